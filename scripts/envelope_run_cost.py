"""Where one envelope run's wall time goes, and what the world template and the compiled
capability check save: runs 1..N of the group-a envelope (default uncertainty, seed 0)
in one process, each flown three ways in turn (the order rotates from run to run):

- ``now``: as ``auvsim envelope`` flies it (the world from :func:`auvsim.world.build_world`'s
  template, the capability check in the compiled loop);
- ``fresh world``: the template cache emptied before the run, so dm_control builds the
  world again;
- ``check in Python``: the compiled loop hands every capability check back to Python.

For each: the assembly, the flight (the compiled loop's share and the Python between its
returns), the record. The three ways give the same record, which is checked. Medians
per way; prints a table and writes JSON (default
``docs/results/bench-issue11/envelope-run-cost.json``).

    python scripts/envelope_run_cost.py [--runs 6] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "disable")

from auvcommon.io import atomic_write_json, to_jsonable  # noqa: E402
from auvsim import guidance_kernel  # noqa: E402
from auvsim import world as world_mod  # noqa: E402
from auvsim.envelope.flight import Job, disturbance_of, run_result  # noqa: E402
from auvsim.flight import assemble, fly, nominal_mission_time  # noqa: E402
from auvsim.planfile import plan_input  # noqa: E402
from auvsim.runner import finish_run  # noqa: E402
from planner.mission import plan_mission  # noqa: E402
from planner.scenario import load_scenario  # noqa: E402
from planner.uncertainty import Uncertainty  # noqa: E402

WAYS = ("now", "fresh world", "check in Python")


def _one(job: Job, k: int, way: str) -> dict[str, Any]:
    pack = guidance_kernel.pack_capability
    if way == "fresh world":
        world_mod._TEMPLATES.clear()
    if way == "check in Python":
        guidance_kernel.pack_capability = lambda profile: None  # type: ignore[assignment]
    try:
        d = disturbance_of(job, k)
        t0 = time.perf_counter()
        fl = assemble(job.scenario, job.plan, disturbance=d, seed=job.seed,
                      compiled_hydrodynamics=True)
        t1 = time.perf_counter()
        log = fly(fl, quiet=True)
        t2 = time.perf_counter()
        record, traj = finish_run(fl, log)
        rec = run_result(k, job, d, record, traj)
        t3 = time.perf_counter()
    finally:
        guidance_kernel.pack_capability = pack
    fast = log.stage_s.get("fast", 0.0)
    return {"assemble_s": t1 - t0, "fly_s": t2 - t1, "compiled_loop_s": fast,
            "python_in_fly_s": (t2 - t1) - fast, "record_s": t3 - t2, "total_s": t3 - t0,
            "mission_s": float(log.t_end), "record": rec}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--out", type=Path,
                    default=Path("docs/results/bench-issue11/envelope-run-cost.json"))
    args = ap.parse_args(argv)
    scenario = load_scenario("group-a")
    plan = plan_input(plan_mission(scenario, "de-pso", 0), scenario)
    job = Job(scenario, plan, scenario.uncertainty or Uncertainty(), 0, 0.1,
              nominal_mission_time(plan, scenario), compiled_hydrodynamics=True)
    _one(job, 0, "now")  # loads the kernels and designs the gains: not measured
    rows: dict[str, list[dict[str, Any]]] = {w: [] for w in WAYS}
    for i, k in enumerate(range(1, args.runs + 1)):
        for j in range(len(WAYS)):
            way = WAYS[(i + j) % len(WAYS)]
            rows[way].append(_one(job, k, way))
            print(f"run {k} {way}: {rows[way][-1]['total_s']:.3f} s", file=sys.stderr)
    same = all(r["record"] == o["record"]
               for w in WAYS[1:] for r, o in zip(rows["now"], rows[w], strict=True))
    keys = ("assemble_s", "fly_s", "compiled_loop_s", "python_in_fly_s", "record_s", "total_s")
    med = {w: {key: statistics.median(r[key] for r in rows[w]) for key in keys} for w in WAYS}
    print(f"| way | {' | '.join(k[:-2].replace('_', ' ') + ' s' for k in keys)} |")
    print("|---|" + "---:|" * len(keys))
    for w in WAYS:
        print(f"| {w} | " + " | ".join(f"{med[w][k]:.3f}" for k in keys) + " |")
    print(f"same records all three ways: {same}; medians over runs 1..{args.runs}, "
          f"load average {os.getloadavg()[0]:.2f}")
    doc = {"runs": list(range(1, args.runs + 1)), "ways": list(WAYS), "medians": med,
           "same_records": same, "load_average_end": list(os.getloadavg()),
           "per_run": {w: [{k: v for k, v in r.items() if k != "record"} for r in rows[w]]
                       for w in WAYS}}
    atomic_write_json(args.out, to_jsonable(doc))
    print(f"wrote {args.out}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
