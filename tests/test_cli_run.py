"""`auvsim run` / `auvsim simulate` end to end: the zero-contact runs of CI, and bad input.

The zero-contact runs plan each built-in scenario once (module fixture, `auvsim run`,
no current) and fly the same plan again in a 0.2 m/s cross current (`auvsim simulate
--current`). Bounds asserted for all four:

- completed, zero contacts, every inspection point reached;
- minimum hull clearance to any cage or the seabed >= MIN_CLEARANCE_M: the planner keeps
  every segment 0.889 m (hull bounding radius 0.389 m + 0.5 m) from every cage, so a
  vehicle on the path keeps >= 0.5 m of hull clearance; the bound leaves 0.1 m for
  tracking error (measured: 0.52-0.55 m, docs/results/plan_then_simulate);
- cross-track RMS <= CROSS_TRACK_RMS_M and max <= CROSS_TRACK_MAX_M (measured with the
  current fed forward: RMS 0.006-0.011 m, max 0.040-0.062 m).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import pytest

from auvsim.cli import main
from auvsim.runner import load_trajectory, read_run

MIN_CLEARANCE_M = 0.4
CROSS_TRACK_RMS_M = 0.05
CROSS_TRACK_MAX_M = 0.25
CROSS_CURRENT = ("0", "0.2", "0")  # north, across the farms' east-west legs
G = [5.0, 5.0, -10.0]


@pytest.fixture(autouse=True)
def _no_gl(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "disable")  # physics only; restored after each test


def _run_dir(tmp_path_factory, scenario):
    out = tmp_path_factory.mktemp(scenario)
    mp = pytest.MonkeyPatch()
    mp.setenv("MUJOCO_GL", "disable")
    try:
        code = main(["run", scenario, "--out", str(out / "still"), "--no-video", "--quiet"])
        code_c = main(["simulate", scenario, "--plan", str(out / "still" / "plan.json"),
                       "--out", str(out / "current" / "run.json"), "--current",
                       *CROSS_CURRENT, "--quiet"])
    finally:
        mp.undo()
    return out, code, code_c


@pytest.fixture(scope="module", params=["group-a", "group-b"])
def missions(request, tmp_path_factory):
    return request.param, *_run_dir(tmp_path_factory, request.param)


def test_auvsim_run_writes_the_run_directory(missions):
    scenario, out, code, _ = missions
    d = out / "still"
    for name in ("plan.json", "run.json", "trajectory.npz", "plan_vs_flown.png",
                 "timeseries.png"):
        assert (d / name).is_file(), name
    assert not list(d.glob(".*tmp*")), "a temporary file was left behind"
    run = read_run(d / "run.json")
    plan = json.loads((d / "plan.json").read_text())
    assert run["scenario"] == scenario and run["plan_file"] == "plan.json"
    assert run["trajectory_file"] == "trajectory.npz"
    assert run["path_length_planned_m"] == pytest.approx(plan["length_m"], rel=1e-9)
    traj = load_trajectory(d / run["trajectory_file"])
    assert traj.qpos.shape[0] == len(traj.t) and traj.t[-1] == pytest.approx(
        run["mission_time_s"], abs=0.05)
    with open(d / "plan_vs_flown.png", "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert code == (0 if run["contacts"] == 0 and run["completed"] else 1)


@pytest.mark.parametrize("which", ["still", "current"])
def test_zero_contact_mission(missions, which):
    scenario, out, code, code_c = missions
    run = read_run(out / which / "run.json")
    where = f"{scenario} ({which})"
    assert run["completed"], f"{where}: {run['status_message']}"
    assert run["contacts"] == 0, f"{where}: {run['contact_events'][:3]}"
    assert run["inspection_points_reached"] == run["inspection_points_total"] == 10, where
    assert run["min_clearance_m"] >= MIN_CLEARANCE_M, where
    assert run["cross_track_error_m"]["rms"] <= CROSS_TRACK_RMS_M, where
    assert run["cross_track_error_m"]["max"] <= CROSS_TRACK_MAX_M, where
    assert run["mujoco_warnings"] == {}
    assert (code if which == "still" else code_c) == 0
    expected = [0.0, 0.2, 0.0] if which == "current" else [0.0, 0.0, 0.0]
    assert run["current"] == expected
    # every inspection hold faced the cage long enough to count (>= hold time)
    assert all(p["time_within_s"] >= 5.0 for p in run["inspection_points"]), where
    # flown path: longer than the plan (it is a polyline the vehicle cannot cut) but close
    assert 0.995 < run["path_length_flown_m"] / run["path_length_planned_m"] < 1.05, where


# ---------------------------------------------------------------------------------------
# malformed plan files: exit 2, one line, no traceback, nothing written

MALFORMED = {
    "not-json": "{'waypoints': oops",
    "missing-key": json.dumps({"waypoints": [G, G]}),
    "non-finite": '{"waypoints": [[5, 5, -10], [5, 5, NaN]], "inspection_waypoints": []}',
    "outside-workspace": json.dumps({"waypoints": [G, [5.0, 5.0, 3.0], G],
                                     "inspection_waypoints": [1]}),
    "bad-index": json.dumps({"waypoints": [G, G], "inspection_waypoints": [4]}),
    "wrong-shape": json.dumps({"waypoints": [[5.0, 5.0], G], "inspection_waypoints": []}),
}


@pytest.mark.parametrize("kind", sorted(MALFORMED))
def test_malformed_plan_exit_2_one_line_nothing_written(tmp_path, capsys, kind):
    plan = tmp_path / "plan.json"
    plan.write_text(MALFORMED[kind], encoding="utf-8")
    out = tmp_path / "out" / "run.json"
    code = main(["simulate", "group-a", "--plan", str(plan), "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("auvsim: error: plan "), captured.err
    assert "Traceback" not in captured.err and captured.out == ""
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]


def test_malformed_plan_in_a_fresh_process_has_no_traceback(tmp_path):
    plan = tmp_path / "plan.json"
    plan.write_text(MALFORMED["non-finite"], encoding="utf-8")
    env = dict(os.environ, MUJOCO_GL="disable")
    proc = subprocess.run(
        [sys.executable, "-m", "auvsim", "simulate", "group-a", "--plan", str(plan),
         "--out", str(tmp_path / "run.json")],
        capture_output=True, text=True, env=env, timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"auvsim: error: plan file {str(plan)!r} contains the non-finite number NaN"
    ]
    assert not (tmp_path / "run.json").exists()


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--current", "nan", "0", "0"], "--current needs three finite numbers"),
        (["--control-hz", "30"], r"--control-hz 30 is not a whole number of 10 ms"),
        (["--time-limit", "-5"], "--time-limit must be a positive number"),
        (["--out", "run.txt"], "must be a .json file or a directory"),
        (["--video", "clip.gif"], "must end in .mp4"),
    ],
)
def test_bad_simulate_options_exit_2(tmp_path, capsys, extra, match, monkeypatch):
    monkeypatch.chdir(tmp_path)
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"waypoints": [G, [5.0, 9.0, -10.0]],
                                "inspection_waypoints": []}), encoding="utf-8")
    code = main(["simulate", "group-a", "--plan", str(plan), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert re.search(match, err[0]), err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]


def test_missing_plan_and_wrong_scenario_exit_2(tmp_path, capsys):
    code = main(["simulate", "group-a", "--plan", str(tmp_path / "none.json"),
                 "--out", str(tmp_path / "run.json")])
    assert code == 2 and "does not exist" in capsys.readouterr().err
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"scenario": "group-b", "waypoints": [G, G],
                                "inspection_waypoints": []}), encoding="utf-8")
    code = main(["simulate", "group-a", "--plan", str(plan), "--out", str(tmp_path / "r.json")])
    assert code == 2 and "made for scenario 'group-b'" in capsys.readouterr().err
    code = main(["simulate", "no-such-farm", "--plan", str(plan)])
    assert code == 2 and "neither a built-in name" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]


def test_no_collision_free_plan_exit_3_nothing_written(tmp_path, capsys):
    from importlib import resources

    text = resources.files("planner.scenarios").joinpath("group-a.toml").read_text()
    shallow = tmp_path / "shallow.toml"  # G 0.3 m below the surface: no plan keeps 0.89 m
    shallow.write_text(text.replace("position = [5.0, 5.0, -10.0]",
                                    "position = [5.0, 5.0, -0.3]"), encoding="utf-8")
    code = main(["run", str(shallow), "--out", str(tmp_path / "out"), "--no-video",
                 "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3 and len(err) == 1 and err[0].startswith("auvsim: error:")
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------------------
# issue 14: where `run` writes, outputs checked before flying, all or none, quiet stderr


def _scenario_named(tmp_path, name_toml):
    from importlib import resources

    text = resources.files("planner.scenarios").joinpath("group-a.toml").read_text()
    path = tmp_path / "farm.toml"
    path.write_text(text.replace('name = "group-a"', f"name = {name_toml}"), encoding="utf-8")
    return path


@pytest.mark.parametrize(("name_toml", "folder"), [
    ('"/"', "unnamed"), ('"../../x"', "x"), ('".."', "unnamed"), ('"a/../../b c"', "a-..-..-b-c"),
])
def test_a_scenario_name_never_steers_run_outside_runs(tmp_path, monkeypatch, capsys,
                                                       name_toml, folder):
    import planner.mission
    from auvcommon.errors import NoCollisionFreePlanError

    work = tmp_path / "work" / "deep"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    seen = []

    def plan_and_look(*args, **kwargs):
        seen.extend(sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")))
        raise NoCollisionFreePlanError("stop here")

    monkeypatch.setattr(planner.mission, "plan_mission", plan_and_look)
    scenario = _scenario_named(tmp_path, name_toml)
    assert main(["run", str(scenario), "--no-video", "--quiet"]) == 3
    staged = [p for p in seen if ".auvsim-stage-" in p]
    assert staged and all(p.startswith(f"work/deep/runs/{folder}/.auvsim-stage-")
                          for p in staged), seen
    locks = [p for p in seen if ".auvsim-lock-" in p]  # held while the outputs are written
    assert "run.json" in {p.rsplit(".auvsim-lock-", 1)[1] for p in locks}
    assert all(p.startswith(f"work/deep/runs/{folder}/.auvsim-lock-") for p in locks), seen
    assert set(seen) - set(staged) - set(locks) == {"farm.toml", "work", "work/deep",
                                                    "work/deep/runs", f"work/deep/runs/{folder}"}
    # nothing stays after the refusal: not even the folders made for the outputs
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["deep", "farm.toml", "work"]


@pytest.mark.parametrize(("name_toml", "message"), [
    ('"a\\u0000b"', "scenario.name must be printable text"),
    (f'"{"n" * 300}"', "scenario.name is 300 characters long"),
])
def test_nul_and_overlong_names_are_refused(tmp_path, monkeypatch, capsys, name_toml, message):
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(_scenario_named(tmp_path, name_toml)), "--no-video"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["farm.toml"]


SHORT = {"waypoints": [G, [5.0, 9.0, -10.0]], "inspection_waypoints": []}


def _short_plan(tmp_path):
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(SHORT), encoding="utf-8")
    return plan


@pytest.mark.parametrize("where", ["trajectory-is-a-folder", "unwritable", "too-long",
                                   "video-folder-unwritable"])
def test_simulate_checks_every_output_before_flying(tmp_path, monkeypatch, capsys, where):
    import auvsim.runner

    def refuse(*args, **kwargs):
        raise AssertionError("flown although an output cannot be written")

    monkeypatch.setattr(auvsim.runner, "simulate", refuse)
    monkeypatch.setattr("auvsim.render.require_backend", lambda: "egl")
    plan, out, extra = _short_plan(tmp_path), tmp_path / "out" / "run.json", []
    if where == "trajectory-is-a-folder":
        (tmp_path / "out" / "trajectory.npz").mkdir(parents=True)
    elif where == "unwritable":
        out = "/proc/auvsim-no-such-folder/run.json"
    elif where == "too-long":
        out = tmp_path / ("r" * 260) / "run.json"
    else:
        extra = ["--video", "/proc/auvsim-no-such-folder/v.mp4"]
    code = main(["simulate", "group-a", "--plan", str(plan), "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("auvsim: error: "), err
    assert ("is a directory" if where == "trajectory-is-a-folder" else "cannot write") in err
    left = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))
    assert left == (["out", "out/trajectory.npz", "plan.json"]
                    if where == "trajectory-is-a-folder" else ["plan.json"])


@pytest.mark.parametrize("which", ["run.json", "trajectory"])
def test_a_full_disk_mid_write_leaves_neither_file(tmp_path, monkeypatch, capsys, which):
    import errno

    import auvsim.rundir

    name = "atomic_write_json" if which == "run.json" else "write_trajectory"
    real = getattr(auvsim.rundir, name)

    def full(obj, path, *a, **k):
        real(obj, path, *a, **k)  # the bytes go out, then the disk is full
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(auvsim.rundir, name, full)
    out = tmp_path / "out" / "run.json"
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "run.json").write_text("earlier run")
    code = main(["simulate", "group-a", "--plan", str(_short_plan(tmp_path)), "--out",
                 str(out), "--time-limit", "1", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert err.endswith(": No space left on device\n") and "Traceback" not in err
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["run.json"]
    assert out.read_text() == "earlier run"


def test_run_offers_the_margin_its_exit_3_message_names(tmp_path, capsys):
    from auvsim.cli import build_parser

    args = build_parser().parse_args(["run", "group-a", "--margin", "0.5"])
    assert args.margin == 0.5
    code = main(["run", "group-a", "--margin", "2.5", "--out", str(tmp_path / "o"),
                 "--no-video", "--quiet"])
    err = capsys.readouterr().err
    assert code == 3 and err.endswith("(use a smaller --margin)\n")
    assert not (tmp_path / "o").exists()


def test_quiet_keeps_library_warnings_off_stderr(tmp_path, monkeypatch, capsys):
    import logging
    import warnings

    import auvsim.runner
    from auvcommon.errors import UserError

    def noisy(*args, **kwargs):
        warnings.warn("overflow encountered in dot", RuntimeWarning, stacklevel=1)
        logging.getLogger("absl").warning("MUJOCO_GL is not set")
        logging.getLogger("matplotlib.font_manager").warning("findfont: not found")
        raise UserError("stop here")

    monkeypatch.setattr(auvsim.runner, "simulate", noisy)
    argv = ["simulate", "group-a", "--plan", str(_short_plan(tmp_path)), "--out",
            str(tmp_path / "r.json")]
    assert main([*argv, "--quiet"]) == 2
    assert capsys.readouterr().err == "auvsim: error: stop here\n"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(argv) == 2  # without --quiet the warning is still raised
    assert [str(w.message) for w in caught] == ["overflow encountered in dot"]


def test_a_plan_that_inspects_nothing_is_flown_with_a_warning(tmp_path, capsys):
    code = main(["simulate", "group-a", "--plan", str(_short_plan(tmp_path)), "--out",
                 str(tmp_path / "r.json"), "--time-limit", "1"])
    err = capsys.readouterr().err.splitlines()
    assert code == 1 and err[0].startswith("auvsim: warning: plan ")
    assert err[0].endswith("has no inspection waypoints: the mission inspects nothing")


def test_a_plan_with_points_far_from_every_cage_is_refused(tmp_path, capsys):
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"waypoints": [G, [95.0, 95.0, -45.0], G],
                                "inspection_waypoints": [1]}))
    code = main(["simulate", "group-a", "--plan", str(plan), "--out", str(tmp_path / "r.json")])
    err = capsys.readouterr().err
    assert code == 2 and "it is not an inspection point of this farm" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]


@pytest.mark.parametrize(("extra", "match"), [
    (["--current", "1e300", "0", "0"], "--current gives a current of 1e\\+300 m/s"),
    (["--current", "-1e-3", "0", "0", "--time-limit", "1e12"],
     "--time-limit 1e\\+12 s exceeds the limit of 86400 s"),
    (["--control-hz", "1e-9"], "--control-hz must be at least 1"),
])
def test_extreme_sim_options_exit_2(tmp_path, capsys, extra, match):
    code = main(["simulate", "group-a", "--plan", str(_short_plan(tmp_path)), "--out",
                 str(tmp_path / "r.json"), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and re.search(match, err[0]), err


def test_a_mission_too_long_to_simulate_is_refused_before_flying(tmp_path, capsys):
    from importlib import resources

    text = resources.files("planner.scenarios").joinpath("group-a.toml").read_text()
    slow = tmp_path / "slow.toml"
    slow.write_text(text + "\n[vehicle]\ncruise_speed = 0.05\nhold_time = 600.0\n")
    plan = tmp_path / "plan.json"
    far = [[5.0, 5.0 + 3.0 * k, -10.0] for k in range(30)] + [[95.0, 95.0, -10.0], G] * 20
    plan.write_text(json.dumps({"waypoints": [G, *far, G], "inspection_waypoints": []}))
    code = main(["simulate", str(slow), "--plan", str(plan), "--out", str(tmp_path / "r.json")])
    err = capsys.readouterr().err
    assert code == 2 and "exceeds 86400 s; give --time-limit" in err, err


def test_a_mission_that_would_end_below_the_battery_reserve_exits_1(tmp_path, capsys):
    from importlib import resources

    text = resources.files("planner.scenarios").joinpath("group-a.toml").read_text()
    small = tmp_path / "small.toml"  # 14.8 V x 0.001 Ah = 53 J: 30 W of hotel load alone
    small.write_text(text + "\n[vehicle]\nbattery_capacity = 0.001\nbattery_reserve = 0.2\n")
    out = tmp_path / "r.json"
    code = main(["simulate", str(small), "--plan", str(_short_plan(tmp_path)), "--out",
                 str(out), "--quiet"])
    err = capsys.readouterr().err.splitlines()
    assert code == 1 and err[-1].startswith("auvsim: mission failed: the battery would end "
                                            "below its reserve"), err
    run = json.loads(out.read_text())
    assert run["completed"] and run["contacts"] == 0 and run["battery_below_reserve"]
    assert run["battery_wh"] == pytest.approx(14.8 * 0.001)
    assert run["battery_fraction_used"] == pytest.approx(
        run["electrical_energy_wh"] / run["battery_wh"])
    assert run["electrical_energy_wh"] == pytest.approx(
        run["thruster_energy_wh"] + run["hotel_energy_wh"])
    assert run["hotel_energy_wh"] == pytest.approx(30.0 * run["mission_time_s"] / 3600, rel=0.02)
    assert run["endurance_left_s"] == 0.0 and run["energy_j"] > 0.0
