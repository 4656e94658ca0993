"""Suite ``envelope``: Monte Carlo runs of group-a per second on 1 and 2 Dask workers.

The group-a plan (:func:`auvsim.bench.sim.group_a_plan`) is flown under the scenario's
``[uncertainty]`` (DESIGN.md §10 defaults for the built-ins: turbulent current, navigation
error, thruster faults, start jitter) by :func:`auvsim.envelope.core.run_envelope`, the
same code path as ``auvsim envelope``: the same ``runs`` runs (indices ``0 .. runs-1`` of
the bench seed) on a LocalCluster of one, then two single-threaded worker processes.
Runs per second are taken over the map of the runs (cluster start excluded; each
worker's first run includes its one-off gain design); the scaling efficiency is
``rate(2) / (2 rate(1))`` and the envelope's real-time factor the mission time flown
by all runs over the map's wall time. The projected wall time of a 200-run envelope
(DESIGN.md §10's default) on 2 workers is ``200 / rate(2)``. ``--quick`` flies the
first 10 s of each run.

The full 200-run envelope with its results and the current polar is measured by
``scripts/bench_envelope.py`` (docs/results/envelope/).

The issue-11 batch figures are these runs seen as a batch of flights of one mission:
``batch_over_bare_per_core_2_workers`` (physics steps per second per core on 2 workers
over bare ``mj_step`` of the same model, no callback) and
``batch_real_time_factor_2_workers``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

from auvsim.bench.common import BenchContext, SuiteResult, Table, require
from auvsim.bench.sim import group_a_plan

NAME = "envelope"
RUNS = 12  # per worker count: enough that a worker's one-off start is a small share
QUICK_RUNS = 2
QUICK_TIME_LIMIT = 10.0  # s of mission time per run in --quick
TARGET_RUNS = 200  # DESIGN.md §10's default --runs


def run(ctx: BenchContext) -> SuiteResult:
    """The same runs on 1 and 2 workers: runs/s, scaling efficiency, real-time factor."""
    core = require("auvsim.envelope.core", "the envelope suite")
    flight_mod = require("auvsim.envelope.flight", "the envelope suite")
    from auvsim.flight import nominal_mission_time
    from planner.scenario import load_scenario
    from planner.uncertainty import Uncertainty

    scenario = load_scenario("group-a")
    plan = group_a_plan(ctx)
    from auvsim.planfile import plan_input

    pin = plan_input(plan, scenario)
    limit = QUICK_TIME_LIMIT if ctx.quick else None
    job = flight_mod.Job(scenario, pin, scenario.uncertainty or Uncertainty(), ctx.seed, 0.1,
                         nominal_mission_time(pin, scenario), time_limit_s=limit,
                         compiled_hydrodynamics=True)  # the fastest flights there are
    runs = QUICK_RUNS if ctx.quick else RUNS
    rows: dict[int, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            ctx.log(f"envelope: {runs} runs of group-a on {workers} worker(s)")
            load0 = os.getloadavg()[0]
            res = core.run_envelope(job, runs, Path(tmp) / f"w{workers}", plan_file="plan",
                                    workers=workers, tolerance=False, quiet=ctx.quiet)
            doc = res.doc
            t = doc["timings"]
            mission = sum(float(r["mission_time_s"] or 0.0) for r in doc["runs"])
            rows[workers] = {
                "runs": runs, "workers": doc["workers"], "runs_s": t["runs_s"],
                "runs_per_s": t["runs_per_s"], "mission_s": mission,
                "real_time_factor": mission / t["runs_s"],
                "run_wall_time_s": t["run_wall_time_s"], "wall_time_s": doc["wall_time_s"],
                "contact_runs": doc["summary"]["contact_runs"],
                "failed_runs": doc["summary"]["failed_runs"],
                "load_average_1min": [load0, os.getloadavg()[0]],
                "records": [{k: r[k] for k in ("index", "status", "contacts",
                                                "min_clearance_m", "mission_time_s")}
                            for r in doc["runs"]],
            }
    # the envelope's many flights of one mission, per core, against bare mj_step of the
    # same compiled model (the batch figures: the runs are this batch)
    from auvsim.bench.sim import bare_steps_per_s
    from auvsim.world import build_world

    world = build_world(scenario, waypoints=pin.waypoints, timestep=0.01)
    bare = bare_steps_per_s(world.model, 20_000)
    steps_per_core = rows[2]["mission_s"] / float(world.model.opt.timestep) \
        / rows[2]["runs_s"] / rows[2]["workers"]
    same = rows[1]["records"] == rows[2]["records"]
    r1, r2 = rows[1]["runs_per_s"], rows[2]["runs_per_s"]
    eff = r2 / (2.0 * r1)
    projected = TARGET_RUNS / r2
    t = Table(
        "Envelope: group-a Monte Carlo runs (default uncertainty) on a Dask LocalCluster",
        ["workers", "runs", "map wall s", "runs/s", "mean run wall s", "mission s flown",
         "real-time factor", "contact runs", "failed runs", "load avg (start, end)"])
    for r in rows.values():
        t.add(str(r["workers"]), r["runs"], r["runs_s"], r["runs_per_s"],
              r["run_wall_time_s"]["mean"], r["mission_s"], r["real_time_factor"],
              r["contact_runs"], r["failed_runs"],
              f"{r['load_average_1min'][0]:.2f}, {r['load_average_1min'][1]:.2f}")
    t.notes.append(f"Scaling efficiency rate(2) / (2 rate(1)) = {eff:.3f}; projected "
                   f"{TARGET_RUNS}-run envelope on 2 workers: {projected:.0f} s of runs "
                   f"(plus the cluster start).")
    t.notes.append("The same runs on 1 and 2 workers gave "
                   + ("identical records." if same else "DIFFERENT records (a bug)."))
    t.notes.append(f"As a batch of flights of one mission: {steps_per_core:.0f} physics steps/s "
                   f"per core on 2 workers against {bare:.0f} of bare mj_step on the same "
                   f"model: {steps_per_core / bare:.4f} of bare per core.")
    if ctx.quick:
        t.notes.append(f"--quick: each run flies the first {QUICK_TIME_LIMIT:g} s only.")
    data = {"scenario": "group-a", "runs": runs, "time_limit_s": limit,
            "workers": {str(w): r for w, r in rows.items()},
            "envelope_runs_per_s_1_worker": r1, "envelope_runs_per_s_2_workers": r2,
            "envelope_scaling_efficiency": eff,
            "envelope_real_time_factor_2_workers": rows[2]["real_time_factor"],
            "projected_200_run_wall_s_2_workers": projected,
            "identical_on_1_and_2_workers": same,
            "bare_steps_per_s": bare,
            "batch_steps_per_s_per_core_2_workers": steps_per_core,
            "batch_over_bare_per_core_2_workers": steps_per_core / bare,
            "batch_real_time_factor_2_workers": rows[2]["real_time_factor"]}
    return SuiteResult(NAME, tables=[t], data=data)
