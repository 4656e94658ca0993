"""Digests of three plans, to show that a change keeps every plan bit for bit.

The plans: group-a and group-b with the defaults of ``auvsim plan`` (de-pso, seed 0), and
group-a with the paper's budget (``--order-method swap-pso --iters 400``). For each, a
SHA-256 over the plan file's content less its timings (``Plan.to_dict(timings=False)``:
every waypoint, the order, every leg record and length, the settings and the
convergence curves, floats as their shortest round-trip repr), one over the waypoint
array's bytes, and the plain length and order to read. Run it on two trees and compare
the files:

    PYTHONPATH=<tree> python scripts/plan_digests.py OUT.json

``--twin`` (a tree with the compiled leg kernels, ``planner.legframe.COMPILED``) plans
more cases in this one process both ways, compiled and with the numpy reference, and
records both digests: the three above, LDIW-PSO and LCPSO on group-a and group-b, seeds
1 and 2, and generated farms of 20 and 40 cages (``planner.farms.generate_farm``, seed 0).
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

TWIN_FARMS = (20, 40)
CASES: dict[str, tuple[str, dict[str, Any]]] = {
    "group-a": ("group-a", {}),
    "group-b": ("group-b", {}),
    "group-a-swap-pso-400": ("group-a", {"order_method": "swap-pso", "iters": 400}),
}


def plan_record(scenario: Any, options: dict[str, Any], algorithm: str = "de-pso",
                seed: int = 0) -> dict[str, Any]:
    """The digests of one plan (``scenario``: a built-in name or a Scenario)."""
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    plan = plan_mission(scenario, algorithm, seed, **options)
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


def twins() -> dict[str, Any]:
    """Each case planned compiled and with the numpy reference, in this process."""
    from planner import legframe
    from planner.farms import generate_farm

    cases: list[tuple[str, Any, dict[str, Any], str, int]] = [
        (name, sc, opt, "de-pso", 0) for name, (sc, opt) in CASES.items()]
    for sc, alg, seed in [(s, a, k) for s in ("group-a", "group-b")
                          for a in ("ldiw-pso", "lcpso") for k in (1, 2)]:
        cases.append((f"{sc}-{alg}-seed{seed}", sc, {}, alg, seed))
    for n in TWIN_FARMS:
        cases.append((f"farm-{n}", generate_farm(n, rng=np.random.default_rng(0),
                                                 name=f"farm-{n}"), {}, "de-pso", 0))
    out: dict[str, Any] = {}
    default = legframe.COMPILED
    try:
        for name, sc, opt, alg, seed in cases:
            both = {}
            for compiled in (True, False):
                legframe.COMPILED = compiled
                both["compiled" if compiled else "numpy"] = plan_record(sc, opt, alg, seed)
            keys = ("plan_json", "waypoints", "length_m", "order", "legs_nfev")
            same = all(both["compiled"][k] == both["numpy"][k] for k in keys)
            out[name] = {**both, "identical": same}
            print(f"twin {name}: {'identical' if same else 'DIFFERENT'} "
                  f"({both['compiled']['total_s']:.3f} s compiled, "
                  f"{both['numpy']['total_s']:.3f} s numpy)", flush=True)
    finally:
        legframe.COMPILED = default
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--twin", action="store_true",
                    help="also plan more cases compiled and with the numpy reference")
    args = ap.parse_args(argv)
    import planner

    root = Path(planner.__file__).resolve().parent.parent  # the tree measured
    commit = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                            "--untracked-files=no"], capture_output=True, text=True).stdout
    commit += "+changes" if dirty.strip() else ""
    out: dict[str, Any] = {"tree": str(root), "commit": commit, "seed": 0,
                           "algorithm": "de-pso"}
    for name, (scenario, options) in CASES.items():
        out[name] = plan_record(scenario, options)
        print(f"{name}: {out[name]['plan_json']} {out[name]['waypoints']} "
              f"{out[name]['length_m']!r} m")
    if args.twin:
        out["twin"] = twins()
        out["twin_all_identical"] = all(v["identical"] for v in out["twin"].values())
    atomic_write_json(args.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
