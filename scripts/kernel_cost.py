"""What the compiled hydrodynamics cost and save: one-off load, then per physics step.

1. The one-off load: a fresh Python process imports numba, then ``auvsim.hydro_kernel``
   (numba's cache already warm: run this script twice), ``--loads`` times; the median.
2. Per step, in one process, on the vehicle's own scene (5 m deep, thrusters idle): bare
   ``mj_step`` with no passive callback, ``Hydrodynamics.step(data, 4)`` compiled and on
   the Python path, the three taking turns ``--rounds`` times; µs per physics step, the
   best round of each.
3. Break-even: the one-off load over the saving per step, in physics steps (and in s of
   mission at 10 ms steps).
4. The whole compiled flight (hydrodynamics, monitor, guidance, control and recorder
   kernels; what ``assemble(..., compiled_hydrodynamics=True)`` turns on), ``--loads``
   fresh processes per path: each plans group-a (numpy legs, so numba is not loaded yet),
   then flies ``--flight-seconds`` of it
   twice. The compiled path's first flight minus its second is the one-off load (numba's
   import and every cached kernel); the Python path's second flight minus the compiled
   second, per physics step, is the saving; their ratio is the flight's break-even
   (``flight.breakeven_steps``), which sets :data:`auvsim.flight.COMPILED_MIN_STEPS`.

Prints a table and writes JSON (``--out``).

    python scripts/kernel_cost.py [--loads 3] [--rounds 5] [--steps 4000]
        [--flight-seconds 100] [--out F]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "disable")

import mujoco  # noqa: E402

from auvcommon.io import atomic_write_json  # noqa: E402
from auvsim.hydro import Hydrodynamics  # noqa: E402
from auvsim.vehicle import load_model  # noqa: E402

LOAD = ("import time; t = time.perf_counter(); import numba; a = time.perf_counter() - t; "
        "t = time.perf_counter(); import auvsim.hydro_kernel; "
        "print(a, time.perf_counter() - t)")


FLIGHT = """
import os, sys, time
os.environ["MUJOCO_GL"] = "disable"
import planner.legframe
from auvsim.flight import assemble, fly
from planner.mission import plan_mission
planner.legframe.COMPILED = False  # numba's import counts in the flight's one-off
from planner.scenario import load_scenario
a = load_scenario("group-a"); p = plan_mission(a, "de-pso", 0)
compiled = sys.argv[1] == "yes"; seconds = float(sys.argv[2])
assert "numba" not in sys.modules or not compiled
out = []
for _ in range(2):
    t = time.perf_counter()
    log = fly(assemble(a, p, time_limit=seconds, compiled_hydrodynamics=compiled))
    out.append(time.perf_counter() - t)
print(out[0], out[1], log.steps)
"""


def _flights(n: int, seconds: float) -> dict[str, list[tuple[float, float, int]]]:
    """Fresh processes taking turns: (first, second flight wall s, steps) per path."""
    runs: dict[str, list[tuple[float, float, int]]] = {"yes": [], "no": []}
    for _ in range(n):
        for path in ("yes", "no"):
            text = subprocess.run([sys.executable, "-c", FLIGHT, path, str(seconds)],
                                  capture_output=True, text=True, check=True).stdout.split()
            runs[path].append((float(text[0]), float(text[1]), int(text[2])))
    return runs


def _loads(n: int) -> list[tuple[float, float]]:
    out = []
    for _ in range(n):
        text = subprocess.run([sys.executable, "-c", LOAD], capture_output=True, text=True,
                              check=True).stdout.split()
        out.append((float(text[0]), float(text[1])))
    return out


def _setup(compiled: bool) -> tuple[mujoco.MjModel, mujoco.MjData, Hydrodynamics]:
    model = load_model("scene.xml")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.qpos[2] = -5.0
    return model, data, Hydrodynamics(model, model.body("bluerov2").id, compiled=compiled)


def _per_step(steps: int, rounds: int) -> dict[str, float]:
    model, bare_data, _ = _setup(False)
    _, cdata, chydro = _setup(True)
    _, pdata, phydro = _setup(False)
    chydro.step(cdata, 4)  # bind (and load the kernel)
    best = {"bare_mj_step": float("inf"), "compiled": float("inf"), "python": float("inf")}
    for _ in range(rounds):
        callback = mujoco.get_mjcb_passive()
        mujoco.set_mjcb_passive(None)
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(model, bare_data)
        best["bare_mj_step"] = min(best["bare_mj_step"], (time.perf_counter() - t0) / steps)
        mujoco.set_mjcb_passive(callback)
        for key, hydro, data in (("compiled", chydro, cdata), ("python", phydro, pdata)):
            t0 = time.perf_counter()
            for _ in range(steps // 4):
                hydro.step(data, 4)
            best[key] = min(best[key], (time.perf_counter() - t0) / (4 * (steps // 4)))
    return {k: 1e6 * v for k, v in best.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loads", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--flight-seconds", type=float, default=100.0)
    ap.add_argument("--out", type=Path,
                    default=Path("docs/results/fast-flight/kernel_cost.json"))
    args = ap.parse_args(argv)
    if args.loads < 1 or args.rounds < 1 or args.steps < 4:
        print("kernel_cost: --loads and --rounds must be >= 1, --steps >= 4", file=sys.stderr)
        return 2
    load0 = os.getloadavg()
    loads = _loads(args.loads)
    us = _per_step(args.steps, args.rounds)
    numba_s = statistics.median(a for a, _ in loads)
    kernel_s = statistics.median(b for _, b in loads)
    saved = us["python"] - us["compiled"]
    breakeven = (numba_s + kernel_s) / (saved * 1e-6) if saved > 0 else None
    doc = {"command": "python scripts/kernel_cost.py " + " ".join(argv or sys.argv[1:]),
           "load_average": [list(load0), list(os.getloadavg())],
           "numba_import_s": numba_s, "kernel_load_s": kernel_s, "loads": loads,
           "us_per_step": us, "saved_us_per_step": saved,
           "breakeven_steps": breakeven,
           "breakeven_mission_s": None if breakeven is None else breakeven * 0.01}
    runs = _flights(args.loads, args.flight_seconds)
    steps = runs["yes"][0][2]
    one_off = statistics.median(f - s for f, s, _ in runs["yes"])
    saved_flight = (statistics.median(s for _, s, _ in runs["no"])
                    - statistics.median(s for _, s, _ in runs["yes"])) / steps
    flight_be = one_off / saved_flight if saved_flight > 0 else None
    doc["flight"] = {"mission_s": args.flight_seconds, "steps": steps, "runs": runs,
                     "one_off_load_s": one_off, "saved_us_per_step": 1e6 * saved_flight,
                     "breakeven_steps": flight_be,
                     "breakeven_mission_s": None if flight_be is None else flight_be * 0.01}
    doc["load_average"].append(list(os.getloadavg()))
    print(f"one-off: numba import {numba_s:.2f} s + cached kernel {kernel_s:.2f} s; per step: "
          f"bare {us['bare_mj_step']:.2f} us, compiled {us['compiled']:.2f} us, Python "
          f"{us['python']:.2f} us; break-even "
          + ("never" if breakeven is None else f"{breakeven:.0f} steps "
             f"({breakeven * 0.01:.0f} s of mission)"))
    print(f"whole compiled flight: one-off {one_off:.2f} s, saves {1e6 * saved_flight:.1f} us "
          "a step; break-even " + ("never" if flight_be is None else
                                   f"{flight_be:.0f} steps ({flight_be * 0.01:.0f} s of mission)"))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(args.out, doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
