"""``auvsim bench``: every table with finite numbers in --quick, the invariants between
the measured figures, the leg reference, and the command's error contract."""

from __future__ import annotations

import json
import math
import os
import statistics
import sys
import types

import numpy as np
import pytest

from auvsim.bench import SUITES, SuiteUnavailableError
from auvsim.bench.legref import polyline_clearance, polyline_length, reference_leg
from auvsim.cli import main
from planner.geometry import leg_lower_bound, sphere_detour_length


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One `auvsim bench --quick` run shared by the tests below."""
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    cap = pytest.MonkeyPatch()
    lines: list[str] = []
    cap.setattr(sys, "stdout", types.SimpleNamespace(write=lines.append, flush=lambda: None))
    try:
        rc = main(["bench", "--quick", "--quiet", "--workers", "1", "--out", str(out)])
    finally:
        cap.undo()
    return rc, "".join(lines), out, json.loads(out.read_text(encoding="utf-8"))


def _cells_finite(table: dict) -> list[str]:
    bad = []
    for row in table["rows"]:
        assert len(row) == len(table["columns"]), table["title"]
        for cell in row:
            if cell.lower() in ("n/a", "nan", "inf", "-inf") or "nan" in cell.lower():
                bad.append(f"{table['title']}: {row}")
    return bad


def _no_gl_allowed() -> set[str]:
    """Outside CI, a machine without an OpenGL backend may report the render suite as
    unavailable (CI=true must render, as the render tests do)."""
    if os.environ.get("CI"):
        return set()
    from auvsim.render import gl_backend

    return {"render"} if gl_backend() is None else set()


def test_quick_bench_produces_every_table_with_finite_numbers(quick) -> None:
    rc, text, out, doc = quick
    allowed = _no_gl_allowed()
    assert rc == (1 if allowed else 0), text
    assert set(doc["suites"]) == set(SUITES)
    for name, suite in doc["suites"].items():
        if name in allowed:
            assert suite["status"] == "unavailable"
            continue
        assert suite["status"] == "ok", f"{name}: {suite['message']}"
        assert suite["tables"], name
        for table in suite["tables"]:
            assert table["rows"], table["title"]
            assert not _cells_finite(table)
    assert doc["targets"]["rows"]
    # the same tables on stdout and in the Markdown file beside the JSON
    assert out.with_suffix(".md").read_text(encoding="utf-8") == text
    assert "### targets" in text
    png = out.parent / "bench-scale.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_leg_figures_keep_their_order(quick) -> None:
    """lower bound <= best-known reference <= every certified planner's length."""
    doc = quick[3]["suites"]["legs"]["data"]
    assert doc["blocked_legs"] >= 2
    for leg in doc["legs"]:
        lb, ref = leg["lower_bound"], leg["reference"]
        assert math.isfinite(lb) and math.isfinite(ref)
        assert lb <= ref * (1 + 1e-9)
        if leg["depso_certified"]:
            assert ref <= leg["depso_length"] * (1 + 1e-12)
        for key, o in leg.items():
            if key.startswith("ompl_") and o["certified"]:
                assert o["length"] >= lb * (1 - 1e-9)
        if not leg["blocked"]:  # a clear straight leg is exact
            assert leg["depso_length"] == pytest.approx(lb, rel=1e-12)
            assert leg["depso_length"] == pytest.approx(
                float(np.linalg.norm(np.subtract(leg["B"], leg["A"]))), rel=1e-12)


def test_order_figures(quick) -> None:
    doc = quick[3]["suites"]["order"]["data"]
    for inst in doc["small"]:
        # Held-Karp is exact: no swap PSO tour can be shorter
        assert min(inst["swap_pso_gaps_percent"]) >= -1e-9
        assert inst["exact_hits"] == sum(g <= 1e-7 for g in inst["swap_pso_gaps_percent"])
    for farm in doc["large"]:
        m = farm["methods"]
        auto = next(v for k, v in m.items() if k.startswith("planner auto:"))["length"]
        kicked = next(v for k, v in m.items() if k.startswith("planner auto +"))["length"]
        assert kicked <= auto + 1e-9  # kicks are kept only when shorter
        # the auto order is LKH-3's, polished on the exact costs: never longer than it
        assert farm["reference"] == "LKH-3 (elkai)"
        assert auto <= m["LKH-3 (elkai)"]["length"] * (1 + 1e-12)
        for v in m.values():
            assert v["length"] > 0 and math.isfinite(v["time_s"])


def test_plan_figures(quick) -> None:
    doc = quick[3]["suites"]["plan"]["data"]
    row = doc["rows"][0]
    assert row["scenario"] == "group-a" and doc["plan_total_s"] == row["total_s"]
    # the plan's parts are timed inside its total
    assert 0 < row["order_s"] + row["legs_s"] + row["certify_s"] <= row["total_s"]
    assert row["certified"] and row["min_clearance_m"] >= 0.0


def test_sim_render_and_scale_figures(quick) -> None:
    suites = quick[3]["suites"]
    sim = suites["sim"]["data"]
    # the loop steps the physics on a fixed grid: steps x timestep = mission time
    assert sim["sim_steps"] * sim["physics_timestep_s"] == pytest.approx(
        sim["mission_time_s"], abs=sim["physics_timestep_s"])
    assert 0 < sim["loop_over_bare"] < math.inf
    assert sim["real_time_factor"] == pytest.approx(
        sim["mission_time_s"] / sim["loop_wall_s"], rel=1e-9)
    # the batch: the same runs on one thread and on one per core, each to its time limit
    walls = sim["batch_wall_s"]
    n = sim["batch_threads"]
    assert sorted(int(k) for k in walls) == sorted({1, n})
    assert sim["batch_steps"] * 0.01 == pytest.approx(sim["batch_runs"] * sim["batch_mission_s"],
                                                      abs=0.05 * sim["batch_runs"])
    # each repeat against its own bare rates; the figures are the repeats' medians
    reps = sim["batch_repeats"]
    for r in reps:
        w = r["wall_s"][str(n)]
        assert r["over_bare_per_core"] == pytest.approx(
            sim["batch_steps"] / w / n / r["bare_steps_per_s"])
        assert r["over_bare_threaded"] == pytest.approx(
            sim["batch_steps"] / w / n / r["bare_threaded_steps_per_s"])
        assert r["real_time_factor"] == pytest.approx(sim["batch_steps"] * 0.01 / w, rel=0.01)
    for key, rkey in (("batch_over_bare_per_core", "over_bare_per_core"),
                      ("batch_over_bare_threaded", "over_bare_threaded"),
                      ("batch_real_time_factor", "real_time_factor")):
        assert sim[key] == statistics.median(r[rkey] for r in reps)
    for row in suites["render"].get("data", {}).get("rows", []):
        assert row["pipeline_frames_fps"] > 0 and row["bare_same_flags_fps"] > 0
        assert row["video_frames"] >= 2
    for row in suites["scale"]["data"]["rows"]:
        assert row["certified_length_m"] >= row["lower_bound_sum_m"] * (1 - 1e-9)
        assert row["min_clearance_m"] >= 0.0
        assert row["rss_plan_mb"] >= row["rss_base_mb"] > 0
        assert row["sim"]["contacts"] == 0


def test_envelope_figures(quick) -> None:
    env = quick[3]["suites"]["envelope"]["data"]
    # the same runs (same seed, same indices) on 1 and 2 workers give the same records
    assert env["identical_on_1_and_2_workers"] is True
    w1, w2 = env["workers"]["1"], env["workers"]["2"]
    assert (w1["workers"], w2["workers"]) == (1, 2)
    assert w1["records"] == w2["records"] and len(w1["records"]) == env["runs"]
    assert [r["index"] for r in w1["records"]] == list(range(env["runs"]))
    # --quick flies each run to its 10 s time limit: the mission time is exact
    assert env["time_limit_s"] is not None
    for r in w1["records"]:
        assert r["mission_time_s"] == pytest.approx(env["time_limit_s"], abs=0.05)
    assert env["envelope_scaling_efficiency"] == pytest.approx(
        env["envelope_runs_per_s_2_workers"] / (2 * env["envelope_runs_per_s_1_worker"]))
    assert env["projected_200_run_wall_s_2_workers"] == pytest.approx(
        200 / env["envelope_runs_per_s_2_workers"])
    assert w2["real_time_factor"] == pytest.approx(w2["mission_s"] / w2["runs_s"])
    # the batch figures: the 2-worker runs' physics steps per core over bare mj_step
    assert env["batch_steps_per_s_per_core_2_workers"] == pytest.approx(
        w2["mission_s"] / 0.01 / w2["runs_s"] / 2)
    assert env["batch_over_bare_per_core_2_workers"] == pytest.approx(
        env["batch_steps_per_s_per_core_2_workers"] / env["bare_steps_per_s"])
    assert env["batch_real_time_factor_2_workers"] == w2["real_time_factor"]


def test_reference_leg_around_one_sphere_meets_the_exact_detour() -> None:
    A, B = np.array([10.0, 10.0, 10.0]), np.array([90.0, 90.0, 90.0])
    C, R = np.array([[50.0, 50.0, 50.0]]), np.array([20.0])
    exact = float(sphere_detour_length(A, B, C[0], R[0]))
    ref = reference_leg(A, B, C, R, np.zeros(3), np.full(3, 100.0), directions=4,
                        offsets=(0.3,), refine_top=1)
    assert polyline_clearance(ref.waypoints, C, R) >= 0.0
    assert ref.length == pytest.approx(polyline_length(ref.waypoints))
    # a polyline outside the sphere is never shorter than the exact detour, and the
    # refined one is within 0.05 % of it (29 interior points hug the arc)
    assert exact <= ref.length <= exact * 1.0005
    np.testing.assert_allclose(ref.waypoints[[0, -1]], [A, B])


def test_reference_leg_of_a_clear_segment_is_the_segment() -> None:
    A, B = np.array([0.0, 0.0, 0.0]), np.array([10.0, 0.0, 0.0])
    C, R = np.array([[5.0, 5.0, 0.0]]), np.array([2.0])
    ref = reference_leg(A, B, C, R, np.full(3, -20.0), np.full(3, 20.0))
    assert ref.source == "straight"
    assert ref.length == 10.0
    assert ref.length == float(leg_lower_bound(A, B, C, R))


def test_random_field_blocks_its_leg_and_validates() -> None:
    from auvsim.bench.legs import random_field
    from planner.geometry import segment_sphere_clearance
    from planner.legs import DEFAULT_CLEARANCE

    for k in (5, 20):
        s, A, B = random_field(k, np.random.default_rng(k), f"f{k}")
        assert len(s.cages) == k
        gap = segment_sphere_clearance(A, B, s.centers, s.radii + DEFAULT_CLEARANCE)
        assert gap.min() < 0  # the straight leg is blocked
        again, A2, B2 = random_field(k, np.random.default_rng(k), f"f{k}")
        np.testing.assert_array_equal(again.centers, s.centers)
        np.testing.assert_array_equal(A2, A)


def test_an_unavailable_suite_is_reported_not_faked(monkeypatch, capsys) -> None:
    fake = types.ModuleType("auvsim.bench._missing")

    def run(ctx):  # noqa: ANN001, ANN202
        raise SuiteUnavailableError("the order suite needs planner.tour, which is missing")

    fake.run = run
    monkeypatch.setitem(sys.modules, "auvsim.bench._missing", fake)
    monkeypatch.setitem(SUITES, "order", "auvsim.bench._missing")
    assert main(["bench", "--suite", "order", "--quiet"]) == 1
    cap = capsys.readouterr()
    assert "UNAVAILABLE: the order suite needs planner.tour" in cap.out
    assert cap.err.strip().splitlines() == [
        "auvsim bench: suite order unavailable: the order suite needs planner.tour, "
        "which is missing"]


@pytest.mark.parametrize("argv, message", [
    (["--out", "bench.txt"], "must be a .json file"),
    (["--workers", "0"], "--workers must be >= 1"),
    (["--seed", "-1"], "--seed must be a non-negative integer"),
])
def test_bad_options_are_one_line_and_write_nothing(argv, message, tmp_path, monkeypatch,
                                                    capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["bench", "--quick", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert list(tmp_path.iterdir()) == []


def test_unknown_suite_is_a_usage_error(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["bench", "--suite", "nope"])
    assert exc.value.code == 2
    assert "invalid choice: 'nope'" in capsys.readouterr().err
