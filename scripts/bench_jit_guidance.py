"""Cost of the guidance stage per 25 Hz control update: the Python update against its
compiled twin (auvsim.guidance_kernel), in one process.

Two figures per variant, on the same group-a flight (de-pso plan, seed 0; compiled
hydrodynamics in both, as /work/coord/golden/stage_us.py flies it):

- ``fly_us``: ``FlightLog.stage_s["guidance"] / updates`` of a whole flight (the stage
  in the loop: ``VehicleState.from_qpos_qvel``, its heading, ``Guidance.update``);
  ``fly_update_us`` / ``fly_update_cpu_us``: ``Guidance.update`` alone inside that
  flight, wall and thread CPU time (``time.thread_time``), timed by a wrapper that both
  variants carry;
- ``update_us`` / ``update_cpu_us``: ``Guidance.update`` alone, replayed on the inputs
  the flight gave it (time, position, velocity, heading), fresh guidance each repeat,
  best of ``--repeat``, in wall and in process CPU time (``time.process_time`` leaves out
  the time other processes hold the shared cores).

The variants alternate round by round after one warm-up flight each (the first call of
the compiled update loads it from numba's cache). The replay checks that both variants
give the same outputs bit for bit (``outputs_identical``). ``compile_cold_s`` is the
time to compile the kernel into an empty numba cache and run its first update, in a
fresh child process (importing numpy, numba and the guidance included);
``load_warm_s`` the same with the cache filled; ``load_warm_after_hydro_kernel_s`` with
the cache filled in a process that has loaded the compiled hydrodynamics first (as a
compiled flight has).

    python scripts/bench_jit_guidance.py [--seconds 200] [--rounds 3] [--repeat 3] \
        [--out docs/results/fast-flight/jit-guidance.json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parents[1]
os.environ.setdefault("MUJOCO_GL", "disable")

_FIRST_CALL = """
import sys
import time
if sys.argv[1] == "after-hydro":
    from auvsim import hydro_kernel  # numba's JIT started, as in a compiled flight
t0 = time.perf_counter()
import numpy as np
from auvsim.guidance import Guidance
g = Guidance(np.array([[0.0, 0.0, -5.0], [5.0, 0.0, -5.0]]), [], compiled=True)
assert g.compiled
g.update(0.0, np.array([0.0, 0.0, -5.0]), np.zeros(3), 0.0)
print(time.perf_counter() - t0)
"""


def _first_call_s(cache_dir: str, mode: str = "alone") -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, PYTHONPATH=str(HERE))
    out = subprocess.run([sys.executable, "-c", _FIRST_CALL, mode], env=env, check=True,
                         capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def _digest(outs: list[Any]) -> str:
    h = hashlib.sha256()
    for o in outs:
        h.update(o.position_ref.tobytes())
        h.update(o.velocity_ref.tobytes())
        h.update(repr((o.yaw_ref, o.yaw_rate_ref, int(o.mode), o.segment,
                       o.cross_track_error, o.path_s, o.hold_elapsed, o.reached,
                       o.inspected)).encode())
    return h.hexdigest()[:16]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=200.0, help="mission time limit (s)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=str(HERE / "docs/results/fast-flight/jit-guidance.json"))
    args = ap.parse_args()

    from auvsim import flight
    from auvsim.guidance import Guidance
    from planner.mission import plan_mission
    from planner.scenario import load_scenario

    load0 = os.getloadavg()
    sc = load_scenario("group-a")
    plan = plan_mission(sc, "de-pso", 0)

    def assemble(compiled: bool, seconds: float) -> flight.Flight:
        fl = flight.assemble(sc, plan, time_limit=seconds, compiled_hydrodynamics=True)
        assert fl.guidance.compiled
        if not compiled:
            fl.guidance._leave_compiled()  # a fresh guidance: the Python path from the start
        return fl

    # the inputs guidance sees in this flight, for the replay
    fl = assemble(False, args.seconds)
    inputs: list[tuple[float, Any, Any, float]] = []
    update = fl.guidance.update

    def recording(t: float, position: Any, velocity: Any = None, yaw: Any = None) -> Any:
        inputs.append((t, position, velocity, yaw))
        return update(t, position, velocity, yaw)

    fl.guidance.update = recording  # type: ignore[method-assign]
    flight.fly(fl)

    def fresh(compiled: bool) -> Guidance:
        g = assemble(compiled, 1.0).guidance
        g.reset()
        return g

    def replay(compiled: bool) -> tuple[float, float, str]:
        best_w = best_c = float("inf")
        digest = ""
        for _ in range(args.repeat):
            g = fresh(compiled)
            up = g.update
            outs = []
            w0, c0 = time.perf_counter(), time.process_time()
            for t, p, v, y in inputs:
                outs.append(up(t, p, v, y))
            w1, c1 = time.perf_counter(), time.process_time()
            best_w, best_c = min(best_w, w1 - w0), min(best_c, c1 - c0)
            digest = _digest(outs)
        n = len(inputs)
        return best_w / n * 1e6, best_c / n * 1e6, digest

    for compiled in (False, True):  # warm-up: the compiled update's first call
        flight.fly(assemble(compiled, 5.0))
    rounds: dict[str, list[dict[str, float]]] = {"python": [], "compiled": []}
    digests: dict[str, str] = {}
    status: dict[str, Any] = {}
    wall, cpu = time.perf_counter, time.thread_time
    for _ in range(args.rounds):
        for name, compiled in (("python", False), ("compiled", True)):
            fl = assemble(compiled, args.seconds)
            spent = [0.0, 0.0]
            inner = fl.guidance.update

            def timed(t: float, position: Any, velocity: Any = None, yaw: Any = None,
                      inner: Any = inner, spent: list[float] = spent) -> Any:
                w0, c0 = wall(), cpu()
                out = inner(t, position, velocity, yaw)
                spent[0] += wall() - w0
                spent[1] += cpu() - c0
                return out

            fl.guidance.update = timed  # type: ignore[method-assign]
            log = flight.fly(fl)
            w, c, digests[name] = replay(compiled)
            status[name] = (log.status, log.steps, log.updates)
            n = log.updates
            rounds[name].append({"fly_us": log.stage_s["guidance"] / n * 1e6,
                                 "fly_update_us": spent[0] / n * 1e6,
                                 "fly_update_cpu_us": spent[1] / n * 1e6,
                                 "update_us": w, "update_cpu_us": c})
    keys = ("fly_us", "fly_update_us", "fly_update_cpu_us", "update_us", "update_cpu_us")
    median = {name: {k: statistics.median(r[k] for r in rs) for k in keys}
              for name, rs in rounds.items()}
    with tempfile.TemporaryDirectory() as cache:
        cold = _first_call_s(cache)
        warm = _first_call_s(cache)
        after_hydro = _first_call_s(cache, "after-hydro")
    result = {
        "command": "python scripts/bench_jit_guidance.py " + " ".join(sys.argv[1:]),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "load_start": load0, "load_end": os.getloadavg()},
        "flight": {"scenario": "group-a", "plan": "de-pso seed 0",
                   "time_limit_s": args.seconds, "updates_replayed": len(inputs),
                   "status_steps_updates": status},
        "rounds": rounds,
        "median": median,
        "ratio_compiled_over_python": {k: median["compiled"][k] / median["python"][k]
                                       for k in keys},
        "outputs_identical": digests["python"] == digests["compiled"],
        "digests": digests,
        "compile_cold_s": cold,
        "load_warm_s": warm,
        "load_warm_after_hydro_kernel_s": after_hydro,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("median", "ratio_compiled_over_python",
                                             "outputs_identical", "compile_cold_s",
                                             "load_warm_s",
                                             "load_warm_after_hydro_kernel_s")},
                     indent=2))


if __name__ == "__main__":
    main()
