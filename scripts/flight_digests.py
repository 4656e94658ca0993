"""Digests of six short flights, to show that a change keeps every flight bit for bit.

The flights: group-a nominal, group-b in a 0.3 m/s current, three group-a envelope runs
(default uncertainty, seed 0, runs 1, 2 and 5: turbulence, navigation error, faults,
start jitter), each cut at 250 s, and a path straight through cage_1 (60 s, a contact).
For each, a SHA-256 over every trajectory array and one over run.json without its
wall-clock fields. ``--compiled`` chooses the hydrodynamics (``auto``, ``yes``, ``no``;
the tree measured may not have the option). Run it on two trees and compare the files:

    PYTHONPATH=<tree> python scripts/flight_digests.py OUT.json [--compiled yes]
"""

from __future__ import annotations

import argparse
import hashlib
import inspect
import json
import os
import sys
import time
from types import SimpleNamespace
from typing import Any

os.environ.setdefault("MUJOCO_GL", "disable")

import numpy as np  # noqa: E402

from auvsim.disturbances import draw, run_rng  # noqa: E402
from auvsim.runner import simulate  # noqa: E402
from planner.mission import plan_mission  # noqa: E402
from planner.scenario import load_scenario  # noqa: E402
from planner.uncertainty import Uncertainty  # noqa: E402

WALL_CLOCK = ("wall_time_s", "setup_time_s", "loop_time_s", "real_time_factor")
THROUGH_CAGE_1 = SimpleNamespace(waypoints=[[20.0, 12.0, -20.0], [20.0, 38.0, -20.0]],
                                 inspection_waypoints=[])


def arrays_digest(arrays: dict[str, Any]) -> str:
    """SHA-256 (16 hex digits) over the named arrays, by name, bytes as stored."""
    h = hashlib.sha256()
    for k in sorted(arrays):
        v = arrays[k]
        if isinstance(v, np.ndarray):
            h.update(k.encode())
            h.update(np.ascontiguousarray(v).tobytes())
    return h.hexdigest()[:16]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--compiled", choices=("auto", "yes", "no"), default="auto")
    args = ap.parse_args(argv)
    extra: dict[str, Any] = {}
    if args.compiled != "auto":
        if "compiled_hydrodynamics" not in inspect.signature(simulate).parameters:
            print("flight_digests: this tree has no compiled hydrodynamics", file=sys.stderr)
            return 2
        extra["compiled_hydrodynamics"] = args.compiled == "yes"
    t0 = time.perf_counter()
    a, b = load_scenario("group-a"), load_scenario("group-b")
    pa, pb = plan_mission(a, "de-pso", 0), plan_mission(b, "de-pso", 0)
    cases: dict[str, tuple[Any, Any, dict[str, Any]]] = {
        "a-nominal": (a, pa, {"time_limit": 250.0}),
        "b-current": (b, pb, {"time_limit": 250.0, "current": (0.3, 0.1, 0.0)}),
    }
    for k in (1, 2, 5):
        d = draw(Uncertainty(), run_rng(0, k), 760.0)
        cases[f"a-env{k}"] = (a, pa, {"time_limit": 250.0, "disturbance": d})
    cases["a-through"] = (a, THROUGH_CAGE_1, {"time_limit": 60.0})
    out: dict[str, Any] = {}
    for name, (scenario, plan, kw) in cases.items():
        record, traj = simulate(scenario, plan, **kw, **extra)
        r = record.to_json()
        text = json.dumps({k: v for k, v in r.items() if k not in WALL_CLOCK},
                          sort_keys=True, default=str)
        out[name] = {"traj": arrays_digest(vars(traj)),
                     "record": hashlib.sha256(text.encode()).hexdigest()[:16],
                     "status": r["status"], "contacts": r["contacts"], "n": len(traj.t)}
        print(name, out[name], flush=True)
    print(f"wall {time.perf_counter() - t0:.1f} s")
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
