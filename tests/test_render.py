"""Headless rendering (issue 6): backend selection, clips, views, physics untouched.

The rendering tests run, not skip, when CI is set (``.ci/run`` exports MUJOCO_GL=egl,
which renders on CPUs through Mesa); elsewhere they skip only when no GL backend exists.
Runs come from the real pipeline on a one-cage scenario (plan with DE-PSO, then fly it
in MuJoCo), so the mission is short and every test stays cheap.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from auvsim import render, rundir
from auvsim.cli import main as cli_main
from auvsim.rundir import WALL_CLOCK_KEYS, RunDirError

IN_CI = os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")
needs_gl = pytest.mark.skipif(
    not IN_CI and render.gl_backend() is None,
    reason="no offscreen OpenGL backend (EGL or OSMesa) on this machine",
)

# one small cage east of the start: three short legs, two inspection holds
TINY_TOML = """\
name = "tiny"
[workspace]
min = [0.0, 0.0, -20.0]
max = [40.0, 30.0, 0.0]
[start]
position = [5.0, 15.0, -8.0]
[inspection]
standoff = 2.0
seed = 3
[[cages]]
center = [20.0, 15.0, -9.0]
radius = 3.0
azimuth_deg = 180.0
"""

CLIP = {"view": "composite", "size": (160, 120), "fps": 10, "speed": 40.0}


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("scn") / "tiny.toml"
    p.write_text(TINY_TOML, encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def run_dir(scenario_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run") / "tiny"
    code = cli_main(["run", str(scenario_file), "--out", str(out), "--no-video", "--quiet"])
    assert code == 0, f"auvsim run exited {code}"
    assert not (out / "video.mp4").exists()
    return out


@pytest.fixture(scope="module")
def clip(run_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> render.RenderResult:
    out = tmp_path_factory.mktemp("clip") / "clip.mp4"
    return render.render_run(run_dir, out, stills=True, **CLIP)


# ---------------------------------------------------------------------------------------
# pure functions: exact answers


def test_frame_times_cover_the_mission_at_the_time_lapse_rate() -> None:
    times = render.frame_times(2.0, 600.0, speed=10.0, fps=30)
    assert times.size == 1801  # 600 s / (10/30 s per frame) + the first frame
    assert times[0] == 2.0 and times[-1] == pytest.approx(602.0)
    assert np.allclose(np.diff(times), 1.0 / 3.0)
    assert render.frame_times(0.0, 0.0, 1.0, 30).tolist() == [0.0]


def test_default_speed_fits_about_a_minute_and_never_slows_down() -> None:
    assert render.default_speed(1200.0) == pytest.approx(1200.0 / render.TARGET_VIDEO_S)
    assert render.default_speed(30.0) == 1.0


def test_interpolate_qpos_is_linear_in_position_and_slerp_like_in_rotation() -> None:
    t = np.array([0.0, 2.0])
    yaw = np.array([0.0, math.pi / 2])
    qpos = np.zeros((2, 7))
    qpos[:, 0] = [0.0, 4.0]
    qpos[:, 3], qpos[:, 6] = np.cos(yaw / 2), np.sin(yaw / 2)
    out = render.interpolate_qpos(t, qpos, np.array([-1.0, 1.0, 5.0]), [slice(3, 7)])
    assert out[1, 0] == pytest.approx(2.0)
    # the halfway quaternion is the 45 degree yaw (nlerp is exact at the midpoint)
    assert out[1, 3:] == pytest.approx([math.cos(math.pi / 8), 0, 0, math.sin(math.pi / 8)])
    assert np.linalg.norm(out[:, 3:], axis=1) == pytest.approx(np.ones(3))
    assert out[0] == pytest.approx(qpos[0]) and out[2] == pytest.approx(qpos[1])  # clamped


def test_interpolate_qpos_takes_the_short_way_round() -> None:
    q = np.array([[0, 0, 0, 1.0, 0, 0, 0], [0, 0, 0, -1.0, 0, 0, 0]])  # same rotation
    out = render.interpolate_qpos(np.array([0.0, 1.0]), q, np.array([0.5]), [slice(3, 7)])
    assert abs(out[0, 3]) == pytest.approx(1.0)


_unit = st.floats(-1.0, 1.0, allow_nan=False)


@settings(deadline=None, max_examples=150, derandomize=True)
@given(n=st.integers(2, 8), data=st.data())
def test_interpolation_hits_the_samples_stays_unit_and_between_neighbours(n: int, data) -> None:
    """At a sample time the sample itself; in between, positions between the neighbours
    (linear), every quaternion unit-norm and on the short arc of its neighbours."""
    steps = np.array(data.draw(st.lists(st.floats(0.01, 5.0), min_size=n - 1,
                                        max_size=n - 1)))
    t = np.concatenate([[0.0], np.cumsum(steps)])
    qpos = np.zeros((n, 7))
    qpos[:, :3] = np.array(data.draw(st.lists(st.tuples(_unit, _unit, _unit), min_size=n,
                                              max_size=n))) * 50.0
    q = np.array(data.draw(st.lists(st.tuples(_unit, _unit, _unit, _unit), min_size=n,
                                    max_size=n)))
    assume(np.all(np.linalg.norm(q, axis=1) > 0.1))
    qpos[:, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    at = render.interpolate_qpos(t, qpos, t, [slice(3, 7)])
    np.testing.assert_allclose(at[:, :3], qpos[:, :3], atol=1e-9)
    same = np.abs(np.sum(at[:, 3:] * qpos[:, 3:], axis=1))  # q and -q: one rotation
    np.testing.assert_allclose(same, 1.0, atol=1e-9)
    times = np.array(data.draw(st.lists(st.floats(0.0, float(t[-1])), min_size=1,
                                        max_size=20)))
    out = render.interpolate_qpos(t, qpos, times, [slice(3, 7)])
    np.testing.assert_allclose(np.linalg.norm(out[:, 3:], axis=1), 1.0, atol=1e-12)
    hi = np.clip(np.searchsorted(t, times, side="right"), 1, n - 1)
    lo_p, hi_p = qpos[hi - 1, :3], qpos[hi, :3]
    assert np.all(out[:, :3] >= np.minimum(lo_p, hi_p) - 1e-9)
    assert np.all(out[:, :3] <= np.maximum(lo_p, hi_p) + 1e-9)
    # nlerp stays on the short arc: never farther from either end than the ends are apart
    d_ends = np.abs(np.sum(qpos[hi - 1, 3:] * qpos[hi, 3:], axis=1))
    for end in (qpos[hi - 1, 3:], qpos[hi, 3:]):
        assert np.all(np.abs(np.sum(out[:, 3:] * end, axis=1)) >= d_ends - 1e-9)


@pytest.mark.parametrize(("text", "match"), [
    ("641x480", "even width and height"),
    ("640", "WIDTHxHEIGHT"),
    ("8x8", "out of range"),
    ("axb", "WIDTHxHEIGHT"),
])
def test_parse_size_rejects_bad_sizes(text: str, match: str) -> None:
    with pytest.raises(render.RenderError, match=match):
        render.parse_size(text)


def test_project_is_a_pinhole_camera_looking_along_minus_z() -> None:
    import mujoco

    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><camera name="c" pos="1 2 3" fovy="90"/></worldbody></mujoco>')
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    size = (200, 100)
    assert render.project(model, data, 0, [1, 2, -7], size) == pytest.approx((100, 50))
    # 45 degrees up (half the vertical field of view) is the top edge, v = 0
    assert render.project(model, data, 0, [1, 2 + 9.999, -7], size) == pytest.approx(
        (100, 0.005), abs=1e-3)
    # 25 px right of centre at f = 50 px is tan = 0.5
    assert render.project(model, data, 0, [1 + 5, 2, -7], size) == pytest.approx((125, 50))
    assert render.project(model, data, 0, [1, 2, 5], size) is None  # behind the camera


def test_parse_size_accepts_wxh() -> None:
    assert render.parse_size("320x240") == (320, 240)


# ---------------------------------------------------------------------------------------
# overlays: the fast paths draw exactly what plain PIL drawing on the whole frame draws

_HUD_CHARS = "0123456789.:/ -+>()_xtdepthspeedclearmlegHOLDTRANSITDONEcagenGhoROVCAMEIN"


def _noise(shape: tuple[int, ...], seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, shape).astype(np.uint8)


@settings(max_examples=150, deadline=None)
@given(text=st.text(alphabet=_HUD_CHARS, min_size=1, max_size=28),
       x=st.floats(0.0, 300.0), y=st.floats(0.0, 60.0), size=st.integers(10, 34),
       bold=st.booleans(), seed=st.integers(0, 2**16))
def test_overlay_text_is_pixel_for_pixel_imagedraw_text(text: str, x: float, y: float,
                                                          size: int, bold: bool,
                                                          seed: int) -> None:
    from PIL import Image, ImageDraw

    from auvsim.render import overlays

    font = overlays._font(size, bold=bold, mono=not bold)
    base = _noise((120, 720, 3), seed)
    ref = Image.fromarray(base)
    ImageDraw.Draw(ref, "RGBA").text((x, y), text, font=font, fill=(250, 120, 20, 230))
    canvas = overlays.Canvas(base.copy())
    with canvas.region(x - 40, y - 40, x + 40 + 2 * size * len(text), y + 3 * size) as pen:
        pen.text(font, (x, y), text, (250, 120, 20, 230))
    assert np.array_equal(canvas.pixels, np.asarray(ref))
    assert overlays._glyphs(font).length(text) == ImageDraw.Draw(ref).textlength(text,
                                                                                 font=font)


@settings(max_examples=150, deadline=None)
@given(box=st.tuples(st.floats(40, 400), st.floats(40, 300), st.floats(1, 120),
                     st.floats(1, 90)),
       corner=st.tuples(st.integers(0, 40), st.integers(0, 40)),
       kind=st.sampled_from(["rounded", "rect", "line", "ring", "paste"]),
       alpha=st.sampled_from([90, 150, 230, 255]), seed=st.integers(0, 2**16))
def test_drawing_in_a_region_equals_drawing_on_the_whole_frame(
        box: tuple[float, float, float, float], corner: tuple[int, int], kind: str,
        alpha: int, seed: int) -> None:
    """Each primitive the overlays use, drawn through a region whose corner is shifted,
    gives the pixels PIL draws on the whole frame."""
    from PIL import Image, ImageDraw

    from auvsim.render import overlays

    x0, y0, w, h = box
    xy = (x0, y0, x0 + w, y0 + h)
    col = (200, 30, 90, alpha)
    base = _noise((480, 640, 3), seed)
    stamp = Image.fromarray(_noise((17, 23, 4), seed + 1), "RGBA")
    ref = Image.fromarray(base)
    d = ImageDraw.Draw(ref, "RGBA")
    canvas = overlays.Canvas(base.copy())
    with canvas.region(corner[0], corner[1], 640, 480) as pen:
        if kind == "rounded":
            d.rounded_rectangle(xy, radius=8, fill=col)
            pen.rounded_rectangle(xy, 8, col)
        elif kind == "rect":
            d.rectangle(xy, fill=col)
            pen.rectangle(xy, col)
        elif kind == "line":
            d.line(xy, fill=col, width=2)
            pen.line(xy, col, 2)
        elif kind == "ring":
            d.ellipse(xy, outline=col, width=2)
            pen.ring(xy, col, 2)
        else:
            at = (int(x0), int(y0))
            ref.paste(stamp, at, stamp)
            pen.paste(stamp, at)
    assert np.array_equal(canvas.pixels, np.asarray(ref))


# ---------------------------------------------------------------------------------------
# bad input: one line, exit 2, nothing written


def test_render_of_a_missing_run_is_one_line_exit_2(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    code = cli_main(["render", str(tmp_path / "nope"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "neither a run directory" in err


def test_render_rejects_a_trajectory_without_qpos(run_dir: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad"
    bad.mkdir()
    for name in ("run.json", "plan.json"):
        (bad / name).write_bytes((run_dir / name).read_bytes())
    with np.load(run_dir / "trajectory.npz") as npz:
        arrays = {k: npz[k] for k in npz.files if k != "qpos"}
    np.savez(bad / "trajectory.npz", **arrays)
    with pytest.raises(RunDirError, match="lacks the array 'qpos'"):
        render.load_run(bad)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"view": "side"}, "unknown view 'side'"),
    ({"fps": 0}, "fps must be between 1 and 240"),
    ({"speed": -2.0}, "must be > 0"),
    ({"size": (100, 75)}, "even width and height"),
])
def test_render_run_rejects_bad_options_before_writing(run_dir: Path, tmp_path: Path,
                                                       kwargs: dict, match: str) -> None:
    out = tmp_path / "v.mp4"
    with pytest.raises(render.RenderError, match=match):
        render.render_run(run_dir, out, **kwargs)
    assert list(tmp_path.iterdir()) == []


def test_output_must_be_mp4(run_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(render.RenderError, match=r"must end in \.mp4"):
        render.render_run(run_dir, tmp_path / "v.avi")


def test_frame_count_is_capped_and_the_message_names_a_speed_that_fits() -> None:
    cap = render.MAX_FRAMES
    assert render.frame_times(0.0, cap - 1.0, 1.0, 1.0).size == cap  # exactly at the cap
    for speed in (1.0, 1e-9, 5e-324):
        with pytest.raises(render.RenderError, match=f"more than the {cap}") as info:
            render.frame_times(0.0, float(cap), speed, 1.0)
        least = float(re.search(r"at least ([0-9.e+-]+)$", str(info.value)).group(1))
        assert render.frame_times(0.0, float(cap), least, 1.0).size <= cap


def _copy_run(run_dir: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "copy"
    shutil.copytree(run_dir, folder)
    return folder


def _render_cli(args: list[str], capsys: pytest.CaptureFixture) -> tuple[int, str]:
    code = cli_main(["render", *args, "--quiet"])
    return code, capsys.readouterr().err


def test_an_absurd_speed_is_refused_with_one_line(run_dir: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "v.mp4"
    code, err = _render_cli([str(run_dir), "--speed", "1e-9", "--out", str(out)], capsys)
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("auvsim: error: ") and "more than the 216000" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("damage", ["truncated", "garbage"])
def test_a_corrupt_trajectory_is_refused_with_one_line(run_dir: Path, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture,
                                                        damage: str) -> None:
    folder = _copy_run(run_dir, tmp_path)
    npz = folder / "trajectory.npz"
    data = npz.read_bytes()
    npz.write_bytes(data[: len(data) // 2] if damage == "truncated" else b"\x00" * 4096)
    code, err = _render_cli([str(folder)], capsys)
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("auvsim: error: cannot read trajectory file")
    assert not (folder / "video.mp4").exists()


@pytest.mark.parametrize("mixed", ["trajectory.npz", "plan.json"])
def test_a_folder_mixing_two_runs_is_refused(run_dir: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture,
                                             mixed: str) -> None:
    """An interrupted rerun into the same --out: one file is another run's."""
    folder = _copy_run(run_dir, tmp_path)
    if mixed == "trajectory.npz":  # the rerun's trajectory, flown a little differently
        traj = rundir.load_trajectory(folder / mixed)
        traj.qpos = traj.qpos + 1e-3
        rundir.write_trajectory(traj, folder / mixed, run_id="f" * 32)
        expected = "come from different runs"
    else:  # the rerun's plan.json: same tour, planned again (its own timings)
        doc = json.loads((folder / mixed).read_text())
        doc["timings"] = {"total_s": 123.0}
        (folder / mixed).write_text(json.dumps(doc), encoding="utf-8")
        expected = "is not the plan"
    code, err = _render_cli([str(folder)], capsys)
    assert code == 2 and err.count("\n") == 1 and expected in err
    assert not (folder / "video.mp4").exists()


def test_inspection_visits_are_the_monitors_verdict(run_dir: Path) -> None:
    rec = render.load_run(run_dir)
    records = rec.record["inspection_points"]
    visits = render.inspection_visits(rec)
    assert [v.label for v in visits] == [r["label"] for r in records]
    assert [v.t_reached for v in visits] == [r["t_reached"] for r in records]
    assert all(r["reached"] for r in records)  # the tiny mission reaches both
    for v in visits:
        # the first sample at or after the monitor's time, and shown reached from then on
        k = v.reached_index
        assert rec.t[k] >= v.t_reached - 1e-6 and (k == 0 or rec.t[k - 1] < v.t_reached)
        assert not v.reached_by(v.t_reached - 0.01) and v.reached_by(v.t_reached)


def test_the_video_follows_the_verdict_not_the_geometry(run_dir: Path,
                                                        tmp_path: Path) -> None:
    """A point the monitor did not count is never shown reached, however close the
    vehicle came; a record that does not match the plan is refused."""
    folder = _copy_run(run_dir, tmp_path)
    doc = json.loads((folder / "run.json").read_text())
    doc["inspection_points"][1].update(reached=False, t_reached=None)
    (folder / "run.json").write_text(json.dumps(doc), encoding="utf-8")
    rec = render.load_run(folder)
    first, second = render.inspection_visits(rec)
    assert first.t_reached is not None
    assert second.t_reached is None and second.reached_index is None and second.hold is None
    assert not second.reached_by(float(rec.t[-1]))
    # its still is the closest approach
    gap = np.linalg.norm(rec.pos - second.position, axis=1)
    assert second.still_index == int(np.argmin(gap))
    del doc["inspection_points"][1]
    (folder / "run.json").write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(render.RenderError, match="must hold the monitor's record"):
        render.inspection_visits(render.load_run(folder))


def test_probing_a_file_that_is_no_video_is_one_render_error(tmp_path: Path) -> None:
    fake = tmp_path / "fake.mp4"
    fake.write_text("not a video\n", encoding="utf-8")
    for probe in (render.probe_video, render.decode_video):
        with pytest.raises(render.RenderError, match="has no readable video stream") as info:
            probe(fake)
        assert "\n" not in str(info.value)


@needs_gl
def test_a_failed_render_leaves_no_file_behind(run_dir: Path, tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "video.mp4"
    out.write_bytes(b"previous video")
    calls = {"n": 0}
    real = render.RunFrames.frame

    def failing(self: render.RunFrames, time_s: float) -> np.ndarray:
        calls["n"] += 1
        if calls["n"] > 3:
            raise RuntimeError("disk on fire")
        return real(self, time_s)

    monkeypatch.setattr(render.RunFrames, "frame", failing)
    with pytest.raises(RuntimeError, match="disk on fire"):
        render.render_run(run_dir, out, **CLIP)
    assert out.read_bytes() == b"previous video"  # the old file is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["video.mp4"]  # no temp left


# ---------------------------------------------------------------------------------------
# clips and views


@needs_gl
def test_short_clip_decodes_to_the_expected_frames_size_and_codec(
        clip: render.RenderResult, run_dir: Path) -> None:
    rec = render.load_run(run_dir)
    expected = math.floor(rec.duration_s * CLIP["fps"] / CLIP["speed"] + 1e-9) + 1
    info = render.probe_video(clip.path)
    assert clip.frames == expected
    assert info.codec == "h264"
    assert (info.width, info.height) == (320, 120) == clip.size  # two 160x120 views
    assert info.frames == expected
    assert info.fps == pytest.approx(CLIP["fps"])
    assert clip.duration_s == pytest.approx(expected / CLIP["fps"])


@needs_gl
def test_frames_are_neither_blank_nor_frozen(clip: render.RenderResult) -> None:
    frames = render.decode_video(clip.path).astype(float)
    assert len(frames) == clip.frames  # decoding agrees with the packet count
    per_frame_std = frames.reshape(len(frames), -1).std(axis=1)
    assert per_frame_std.min() > 10.0  # a blank or uniform frame has std ~0
    # the vehicle moves: the first and the middle frame differ substantially
    diff = np.abs(frames[0] - frames[len(frames) // 2]).mean()
    assert diff > 5.0


@needs_gl
def test_stills_are_written_for_start_each_inspection_point_and_end(
        clip: render.RenderResult) -> None:
    from PIL import Image

    names = [p.name for p in clip.stills]
    assert names[0] == "00_start.png" and names[-1].endswith("_end.png")
    assert [n.split("_", 1)[1] for n in names[1:-1]] == ["cage_1-1.png", "cage_1-2.png"]
    for p in clip.stills:
        with Image.open(p) as im:
            assert im.size == clip.size and im.mode == "RGB"


@needs_gl
def test_chase_view_shows_the_vehicle(run_dir: Path) -> None:
    rec = render.load_run(run_dir)
    frames = render.RunFrames(rec, view="chase", size=(160, 120))
    try:
        model = frames.model
        root = model.body_rootid[frames.world.vehicle_body]
        vehicle = {g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]]
                   == root and model.body_rootid[model.geom_bodyid[g]] != 0}
        for tk in (rec.t[0], rec.t[len(rec.t) // 3], rec.t[-1]):
            seg = frames.segment("chase", float(tk))
            mask = seg.geom_mask(vehicle)
            assert mask.mean() > 0.01, f"vehicle covers {mask.mean():.1%} of the chase view"
            rows, cols = np.nonzero(mask)  # and it is in the middle of the picture
            assert 0.2 < cols.mean() / 160 < 0.8 and 0.2 < rows.mean() / 120 < 0.8
            # where the camera model puts the vehicle's body is a vehicle pixel
            u, v = render.project(model, frames.data, frames.world.cameras["chase"],
                                  frames.data.xpos[frames.world.vehicle_body], (160, 120))
            assert mask[int(v), int(u)]
    finally:
        frames.close()


@needs_gl
def test_inspection_view_at_an_inspection_point_shows_the_cage(run_dir: Path) -> None:
    rec = render.load_run(run_dir)
    frames = render.RunFrames(rec, view="inspection", size=(160, 120))
    try:
        net = int(frames.world.cage_geoms["cage_1"])
        cage = {net, *frames.world.cage_decor_geoms["cage_1"]}  # the net and its collar
        visits = frames.visits
        assert len(visits) == 2 and all(v.reached_index is not None for v in visits)
        centre = (slice(40, 80), slice(53, 107))  # the middle third of the 160x120 frame
        for v in visits:
            seg = frames.segment("inspection", float(rec.t[v.still_index]))
            whole, sphere = seg.geom_mask(cage)[centre], seg.geom_mask({net})[centre]
            assert whole.mean() > 0.95, f"the cage fills {whole.mean():.0%} of the centre"
            assert sphere.mean() > 0.5, f"the net fills {sphere.mean():.0%} of the centre"
        # at the start, 9 m away and heading for the first point, the net is not all it sees
        seg = frames.segment("inspection", float(rec.t[0]))
        assert seg.geom_mask(cage)[centre].mean() < 0.9
    finally:
        frames.close()


@needs_gl
def test_a_frame_does_not_depend_on_the_frames_rendered_before_it(run_dir: Path) -> None:
    """The renderer keeps scene lines and geom slots from frame to frame: frames rendered
    out of order equal the same frames from a fresh renderer."""
    rec = render.load_run(run_dir)
    times = [float(rec.t[len(rec.t) * k // 5]) for k in (4, 1, 3, 0)]
    first = render.RunFrames(rec, view="composite", size=(96, 72))
    try:
        seen = [first.frame(tk) for tk in times]
        for tk, img in zip(times, seen, strict=True):
            fresh = render.RunFrames(rec, view="composite", size=(96, 72), world=first.world)
            try:
                assert np.array_equal(fresh.frame(tk), img)
            finally:
                fresh.close()
    finally:
        first.close()


_CULL_XML = """
<mujoco>
  <visual><global offwidth="64" offheight="48"/></visual>
  <worldbody>
    <light pos="0 0 3"/>
    <camera name="cam" pos="0 0 0" fovy="60"/>
    <geom name="seen" type="sphere" size="0.2" pos="0 0 -5"/>
    <geom name="beyond" type="sphere" size="0.2" pos="{beyond} 0 -5"/>
    <geom name="within" type="sphere" size="0.2" pos="{within} 0 -5"/>
    <geom name="behind" type="box" size="0.1 0.1 0.1" pos="0 0 0.5"/>
    <geom name="floor" type="plane" size="1 1 0.1" pos="0 0 40"/>
  </worldbody>
</mujoco>
"""


@needs_gl
def test_a_geom_is_culled_exactly_when_its_bounding_sphere_is_out_of_view() -> None:
    """Camera at the origin looking along -z, fovy 60 deg, 64 x 48 pixels: the view's
    right face, widened by CULL_MARGIN_PX, has the normal (f, 0, 32 + margin) with
    f = 24 / tan 30 deg. A sphere (r = 0.2) whose centre lies r + 0.05 beyond that face is
    drawn as mjGEOM_NONE, one at r - 0.05 is not, nor the sphere in view; a box wholly
    behind the camera is culled, a plane (unbounded) never; the picture is the same bytes
    with culling off."""
    import mujoco

    from auvsim.render.scene import CULL_MARGIN_PX

    f, side = 24.0 / math.tan(math.radians(30.0)), 32.0 + CULL_MARGIN_PX
    norm = math.hypot(f, side)

    def x_at(d: float) -> float:  # centre (x, 0, -5) at signed distance d from the face
        return (d * norm + 5.0 * side) / f

    model = mujoco.MjModel.from_xml_string(
        _CULL_XML.format(beyond=x_at(0.25), within=x_at(0.15)))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "cam")
    with render.SceneRenderer(model, 64, 48) as culled, \
            render.SceneRenderer(model, 64, 48, cull=False) as full:
        img = culled.render(data, cam)
        scn = culled._views[cam].scene
        drawn = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, scn.geoms[i].objid):
                 scn.geoms[i].type != mujoco.mjtGeom.mjGEOM_NONE for i in range(scn.ngeom)}
        assert drawn == {"seen": True, "beyond": False, "within": True, "behind": False,
                         "floor": True}
        assert img.std() > 0  # the sphere in view is drawn
        assert np.array_equal(img, full.render(data, cam))


@needs_gl
def test_culling_changes_no_frame_and_no_segmentation(run_dir: Path) -> None:
    """Frames and segmentations of both composite cameras are the same bytes with the
    out-of-view model geoms culled and with every geom drawn, and some were culled."""
    import mujoco

    rec = render.load_run(run_dir)
    frames = render.RunFrames(rec, view="composite", size=(96, 72))
    none = mujoco.mjtGeom.mjGEOM_NONE
    culled = 0
    try:
        for k in range(4):
            tk = float(rec.t[len(rec.t) * k // 4])
            frames.renderer.cull = True
            img = frames.frame(tk)
            culled += sum(v.scene.geoms[i].type == none
                          for v in frames.renderer._views.values() for i in range(v.base))
            segs = [frames.segment(cam, tk) for cam in ("chase", "inspection")]
            frames.renderer.cull = False
            assert np.array_equal(frames.frame(tk), img)
            for cam, seg in zip(("chase", "inspection"), segs, strict=True):
                again = frames.segment(cam, tk)
                assert np.array_equal(again.objtype, seg.objtype)
                assert np.array_equal(again.objid, seg.objid)
    finally:
        frames.close()
    assert culled > 0


# ---------------------------------------------------------------------------------------
# rendering never changes the physics


def _numbers(run_json: Path) -> dict:
    """run.json without the wall clock and the plan file's hash (each `auvsim run` writes
    its plan.json with its own planning times)."""
    rec = json.loads(run_json.read_text())
    return {k: v for k, v in rec.items() if k not in WALL_CLOCK_KEYS | {"plan_sha256"}}


@needs_gl
def test_rendering_does_not_change_the_run(run_dir: Path, scenario_file: Path,
                                           tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    before = {p.name: _sha(p) for p in run_dir.iterdir() if p.is_file()}
    render.render_run(run_dir, tmp_path / "again.mp4", **{**CLIP, "speed": 120.0})
    assert {p.name: _sha(p) for p in run_dir.iterdir() if p.is_file()} == before  # read only
    # `auvsim run` with its video (made small here) against the --no-video run
    monkeypatch.setattr(render, "render_run",
                        functools.partial(render.render_run, size=(96, 72), speed=60.0))
    with_video = tmp_path / "with_video"
    assert cli_main(["run", str(scenario_file), "--out", str(with_video), "--quiet"]) == 0
    assert render.probe_video(with_video / "video.mp4").codec == "h264"
    assert _numbers(with_video / "run.json") == _numbers(run_dir / "run.json")
    with np.load(run_dir / "trajectory.npz") as a, \
            np.load(with_video / "trajectory.npz") as b:
        assert a.files == b.files
        for k in a.files:
            assert np.array_equal(a[k], b[k]), k


# ---------------------------------------------------------------------------------------
# no backend: render exits 2 with the clear line, run completes without video


def _cli(args: list[str], env_gl: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": env_gl}
    return subprocess.run([sys.executable, "-m", "auvsim", *args], env=env,
                          capture_output=True, text=True, timeout=300)


def test_without_a_backend_render_exits_2_with_one_clear_line(run_dir: Path,
                                                              tmp_path: Path) -> None:
    out = tmp_path / "v.mp4"
    proc = _cli(["render", str(run_dir), "--out", str(out), "--quiet"], "bogus")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "MUJOCO_GL='bogus'" in lines[0]
    assert "libegl1" in lines[0] and "libosmesa6" in lines[0]
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_without_a_backend_run_completes_and_skips_the_video(scenario_file: Path,
                                                             run_dir: Path,
                                                             tmp_path: Path) -> None:
    out = tmp_path / "novideo"
    proc = _cli(["run", str(scenario_file), "--out", str(out)], "bogus")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert (out / "run.json").is_file() and not (out / "video.mp4").exists()
    assert "video skipped" in proc.stdout and "MUJOCO_GL='bogus'" in proc.stdout
    assert _numbers(out / "run.json") == _numbers(run_dir / "run.json")
