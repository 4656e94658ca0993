"""What one ``auvsim plan`` costs in a fresh process, for several trees, runs interleaved.

``auvsim bench --suite plan`` times plans inside one process (``timings.total_s``, without
imports or the one-off load of the compiled leg kernels). This script runs the command
line itself, ``python -m auvsim plan SCENARIO --no-plot --quiet``, ``--runs`` times per
tree, the trees taking turns so that they share the machine's load, and records per run
the process's wall time and the plan file's ``timings`` (``total_s``, ``cpu_s`` and, where
the tree has it, ``kernel_load_s``) and the process's CPU seconds, with the load
average before and after.
``--cold`` gives every run an empty numba cache (``NUMBA_CACHE_DIR``), so that
``kernel_load_s`` is the compilation of the kernels, as on a fresh CI checkout::

    python scripts/plan_fresh_process.py --tree main=/work/main --tree new=. \\
        --runs 5 --out docs/results/plan-fast/fresh-process.json
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from auvcommon.io import atomic_write_json


def one_run(tree: Path, scenario: str, out_dir: Path, cold: bool) -> dict[str, Any]:
    """Plan once in a fresh interpreter with ``tree`` first on the path."""
    out = out_dir / "plan.json"
    env = {**os.environ, "PYTHONPATH": str(tree)}
    if cold:
        env["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(dir=out_dir)
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "auvsim", "plan", scenario, "--out", str(out),
                           "--no-plot", "--quiet"], cwd=tree, env=env, capture_output=True,
                          text=True)
    wall = time.perf_counter() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"plan_fresh_process: {tree}: exit {proc.returncode}: "
                         f"{proc.stderr.strip()[-300:]}")
    tim = json.loads(out.read_text())["timings"]
    return {"process_wall_s": wall, "process_cpu_s": cpu, "total_s": tim["total_s"],
            "cpu_s": tim["cpu_s"], "kernel_load_s": tim.get("kernel_load_s")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", required=True, metavar="NAME=PATH")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--scenario", default="group-a")
    ap.add_argument("--out", required=True)
    ap.add_argument("--cold", action="store_true", help="an empty numba cache for every run")
    args = ap.parse_args(argv)
    trees = {}
    for spec in args.tree:
        name, _, path = spec.partition("=")
        trees[name] = Path(path).resolve()
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in trees}
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.runs):
            for name, tree in trees.items():
                runs[name].append(one_run(tree, args.scenario, Path(tmp), args.cold))
    load_after = os.getloadavg()
    summary = {name: {key: statistics.median(r[key] for r in rs)
                      for key in ("process_wall_s", "process_cpu_s", "total_s", "cpu_s")}
               for name, rs in runs.items()}
    doc = {"scenario": args.scenario, "runs_per_tree": args.runs, "cold_numba_cache": args.cold,
           "trees": {k: str(v) for k, v in trees.items()},
           "loadavg_before": list(load_before), "loadavg_after": list(load_after),
           "median": summary, "runs": runs}
    atomic_write_json(args.out, doc)
    for name, s in summary.items():
        print(f"{name}: process {s['process_wall_s']:.3f} s ({s['process_cpu_s']:.3f} s CPU), "
              f"total_s {s['total_s']:.3f}, cpu_s {s['cpu_s']:.3f} (median of {args.runs})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
