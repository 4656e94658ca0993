"""``auvsim certify SCENARIO --out DIR``: plan, fly, envelope, repair, and a certificate.

Plan → nominal flight → safety envelope → re-plan only the failing legs with a larger
margin → again, for at most ``--max-rounds`` rounds (DESIGN.md §11,
:mod:`auvsim.certification`). DIR receives plan.json (the final plan), run.json and
trajectory.npz (its nominal flight), envelope.json and its plots, plan_vs_flown.png,
timeseries.png, certify.json (every round), video.mp4 where an OpenGL backend exists,
and report.html (:mod:`auvsim.report`). Exit codes: 0 certified; 1 not certifiable (one
line on stderr says why, naming the leg); 2 bad input; 3 no collision-free plan.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from auvcommon.errors import UserError

# auvsim.render imports no MuJoCo and repairs an invalid MUJOCO_GL before anything does.
from auvsim import render
from auvsim.commands.simulate import video_backend

NAME = "certify"
VIDEO = "video.mp4"


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"invalid count {text!r} (an integer >= 1)")
    return v


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from auvsim.certification import DEFAULT_MARGIN_STEP_M, DEFAULT_MAX_ROUNDS
    from auvsim.commands.envelope import add_envelope_options

    p = sub.add_parser(
        NAME,
        help="plan, fly, envelope and repair until certified (exit 0) or not (exit 1)",
        description=(
            "Plan the scenario, fly it, fly its Monte Carlo safety envelope and re-plan "
            "only the legs that fail (their clearance p5 below the criterion, or contacts) "
            "with a larger margin, round after round, until the envelope passes or no "
            "repair helps. Writes plan.json, run.json, envelope.json, certify.json, plots, "
            "report.html and (with a GL backend) video.mp4 to DIR. Exit 0 certified; 1 not "
            "certifiable; 2 bad input; 3 no collision-free plan."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO",
                   help="built-in scenario name (group-a, group-b) or a TOML file")
    p.add_argument("--out", required=True, type=Path, metavar="DIR",
                   help="folder for the certificate and everything it rests on")
    add_envelope_options(p, "certify")
    p.add_argument("--max-rounds", type=_positive_int, default=DEFAULT_MAX_ROUNDS,
                   metavar="R", help=f"rounds at most (default {DEFAULT_MAX_ROUNDS})")
    p.add_argument("--margin-step", type=float, default=DEFAULT_MARGIN_STEP_M, metavar="M",
                   help="how much a failing leg's margin grows per round, metres "
                        f"(default {DEFAULT_MARGIN_STEP_M:g})")
    p.add_argument("--iters", type=_positive_int, default=None, metavar="N",
                   help="optimizer iterations per leg (default: 400, Table 5)")
    p.add_argument("--pop-size", type=_positive_int, default=None, metavar="N",
                   help="optimizer population per leg (default: 60, Table 5)")
    p.add_argument("--video", action=argparse.BooleanOptionalAction, default=True,
                   help="render video.mp4 of the final nominal flight when an OpenGL "
                        "backend exists (default: on)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bars and no summary (exit code and error lines only)")
    return p


def _check(args: argparse.Namespace) -> None:
    from auvsim.commands.envelope import check_envelope_options

    check_envelope_options(args)
    if not (math.isfinite(args.margin_step) and args.margin_step > 0):
        raise UserError("--margin-step must be a positive number of metres")
    if args.out.exists() and not args.out.is_dir():
        raise UserError(f"--out {str(args.out)!r} exists and is not a folder")


def run(args: argparse.Namespace) -> int:
    from planner.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    _check(args)
    notes: list[str] = []
    backend = video_backend(args.video, notes)

    from auvsim.certification import CertifySettings, run_certify
    from auvsim.report import make_report

    overrides = {k: v for k, v in (("iters", args.iters), ("pop_size", args.pop_size))
                 if v is not None}
    settings = CertifySettings(
        runs=args.runs, seed=args.seed, max_contact_probability=args.max_contact_probability,
        min_clearance_m=args.min_clearance, max_rounds=args.max_rounds,
        margin_step_m=args.margin_step, workers=args.workers, scheduler=args.scheduler,
        tolerance=args.tolerance, headings=args.headings, plan_overrides=overrides,
        quiet=args.quiet,
    )
    out: Path = args.out
    result = run_certify(scenario, out, settings)
    written = list(result.written)
    video = out / VIDEO
    if backend is not None:
        rendered = render.render_run(out, video, quiet=args.quiet)
        written.append(rendered.path)
    elif video.exists():
        video.unlink()  # an earlier certificate's video would not show this plan
        notes.append(f"removed the earlier {video}")
    page, _ = make_report(out)
    written.append(page)
    if not args.quiet:
        rounds = result.doc["rounds"]
        last = rounds[-1]
        lo, hi = last["p_contact_ci95"]
        print(f"{scenario.name}: {'CERTIFIED' if result.certified else 'NOT CERTIFIABLE'} "
              f"after {len(rounds)} round(s): {result.reason}")
        print(f"  P(contact) {last['contact_runs']}/{last['runs']} (95 % CI {lo:.4f} to "
              f"{hi:.4f})  clearance p1 {_m(last['min_clearance_percentiles_m'].get('p1'))}"
              f"  length {last['length_m']:.1f} m (+{result.doc['length_added_m']:.1f} m)")
        for path in written:
            print(f"  wrote {path}")
        for note in notes:
            print(f"  {note}")
        sys.stdout.flush()
    if not result.certified:
        sys.stderr.write(f"auvsim: not certifiable: {result.reason}\n")
    return result.exit_code


def _m(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f} m"
