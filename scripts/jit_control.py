"""Cost of the control stage per update, compiled (:mod:`auvsim.control.kernel`) and Python.

In one process (issue 11): group-a (DE-PSO, seed 0) planned once and flown for
``--mission`` s of mission time with compiled hydrodynamics, alternately with the
compiled controller the flight assembles and a Python controller of the same
configuration swapped in, ``--rounds`` times after one warm-up flight each.
``FlightLog.stage_s`` gives the control stage's µs per update (the flight loop's own
wall clocks: the controller and the write of the thrusts into ``MjData``); the two
trajectories must be identical (one SHA-256 over the recorder's arrays each). Then the
first compiled flight's controller inputs (time, state, guidance output) are replayed
through a fresh controller of each kind, ``--repeat`` passes, best pass kept (a
preempted pass only ever reads slower); each replayed state is fresh and its heading is
read first, as the flight loop does for the guidance before the controller. Last, the
kernel's one-off cost in fresh processes: compiled into an empty numba cache
(``NUMBA_CACHE_DIR``), then loaded from that cache, alone and after the hydrodynamics
kernel (as a compiled flight loads both). With ``--tree NAME=PATH`` (e.g.
main before and this tree after) each round also runs one child process per tree, back to
back, with ``PYTHONPATH`` set to the tree: it flies the same flight twice (the second
warm) with compiled hydrodynamics, the flight's own controller, and reports the stages
of the second. ``--blas-cases`` random cases check the kernel's matrix products: numba's
``np.dot`` against numpy (``R.T @ v`` 3x3, ``pinv @ w`` 8x6, ``B @ u`` 6x8, ``q.dot(q)``
and ``R[2] @ w``), and a plain loop for contrast. The machine is shared: the load average
at the start and the end goes into ``--out`` (JSON) with the command.

    python scripts/jit_control.py [--mission 200] [--rounds 3] [--repeat 5]
        [--tree before=/path/to/main --tree after=.] [--out FILE]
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

os.environ.setdefault("MUJOCO_GL", "disable")

ONE_OFF = """
import sys, time
import mujoco
from auvsim import flight
from auvsim.vehicle import load_model
import numpy as np
from auvsim.control import VehicleState
from auvsim.guidance import GuidanceMode, GuidanceOutput
model = load_model()
vehicle = flight.assemble_vehicle(model, None, compiled=True)
if sys.argv[1] == "after-hydro":  # the hydrodynamics kernel loaded (and stepped) first
    vehicle.hydro.step(mujoco.MjData(model), 1)
ctl = vehicle.controller
st = VehicleState(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), np.zeros(3))
g = GuidanceOutput(np.ones(3), np.zeros(3), 0.0, 0.0, GuidanceMode.TRANSIT, 0, 0.0, 0.0, 0.0)
c = time.perf_counter()
ctl.thrust_command(0.0, st, g)
print(time.perf_counter() - c, ctl.compiled)
"""


def child(mission: float) -> dict[str, float]:
    """Stage µs per update of the second of two flights (any tree with ``assemble``)."""
    from auvsim import flight
    from planner.mission import plan_mission
    from planner.scenario import load_scenario

    sc = load_scenario("group-a")
    plan = plan_mission(sc, "de-pso", 0)
    us: dict[str, float] = {}
    for _ in range(2):
        fl = flight.assemble(sc, plan, time_limit=mission, compiled_hydrodynamics=True)
        log = flight.fly(fl)
        us = {k: v / log.updates * 1e6 for k, v in log.stage_s.items()}
    return us


def _trees(trees: list[str], mission: float, rounds: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for _ in range(rounds):
        for spec in trees:
            name, path = spec.split("=", 1)
            env = dict(os.environ, PYTHONPATH=str(Path(path).resolve()))
            text = subprocess.run([sys.executable, __file__, "--child", "--mission",
                                   str(mission)], env=env, check=True, capture_output=True,
                                  text=True).stdout
            commit = subprocess.run(["git", "-C", path, "rev-parse", "--short", "HEAD"],
                                    capture_output=True, text=True).stdout.strip()
            row = out.setdefault(name, {"tree": path, "commit": commit,
                                        "stage_us_per_update": []})
            row["stage_us_per_update"].append(json.loads(text.strip().splitlines()[-1]))
    for row in out.values():
        runs = row["stage_us_per_update"]
        row["stage_us_per_update_median"] = {k: statistics.median(r[k] for r in runs)
                                             for k in runs[0]}
    return out


def blas_check(cases: int) -> dict[str, Any]:
    """How many of ``cases`` random products differ from numpy's, numba ``np.dot`` and a
    plain loop (the products of :func:`auvsim.control.kernel.update`)."""
    import numpy as np
    from numba import njit

    @njit(cache=False)
    def products(R: Any, v: Any, P: Any, w: Any, B: Any, u: Any, q: Any, out: Any) -> None:
        out[0:3] = np.dot(R.T, v)
        out[3:11] = np.dot(P, w)
        out[11:17] = np.dot(B, u)
        out[17] = np.dot(q, q)
        out[18] = np.dot(R[2], v)

    @njit(cache=False)
    def loops(R: Any, v: Any, P: Any, w: Any, B: Any, u: Any, q: Any, out: Any) -> None:
        for i in range(3):
            out[i] = R[0, i] * v[0] + R[1, i] * v[1] + R[2, i] * v[2]
        for i in range(8):
            out[3 + i] = 0.0
            for j in range(6):
                out[3 + i] += P[i, j] * w[j]
        for i in range(6):
            out[11 + i] = 0.0
            for j in range(8):
                out[11 + i] += B[i, j] * u[j]
        out[17] = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
        out[18] = R[2, 0] * v[0] + R[2, 1] * v[1] + R[2, 2] * v[2]

    names = {"R.T @ v": slice(0, 3), "pinv @ w": slice(3, 11), "B @ u": slice(11, 17),
             "q.dot(q)": slice(17, 18), "R[2] @ v": slice(18, 19)}
    rng = np.random.default_rng(0)
    bad = {k: {n: 0 for n in names} for k in ("numba_np_dot", "plain_loop")}
    out = np.empty(19)
    for _ in range(cases):
        R, P, B = rng.normal(size=(3, 3)), rng.normal(size=(8, 6)), rng.normal(size=(6, 8))
        v, w, u, q = rng.normal(size=3), rng.normal(size=6), rng.normal(size=8), rng.normal(size=4)
        want = np.concatenate([R.T @ v, P @ w, B @ u, [q.dot(q)], [R[2] @ v]])
        for kind, fn in (("numba_np_dot", products), ("plain_loop", loops)):
            fn(R, v, P, w, B, u, q, out)
            for n, sl in names.items():
                bad[kind][n] += int(out[sl].tobytes() != want[sl].tobytes())
    return {"cases": cases, "differ_from_numpy": bad}


def _digest(arrays: dict[str, Any]) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        h.update(k.encode())
        h.update(arrays[k].tobytes())
    return h.hexdigest()[:16]


def _one_off(cache_dir: str, when: str = "alone") -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", ONE_OFF, when], env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    if out[1] != "True":
        raise RuntimeError("the controller did not compile")
    return float(out[0])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=float, default=200.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--out", default="docs/results/fast-flight/jit-control.json")
    ap.add_argument("--tree", action="append", default=[], metavar="NAME=PATH")
    ap.add_argument("--blas-cases", type=int, default=5000)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.mission)))
        return 0

    from auvsim import flight
    from auvsim.control import Controller, VehicleState
    from planner.mission import plan_mission
    from planner.scenario import load_scenario

    load0 = os.getloadavg()
    sc = load_scenario("group-a")
    plan = plan_mission(sc, "de-pso", 0)
    inputs: list[tuple[float, Any, Any]] = []

    def fly(kind: str, record: bool = False) -> tuple[dict[str, float], str, int]:
        fl = flight.assemble(sc, plan, time_limit=args.mission, compiled_hydrodynamics=True)
        ctl = fl.vehicle.controller
        if not ctl.compiled:
            raise RuntimeError("the flight's controller is not compiled")
        if kind == "python":
            fl.vehicle.controller = ctl = Controller(
                ctl.params, ctl.allocator.B, design=ctl.design, current=ctl._current,
                thrusters=ctl.allocator.curve)
        if record:
            command = ctl.thrust_command

            def recording(t: float, state: Any, g: Any) -> Any:
                inputs.append((t, state, g))
                return command(t, state, g)

            vars(ctl)["thrust_command"] = recording
        log = flight.fly(fl)
        us = {k: v / log.updates * 1e6 for k, v in log.stage_s.items()}
        return us, _digest(fl.recorder.arrays()), log.updates

    fly("compiled", record=True)  # warm-up (loads the kernels), and the replay's inputs
    fly("python")
    rounds: dict[str, list[dict[str, float]]] = {"compiled": [], "python": []}
    digests: dict[str, set[str]] = {"compiled": set(), "python": set()}
    updates = 0
    for _ in range(args.rounds):
        for kind in ("compiled", "python"):
            us, digest, updates = fly(kind)
            rounds[kind].append(us)
            digests[kind].add(digest)

    clock = time.perf_counter
    probe = flight.assemble(sc, plan, time_limit=1.0, compiled_hydrodynamics=True)
    base = probe.vehicle.controller
    replay: dict[str, list[float]] = {"compiled": [], "python": []}
    thrusts: dict[str, str] = {}
    for _ in range(args.repeat):
        for kind in ("compiled", "python"):
            ctl = Controller(base.params, base.allocator.B, design=base.design,
                             current=base._current, thrusters=base.allocator.curve,
                             compiled=kind == "compiled")
            states = []
            for t, s, g in inputs:
                fresh = VehicleState(s.position, s.quaternion, s.velocity, s.angular_velocity)
                _ = fresh.yaw  # read by the guidance first, as in the flight loop
                states.append((t, fresh, g))
            h = hashlib.sha256()
            c0 = clock()
            for t, s, g in states:
                h.update(ctl.thrust_command(t, s, g).tobytes())
            replay[kind].append((clock() - c0) / len(states) * 1e6)
            thrusts[kind] = h.hexdigest()[:16]

    trees = _trees(args.tree, args.mission, args.rounds) if args.tree else {}
    blas = blas_check(args.blas_cases)
    with tempfile.TemporaryDirectory() as cache:
        cold_s = _one_off(cache)
        warm_s = _one_off(cache)
        after_hydro_s = _one_off(cache, "after-hydro")
    load1 = os.getloadavg()

    def median(kind: str, stage: str) -> float:
        return statistics.median(r[stage] for r in rounds[kind])

    stages = list(rounds["compiled"][0])
    doc = {
        "command": "python scripts/jit_control.py " + " ".join(argv or sys.argv[1:]),
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.python_version()}",
        "load_average_start": list(load0),
        "load_average_end": list(load1),
        "scenario": "group-a, de-pso seed 0, compiled hydrodynamics",
        "mission_s": args.mission,
        "updates": updates,
        "rounds": args.rounds,
        "stage_us_per_update": rounds,
        "stage_us_per_update_median": {k: {s: median(k, s) for s in stages} for k in rounds},
        "control_ratio_median": median("compiled", "control") / median("python", "control"),
        "trajectory_digests": {k: sorted(v) for k, v in digests.items()},
        "trajectories_identical": len(digests["compiled"] | digests["python"]) == 1,
        "replay_updates": len(inputs),
        "replay_us_per_update": replay,
        "replay_best_us": {k: min(v) for k, v in replay.items()},
        "replay_thrust_digests": thrusts,
        "replay_identical": thrusts["compiled"] == thrusts["python"],
        "kernel_first_call_s": {"cold_cache_compile": cold_s, "cached_load": warm_s,
                                "cached_load_after_hydro_kernel": after_hydro_s},
        "trees": trees,
        "blas_check": blas,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"control stage µs/update (median of {args.rounds}): "
          f"compiled {median('compiled', 'control'):.1f}, python {median('python', 'control'):.1f}"
          f" (ratio {doc['control_ratio_median']:.3f}); replay best: compiled "
          f"{doc['replay_best_us']['compiled']:.1f}, python {doc['replay_best_us']['python']:.1f}")
    for name, row in trees.items():
        print(f"tree {name}: control stage {row['stage_us_per_update_median']['control']:.1f} "
              "µs/update (second flight, median)")
    print(f"matrix products differing from numpy's in {blas['cases']} cases: "
          f"{blas['differ_from_numpy']}")
    print(f"identical trajectories {doc['trajectories_identical']}, replayed thrusts "
          f"{doc['replay_identical']}; kernel first call: {cold_s:.2f} s cold cache, "
          f"{warm_s:.2f} s cached ({after_hydro_s:.2f} s after the hydro kernel); "
          f"load {load0[0]:.2f} -> {load1[0]:.2f}; wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
