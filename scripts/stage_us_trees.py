"""The per-stage cost of a flight (µs per control update) in two source trees, back to back.

Runs ``/work/coord/golden/stage_us.py`` (group-a, compiled hydrodynamics, two flights:
the second is warm) in a child process per tree (``PYTHONPATH=<tree>``), the trees
alternating ``--rounds`` times, and writes every printed flight line, parsed, with the
medians of the warm flights and the load averages.

    python scripts/stage_us_trees.py BASE_TREE [--seconds 200] [--rounds 2] \
        [--script /work/coord/golden/stage_us.py] \
        [--out docs/results/fast-flight/jit-guidance-stage-us.json]
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parents[1]


def _run(tree: Path, script: str, seconds: float) -> list[dict[str, Any]]:
    env = dict(os.environ, PYTHONPATH=str(tree), MUJOCO_GL="disable")
    out = subprocess.run([sys.executable, script, str(seconds)], cwd=tree, env=env,
                         check=True, capture_output=True, text=True).stdout
    flights = []
    for line in out.splitlines():
        if line.startswith("flight "):
            head, _, stages = line.partition("{")
            words = head.split()
            flights.append({"flight": int(words[1]), "status": words[2],
                            "steps": int(words[3]), "updates": int(words[4]),
                            "wall_s": float(words[6]),
                            "us_per_update": ast.literal_eval("{" + stages)})
    return flights


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base", type=Path, help="the source tree to compare with")
    ap.add_argument("--seconds", type=float, default=200.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--script", default="/work/coord/golden/stage_us.py")
    ap.add_argument("--out", type=Path,
                    default=HERE / "docs/results/fast-flight/jit-guidance-stage-us.json")
    args = ap.parse_args()
    trees = {"base": args.base.resolve(), "this": HERE}
    load0 = os.getloadavg()
    runs: dict[str, list[list[dict[str, Any]]]] = {k: [] for k in trees}
    for _ in range(args.rounds):
        for name, tree in trees.items():
            runs[name].append(_run(tree, args.script, args.seconds))
    warm = {name: statistics.median(r[-1]["us_per_update"]["guidance"] for r in rs)
            for name, rs in runs.items()}
    result = {
        "command": "python scripts/stage_us_trees.py " + " ".join(sys.argv[1:]),
        "trees": {k: str(v) for k, v in trees.items()},
        "load_start": load0, "load_end": os.getloadavg(),
        "runs": runs,
        "guidance_us_warm_median": warm,
        "guidance_ratio_this_over_base": warm["this"] / warm["base"],
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("guidance_us_warm_median",
                                             "guidance_ratio_this_over_base")}, indent=2))


if __name__ == "__main__":
    main()
