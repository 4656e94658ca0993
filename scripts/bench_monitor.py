"""Monitor and record stages of a flight, this tree against a reference tree, back to back.

Two measurements, both of the same short missions:

1. **stages**: the code of two source trees flown in alternating child processes
   (reference, this, reference, ...); each stage of :func:`auvsim.flight.fly` in µs per
   control update (``FlightLog.stage_s`` / updates), the median over the repeats, and
   this tree's median over the reference's;
2. **paired**: one flight of this tree in which the reference tree's ``Monitor`` and
   ``Recorder`` (loaded from its files) watch the same ``MjData`` beside this tree's, at
   every control update and every row, in alternating order; their calls are timed one
   against the other (µs per call) and their results compared bit for bit (every
   trajectory array, every ``MonitorResult`` field). The shared ``mj_kinematics`` +
   ``mj_collision`` of the monitor stage are timed apart over the flight's states.

The machine is shared and noisy: compare the ratios of one run, not absolute figures
across runs; the paired figures see the same load on both sides.

    python scripts/bench_monitor.py --base /tmp/ref-4796b3f [--seconds 60] [--repeat 3] \\
        [--clock cpu|wall] [--out docs/results/fast-flight/monitor.json]

``--base`` is a checkout of the reference commit (e.g. ``git archive 4796b3f | tar -x``).
The cases: group-a in its own current, and group-b in a 0.3 m/s current (the moving-water
energy path), and the scale bench's generated 50-cage farm (many obstacles: where the
pruned clearance pays), all planned with ``de-pso`` seed 0; each is flown 2 s first to
warm up (a JIT-compiled physics kernel compiles there, not in the figures).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = {"group-a": ("group-a", None), "group-b-current": ("group-b", (0.3, 0.1, 0.0)),
         "farm-50": ("farm-50", None)}


def _scenario(name: str):  # noqa: ANN202 - a planner Scenario
    """A built-in scenario, or ``farm-N``: the scale bench's generated farm of N cages."""
    if name.startswith("farm-"):
        from auvsim.bench.scale import farm

        return farm(int(name.split("-")[1]), 0)
    from planner.scenario import load_scenario

    return load_scenario(name)


def child(seconds: float, clock: str) -> None:
    """Fly every case once with the code on ``sys.path``; print one JSON line.

    With ``clock == "cpu"`` the loop's stage clock (``time.perf_counter``, read by
    :func:`auvsim.flight.fly`) is this thread's CPU time, so time the scheduler gives to
    other processes on the shared machine is not counted.
    """
    if clock == "cpu":
        time.perf_counter = time.thread_time
    import auvsim
    from auvsim import flight
    from planner.mission import plan_mission

    out: dict[str, object] = {"auvsim": str(Path(auvsim.__file__).resolve().parent)}
    plans = {}
    for name, (scenario, current) in CASES.items():
        sc = _scenario(scenario)
        plans[name] = (sc, plan_mission(sc, "de-pso", 0), current)
        # a 2 s warm-up flight: any compilation (a JIT physics kernel) happens outside
        flight.fly(flight.assemble(sc, plans[name][1], time_limit=2.0, current=current))
    for name, (sc, plan, current) in plans.items():
        fl = flight.assemble(sc, plan, time_limit=seconds, current=current)
        log = flight.fly(fl)
        out[name] = {
            "updates": log.updates,
            "rows": fl.recorder.n,
            "wall_s": log.wall_s,
            "us_per_update": {k: v / log.updates * 1e6 for k, v in log.stage_s.items()},
        }
    print(json.dumps(out))


def _load(tree: Path, module: str, name: str):  # noqa: ANN202 - a module object
    spec = importlib.util.spec_from_file_location(name, tree / module)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


class _Twin:
    """This tree's monitor or recorder with the reference's beside it, both timed."""

    def __init__(self, this: object, ref: object) -> None:
        self.this, self.ref = this, ref
        self.spent = {"this": 0.0, "reference": 0.0}
        self.calls = 0
        self.mismatch = 0

    def __getattr__(self, name: str) -> object:
        return getattr(self.this, name)

    clock = staticmethod(time.perf_counter)

    def _both(self, method: str, *args: object) -> object:
        clock = self.clock
        pair = [("this", self.this), ("reference", self.ref)]
        if self.calls % 2:
            pair.reverse()
        out = {}
        for label, obj in pair:
            t0 = clock()
            out[label] = getattr(obj, method)(*args)
            self.spent[label] += clock() - t0
        self.calls += 1
        if repr(out["this"]) != repr(out["reference"]):
            self.mismatch += 1
        return out["this"]


class _TwinMonitor(_Twin):
    def __init__(self, this: object, ref: object) -> None:
        super().__init__(this, ref)
        self.checks = _Twin(this, ref)
        self.states: list[object] = []  # qpos at each observation

    def observe(self, data: object, dt: float) -> object:
        self.states.append(data.qpos.copy())  # type: ignore[attr-defined]
        return self._both("observe", data, dt)

    def check(self, data: object) -> object:
        return self.checks._both("check", data)

    def observe_check(self, data: object, dt: float) -> object:
        """The flight loop's call (``Monitor.observe_check``), both sides paired as the
        two calls it stands for."""
        self.observe(data, dt)
        return self.check(data)

    def observe_contacts(self, data: object, t: float) -> bool:
        self.ref.observe_contacts(data, t)  # type: ignore[attr-defined]
        return self.this.observe_contacts(data, t)  # type: ignore[attr-defined]


class _TimedCurve:
    """A thruster curve whose ``current_for_thrust`` (auvsim.thrusters) is timed."""

    def __init__(self, curve: object) -> None:
        self.curve, self.spent, self.calls = curve, 0.0, 0

    def __getattr__(self, name: str) -> object:
        return getattr(self.curve, name)

    def current_for_thrust(self, thrust: object) -> object:
        t0 = _Twin.clock()
        out = self.curve.current_for_thrust(thrust)  # type: ignore[attr-defined]
        self.spent += _Twin.clock() - t0
        self.calls += 1
        return out


def _clock_cost(clock: object, n: int = 20000) -> float:
    """Seconds one reading of ``clock`` adds to a timed interval (median of 5)."""
    runs = []
    for _ in range(5):
        t0 = clock()  # type: ignore[operator]
        for _ in range(n):
            clock()  # type: ignore[operator]
        runs.append((clock() - t0) / n)  # type: ignore[operator]
    return statistics.median(runs)


class _TwinRecorder(_Twin):
    def sample(self, data: object, ref: object, mode: int) -> None:
        self._both("sample", data, ref, mode)


def paired(base: Path, seconds: float, clock: str) -> dict:
    """Measurement 2 of the module docstring, for every case (``clock`` as in :func:`child`)."""
    import mujoco
    import numpy as np

    from auvsim import flight
    from planner.mission import plan_mission

    _Twin.clock = staticmethod(time.thread_time if clock == "cpu" else time.perf_counter)
    ref_mon = _load(base, "auvsim/monitor.py", "_reference_monitor")
    ref_flight = _load(base, "auvsim/flight.py", "_reference_flight")
    out = {}
    for name, (scenario, current) in CASES.items():
        sc = _scenario(scenario)
        plan = plan_mission(sc, "de-pso", 0)
        flight.fly(flight.assemble(sc, plan, time_limit=2.0, current=current))  # warm-up
        fl = flight.assemble(sc, plan, time_limit=seconds, current=current)
        mon = fl.monitor
        curve = _TimedCurve(mon.thrusters)
        mon.thrusters = curve  # type: ignore[assignment]
        ref = ref_mon.Monitor(
            fl.world.model, vehicle_body=mon.vehicle_body, hull_geoms=list(mon.hull_geoms),
            obstacles=dict(zip(mon.obstacle_names, mon.obstacle_geoms, strict=True)),
            thruster_actuators=list(mon.actuators), waypoints=mon.path,
            inspection_waypoints=list(fl.plan.inspection_waypoints),
            inspection_labels=fl.world.inspection_labels,
            arrival_tolerance=mon.arrival_tolerance, current=mon.current,
            time_limit=mon.time_limit, thrusters=curve,
            hotel_load_w=mon.hotel_load_w)
        ref.start(fl.data)
        twin = _TwinMonitor(mon, ref)
        ref_rec = ref_flight.Recorder(fl.world, ref, capacity=len(fl.recorder._buf["t"]))
        rows = _TwinRecorder(fl.recorder, ref_rec)
        fl.monitor, fl.recorder = twin, rows  # type: ignore[assignment]
        log = flight.fly(fl)
        same_rows = all(np.array_equal(v, ref_rec.arrays()[k], equal_nan=True)
                        for k, v in fl.recorder.arrays().items())
        this_res, ref_res = mon.result(fl.data), ref.result(fl.data)
        same_result = all(repr(getattr(this_res, f.name)) == repr(getattr(ref_res, f.name))
                          for f in dataclasses.fields(this_res))
        # the shared part of the monitor stage, over the same states
        model, data = fl.world.model, mujoco.MjData(fl.world.model)
        t0 = _Twin.clock()
        for q in twin.states:
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            mujoco.mj_collision(model, data)
        kin = (_Twin.clock() - t0) / len(twin.states)
        n_obs, n_chk, n_rows = twin.calls, twin.checks.calls, rows.calls
        thr = curve.spent / curve.calls  # the same calls on both sides
        per = {
            "observe": {k: v / n_obs * 1e6 for k, v in twin.spent.items()},
            "check": {k: v / n_chk * 1e6 for k, v in twin.checks.spent.items()},
            "sample": {k: v / n_rows * 1e6 for k, v in rows.spent.items()},
        }
        ups = log.updates
        stage = {lab: {
            "monitor": kin * 1e6 * n_obs / ups + (twin.spent[lab] + twin.checks.spent[lab])
            / ups * 1e6,
            "record": rows.spent[lab] / ups * 1e6} for lab in ("reference", "this")}
        out[name] = {
            "updates": ups, "observations": n_obs, "rows": n_rows,
            "kinematics_collision_us": round(kin * 1e6, 2),
            "clock_reading_us": round(_clock_cost(_Twin.clock) * 1e6, 3),
            "thruster_current_us_per_observe": round(thr * 1e6, 2),
            "observe_without_thruster_current_us": {
                lab: round(twin.spent[lab] / n_obs * 1e6 - thr * 1e6, 2)
                for lab in ("reference", "this")},
            "us_per_call": {k: {lab: round(x, 2) for lab, x in v.items()}
                            for k, v in per.items()},
            "us_per_update": {lab: {k: round(x, 2) for k, x in v.items()}
                              for lab, v in stage.items()},
            "this_over_reference": {k: round(stage["this"][k] / stage["reference"][k], 3)
                                    for k in ("monitor", "record")},
            "calls_with_different_returns": twin.mismatch + twin.checks.mismatch
            + rows.mismatch,
            "rows_bit_identical": same_rows,
            "monitor_result_identical": same_result,
        }
        # mj_geomDistance calls per update: the reference measures every obstacle at every
        # observation and row; this tree's counted in a second, untimed flight
        real = mujoco.mj_geomDistance
        count = [0]

        def counted(*args: object, real: object = real, count: list = count) -> float:
            count[0] += 1
            return real(*args)  # type: ignore[operator]

        fl2 = flight.assemble(sc, plan, time_limit=seconds, current=current)
        mujoco.mj_geomDistance = counted
        try:
            log2 = flight.fly(fl2)
        finally:
            mujoco.mj_geomDistance = real
        n_obst = len(mon.obstacle_geoms)
        out[name]["obstacles"] = n_obst
        out[name]["geom_distance_calls_per_update"] = {
            "reference": round((n_obs + n_rows) * n_obst / ups, 2),
            "this": round(count[0] / log2.updates, 2)}
        print(f"{name:16s} paired  " + json.dumps(out[name]["us_per_update"]) + " ratio "
              + json.dumps(out[name]["this_over_reference"]) + f" identical rows {same_rows}"
              f" result {same_result}")
    return out


def _run(tree: Path, seconds: float, clock: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    res = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child",
                          "--seconds", str(seconds), "--clock", clock], env=env,
                         capture_output=True,
                         text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True
                          ).stdout.strip()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, help="checkout of the reference commit")
    ap.add_argument("--seconds", type=float, default=60.0, help="mission seconds per flight")
    ap.add_argument("--repeat", type=int, default=3,
                    help="child-process flights per tree for the stage figures (0: none)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs/results/fast-flight/monitor.json")
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                    help="the clock of both measurements: this thread's CPU time (default) "
                         "or wall time")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        child(a.seconds, a.clock)
        return
    if a.base is None or not (a.base / "auvsim").is_dir():
        print("bench_monitor: --base must name a source tree with auvsim/", file=sys.stderr)
        sys.exit(2)
    load0 = os.getloadavg()
    trees = {"reference": a.base.resolve(), "this": ROOT}
    runs: dict[str, list[dict]] = {k: [] for k in trees}
    t0 = time.perf_counter()
    for _ in range(a.repeat):
        for label, tree in trees.items():
            runs[label].append(_run(tree, a.seconds, a.clock))
    pairs = paired(a.base.resolve(), a.seconds, a.clock)
    load1 = os.getloadavg()
    cases = {}
    for name in CASES if a.repeat > 0 else ():
        per = {}
        for label in trees:
            stages = runs[label][0][name]["us_per_update"].keys()
            per[label] = {s: round(statistics.median(r[name]["us_per_update"][s]
                                                     for r in runs[label]), 2)
                          for s in stages}
        cases[name] = {
            "updates": runs["this"][0][name]["updates"],
            "rows": runs["this"][0][name]["rows"],
            "us_per_update_median": per,
            "this_over_reference": {s: round(per["this"][s] / per["reference"][s], 3)
                                    for s in per["this"] if per["reference"][s] > 0},
        }
        for label in trees:
            print(f"{name:16s} {label:9s} " + "  ".join(
                f"{s} {v:7.1f}" for s, v in per[label].items()))
        print(f"{name:16s} ratio     " + "  ".join(
            f"{s} {v:7.3f}" for s, v in cases[name]["this_over_reference"].items()))
    result = {
        "command": "python scripts/bench_monitor.py " + " ".join(sys.argv[1:]),
        "what": "µs per 25 Hz control update by stage of auvsim.flight.fly "
                "(FlightLog.stage_s / updates), median of the repeats; reference and this "
                "tree flown alternately in child processes",
        "clock": a.clock,
        "reference_tree": str(trees["reference"]),
        "this_commit": _git("rev-parse", "HEAD"),
        "this_dirty": bool(_git("status", "--porcelain", "--untracked-files=no")),
        "seconds_per_flight": a.seconds,
        "repeat": a.repeat,
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                    "python": platform.python_version(),
                    "load_average_start": [round(x, 2) for x in load0],
                    "load_average_end": [round(x, 2) for x in load1]},
        "wall_s": round(time.perf_counter() - t0, 1),
        "stages": cases,
        "paired": pairs,
        "runs": runs,
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    from auvcommon.io import atomic_write_json

    atomic_write_json(a.out, result)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
