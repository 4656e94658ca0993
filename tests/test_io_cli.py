"""The lead's shared pieces: atomic writes and the command-line error contract."""

from __future__ import annotations

import argparse
import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from auvcommon.errors import PlanFileError, ScenarioError, UserError
from auvcommon.io import (
    SAFE_NAME_MAX,
    OutputSet,
    atomic_write,
    atomic_write_json,
    atomic_write_text,
    read_input_text,
    safe_name,
)
from auvsim.cli import build_parser, main
from auvsim.commands import COMMANDS


def test_atomic_write_replaces_only_when_complete(tmp_path: Path) -> None:
    target = tmp_path / "plan.json"
    atomic_write_text(target, "old")

    def failing_writer(tmp: Path) -> None:
        tmp.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(target, failing_writer)
    assert target.read_text() == "old"
    assert list(tmp_path.iterdir()) == [target]  # no temporary file left behind


def test_atomic_write_keeps_suffix_for_format_sniffing(tmp_path: Path) -> None:
    seen = []
    atomic_write(tmp_path / "video.mp4", lambda tmp: (seen.append(tmp.suffix), tmp.touch()))
    assert seen == [".mp4"]


def test_atomic_write_gives_the_usual_file_mode(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        path = atomic_write_text(tmp_path / "run.json", "{}")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644


def test_atomic_write_json_refuses_nan(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="Out of range float"):
        atomic_write_json(tmp_path / "run.json", {"x": float("nan")})
    assert not (tmp_path / "run.json").exists()
    atomic_write_json(tmp_path / "run.json", {"x": 1.5})
    assert json.loads((tmp_path / "run.json").read_text()) == {"x": 1.5}


def test_every_documented_subcommand_is_registered() -> None:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert sorted(sub.choices) == sorted(COMMANDS)
    out = subprocess.run(
        [sys.executable, "-m", "auvsim", "--version"], capture_output=True, text=True, check=True
    ).stdout
    assert out.startswith("auvsim ")


def test_usage_error_is_one_line_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["no-such-command"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid choice" in err


# ---------------------------------------------------------------------------------------
# issue 14: the shared reader, safe names, the all-or-none output set, the CLI's streams


def test_reader_refuses_special_files_at_once(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)  # opening it for reading would block until a writer came
    with pytest.raises(ScenarioError, match="is not a regular file"):
        read_input_text(fifo, "scenario file", ScenarioError)
    with pytest.raises(PlanFileError, match="is not a regular file"):
        read_input_text("/dev/zero", "plan file", PlanFileError)  # never ends if read
    big = tmp_path / "big.json"
    big.write_bytes(b" " * 2048)
    with pytest.raises(PlanFileError, match="is larger than"):
        read_input_text(big, "plan file", PlanFileError, max_bytes=1024)
    with pytest.raises(PlanFileError, match="embedded null byte"):
        read_input_text("a\0b", "plan file", PlanFileError)


def test_reader_drops_a_byte_order_mark(tmp_path: Path) -> None:
    p = tmp_path / "s.toml"
    p.write_bytes(b"\xef\xbb\xbfname = 'x'\n")
    assert read_input_text(p, "scenario file", ScenarioError) == "name = 'x'\n"


@pytest.mark.parametrize(("name", "safe"), [
    ("group-a", "group-a"), ("/", "unnamed"), ("..", "unnamed"), ("../../x", "x"),
    ("a\0b", "a-b"), ("x" * 300, "x" * SAFE_NAME_MAX), ("-rf", "rf"),
    ("ferme aquacole", "ferme-aquacole"), ("café/../..", "caf"), (".hidden", "hidden"),
])
def test_safe_name_is_one_harmless_component(name: str, safe: str) -> None:
    out = safe_name(name)
    assert out == safe
    assert "/" not in out and out not in ("", ".", "..") and not out.startswith((".", "-"))


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def test_output_set_commits_all_files_or_none(tmp_path: Path) -> None:
    out = tmp_path / "run"
    (tmp_path / "keep").mkdir()
    with OutputSet() as outputs:
        a, b = outputs.stage(out / "run.json"), outputs.stage(out / "trajectory.npz")
        assert a.parent == b.parent and a.name == "run.json"  # names kept side by side
        assert not (out / "run.json").exists()
        a.write_text("1")
        atomic_write_text(b, "2")  # atomic writers work on staged paths too
    assert _tree(tmp_path) == ["keep", "run", "run/run.json", "run/trajectory.npz"]
    # a later failure: the earlier file of the same set does not appear, old ones stay
    with pytest.raises(RuntimeError, match="late"), OutputSet() as outputs:
        outputs.stage(out / "run.json").write_text("new")
        outputs.stage(out / "trajectory.npz")
        raise RuntimeError("late")
    assert (out / "run.json").read_text() == "1"
    assert _tree(tmp_path) == ["keep", "run", "run/run.json", "run/trajectory.npz"]


def test_a_second_command_into_the_same_outputs_is_refused_while_the_first_writes(
        tmp_path: Path) -> None:
    """Two runs into one folder would mix their files: the second is refused, naming the
    first's process; another file of the folder is free; all is free again after."""
    out = tmp_path / "run"
    with OutputSet() as first:
        first.stage(out / "run.json").write_text("first")
        with pytest.raises(UserError, match=rf"'.*run\.json' is being written by another "
                                            rf"auvsim command \(process {os.getpid()}\)"), \
                OutputSet() as second:
            second.stage(out / "plan.json")  # a different file: no conflict
            second.stage(out / "run.json")
        assert not (out / "plan.json").exists()  # the refused set wrote nothing
    assert _tree(tmp_path) == ["run", "run/run.json"]  # no lock file left behind
    with OutputSet() as third:
        third.stage(out / "run.json").write_text("third")
    assert (out / "run.json").read_text() == "third"
    assert _tree(tmp_path) == ["run", "run/run.json"]


def test_simulate_into_outputs_being_written_exits_2_with_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"waypoints": [[31.0, 12.0, -20.0], [31.0, 38.0, -20.0]],
                                "inspection_waypoints": []}))
    out = tmp_path / "run.json"
    with OutputSet() as other:
        staged = other.stage(out)
        code = main(["simulate", "group-a", "--plan", str(plan), "--out", str(out),
                     "--time-limit", "1", "--quiet"])
        assert not out.exists() and not (tmp_path / "trajectory.npz").exists()
        staged.write_text("{}")  # the other command's own output
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is being written by another auvsim command" in err[0]
    assert out.read_text() == "{}"


def test_output_set_removes_folders_it_made_and_turns_oserror_into_one_line(
        tmp_path: Path) -> None:
    target = tmp_path / "a" / "b" / "plan.json"
    with pytest.raises(UserError, match=r"cannot write .*plan\.json.*No space left"), \
            OutputSet() as outputs:
        staged = outputs.stage(target)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(staged))
    assert _tree(tmp_path) == []


def test_output_set_checks_targets_before_any_work(tmp_path: Path) -> None:
    (tmp_path / "trajectory.npz").mkdir()
    with pytest.raises(UserError, match="'.*trajectory.npz' is a directory"), OutputSet() as o:
        o.stage(tmp_path / "trajectory.npz", "trajectory")
    with pytest.raises(UserError, match="File name too long"), OutputSet() as o:
        o.stage(tmp_path / ("x" * 250 + ".json"))
    with pytest.raises(UserError, match="cannot write"), OutputSet() as o:
        o.stage(Path("/proc/auvsim-no-such-folder/run.json"))  # not writable, even for root
    assert _tree(tmp_path) == ["trajectory.npz"]


def test_output_set_commit_is_undone_when_a_rename_fails(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("a.json", "b.json"):
        (tmp_path / name).write_text("old")
    real = os.replace
    calls = []

    def flaky(src: object, dst: object) -> None:
        calls.append(dst)
        if str(dst).endswith("b.json") and len(calls) > 2:
            raise OSError(errno.EIO, "I/O error", str(dst))
        real(src, dst)

    monkeypatch.setattr(os, "replace", flaky)
    with pytest.raises(UserError, match="I/O error"), OutputSet() as o:
        o.stage(tmp_path / "a.json").write_text("new")
        o.stage(tmp_path / "b.json").write_text("new")
    monkeypatch.undo()
    assert [(tmp_path / n).read_text() for n in ("a.json", "b.json")] == ["old", "old"]
    assert _tree(tmp_path) == ["a.json", "b.json"]


def test_usage_errors_say_auvsim_error_and_the_subcommand(
        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["plan"])
    assert exc.value.code == 2
    assert capsys.readouterr().err == (
        "auvsim: error: plan: the following arguments are required: SCENARIO\n")


def test_negative_numbers_in_scientific_notation_are_values() -> None:
    args = build_parser().parse_args(
        ["simulate", "group-a", "--plan", "p.json", "--current", "-1e-3", "-2.5E+1", "-.5"])
    assert args.current == [-1e-3, -25.0, -0.5]


def _cli(args: list[str], **kw: object) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, MUJOCO_GL="disable", **kw.pop("env", {}))  # type: ignore[arg-type]
    return subprocess.run([sys.executable, "-m", "auvsim", *args], capture_output=True,
                          text=True, env=env, timeout=120, **kw)  # type: ignore[call-overload]


QUICK_PLAN = ["--iters", "1", "--pop-size", "3", "--no-plot", "--no-timings",
              "--order-method", "held-karp", "--order-cost", "euclidean"]


@pytest.mark.parametrize("how", ["full", "closed"])
def test_full_or_closed_stdout_is_one_error_line_not_a_traceback(tmp_path: Path,
                                                                 how: str) -> None:
    argv = [sys.executable, "-m", "auvsim", "plan", "group-a", "--out",
            str(tmp_path / "p.json"), *QUICK_PLAN]
    env = dict(os.environ, MUJOCO_GL="disable")
    if how == "full":
        with open("/dev/full", "w") as full:
            proc = subprocess.run(argv, stdout=full, stderr=subprocess.PIPE, text=True,
                                  env=env, timeout=300)
    else:
        r, w = os.pipe()
        os.close(r)  # the reader went away (`| head -0`): writing gives EPIPE
        try:
            proc = subprocess.run(argv, stdout=w, stderr=subprocess.PIPE, text=True,
                                  env=env, timeout=300)
        finally:
            os.close(w)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("auvsim: error: cannot write to standard output")
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert (tmp_path / "p.json").is_file()  # the plan itself was written


def test_unicode_name_on_an_ascii_terminal(tmp_path: Path) -> None:
    from importlib import resources

    text = resources.files("planner.scenarios").joinpath("group-a.toml").read_text()
    path = tmp_path / "s.toml"
    path.write_text(text.replace('name = "group-a"', 'name = "élevage-鱼"'), encoding="utf-8")
    proc = _cli(["plan", str(path), "--out", str(tmp_path / "p.json"), *QUICK_PLAN],
                env={"PYTHONIOENCODING": "ascii", "LC_ALL": "C"})
    assert proc.returncode == 0 and proc.stderr == ""
    assert proc.stdout.startswith("\\xe9levage-\\u9c7c: 10 inspection points")
