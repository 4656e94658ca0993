"""``auvsim simulate SCENARIO --plan plan.json``: fly a plan in MuJoCo and judge it.

Exit codes (DESIGN.md §6): 0 the mission completed with zero contacts and the battery
above its reserve; 1 a contact, the mission did not complete or it would end below the
battery's reserve (one line on stderr says why); 2 bad input (a malformed
plan, a bad scenario or option, an output that cannot be written), reported before
anything is flown or written. run.json, the trajectory and the video appear together
or not at all (:class:`auvcommon.io.OutputSet`).

Limits: ``--time-limit`` (or the default, three times the scheduled mission time at
the headway schedule's ground speeds in the run's current, plus 60 s) at most
``MAX_MISSION_TIME_S`` (one day of sim time: the trajectory is recorded at 20 Hz);
``--control-hz`` at least 1; ``--current`` at most
:data:`planner.scenario.MAX_CURRENT_SPEED`.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from auvcommon.errors import UserError
from auvcommon.io import OutputSet, is_dir

# auvsim.render loads MuJoCo only on first use of its pipeline; its backend module (the
# one home of MUJOCO_GL) repaired an invalid value when auvsim was imported.
from auvsim import render
from auvsim.rates import DEFAULT_CONTROL_HZ, DEFAULT_TIMESTEP, whole_steps
from auvsim.render.backend import physics_only as physics_only_gl

NAME = "simulate"
EXIT_OK, EXIT_FAILED = 0, 1
MAX_MISSION_TIME_S = 86_400.0  # s of sim time a run may ask for (recorded at 20 Hz)
MIN_CONTROL_HZ = 1.0


def add_sim_options(p: argparse.ArgumentParser) -> None:
    """Options shared by ``simulate`` and ``run``."""
    p.add_argument("--current", nargs=3, type=float, default=None, metavar=("VX", "VY", "VZ"),
                   help="uniform water current in m/s (world frame: x east, y north, z up); "
                        "replaces the scenario's current")
    p.add_argument("--no-current-feedforward", dest="current_feedforward",
                   action="store_false",
                   help="do not tell guidance and control the current (the PID integrators "
                        "alone must hold against it)")
    p.add_argument("--control-hz", type=float, default=DEFAULT_CONTROL_HZ, metavar="HZ",
                   help=f"control rate (default {DEFAULT_CONTROL_HZ:g}; a whole number of "
                        f"{DEFAULT_TIMESTEP * 1000:g} ms physics steps)")
    p.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="stop the mission after S seconds of sim time (default: three "
                        "times the mission time at the scheduled ground speeds in the "
                        "run's current, plus 60 s)")
    p.add_argument("--view", choices=render.VIEWS, default="composite",
                   help="video camera layout (default: composite = chase + inspection)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bars and no summary (exit code and error lines only)")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        NAME,
        help="fly a plan in MuJoCo: contacts, clearance, tracking (exit 0 only if safe)",
        description=(
            "Fly plan.json with the buoyant BlueROV2 Heavy-class vehicle under PID control "
            "and write run.json (contacts, clearance, cross-track error, inspection points, "
            "energy) and a trajectory .npz beside it. A hand-made plan with only "
            "'waypoints' and 'inspection_waypoints' is flown as given. Exit 0 only when "
            "the mission completed with zero contacts and the battery above its reserve "
            "([vehicle] battery_voltage, battery_capacity, battery_reserve); 1 otherwise; "
            "2 bad input."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO",
                   help="built-in scenario name (group-a, group-b) or a TOML file")
    p.add_argument("--plan", required=True, type=Path, metavar="PLAN.json",
                   help="the plan file to fly (DESIGN.md §4)")
    p.add_argument("--out", type=Path, default=Path("run.json"), metavar="RUN.json",
                   help="run file to write (default run.json; the trajectory goes beside "
                        "it); a directory gets run.json inside")
    p.add_argument("--video", type=Path, default=None, metavar="OUT.mp4",
                   help="also render an MP4 of the run (needs an OpenGL backend: EGL or "
                        "OSMesa)")
    p.add_argument("--seed", type=int, default=0, metavar="N",
                   help="recorded in run.json (the simulation draws no random numbers)")
    p.add_argument("--envelope", type=Path, default=None, metavar="DIR",
                   help="with --envelope-run K: replay run K of the envelope in DIR exactly "
                        "(its draws and flight settings; same scenario and plan)")
    p.add_argument("--envelope-run", type=int, default=None, metavar="K",
                   help="the envelope run to replay (see --envelope)")
    add_sim_options(p)
    return p


def run_json_path(out: Path) -> Path:
    """``--out``: a run.json path, or a directory (existing, or ending in a separator)."""
    if is_dir(out) or str(out).endswith(("/", "\\")):
        return out / "run.json"
    if out.suffix.lower() != ".json":
        raise UserError(f"--out {str(out)!r} must be a .json file or a directory")
    return out


def check_video_path(video: Path) -> None:
    if video.suffix.lower() != ".mp4":
        raise UserError(f"--video {str(video)!r} must end in .mp4")
    if is_dir(video):
        raise UserError(f"--video {str(video)!r} is a directory, not a file")


def trajectory_path(run_json: Path) -> Path:
    """Where ``simulate`` writes the trajectory: ``trajectory.npz`` beside ``run.json``,
    else ``<stem>.trajectory.npz`` (the same rule as :func:`auvsim.runner.save_run`)."""
    stem = run_json.stem
    return run_json.parent / ("trajectory.npz" if stem == "run" else f"{stem}.trajectory.npz")


def check_sim_options(args: argparse.Namespace) -> None:
    """Refuse bad numbers before any work is done (exit 2)."""
    from planner.scenario import check_current

    if args.current is not None:
        if not all(math.isfinite(v) for v in args.current):
            raise UserError("--current needs three finite numbers VX VY VZ (m/s)")
        check_current(args.current, "--current")
    if args.time_limit is not None and not (
        math.isfinite(args.time_limit) and args.time_limit > 0
    ):
        raise UserError("--time-limit must be a positive number of seconds")
    if args.time_limit is not None and args.time_limit > MAX_MISSION_TIME_S:
        raise UserError(f"--time-limit {args.time_limit:g} s exceeds the limit of "
                        f"{MAX_MISSION_TIME_S:g} s")
    hz = args.control_hz
    if not (math.isfinite(hz) and hz > 0):
        raise UserError("--control-hz must be a positive number")
    if hz < MIN_CONTROL_HZ:
        raise UserError(f"--control-hz must be at least {MIN_CONTROL_HZ:g}")
    if whole_steps(hz, DEFAULT_TIMESTEP) is None:
        n = round(1.0 / (hz * DEFAULT_TIMESTEP))
        raise UserError(
            f"--control-hz {hz:g} is not a whole number of {DEFAULT_TIMESTEP * 1000:g} ms "
            f"physics steps (try {1.0 / (max(n, 1) * DEFAULT_TIMESTEP):g})"
        )


def video_backend(video: bool, notes: list[str]) -> Any:
    """The GL backend for a run's video, probed before MuJoCo is imported; None (and a note
    on why in ``notes``) when there is no video, and MuJoCo is then set to physics only."""
    backend = None
    if video:
        try:
            backend = render.require_backend()
        except render.NoBackendError as exc:
            notes.append(f"video skipped: {exc}")
    else:
        notes.append("video skipped: --no-video")
    if backend is None:
        physics_only_gl()
    return backend


def check_mission_time(args: argparse.Namespace, plan: Any, scenario: Any) -> None:
    """Refuse a mission whose time limit would exceed ``MAX_MISSION_TIME_S`` (exit 2)."""
    from auvsim.runner import default_time_limit

    if args.time_limit is None:
        limit = default_time_limit(plan, scenario, getattr(args, "current", None))
        if not limit <= MAX_MISSION_TIME_S:
            raise UserError(
                f"the mission's default time limit ({limit:.3g} s: three times the "
                f"scheduled time plus 60 s) exceeds {MAX_MISSION_TIME_S:g} s; give --time-limit"
            )


def simulate_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "current": args.current,
        "control_hz": args.control_hz,
        "timestep": DEFAULT_TIMESTEP,
        "time_limit": args.time_limit,
        "current_feedforward": args.current_feedforward,
        "quiet": args.quiet,
    }


def failure_reason(record: Any) -> str:
    """One line saying why a run is not a success (empty for a success)."""
    if record.success:
        return ""
    parts = []
    if record.contacts:
        evs = record.contact_events
        shown = ", ".join(f"{e['obstacle']} at t = {e['time']:.1f} s" for e in evs[:3])
        more = f" and {len(evs) - 3} more" if len(evs) > 3 else ""
        parts.append(f"{record.contacts} contact event(s): {shown}{more}")
    if not record.completed:
        parts.append(f"not completed ({record.status}: {record.status_message})")
    if getattr(record, "battery_below_reserve", False):
        parts.append(
            f"the battery would end below its reserve: {record.electrical_energy_wh:.1f} Wh "
            f"used = {100 * record.battery_fraction_used:.1f} % of {record.battery_wh:.0f} Wh, "
            f"more than the {100 * (1 - record.battery_reserve):.0f} % usable"
        )
    return "; ".join(parts)


def summary(record: Any, written: Sequence[Path | str]) -> list[str]:
    """A few lines for the terminal."""
    r = record
    verdict = "SAFE" if r.success else "FAILED"
    lines = [
        f"{r.scenario}: {verdict}: {r.status} after {r.mission_time_s:.1f} s sim time "
        f"({r.wall_time_s:.1f} s wall, {r.real_time_factor:.0f}x real time, "
        f"{r.sim_steps} steps)",
        f"  contacts {r.contacts}  min clearance "
        + ("n/a" if r.min_clearance_m is None else f"{r.min_clearance_m:.2f} m")
        + f" ({r.min_clearance_obstacle})  cross-track rms {r.cross_track_error_m['rms']:.3f} m"
        f" max {r.cross_track_error_m['max']:.3f} m",
        f"  inspection points {r.inspection_points_reached}/{r.inspection_points_total}  "
        f"path {r.path_length_planned_m:.1f} m planned, {r.path_length_flown_m:.1f} m flown  "
        f"energy {r.energy_j / 1000:.2f} kJ  saturation {r.thruster_saturation_s:.1f} s",
        f"  electrical {r.electrical_energy_wh:.1f} Wh = {100 * r.battery_fraction_used:.1f} % "
        f"of the {r.battery_wh:.0f} Wh battery (reserve {100 * r.battery_reserve:.0f} %), "
        "endurance left "
        + ("n/a" if r.endurance_left_s is None else f"{r.endurance_left_s / 60:.0f} min"),
    ]
    if r.current and any(r.current):
        lines.append("  current [" + ", ".join(f"{v:g}" for v in r.current) + "] m/s")
    for path in written:
        lines.append(f"  wrote {path}")
    return lines


def report(record: Any, written: Sequence[Path | str], quiet: bool,
           notes: Sequence[str] = ()) -> int:
    """Print the summary (unless quiet) and the failure line; return the exit code."""
    if not quiet:
        for line in summary(record, written):
            print(line)
        for note in notes:
            print(f"  {note}")
        sys.stdout.flush()
    if not record.success:
        sys.stderr.write(f"auvsim: mission failed: {failure_reason(record)}\n")
        return EXIT_FAILED
    return EXIT_OK


def run(args: argparse.Namespace) -> int:
    from auvsim.planfile import read_plan_file
    from planner.scenario import load_scenario

    # validate everything before any work: nothing is written for bad input
    scenario = load_scenario(args.scenario)
    plan = read_plan_file(args.plan, scenario)
    check_sim_options(args)
    out = run_json_path(args.out)
    if args.video is not None:
        check_video_path(args.video)
        render.require_backend()
    else:
        physics_only_gl()

    kwargs = dict(simulate_kwargs(args), seed=args.seed)
    expected = None
    if args.envelope is not None or args.envelope_run is not None:
        if args.envelope is None or args.envelope_run is None or args.current is not None:
            raise UserError("--envelope DIR and --envelope-run K go together, without --current")
        from auvsim.envelope.core import replay_options

        replay, expected = replay_options(args.envelope, args.envelope_run, scenario, plan)
        kwargs.update(replay)

    from auvsim.runner import save_run, simulate

    check_mission_time(args, plan, scenario)
    with OutputSet() as outputs:
        run_tmp = outputs.stage(out, "--out")
        traj_tmp = outputs.stage(trajectory_path(out), "trajectory")
        video_tmp = None if args.video is None else outputs.stage(args.video, "--video")
        record, traj = simulate(scenario, plan, **kwargs)
        save_run(record, traj, run_tmp, trajectory_path=traj_tmp,
                 plan_path=args.plan,
                 plan_file=os.path.relpath(args.plan.resolve(), out.parent.resolve()))
        written: list[Path | str] = [out, out.parent / str(record.trajectory_file)]
        if video_tmp is not None:
            render.render_run(run_tmp, video_tmp, view=args.view, quiet=args.quiet)
            written.append(args.video)
    if not args.quiet and not plan.inspection_waypoints:
        sys.stderr.write(f"auvsim: warning: plan {str(args.plan)!r} has no inspection "
                         "waypoints: the mission inspects nothing\n")
    notes: list[str] = []
    if expected is not None:
        from auvsim.envelope.core import replay_note

        notes.append(replay_note(record, expected))
    return report(record, written, args.quiet, notes)
