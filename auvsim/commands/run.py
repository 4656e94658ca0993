"""``auvsim run SCENARIO``: plan, then simulate; the product's main job.

Writes to ``--out DIR`` (default ``runs/<scenario name made safe>``, always inside
``runs/``: see :func:`auvcommon.io.safe_name`): ``plan.json``, ``run.json``,
``trajectory.npz``, ``plan_vs_flown.png``, ``timeseries.png`` and, where an OpenGL
backend exists, ``video.mp4`` (otherwise it says the video was skipped and why). Every
output is checked for writability before planning, and they appear together or not at
all (:class:`auvcommon.io.OutputSet`).

Exit codes (DESIGN.md §6): 0 the mission completed with zero contacts and the battery
above its reserve; 1 a contact, not completed or below the reserve; 2 bad input or an
output that cannot be written; 3 no collision-free plan found (nothing is written).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from auvcommon.errors import UserError
from auvcommon.io import OutputSet, exists, is_dir, safe_name

# auvsim.render loads MuJoCo only on first use of its pipeline (see its docstring).
from auvsim import render
from auvsim.commands.plan import margin_option
from auvsim.commands.simulate import (
    add_sim_options,
    check_mission_time,
    check_sim_options,
    report,
    simulate_kwargs,
    video_backend,
)

NAME = "run"
ALGORITHMS = ("de-pso", "ldiw-pso", "lcpso")
FILES = ("plan.json", "run.json", "trajectory.npz", "plan_vs_flown.png", "timeseries.png")
VIDEO = "video.mp4"
RUNS = Path("runs")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        NAME,
        help="plan the inspection tour, then fly it in MuJoCo (exit 0 only if safe)",
        description=(
            "Plan the scenario's inspection tour (DE-PSO by default) and certify it, then "
            "fly it with the buoyant vehicle under PID control. Writes plan.json, run.json, "
            "trajectory.npz, PNG plots and, where an OpenGL backend exists, video.mp4. "
            "Exit 0 only when the mission completed with zero contacts and the battery above its "
            "reserve; 1 otherwise; "
            "2 bad input; 3 no collision-free plan."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO",
                   help="built-in scenario name (group-a, group-b) or a TOML file")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default runs/<scenario name>)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="planner seed (default 0)")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="de-pso",
                   help="leg optimizer (default de-pso)")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="processes for planning the legs (default 1)")
    margin_option(p)
    p.add_argument("--video", action=argparse.BooleanOptionalAction, default=True,
                   help="render video.mp4 when an OpenGL backend exists (default: on)")
    add_sim_options(p)
    return p


def _out_dir(args: argparse.Namespace, scenario_name: str) -> Path:
    """``--out``, or ``runs/<safe name>``: a scenario's name never steers the path."""
    out = args.out if args.out is not None else RUNS / safe_name(scenario_name)
    if exists(out) and not is_dir(out):
        raise UserError(f"--out {str(out)!r} exists and is not a directory")
    return out


def run(args: argparse.Namespace) -> int:
    from planner.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    check_sim_options(args)
    if args.seed < 0:
        raise UserError("--seed must be a non-negative integer")
    if args.workers < 1:
        raise UserError("--workers must be at least 1")
    out = _out_dir(args, scenario.name)
    notes: list[str] = []
    backend = video_backend(args.video, notes)

    from auvsim.plots import plot_plan_vs_flown, plot_timeseries
    from auvsim.runner import save_run, simulate
    from planner.mission import plan_mission
    from planner.plan import write_plan

    video = out / VIDEO
    with OutputSet() as outputs:
        tmp = {name: outputs.stage(out / name, name) for name in FILES}
        video_tmp = None if backend is None else outputs.stage(video, VIDEO)
        plan = plan_mission(scenario, args.algorithm, args.seed, workers=args.workers,
                            quiet=args.quiet, margin=args.margin)
        check_mission_time(args, plan, scenario)
        write_plan(plan, tmp["plan.json"])
        record, traj = simulate(scenario, plan, seed=args.seed, **simulate_kwargs(args))
        save_run(record, traj, tmp["run.json"], trajectory_path=tmp["trajectory.npz"],
                 plan_path=tmp["plan.json"])
        title = f"{scenario.name}: {record.status}, {record.contacts} contacts"
        plot_plan_vs_flown(
            scenario, plan.waypoints, traj.pos, tmp["plan_vs_flown.png"],
            inspection_waypoints=list(plan.inspection_waypoints),
            contact_events=record.contact_events, title=title,
        )
        plot_timeseries(
            traj.arrays(), tmp["timeseries.png"], seabed_z=scenario.workspace.seabed_z,
            title=title,
            contact_times=[e["time"] for e in record.contact_events],
        )
        written: list[Path | str] = [out / name for name in FILES]
        rendered = False
        if video_tmp is not None:
            try:
                render.render_run(tmp["run.json"], video_tmp, view=args.view,
                                  quiet=args.quiet)
                written.append(video)
                rendered = True
            except render.NoBackendError as exc:
                outputs.drop(video)
                notes.append(f"video skipped: {exc}")
        if not rendered and exists(video):
            outputs.remove(video)  # a video of an earlier run would not show this one
            notes.append(f"removed the earlier run's {video}")
    return report(record, written, args.quiet, notes)
