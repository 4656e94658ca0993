"""Digests of three plans, to show that a change keeps every plan bit for bit.

The plans: group-a and group-b with the defaults of ``auvsim plan`` (de-pso, seed 0), and
group-a with the paper's budget (``--order-method swap-pso --iters 400``). For each, a
SHA-256 over the plan file's content less its timings (``Plan.to_dict(timings=False)``:
every waypoint, the order, every leg record and length, the settings and the
convergence curves, floats as their shortest round-trip repr), one over the waypoint
array's bytes, and the plain length and order to read. Run it on two trees and compare
the files:

    PYTHONPATH=<tree> python scripts/plan_digests.py OUT.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from auvcommon.io import atomic_write_json
from planner.mission import plan_mission
from planner.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from flight_digests import arrays_digest  # noqa: E402  (the project's one arrays digest)

CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "group-a": ("group-a", {}),
    "group-b": ("group-b", {}),
    "group-a-swap-pso-400": ("group-a", {"order_method": "swap-pso", "iters": 400}),
}


def plan_record(scenario: str, options: dict[str, Any]) -> dict[str, Any]:
    """The digests of one plan (seed 0, de-pso)."""
    plan = plan_mission(load_scenario(scenario), "de-pso", 0, **options)
    doc = plan.to_dict(timings=False)
    text = json.dumps(doc, sort_keys=True)
    return {
        "plan_json": hashlib.sha256(text.encode()).hexdigest()[:16],
        "waypoints": arrays_digest({"waypoints": np.asarray(plan.waypoints, dtype=float)}),
        "n_waypoints": len(plan.waypoints),
        "length_m": plan.length_m,
        "order": list(plan.order),
        "legs_nfev": [leg.nfev for leg in plan.legs],
        "total_s": plan.timings["total_s"],  # for reading only; not part of a digest
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    args = ap.parse_args(argv)
    import planner

    root = Path(planner.__file__).resolve().parent.parent  # the tree measured
    commit = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    out: dict[str, Any] = {"tree": str(root), "commit": commit, "seed": 0,
                           "algorithm": "de-pso"}
    for name, (scenario, options) in CASES.items():
        out[name] = plan_record(scenario, options)
        print(f"{name}: {out[name]['plan_json']} {out[name]['waypoints']} "
              f"{out[name]['length_m']!r} m")
    atomic_write_json(args.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
