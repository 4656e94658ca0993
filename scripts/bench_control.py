"""Cost of the control stage per control update, and of the T200 current lookup (issue 11).

Compares source trees (e.g. main and a branch) back to back on this machine: each round
runs one child process per tree, alternating, with ``PYTHONPATH`` set to the tree. A child
plans group-a (DE-PSO, seed 0), flies it for ``--mission`` s of mission time and reads
``FlightLog.stage_s`` (µs per control update by stage, the flight loop's own wall clocks).
Because this machine is shared, it also replays the flight's controller inputs (time,
state, guidance output) through a reset controller ``--repeat`` times and keeps the best
pass (``update_replay_best_us``: a preempted pass only ever reads slower); each state is
fresh and its heading read first, as the flight loop does before the controller. Then it
times ``ThrusterCurve.current_for_thrust`` (the monitor's call, once per update) on
``--calls`` vectors of eight thrusts drawn from ``numpy.random.default_rng(0)`` within the
curve's limits, best of ``--repeat``. Digests of the replayed thrusts and of the currents
check that the trees agree bit for bit. Medians and minima over ``--rounds`` rounds (the
minimum is the pass least disturbed by other load), the load average and the command go
to ``--out`` (JSON), a table to stdout.

    python scripts/bench_control.py --tree before=/tmp/main --tree after=. \\
        [--rounds 3] [--mission 150] [--calls 20000] [--repeat 5] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any


def child(mission: float, calls: int, repeat: int) -> dict[str, Any]:
    """One measurement in this process (the tree is whatever ``PYTHONPATH`` imports)."""
    import numpy as np

    from auvsim import flight
    from auvsim.control import VehicleState
    from planner.mission import plan_mission
    from planner.scenario import load_scenario

    sc = load_scenario("group-a")
    plan = plan_mission(sc, "de-pso", 0)
    fl = flight.assemble(sc, plan, time_limit=mission)
    ctl = fl.vehicle.controller
    inputs = []
    update = ctl.update
    # the flight loop's call: thrust_command (update before it existed)
    name = "thrust_command" if hasattr(ctl, "thrust_command") else "update"
    call = getattr(ctl, name)

    def recording(t: float, state: Any, g: Any) -> Any:
        inputs.append((t, state, g))
        return call(t, state, g)

    vars(ctl)[name] = recording
    log = flight.fly(fl)
    del vars(ctl)[name]
    stage_us = {k: v / log.updates * 1e6 for k, v in log.stage_s.items()}
    clock = time.perf_counter
    best = float("inf")
    thrusts: list[Any] = []
    for _ in range(repeat):
        fresh = [(t, VehicleState(s.position, s.quaternion, s.velocity, s.angular_velocity), g)
                 for t, s, g in inputs]
        for _, s, _ in fresh:
            _ = s.yaw  # read by the flight loop for guidance, before the controller
        ctl.reset()
        thrusts = []
        t0 = clock()
        for t, s, g in fresh:
            thrusts.append(update(t, s, g).thrust)
        best = min(best, clock() - t0)
    replay_digest = hashlib.sha256(np.ascontiguousarray(thrusts).tobytes()).hexdigest()[:16]
    curve = fl.vehicle.thrusters
    lo, hi = curve.limits
    rows = list(np.random.default_rng(0).uniform(lo, hi, size=(calls, 8)))
    lookup = float("inf")
    out: list[Any] = []
    for _ in range(repeat):
        out = []
        t0 = clock()
        for f in rows:
            out.append(curve.current_for_thrust(f))
        lookup = min(lookup, clock() - t0)
    digest = hashlib.sha256(np.ascontiguousarray(out).tobytes()).hexdigest()[:16]
    return {"updates": log.updates, "status": log.status, "stage_us": stage_us,
            "update_replay_best_us": best / len(inputs) * 1e6, "replay_digest": replay_digest,
            "current_for_thrust_us": lookup / calls * 1e6, "current_digest": digest,
            "import": str(Path(flight.__file__).resolve().parent.parent)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", default=[], metavar="NAME=PATH",
                    help="a source tree to measure (repeatable)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--mission", type=float, default=150.0, help="mission seconds flown")
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5, help="replays and lookup passes")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(a.mission, a.calls, a.repeat)))
        return
    trees = dict(t.split("=", 1) for t in a.tree)
    if not trees:
        ap.error("give at least one --tree NAME=PATH")
    load0 = os.getloadavg()
    runs: dict[str, list[dict[str, Any]]] = {k: [] for k in trees}
    for r in range(a.rounds):
        for name, path in trees.items():
            env = dict(os.environ, PYTHONPATH=str(Path(path).resolve()))
            p = subprocess.run([sys.executable, __file__, "--child", "--mission",
                                str(a.mission), "--calls", str(a.calls),
                                "--repeat", str(a.repeat)],
                               env=env, capture_output=True, text=True, check=True)
            res = json.loads(p.stdout.strip().splitlines()[-1])
            runs[name].append(res)
            print(f"round {r} {name}: control stage {res['stage_us']['control']:.1f} µs, "
                  f"update replay {res['update_replay_best_us']:.1f} µs, "
                  f"current_for_thrust {res['current_for_thrust_us']:.2f} µs", flush=True)
    load1 = os.getloadavg()
    summary = {}
    for name, rs in runs.items():
        stages = rs[0]["stage_us"].keys()
        summary[name] = {
            "tree": trees[name],
            "updates": rs[0]["updates"],
            "status": rs[0]["status"],
            "stage_us_per_update_median": {s: statistics.median(x["stage_us"][s] for x in rs)
                                           for s in stages},
            "control_us_per_update": [x["stage_us"]["control"] for x in rs],
            "update_replay_best_us_median": statistics.median(
                x["update_replay_best_us"] for x in rs),
            "update_replay_best_us": [x["update_replay_best_us"] for x in rs],
            "update_replay_min_us": min(x["update_replay_best_us"] for x in rs),
            "control_min_us": min(x["stage_us"]["control"] for x in rs),
            "current_for_thrust_min_us": min(x["current_for_thrust_us"] for x in rs),
            "replay_digest": rs[0]["replay_digest"],
            "current_for_thrust_us_median": statistics.median(
                x["current_for_thrust_us"] for x in rs),
            "current_for_thrust_us": [x["current_for_thrust_us"] for x in rs],
            "current_digest": rs[0]["current_digest"],
        }
    result: dict[str, Any] = {
        "command": "python " + " ".join(sys.argv),
        "load_average_start": list(load0),
        "load_average_end": list(load1),
        "mission_s": a.mission,
        "calls": a.calls,
        "trees": summary,
    }
    names = list(trees)
    if len(names) == 2:
        b, c = (summary[n] for n in names)
        result["ratio"] = {
            "control": c["stage_us_per_update_median"]["control"]
            / b["stage_us_per_update_median"]["control"],
            "update_replay": c["update_replay_best_us_median"]
            / b["update_replay_best_us_median"],
            "current_for_thrust": c["current_for_thrust_us_median"]
            / b["current_for_thrust_us_median"],
            "min_over_rounds": {k: c[k] / b[k] for k in (
                "control_min_us", "update_replay_min_us", "current_for_thrust_min_us")},
            "current_results_identical": b["current_digest"] == c["current_digest"],
            "replayed_thrusts_identical": b["replay_digest"] == c["replay_digest"],
        }
    print(f"{'tree':<10} {'control µs':>11} {'replay µs':>10} {'monitor µs':>11} "
          f"{'current µs':>11}")
    for name, s in summary.items():
        m = s["stage_us_per_update_median"]
        print(f"{name:<10} {m['control']:>11.1f} {s['update_replay_best_us_median']:>10.1f} "
              f"{m['monitor']:>11.1f} {s['current_for_thrust_us_median']:>11.2f}")
    if "ratio" in result:
        print("ratio", json.dumps(result["ratio"]))
    if a.out is not None:
        from auvcommon.io import atomic_write_json

        atomic_write_json(a.out, result)


if __name__ == "__main__":
    main()
