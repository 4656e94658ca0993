"""Headway in a current (issue 16): the schedule's closed forms, the capability verdict,
the scheduled time limit, and two short flights (a head current stronger than the
cruise speed, one stronger than the vehicle)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from auvcommon.current import CurrentField
from auvcommon.errors import ScenarioError
from auvcommon.path import Path
from auvsim.control import ThrustAllocator
from auvsim.speed_profile import CONTROL_RESERVE, Capability, SpeedProfile
from auvsim.vehicle import VehicleParams, load_model, thruster_matrix
from planner.scenario import DEFAULT_MIN_GROUND_SPEED, load_scenario, parse_scenario

CRUISE, CREEP, U_MIN = 0.5, 0.03, 0.25
# cage_1 of group-a: center (20, 25, -20), radius 8; x = 31 passes 3 m from its surface
SHORT = {"waypoints": [[31.0, 12.0, -20.0], [31.0, 17.0, -20.0]], "inspection_waypoints": []}


@pytest.fixture(autouse=True)
def _no_gl(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "disable")


@pytest.fixture(scope="module")
def vehicle():
    from auvsim.thrusters import t200_curve
    from auvsim.vehicle import set_thrust_limits
    from planner.scenario import DEFAULT_BATTERY_VOLTAGE

    model = load_model()  # with the T200 limits the flights use (auvsim.flight)
    set_thrust_limits(model, t200_curve(DEFAULT_BATTERY_VOLTAGE).limits)
    params = VehicleParams.from_model(model)
    alloc = ThrustAllocator(thruster_matrix(model), params.thrust_limits)
    return params, alloc, Capability.of(params, alloc)


def _profile(W, current, capability, nets=(), **kw):
    return SpeedProfile(Path(np.asarray(W, dtype=float)), cruise_speed=CRUISE,
                        max_acceleration=0.1, corner_speed_jump=0.1, creep_speed=CREEP,
                        current=None if current is None else CurrentField.uniform(current),
                        min_ground_speed=kw.pop("min_ground_speed", U_MIN),
                        capability=capability, nets=nets, **kw)


LEG = [[0.0, 0.0, -20.0], [100.0, 0.0, -20.0]]  # straight along +x, far from any net


def test_surge_capability_is_the_steady_speed_of_the_thrust_left_after_the_reserve(vehicle):
    params, alloc, cap = vehicle
    f_surge = float(alloc.axis_limits()[0, 1])  # N, the most surge the allocation gives
    w_max = params.steady_speed(0, (1.0 - CONTROL_RESERVE) * f_surge)
    t = np.array([1.0, 0.0, 0.0])
    assert cap.available_speed(t, t) == pytest.approx(w_max, abs=2e-6)
    assert 0.65 < w_max < params.steady_speed(0, f_surge) < 0.86


@pytest.mark.parametrize("c", [0.0, 0.1, 0.25, 0.3, 0.45, 0.55, 0.65])
def test_head_current_closed_form_on_a_straight_leg(vehicle, c):
    """w = min(max(V, u_min + c), w_max) through the water, w - c over ground."""
    params, alloc, cap = vehicle
    w_max = cap.available_speed(np.array([1.0, 0, 0]), np.array([1.0, 0, 0]))
    prof = _profile(LEG, (-c, 0.0, 0.0), cap)
    w = min(max(CRUISE, U_MIN + c), w_max)
    assert prof.cap[0] == pytest.approx(w - c, abs=1e-5)
    assert prof.speed(50.0) == pytest.approx(w - c, abs=1e-5)
    assert prof.exceeded is None
    # the time at the scheduled speed is what the scheduled time limit is built from
    assert prof.mission_time() == pytest.approx(100.0 / (w - c), rel=1e-4)


def test_zero_current_schedule_is_the_cruise_profile_bit_for_bit(vehicle):
    _, _, cap = vehicle
    W = [[0, 0, -5], [10, 0, -5], [10, 8, -5], [14, 20, -6], [14, 20, -6], [0, 0, -5.0]]
    nets = [(np.array([5.0, 5.0, -5.0]), 2.0)]
    new = _profile(W, (0.0, 0.0, 0.0), cap, nets, stops=[2])
    old = SpeedProfile(Path(np.asarray(W, dtype=float)), [2], cruise_speed=CRUISE,
                       max_acceleration=0.1, corner_speed_jump=0.1, creep_speed=CREEP)
    np.testing.assert_array_equal(new.vertex_speed, old.vertex_speed)
    np.testing.assert_array_equal(new.cap, old.cap)


def test_following_current_never_exceeds_the_cruise_speed_near_a_net(vehicle):
    _, _, cap = vehicle
    c = 0.3
    far = _profile(LEG, (c, 0.0, 0.0), cap)
    assert far.cap[0] == pytest.approx(c + CRUISE, abs=1e-12)  # cruise through the water
    near = _profile(LEG, (c, 0.0, 0.0), cap, nets=[(np.array([50.0, 5.0, -20.0]), 3.0)])
    assert bool(near.near[0]) and near.cap[0] == CRUISE


def test_cross_current_crabs_at_the_cruise_speed_through_the_water(vehicle):
    _, _, cap = vehicle
    c = 0.3  # u = sqrt(V^2 - c^2) = 0.4 >= u_min: the cruise speed through the water
    assert _profile(LEG, (0.0, c, 0.0), cap).cap[0] == pytest.approx(0.4, abs=1e-12)
    # 0.45 across: cruise gives 0.218 < u_min; the schedule swims faster, up to the limit
    prof = _profile(LEG, (0.0, 0.45, 0.0), cap)
    u = prof.cap[0]
    t = np.array([1.0, 0.0, 0.0])
    c_vec = np.array([0.0, 0.45, 0.0])
    assert math.sqrt(CRUISE**2 - 0.45**2) < u <= U_MIN + 1e-12
    assert cap.usage_along(t, c_vec, u) <= cap.limit + 1e-9


def test_tight_turn_near_a_net_slows_to_the_centripetal_limit(vehicle):
    _, _, cap = vehicle
    # 20 chords of 0.2 m turning 10 degrees each: an arc of radius R = 0.2 / (2 sin 5 deg)
    step = math.radians(10.0)
    pts = [[0.0, 0.0, -10.0]]
    for k in range(20):
        x, y, _ = pts[-1]
        pts.append([x + 0.2 * math.cos(k * step), y + 0.2 * math.sin(k * step), -10.0])
    R = 0.2 / (2.0 * math.sin(step / 2))
    mid = 10
    centre = np.array(pts[mid]) + np.array([0.0, 3.0, 0.0])
    near = _profile(pts, (0.0, 0.0, 0.0), cap, nets=[(centre, 1.0)])
    far = _profile(pts, (0.0, 0.0, 0.0), cap)
    assert near.vertex_speed[mid] == pytest.approx(math.sqrt(0.1 * R), rel=1e-12)
    assert far.vertex_speed[mid] == pytest.approx(CRUISE)  # the corner rule allows 0.57


def test_a_current_beyond_the_vehicle_is_named_with_both_speeds(vehicle):
    _, _, cap = vehicle
    w_max = cap.available_speed(np.array([1.0, 0, 0]), np.array([1.0, 0, 0]))
    ok = _profile(LEG, (-(w_max - CREEP) + 1e-3, 0.0, 0.0), cap)
    assert ok.exceeded is None and ok.cap[0] >= CREEP
    prof = _profile([[0, 50, -20], [0, 0, -20], [0, 50, -20.0]], (0.0, -0.9, 0.0), cap)
    bad = prof.exceeded
    assert bad is not None and bad.segment == 1  # the northward leg; the first follows it
    assert prof.cap[0] == pytest.approx(0.9 + CRUISE)
    assert bad.required == pytest.approx(0.9 + CREEP, abs=1e-12)
    assert bad.available == pytest.approx(w_max, abs=1e-5) and bad.available < bad.required


def test_min_ground_speed_is_parsed_with_its_default_and_bounds():
    base = load_scenario("group-a")
    assert base.vehicle.min_ground_speed == DEFAULT_MIN_GROUND_SPEED == 0.25
    text = _scenario_text()
    s = parse_scenario(text + "[vehicle]\ncruise_speed = 0.2\n")
    assert s.vehicle.min_ground_speed == 0.2  # never above the cruise speed
    s = parse_scenario(text + "[vehicle]\nmin_ground_speed = 0.0\n")
    assert s.vehicle.min_ground_speed == 0.0
    for bad in ("0.6", "-0.1"):
        with pytest.raises(ScenarioError, match=r"vehicle\.min_ground_speed must be in "
                                                r"\[0, 0\.5\] m/s"):
            parse_scenario(text + f"[vehicle]\nmin_ground_speed = {bad}\n")


def _scenario_text() -> str:
    return ('name = "t"\n[workspace]\nmin = [0.0, 0.0, -50.0]\nmax = [100.0, 100.0, 0.0]\n'
            '[start]\nposition = [5.0, 5.0, -10.0]\n[inspection]\nstandoff = 2.0\nseed = 1\n'
            '[[cages]]\ncenter = [50.0, 50.0, -20.0]\nradius = 8.0\n')


def test_default_time_limit_comes_from_the_scheduled_speeds(vehicle):
    from auvsim.flight import default_time_limit, nominal_mission_time
    from auvsim.planfile import parse_plan

    sc = load_scenario("group-a")
    plan = parse_plan(SHORT, scenario=sc)
    still = default_time_limit(plan, sc)
    assert still == 3.0 * nominal_mission_time(plan, sc) + 60.0 == 3.0 * 10.0 + 60.0
    _, _, cap = vehicle
    w_max = cap.available_speed(np.array([1.0, 0, 0]), np.array([1.0, 0, 0]))
    head = default_time_limit(plan, sc, (0.0, -0.55, 0.0))
    assert head == pytest.approx(3.0 * 5.0 / (w_max - 0.55) + 60.0, rel=1e-4)


# ---------------------------------------------------------------------------------------
# flights


@pytest.fixture(scope="module")
def head_runs():
    from auvsim.planfile import parse_plan
    from auvsim.runner import simulate

    sc = load_scenario("group-a")
    plan = parse_plan(SHORT, scenario=sc)
    return [simulate(sc, plan, current=(0.0, -0.55, 0.0), seed=3) for _ in range(2)]


def test_a_head_current_above_the_cruise_speed_completes_safely(head_runs, vehicle):
    """0.55 m/s against a 0.5 m/s cruise: no headway at the cruise speed through the
    water; the schedule swims at the capability (0.73 m/s) and makes 0.18 m/s."""
    rec, traj = head_runs[0]
    assert rec.status == "completed" and rec.success
    assert rec.contacts == 0 and rec.clearance_by_obstacle["cage_1"] > 2.5  # 3 m leg
    _, _, cap = vehicle
    w_max = cap.available_speed(np.array([1.0, 0, 0]), np.array([1.0, 0, 0]))
    mid = (traj.mode == 0) & (traj.pos[:, 1] > 13.5) & (traj.pos[:, 1] < 15.5)
    vy = np.diff(traj.pos[:, 1]) / np.diff(traj.t)
    assert float(np.mean(vy[mid[1:]])) == pytest.approx(w_max - 0.55, abs=0.02)
    assert rec.mission_time_s < rec.time_limit_s / 2


def test_the_same_head_current_flight_is_identical_bit_for_bit(head_runs):
    from auvsim.runner import WALL_CLOCK_KEYS

    (a, ta), (b, tb) = head_runs
    ja = {k: v for k, v in a.to_json().items() if k not in WALL_CLOCK_KEYS}
    jb = {k: v for k, v in b.to_json().items() if k not in WALL_CLOCK_KEYS}
    assert json.dumps(ja, sort_keys=True) == json.dumps(jb, sort_keys=True)
    for key, arr in ta.arrays().items():
        np.testing.assert_array_equal(arr, tb[key], err_msg=key)


def test_a_current_beyond_the_vehicle_ends_at_once_with_its_status(tmp_path, capsys):
    from auvsim.cli import main
    from auvsim.runner import read_run

    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(SHORT), encoding="utf-8")
    out = tmp_path / "run.json"
    code = main(["simulate", "group-a", "--plan", str(plan), "--out", str(out), "--quiet",
                 "--current", "0", "-0.9", "0"])
    assert code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "current_exceeds_capability" in err[0]
    run = read_run(out)
    assert run["status"] == "current_exceeds_capability" and not run["completed"]
    assert run["mission_time_s"] < 1.0 < 100.0 < run["time_limit_s"]
    msg = run["status_message"]
    from auvsim.flight import _standard_capability

    t = np.array([0.0, 1.0, 0.0])
    w_max = _standard_capability().available_speed(t, t)  # the T200s at 14.8 V
    assert "leg 0 (G to end, plan segment 0)" in msg
    assert "0.930 m/s through the water needed" in msg
    assert f"{w_max:.3f} m/s available" in msg


class _Surge(CurrentField):
    """Still water until t = 5 s, then 1 m/s against +x (a time-varying field)."""

    @property
    def is_steady(self) -> bool:
        return False

    def velocity_at(self, position, t=0.0):
        v = np.zeros(3) if t < 5.0 else np.array([-1.0, 0.0, 0.0])
        return np.broadcast_to(v, np.shape(position)).copy()


def test_a_time_varying_current_beyond_the_vehicle_is_named_after_ten_seconds(vehicle):
    from auvsim.guidance import CAPABILITY_TIME_S, Guidance, GuidanceSettings

    _, _, cap = vehicle
    g = Guidance(np.array(LEG), [], settings=GuidanceSettings(min_ground_speed=U_MIN),
                 current=_Surge(np.zeros(3)), capability=cap)
    assert g.exceeded is None  # still water at t = 0: nothing known yet
    found = None
    position = np.array(LEG[0])
    for k in range(26 * 25):  # a vehicle that sits on its reference
        t = k / 25.0
        position = g.update(t, position).position_ref
        if g.exceeded is not None:
            found = t
            break
    # checks once a second; the first failing one at t = 5 s, the verdict 10 s later
    assert found is not None and 5.0 + CAPABILITY_TIME_S <= found < 5.0 + CAPABILITY_TIME_S + 1.1
    assert g.exceeded.segment == 0 and g.exceeded.required == pytest.approx(1.0 + CREEP)


def test_thrust_use_along_a_leg_is_the_array_formula_bit_for_bit(vehicle):
    """``usage_along`` (``u t - c`` in plain floats) equals ``usage(body(t, u t - c))``
    on numpy arrays, over random directions, currents and speeds."""
    cap = vehicle[2]
    rng = np.random.default_rng(7)
    for _ in range(200):
        t = rng.normal(0.0, 1.0, 3)
        t /= np.linalg.norm(t)
        c, u = rng.normal(0.0, 0.4, 3), float(rng.uniform(0.0, 1.0))
        assert cap.usage_along(t, c, u) == cap.usage(cap.body(t, u * t - c))
