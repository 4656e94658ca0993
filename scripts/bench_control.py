"""Cost of the control stage per control update, and of the T200 current lookup (issue 11).

Compares source trees (e.g. main and a branch) back to back on this machine: each round
runs one child process per tree, alternating, with ``PYTHONPATH`` set to the tree. A child
plans group-a (DE-PSO, seed 0), flies it for ``--mission`` s of mission time and reads
``FlightLog.stage_s`` (µs per control update by stage, the flight loop's own clocks); then
it times ``ThrusterCurve.current_for_thrust`` (what the monitor calls once per update) on
``--calls`` vectors of eight thrusts drawn from ``numpy.random.default_rng(0)`` within the
curve's limits, and hashes the results so that the trees can be checked to agree.
The medians over ``--rounds`` rounds, the machine's load average and the command go to
``--out`` (JSON) and a table to stdout.

    python scripts/bench_control.py --tree before=/tmp/base --tree after=. \\
        [--rounds 3] [--mission 150] [--calls 20000] [--out docs/results/fast-flight/control.json]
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


def child(mission: float, calls: int) -> dict[str, Any]:
    """One measurement in this process (the tree is whatever ``PYTHONPATH`` imports)."""
    import numpy as np

    from auvsim import flight
    from planner.mission import plan_mission
    from planner.scenario import load_scenario

    sc = load_scenario("group-a")
    plan = plan_mission(sc, "de-pso", 0)
    fl = flight.assemble(sc, plan, time_limit=mission)
    log = flight.fly(fl)
    stage_us = {k: v / log.updates * 1e6 for k, v in log.stage_s.items()}
    curve = fl.vehicle.thrusters
    lo, hi = curve.limits
    forces = np.random.default_rng(0).uniform(lo, hi, size=(calls, 8))
    rows = list(forces)
    out = []
    t0 = time.perf_counter()
    for f in rows:
        out.append(curve.current_for_thrust(f))
    lookup_us = (time.perf_counter() - t0) / calls * 1e6
    digest = hashlib.sha256(np.ascontiguousarray(out).tobytes()).hexdigest()[:16]
    return {"updates": log.updates, "status": log.status, "stage_us": stage_us,
            "current_for_thrust_us": lookup_us, "current_digest": digest,
            "import": str(Path(flight.__file__).resolve().parent.parent)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", default=[], metavar="NAME=PATH",
                    help="a source tree to measure (repeatable)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--mission", type=float, default=150.0, help="mission seconds flown")
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(a.mission, a.calls)))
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
                                str(a.mission), "--calls", str(a.calls)],
                               env=env, capture_output=True, text=True, check=True)
            res = json.loads(p.stdout.strip().splitlines()[-1])
            runs[name].append(res)
            print(f"round {r} {name}: control {res['stage_us']['control']:.1f} µs, "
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
            "current_for_thrust": c["current_for_thrust_us_median"]
            / b["current_for_thrust_us_median"],
            "current_results_identical": b["current_digest"] == c["current_digest"],
        }
    print(f"{'tree':<10} {'control µs':>11} {'monitor µs':>11} {'current µs':>11}")
    for name, s in summary.items():
        m = s["stage_us_per_update_median"]
        print(f"{name:<10} {m['control']:>11.1f} {m['monitor']:>11.1f} "
              f"{s['current_for_thrust_us_median']:>11.2f}")
    if "ratio" in result:
        print("ratio", json.dumps(result["ratio"]))
    if a.out is not None:
        from auvcommon.io import atomic_write_json

        atomic_write_json(a.out, result)


if __name__ == "__main__":
    main()
