"""The monitor and record stages with the compiled twin (auvsim/monitor_kernel.py) against a
reference tree, back to back, and the twin's cold-cache compile time.

1. **stages**: group-a (de-pso, seed 0) flown ``--seconds`` of mission with compiled
   hydrodynamics, twice per child process (the second flight is warm: numba's cache is
   loaded and the code has run); the children alternate between the reference tree and
   this one, ``--repeat`` each. Each stage of :func:`auvsim.flight.fly` in µs per control
   update (``FlightLog.stage_s`` / updates) of the warm flight; medians, and this tree's
   median over the reference's. The same figures as /work/coord/golden/stage_us.py.
2. **compile**: in a child with an empty ``NUMBA_CACHE_DIR``, the seconds to compile the
   four entry points (``observe``, ``check``, ``row_values``, ``record``, with every
   function they call) for the flight's argument types; then the same with that cache
   filled (the load).

    python scripts/jit_monitor_cost.py --base /tmp/ref [--seconds 200] [--repeat 3] \\
        [--out docs/results/fast-flight/jit-monitor.json]

``--base`` is a checkout of the reference commit (``git archive <commit> | tar -x``). The
machine is shared: compare the ratios of one run; the load average is recorded.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STAGE_KEYS = ("physics", "monitor", "guidance", "control", "record")


def child_stages(seconds: float) -> None:
    """Two flights with the code on ``sys.path``; one JSON line: the warm one's stages."""
    os.environ.setdefault("MUJOCO_GL", "disable")
    from auvsim import flight as fl
    from planner.mission import plan_mission
    from planner.scenario import load_scenario

    sc = load_scenario("group-a")
    plan = plan_mission(sc, "de-pso", 0)
    out = {}
    for _ in range(2):
        f = fl.assemble(sc, plan, time_limit=seconds, compiled_hydrodynamics=True)
        log = fl.fly(f)
        out = {"updates": log.updates, "status": log.status, "wall_s": log.wall_s,
               "compiled_monitor": getattr(f.monitor, "_kernel", None) is not None,
               "us_per_update": {s: v / log.updates * 1e6 for s, v in log.stage_s.items()}}
    print(json.dumps(out))


def child_compile() -> None:
    """Compile (or load) the twin's entry points; one JSON line with the seconds."""
    t0 = time.perf_counter()
    from auvsim import monitor_kernel as mk

    t1 = time.perf_counter()
    sigs = {"observe": "(int64[::1], float64[::1], float64, float64, int64)",
            "check": "(int64[::1], float64[::1], float64)",
            "row_values": "(int64[::1], float64[::1])",
            "record": "(int64[::1], float64[::1], int64[::1], int64, float64, int64, int64)"}
    each = {}
    for name, sig in sigs.items():
        a = time.perf_counter()
        getattr(mk, name).compile(sig)
        each[name] = time.perf_counter() - a
    print(json.dumps({"import_s": t1 - t0, "entry_s": each,
                      "total_s": sum(each.values())}))


def _run(tree: Path, args: list[str], env: dict[str, str] | None = None) -> dict:
    e = dict(os.environ, PYTHONPATH=str(tree), MUJOCO_GL="disable", **(env or {}))
    r = subprocess.run([sys.executable, str(Path(__file__).resolve()), *args], env=e,
                       capture_output=True, text=True, check=True, cwd=tree)
    return json.loads(r.stdout.strip().splitlines()[-1])


def _paired(runs: dict[str, list[dict]], stage: str) -> list[float]:
    """Each pair's this/reference ratio of ``stage`` over that of guidance + control."""
    def us(r: dict, k: str) -> float:
        u = r["us_per_update"]
        return u["monitor"] + u["record"] if k == "monitor+record" else u[k]
    out = []
    for ref, this in zip(runs["reference"], runs["this"], strict=True):
        load = (us(this, "guidance") + us(this, "control")) / (us(ref, "guidance")
                                                               + us(ref, "control"))
        out.append(us(this, stage) / us(ref, stage) / load)
    return out


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, help="the reference tree (required)")
    ap.add_argument("--seconds", type=float, default=200.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", type=Path, default=ROOT / "docs/results/fast-flight/jit-monitor.json")
    ap.add_argument("--child", choices=("stages", "compile"))
    a = ap.parse_args()
    if a.child == "stages":
        child_stages(a.seconds)
        return
    if a.child == "compile":
        child_compile()
        return
    if a.base is None:
        ap.error("--base is required")
    load0 = _load()
    runs: dict[str, list[dict]] = {"reference": [], "this": []}
    for _ in range(a.repeat):
        for side, tree in (("reference", a.base.resolve()), ("this", ROOT)):
            r = _run(tree, ["--child", "stages", "--seconds", str(a.seconds)])
            runs[side].append(r)
            print(side, {k: round(v, 1) for k, v in r["us_per_update"].items()}, flush=True)
    med = {side: {k: statistics.median(r["us_per_update"][k] for r in rs) for k in STAGE_KEYS}
           for side, rs in runs.items()}
    with tempfile.TemporaryDirectory() as cache:
        cold = _run(ROOT, ["--child", "compile"], {"NUMBA_CACHE_DIR": cache})
        warm = _run(ROOT, ["--child", "compile"], {"NUMBA_CACHE_DIR": cache})
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                          capture_output=True, text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                cwd=ROOT, capture_output=True, text=True).stdout.strip())
    doc = {
        "command": "python scripts/jit_monitor_cost.py " + " ".join(sys.argv[1:]),
        "this_commit": head + ("+dirty" if dirty else ""),
        "base": str(a.base),
        "case": f"group-a de-pso seed 0, {a.seconds:g} s mission, compiled hydrodynamics, "
                "the second (warm) flight of each child process",
        "loadavg_start": load0, "loadavg_end": _load(), "cpus": os.cpu_count(),
        "median_us_per_update": {s: {k: round(v, 2) for k, v in m.items()}
                                 for s, m in med.items()},
        "ratio_this_over_reference": {k: round(med["this"][k] / med["reference"][k], 3)
                                      for k in STAGE_KEYS},
        "monitor_plus_record_us": {s: round(m["monitor"] + m["record"], 2)
                                   for s, m in med.items()},
        "paired_ratio_over_load": {
            "what": "per pair (reference run i, this run i): this/reference of the stage over "
                    "this/reference of guidance + control (code the two trees share, so its "
                    "ratio is the load's); the median over the pairs",
            **{k: round(statistics.median(_paired(runs, k)), 3)
               for k in ("monitor", "record", "monitor+record")}},
        "runs": runs,
        "compile_cold_cache": cold, "compile_warm_cache": warm,
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(doc, indent=1) + "\n")
    print(json.dumps({k: doc[k] for k in ("median_us_per_update", "ratio_this_over_reference",
                                          "monitor_plus_record_us", "paired_ratio_over_load")},
                     indent=1))
    print("compile cold", round(cold["total_s"], 2), "s; warm", round(warm["total_s"], 2), "s")


if __name__ == "__main__":
    main()
