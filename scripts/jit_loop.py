"""Cost of the compiled flight loop (:mod:`auvsim.loop_kernel`) against the per-update loop.

In one process (issue 11): group-a (DE-PSO, seed 0) planned once and flown for
``--mission`` s of mission time with compiled hydrodynamics (every stage on its compiled
twin), alternately through the compiled loop and through the per-update loop of
:func:`auvsim.flight.fly` (``_FastLoop.covers`` patched to None), ``--rounds`` times after
one warm-up flight each. For each flight: the loop's wall clock per control update
(``FlightLog.wall_s / updates``) and ``FlightLog.stage_s`` per update; the two
trajectories must be identical (one SHA-256 over the recorder's arrays each). Then a bare
``mj_step`` loop on the same compiled model (a fresh ``MjData``, no callback armed), the
steps of one control update per call, best of ``--repeat`` passes. Last, the one-off cost
in fresh processes: a 1 s flight with an empty numba cache (``NUMBA_CACHE_DIR``: every
kernel compiled), with and without the compiled loop, and then from that cache. With
``--bench NAME=FILE`` (the JSON of ``auvsim bench --suite sim``, e.g. of main and of this
tree, run back to back) their sim figures are copied in.
The machine is shared: the load average at the start and the end goes into ``--out``.

    python scripts/jit_loop.py [--mission 200] [--rounds 3] [--repeat 5]
        [--bench after=/tmp/loop-sim.json --bench before=/tmp/main-sim.json]
        [--out docs/results/fast-flight/jit-loop.json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

os.environ.setdefault("MUJOCO_GL", "disable")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from auvsim import flight as fm  # noqa: E402
from planner.mission import plan_mission  # noqa: E402
from planner.scenario import load_scenario  # noqa: E402

_CHILD = """
import os, sys, time
os.environ.setdefault("MUJOCO_GL", "disable")
t0 = time.perf_counter()
from planner.mission import plan_mission
from planner.scenario import load_scenario
from auvsim import flight as fm
if sys.argv[1] == "no":
    fm._FastLoop.covers = staticmethod(lambda flight: None)
sc = load_scenario("group-a")
plan = plan_mission(sc, "de-pso", 0)
fl = fm.assemble(sc, plan, time_limit=1.0, compiled_hydrodynamics=True)
t1 = time.perf_counter()
log = fm.fly(fl)
print(time.perf_counter() - t1)
"""


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        h.update(k.encode())
        h.update(np.ascontiguousarray(arrays[k]).tobytes())
    return h.hexdigest()[:16]


def _fly(sc: Any, plan: Any, mission: float, fast: bool) -> dict[str, Any]:
    covers = fm._FastLoop.covers
    if not fast:
        fm._FastLoop.covers = staticmethod(lambda flight: None)  # type: ignore[method-assign]
    try:
        fl = fm.assemble(sc, plan, time_limit=mission, compiled_hydrodynamics=True)
        log = fm.fly(fl)
    finally:
        fm._FastLoop.covers = covers  # type: ignore[method-assign]
    n = log.updates
    return {"us_per_update": log.wall_s / n * 1e6,
            "stage_us": {k: v / n * 1e6 for k, v in log.stage_s.items()},
            "updates": n, "steps": log.steps, "status": log.status,
            "digest": _digest(fl.recorder.arrays()), "model": fl.world.model,
            "n_ctrl": fl.rates.control_steps}


def _bare_us(model: mujoco.MjModel, n_ctrl: int, calls: int, repeat: int) -> float:
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(calls):
            mujoco.mj_step(model, data, nstep=n_ctrl)
        best = min(best, (time.perf_counter() - t0) / calls * 1e6)
    return best


def _one_off(fast: bool, cache: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, "-c", _CHILD, "yes" if fast else "no"], env=env,
                         capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=float, default=200.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--bench", action="append", default=[])
    ap.add_argument("--out", default="docs/results/fast-flight/jit-loop.json")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    sc = load_scenario("group-a")
    plan = plan_mission(sc, "de-pso", 0)
    rounds: dict[str, list[dict[str, Any]]] = {"fast": [], "per_update": []}
    model, n_ctrl = None, 4
    for r in range(args.rounds + 1):
        for name, fast in (("per_update", False), ("fast", True)):
            res = _fly(sc, plan, args.mission, fast)
            model, n_ctrl = res.pop("model"), res.pop("n_ctrl")
            if r > 0:  # the first round is the warm-up (compiles, caches)
                rounds[name].append(res)
            print(name, r, f"{res['us_per_update']:.1f} us/update", res["digest"], flush=True)
    digests = {res["digest"] for v in rounds.values() for res in v}
    if len(digests) != 1:
        print(f"jit_loop: the trajectories differ: {sorted(digests)}", file=sys.stderr)
        return 1
    assert model is not None
    bare = _bare_us(model, n_ctrl, 2000, args.repeat)
    med = {k: statistics.median(x["us_per_update"] for x in v) for k, v in rounds.items()}
    with tempfile.TemporaryDirectory() as cold_fast, tempfile.TemporaryDirectory() as cold:
        one_off = {"cold_cache_first_flight_s_with_loop": _one_off(True, cold_fast),
                   "cold_cache_first_flight_s_per_update": _one_off(False, cold),
                   "warm_cache_first_flight_s_with_loop": _one_off(True, cold_fast),
                   "warm_cache_first_flight_s_per_update": _one_off(False, cold)}
    out: dict[str, Any] = {
        "command": "python scripts/jit_loop.py " + " ".join(argv or sys.argv[1:]),
        "scenario": "group-a (de-pso, seed 0)", "mission_s": args.mission,
        "load_average_start": load0, "load_average_end": os.getloadavg(),
        "rounds": rounds, "digest": digests.pop(),
        "median_us_per_update": med,
        "bare_mj_step_us_per_update": bare,
        "per_update_over_fast": med["per_update"] / med["fast"],
        "fast_loop_over_bare": bare / med["fast"],
        "one_off": one_off,
    }
    out["bench_sim"] = {}
    for spec in args.bench:
        name, _, path = spec.partition("=")
        with open(path, encoding="utf-8") as f:
            sim = json.load(f)["suites"]["sim"]["data"]
        out["bench_sim"][name] = {k: v for k, v in sim.items() if k in (
            "loop_over_bare", "loop_steps_per_s", "bare_steps_per_s", "real_time_factor",
            "us_per_control_update", "bare_us_per_control_update", "sim_steps",
            "mission_time_s", "completed", "contacts") or "batch" in k}
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(out, f, indent=1)
    print(json.dumps({k: out[k] for k in ("median_us_per_update", "bare_mj_step_us_per_update",
                                          "fast_loop_over_bare", "one_off")}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
