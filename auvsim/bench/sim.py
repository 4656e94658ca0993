"""Suite ``sim``: the mission loop against a bare ``mj_step`` loop on the same model.

The group-a mission (the plan of ``plan_mission(group-a, "de-pso", seed)``) is flown by
:func:`auvsim.runner.simulate` without video: hydrodynamics (buoyancy, added mass,
Fossen damping vs the current), guidance, PID control and thrust allocation at the
control rate, the monitor (contacts, clearance, cross-track, energy). Its steps per
second (physics steps / loop wall time) are set against a bare ``mujoco.mj_step`` loop
on a model compiled by :func:`auvsim.world.build_world` from the same scenario, plan
waypoints and timestep (the same bodies, geoms, actuators and options), from the same
start keyframe with zero controls, measured right after in the same process. The
real-time factor is mission time / loop wall time. ``--quick`` flies the first 60 s.

A 2 s flight first loads the compiled kernels (numba loads each from its cache on first
call), so the timed flight measures the loop, not the one-off load
(``scripts/kernel_cost.py`` measures that). Then the batch (:mod:`auvsim.batch`):
:data:`BATCH_RUNS` runs of group-a, each :data:`BATCH_MISSION_S` s of mission in its own
uniform current, flown once on one thread and once on one thread per core
(``batch_threads``), :data:`BATCH_REPEATS` times. Each repeat is set against bare
``mj_step`` measured just before it, on one thread and on as many threads at once
(``mj_step(..., nstep)`` lets go of Python's lock): the machine's load moves the bare rate
by tens of percent within a minute, so a ratio is only fair against its neighbour.
``batch_over_bare_per_core`` is the median over the repeats of the batch's physics steps
per second per thread over the one-thread bare rate, ``batch_real_time_factor`` of its
mission seconds per wall second, ``batch_speedup`` of one thread's wall over the
threads'; ``batch_over_bare_threaded`` sets the batch against bare ``mj_step`` on the
same number of threads at once (``bare_threaded_steps_per_s``), what bounds it.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from auvsim.bench.common import BenchContext, SuiteResult, Table, median, require

NAME = "sim"
QUICK_TIME_LIMIT = 60.0  # s of mission time in --quick
BARE_STEPS_MAX = 60000
BARE_REPEATS = 3
BATCH_RUNS = 4
BATCH_MISSION_S = 150.0
BATCH_REPEATS = 3  # the batch figures are medians over repeats, each with its own bare
BATCH_CURRENTS = ((0.0, 0.0, 0.0), (0.15, 0.0, 0.0), (0.0, -0.15, 0.0), (-0.1, 0.1, 0.0))


def group_a_plan(ctx: BenchContext) -> Any:
    """The group-a plan shared by the suites of one run."""
    from planner.mission import plan_mission
    from planner.scenario import load_scenario

    return ctx.cached(f"plan:group-a:{ctx.seed}",
                      lambda: plan_mission(load_scenario("group-a"), "de-pso", ctx.seed))


def bare_steps_per_s(model: Any, steps: int, repeats: int = BARE_REPEATS) -> float:
    """Median over ``repeats`` of the steps/s of ``mj_step`` from the start keyframe, with
    no passive callback installed (the compiled hydrodynamics' is put back after)."""
    import mujoco

    data = mujoco.MjData(model)
    rates = []
    callback = mujoco.get_mjcb_passive()
    mujoco.set_mjcb_passive(None)
    try:
        for _ in range(repeats):
            mujoco.mj_resetDataKeyframe(model, data, 0)
            data.ctrl[:] = 0.0
            mujoco.mj_forward(model, data)
            t0 = time.perf_counter()
            for _ in range(steps):
                mujoco.mj_step(model, data)
            rates.append(steps / (time.perf_counter() - t0))
    finally:
        mujoco.set_mjcb_passive(callback)
    return median(rates)


def bare_threaded_steps_per_s(model: Any, steps: int, threads: int,
                              repeats: int = BARE_REPEATS) -> float:
    """Median over ``repeats`` of the mean per-thread steps/s of ``threads`` bare
    ``mj_step(model, data, nstep=steps)`` loops at once, one ``MjData`` each."""
    import threading

    import mujoco

    def loop(data: Any, out: list[float], i: int) -> None:
        t0 = time.perf_counter()
        mujoco.mj_step(model, data, nstep=steps)
        out[i] = steps / (time.perf_counter() - t0)

    rates = []
    callback = mujoco.get_mjcb_passive()
    mujoco.set_mjcb_passive(None)
    try:
        for _ in range(repeats):
            datas = [mujoco.MjData(model) for _ in range(threads)]
            out = [0.0] * threads
            for d in datas:
                mujoco.mj_resetDataKeyframe(model, d, 0)
                mujoco.mj_forward(model, d)
            pool = [threading.Thread(target=loop, args=(d, out, i))
                    for i, d in enumerate(datas)]
            for th in pool:
                th.start()
            for th in pool:
                th.join()
            rates.append(sum(out) / threads)
    finally:
        mujoco.set_mjcb_passive(callback)
    return median(rates)


def run(ctx: BenchContext) -> SuiteResult:
    """Fly group-a, then time bare mj_step on the same compiled model."""
    runner = require("auvsim.runner", "the sim suite")
    world_mod = require("auvsim.world", "the sim suite")
    require("planner.mission", "the sim suite")
    from planner.scenario import load_scenario

    scenario = load_scenario("group-a")
    plan = group_a_plan(ctx)
    limit = QUICK_TIME_LIMIT if ctx.quick else None
    ctx.log("sim: flying group-a")
    runner.simulate(scenario, plan, time_limit=2.0, quiet=True, compiled_hydrodynamics=True)
    record, _ = runner.simulate(scenario, plan, time_limit=limit, quiet=ctx.quiet,
                                compiled_hydrodynamics=True)
    ctx.cache[f"run:group-a:{ctx.seed}:{limit}"] = record
    loop_rate = record.sim_steps / record.wall_time_s
    world = world_mod.build_world(scenario, waypoints=np.asarray(plan.waypoints),
                                  timestep=record.physics_timestep_s)
    steps = int(min(record.sim_steps, BARE_STEPS_MAX if not ctx.quick else 5000))
    bare = bare_steps_per_s(world.model, max(steps, 1000))
    from auvsim import hydro_kernel

    compiled = hydro_kernel.active()  # the flight's forces came from the compiled kernel
    spent = dict(record.loop_time_s)
    physics = spent.get("physics", float("nan"))
    rtf = record.mission_time_s / record.wall_time_s
    t = Table(
        "Simulation: mission loop vs bare mj_step, same compiled model (group-a, no video)",
        ["scenario", "sim steps", "mission s", "loop wall s", "loop steps/s",
         "bare mj_step steps/s", "loop / bare", "real-time factor", "completed", "contacts"],
    )
    t.add("group-a" + (" (first 60 s)" if ctx.quick else ""), record.sim_steps,
          record.mission_time_s, record.wall_time_s, loop_rate, bare, loop_rate / bare, rtf,
          bool(record.completed), record.contacts)
    share = Table("Simulation: where the mission loop's wall time goes",
                  ["stage", "wall s", "share %", "us per control update"])
    total = sum(spent.values())
    updates = max(int(record.control_steps), 1)
    for k, v in spent.items():
        share.add(k, v, 100.0 * v / record.wall_time_s, 1e6 * v / updates)
    share.add("other (loop overhead)", record.wall_time_s - total,
              100.0 * (record.wall_time_s - total) / record.wall_time_s,
              1e6 * (record.wall_time_s - total) / updates)
    share.add("(reference) bare mj_step, same steps", record.sim_steps / bare,
              100.0 * record.sim_steps / bare / record.wall_time_s,
              1e6 * record.sim_steps / bare / updates)
    fast = spent.get("fast", 0.0)
    if fast > 0.5 * record.wall_time_s:
        share.notes.append(
            "The flight ran in the compiled loop (auvsim.loop_kernel): its physics, monitor, "
            "guidance, control and rows are all in 'fast'; the other stages are the Python "
            f"work between its returns. Timestep {record.physics_timestep_s} s, control "
            f"{record.control_hz:g} Hz.")
    else:
        share.notes.append(
            f"Physics alone inside the loop (hydrodynamics + mj_step; hydrodynamics compiled "
            f"inside mj_step: {compiled}): "
            f"{record.sim_steps / physics:.0f} steps/s; timestep {record.physics_timestep_s} "
            f"s, control {record.control_hz:g} Hz." if physics == physics and physics > 0
            else "The runner reported no physics time.")
    data = {"scenario": "group-a", "time_limit_s": limit, "sim_steps": record.sim_steps,
            "mission_time_s": record.mission_time_s, "loop_wall_s": record.wall_time_s,
            "loop_steps_per_s": loop_rate, "bare_steps_per_s": bare,
            "loop_over_bare": loop_rate / bare, "real_time_factor": rtf,
            "completed": bool(record.completed), "contacts": record.contacts,
            "loop_time_s": spent, "control_updates": updates,
            "us_per_control_update": {k: 1e6 * v / updates for k, v in spent.items()},
            "bare_us_per_control_update": 1e6 * record.sim_steps / bare / updates,
            "physics_timestep_s": record.physics_timestep_s,
            "compiled_hydrodynamics": compiled,
            "control_hz": record.control_hz, "bare_steps": max(steps, 1000)}
    batch, bt = _batch(ctx, scenario, plan, bare, world.model, max(steps, 1000))
    data.update(batch)
    return SuiteResult(NAME, tables=[t, share, bt], data=data)


def _batch(ctx: BenchContext, scenario: Any, plan: Any, bare: float, model: Any,
           bare_steps: int) -> tuple[dict[str, Any], Table]:
    """The batch of runs on one thread, then on one per core, :data:`BATCH_REPEATS` times,
    each repeat set against bare ``mj_step`` on one thread and on as many at once measured
    right before it (module docstring); the figures are the repeats' medians."""
    from auvsim.batch import default_threads, fly_batch
    from auvsim.flight import assemble

    threads = default_threads()
    seconds = 20.0 if ctx.quick else BATCH_MISSION_S
    repeats = 1 if ctx.quick else BATCH_REPEATS
    steps = 0
    mission = 0.0
    reps: list[dict[str, Any]] = []
    for _ in range(repeats):
        one = bare_steps_per_s(model, bare_steps, repeats=1)
        threaded = bare_threaded_steps_per_s(model, bare_steps, threads, repeats=1)
        walls: dict[str, float] = {}
        for n in sorted({1, threads}):
            flights = [assemble(scenario, plan, time_limit=seconds, current=c,
                                compiled_hydrodynamics=True)
                       for c in BATCH_CURRENTS[:BATCH_RUNS]]
            ctx.log(f"sim: batch of {len(flights)} runs on {n} thread(s)")
            t0 = time.perf_counter()
            logs = fly_batch(flights, threads=n)
            walls[str(n)] = time.perf_counter() - t0
            steps = sum(log.steps for log in logs)
            mission = sum(log.t_end for log in logs)
        w = walls[str(threads)]
        reps.append({"wall_s": walls, "bare_steps_per_s": one,
                     "bare_threaded_steps_per_s": threaded,
                     "over_bare_per_core": steps / w / threads / one,
                     "over_bare_threaded": steps / w / threads / threaded,
                     "real_time_factor": mission / w, "speedup": walls["1"] / w})
    t = Table(f"Batch: {BATCH_RUNS} runs of group-a ({seconds:g} s each, uniform currents) "
              f"in threads, {repeats} repeat(s), each against bare mj_step measured just "
              "before it", ["repeat", "threads", "wall s", "steps/s per thread",
                            "bare mj_step steps/s (1 thread)", "per thread / bare mj_step",
                            "bare mj_step per thread, all threads at once",
                            "per thread / bare at once", "real-time factor"])
    for i, r in enumerate(reps):
        for n in sorted({1, threads}):
            w = r["wall_s"][str(n)]
            t.add(i + 1, n, w, steps / w / n, r["bare_steps_per_s"],
                  steps / w / n / r["bare_steps_per_s"],
                  r["bare_threaded_steps_per_s"] if n == threads else "-",
                  steps / w / n / r["bare_threaded_steps_per_s"] if n == threads else "-",
                  mission / w)
    med = {k: median([r[k] for r in reps]) for k in (
        "over_bare_per_core", "over_bare_threaded", "real_time_factor", "speedup",
        "bare_steps_per_s", "bare_threaded_steps_per_s")}
    t.notes.append(
        f"Medians over the repeats: {med['over_bare_per_core']:.4f} of bare per thread "
        f"({threads} threads), {med['over_bare_threaded']:.4f} of bare run on "
        f"{threads} threads at once, {med['real_time_factor']:.1f}x real time, "
        f"{med['speedup']:.3f}x one thread.")
    data = {"batch_threads": threads, "batch_runs": BATCH_RUNS, "batch_mission_s": seconds,
            "batch_steps": steps, "batch_repeats": reps,
            "batch_wall_s": {n: median([r["wall_s"][n] for r in reps])
                             for n in reps[0]["wall_s"]},
            "batch_bare_steps_per_s": med["bare_steps_per_s"],
            "batch_over_bare_per_core": med["over_bare_per_core"],
            "batch_real_time_factor": med["real_time_factor"],
            "batch_speedup": med["speedup"],
            "bare_threaded_steps_per_s": med["bare_threaded_steps_per_s"],
            "batch_over_bare_threaded": med["over_bare_threaded"]}
    return data, t
