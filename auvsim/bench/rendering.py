"""Suite ``render``: the video pipeline against a bare ``mujoco.Renderer`` loop.

A short group-a run (the first 40 s of the mission, 20 s with ``--quick``) is flown and
saved; then, on the render model the pipeline builds (:class:`auvsim.render.RunFrames`)
and at the same size:

* ``pipeline, end to end``: :func:`auvsim.render.render_run` to an H.264 MP4 (world
  build, replay, scene decorations, overlays, encoding): frames / its wall time;
* ``pipeline, frames``: ``RunFrames.frame`` alone (no encoding);
* ``pipeline, every geom drawn``: the same with the renderer's culling of model geoms out
  of view turned off (``SceneRenderer.cull``; the frames are the same bytes), so the run
  shows what the culling gives;
* ``bare Renderer``: ``mujoco.Renderer(model, h, w)``; per frame the recorded qpos,
  ``mj_kinematics`` + ``mj_camlight``, ``update_scene`` and ``render()`` for the same
  camera(s), with MuJoCo's default scene flags and with the pipeline's own scene flags
  (shadows and reflections off, fog on).

The shared machine's load drifts, so the four take turns frame by frame (each renders
frame i before any renders frame i + 1, the first to go rotating); frames/s are over all
frames, and the data also gives each one's process CPU time per frame.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from auvsim import render
from auvsim.bench.common import BenchContext, SuiteResult, SuiteUnavailableError, Table
from auvsim.bench.sim import group_a_plan
from auvsim.render.options import view_cameras
from auvsim.rundir import save_run
from auvsim.runner import simulate
from planner.plan import write_plan
from planner.scenario import load_scenario

NAME = "render"


@dataclass(frozen=True)
class _Config:
    mission_s: float  # the first seconds of the group-a mission are flown and rendered
    frames: int  # frames timed per case and method
    sizes: tuple[tuple[int, int], ...]
    views: tuple[str, ...]


FULL = _Config(40.0, 60, ((640, 480),), ("chase", "composite"))
QUICK = _Config(20.0, 8, ((320, 240),), ("chase",))


class _BareLoop:
    """A bare ``mujoco.Renderer`` loop: recorded qpos, position stages, scene, render."""

    def __init__(self, model: mujoco.MjModel, cameras: list[int], size: tuple[int, int],
                 flags: list[int] | None) -> None:
        w, h = size
        self.model, self.cameras, self.flags = model, cameras, flags
        self.data = mujoco.MjData(model)
        self.renderer = mujoco.Renderer(model, h, w)

    def frame(self, q: np.ndarray) -> None:
        self.data.qpos[:] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        for cam in self.cameras:
            self.renderer.update_scene(self.data, camera=cam)
            if self.flags is not None:
                self.renderer.scene.flags[:] = self.flags
            self.renderer.render()

    def close(self) -> None:
        self.renderer.close()


def _alternate(steps: dict[str, Callable[[int], object]], n: int
               ) -> tuple[dict[str, float], dict[str, float]]:
    """Frames/s (wall clock) and process CPU seconds per frame of each step, the steps
    taking turns frame by frame (the first to go rotating) so that the machine's load
    falls on all of them alike."""
    names = list(steps)
    wall = dict.fromkeys(names, 0.0)
    cpu = dict.fromkeys(names, 0.0)
    for i in range(n):
        for j in range(len(names)):
            name = names[(i + j) % len(names)]
            w0, c0 = time.perf_counter(), time.process_time()
            steps[name](i)
            wall[name] += time.perf_counter() - w0
            cpu[name] += time.process_time() - c0
    return ({k: n / v for k, v in wall.items()}, {k: v / n for k, v in cpu.items()})


def _pipeline(frames: render.RunFrames, time_s: float, cull: bool) -> np.ndarray:
    """``frames.frame(time_s)`` with the renderer's culling on or off."""
    frames.renderer.cull = cull
    return frames.frame(float(time_s))


def _measure(rec: render.RecordedRun, view: str, size: tuple[int, int], times: np.ndarray
             ) -> tuple[list[int], dict[str, float], dict[str, float]]:
    """Cameras; frames/s and CPU s per frame of the pipeline and both bare loops."""
    frames = render.RunFrames(rec, view=view, size=size)
    cams = [int(frames.world.cameras[c]) for c in view_cameras(view)]
    idx = np.clip(np.searchsorted(rec.t, times), 0, len(rec.t) - 1)
    qpos = rec.qpos[idx]
    default = _BareLoop(frames.model, cams, size, None)
    same = _BareLoop(frames.model, cams, size, frames.renderer.scene.flags.tolist())
    try:
        frames.frame(float(times[0]))  # warm-up: shader compile, texture upload
        default.frame(qpos[0])
        same.frame(qpos[0])
        fps, cpu = _alternate({"pipe": lambda i: _pipeline(frames, times[i], True),
                               "all": lambda i: _pipeline(frames, times[i], False),
                               "default": lambda i: default.frame(qpos[i]),
                               "same": lambda i: same.frame(qpos[i])}, len(times))
    finally:
        frames.close()
        default.close()
        same.close()
    return cams, fps, cpu


def run(ctx: BenchContext) -> SuiteResult:
    """Render the same frames through the pipeline and through a bare Renderer loop."""
    backend = render.gl_backend()
    if backend is None:
        raise SuiteUnavailableError("the render suite needs an OpenGL backend (MUJOCO_GL=egl with "
                               "Debian's libegl1 + Mesa, or osmesa with libosmesa6); none "
                               "works here")
    cfg = QUICK if ctx.quick else FULL
    scenario = load_scenario("group-a")
    plan = group_a_plan(ctx)
    ctx.log("render: flying a short group-a run")
    record, traj = simulate(scenario, plan, time_limit=cfg.mission_s, quiet=True)
    t = Table(f"Rendering: frames/s, pipeline vs bare mujoco.Renderer ({backend})",
              ["view", "size", "renders/frame", "pipeline end to end", "pipeline frames",
               "every geom drawn", "bare (default flags)", "bare (same flags)",
               "pipeline / bare same flags", "every geom drawn / bare same flags"])
    rows = []
    with tempfile.TemporaryDirectory(prefix="auvsim-bench-") as tmp:
        folder = Path(tmp)
        write_plan(plan, folder / "plan.json")
        save_run(record, traj, folder / "run.json", plan_path=folder / "plan.json")
        rec = render.load_run(folder)
        times = np.linspace(rec.t[0], rec.t[-1], cfg.frames)
        for size in cfg.sizes:
            for view in cfg.views:
                ctx.log(f"render: {view} {size[0]}x{size[1]}")
                speed = rec.duration_s * 30.0 / max(cfg.frames - 1, 1)
                video = render.render_run(folder, folder / f"{view}.mp4", view=view,
                                          speed=speed, fps=30, size=size, quiet=True)
                cams, fps, cpu = _measure(rec, view, size, times)
                pipe, bare_def, bare_same = fps["pipe"], fps["default"], fps["same"]
                ratio, ratio_all = pipe / bare_same, fps["all"] / bare_same
                e2e = video.frames_per_s
                t.add(view, f"{size[0]}x{size[1]}", len(cams), e2e, pipe, fps["all"], bare_def,
                      bare_same, ratio, ratio_all)
                rows.append({"view": view, "size": list(size), "renders_per_frame": len(cams),
                             "video_frames": video.frames, "video_wall_s": video.wall_time_s,
                             "pipeline_end_to_end_fps": e2e, "pipeline_frames_fps": pipe,
                             "bare_default_fps": bare_def, "bare_same_flags_fps": bare_same,
                             "pipeline_over_bare_same_flags": ratio,
                             "pipeline_cpu_s_per_frame": cpu["pipe"],
                             "bare_same_flags_cpu_s_per_frame": cpu["same"],
                             "pipeline_over_bare_same_flags_cpu": cpu["same"] / cpu["pipe"],
                             "pipeline_all_geoms_fps": fps["all"],
                             "pipeline_all_geoms_over_bare_same_flags": ratio_all,
                             "pipeline_all_geoms_cpu_s_per_frame": cpu["all"],
                             "pipeline_all_geoms_over_bare_same_flags_cpu":
                                 cpu["same"] / cpu["all"],
                             "frames_timed": len(times)})
    t.notes.append("End to end includes building the render world, replay, overlays and "
                   "H.264 encoding of the clip; 'pipeline frames' is RunFrames.frame alone; "
                   "'every geom drawn' the same without culling the model geoms out of view "
                   "(same frames); 'same flags' are the pipeline's scene flags (no shadows or "
                   "reflections, fog); the four take turns frame by frame.")
    return SuiteResult(NAME, tables=[t], data={"backend": backend, "rows": rows})
