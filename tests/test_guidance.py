"""Guidance: the carrot on the polyline, speed profile, holds facing the cage, return to G.

Most tests fly a *perfect follower*: the vehicle is wherever the last reference put it,
so what is checked is the reference itself (on the path, at the planned speed, holding
for the set time), independent of any controller.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from auvcommon.current import CurrentField
from auvcommon.errors import PlanFileError
from auvsim.guidance import Guidance, GuidanceMode, GuidanceSettings, wrap_angle
from planner.scenario import VehicleSettings

DT = 0.02


def fly(g: Guidance, T: float, *, position=None, yaw=None, start=None):
    """Run ``g`` for ``T`` s; the vehicle follows the reference exactly unless pinned.

    ``position`` / ``yaw`` pin the vehicle's position / heading. Returns the outputs.
    """
    p = np.array(g.waypoints[0] if start is None else start, dtype=float)
    v = np.zeros(3)
    psi = g._initial_yaw
    outs = []
    for k in range(int(round(T / DT)) + 1):
        out = g.update(k * DT, p if position is None else np.asarray(position, float), v,
                       psi if yaw is None else yaw)
        outs.append(out)
        if g.done:
            break
        p, v, psi = out.position_ref, out.velocity_ref, out.yaw_ref
    return outs


def _dist_to_polyline(W: np.ndarray, q: np.ndarray) -> float:
    best = math.inf
    for a, b in zip(W[:-1], W[1:], strict=True):
        d = b - a
        L2 = float(d @ d)
        t = 0.0 if L2 == 0 else min(max(float((q - a) @ d) / L2, 0.0), 1.0)
        best = min(best, float(np.linalg.norm(a + t * d - q)))
    return best


# =======================================================================================
# transit


def test_straight_line_reference_on_the_path_at_cruise_speed():
    W = np.array([[0.0, 0.0, -5.0], [40.0, 0.0, -5.0]])
    st = GuidanceSettings()
    g = Guidance(W, [], settings=st)
    outs = fly(g, 200.0)
    assert g.done and outs[-1].mode == GuidanceMode.DONE
    refs = np.array([o.position_ref for o in outs])
    assert np.all(refs[:, 1:] == [0.0, -5.0])  # exactly on the line
    speeds = np.array([np.linalg.norm(o.velocity_ref) for o in outs])
    assert speeds.max() == pytest.approx(st.cruise_speed, abs=1e-12)
    # trapezoid: accelerate and brake at max_acceleration, cruise in between
    t_done = len(outs) * DT
    t_expected = 40.0 / st.cruise_speed + st.cruise_speed / st.max_acceleration
    assert t_done == pytest.approx(t_expected, abs=0.3)
    assert np.all(np.diff(refs[:, 0]) >= 0)  # the carrot never goes back


def test_corner_slows_to_the_velocity_jump_limit_and_passes_the_vertex():
    W = np.array([[0.0, 0.0, -5.0], [15.0, 0.0, -5.0], [15.0, 15.0, -5.0]])
    st = GuidanceSettings()
    g = Guidance(W, [], settings=st)
    v_corner = st.corner_speed_jump / (2 * math.sin(math.pi / 4))
    assert g.vertex_speed[1] == pytest.approx(v_corner, rel=1e-12)
    outs = fly(g, 200.0)
    assert g.done
    refs = np.array([o.position_ref for o in outs])
    assert max(_dist_to_polyline(W, q) for q in refs) < 1e-12  # never cuts the corner
    assert np.min(np.linalg.norm(refs - W[1], axis=1)) < v_corner * DT + 1e-9
    vel = np.array([o.velocity_ref for o in outs])
    assert np.max(np.linalg.norm(np.diff(vel, axis=0), axis=1)) <= st.corner_speed_jump + 0.01
    near = np.linalg.norm(refs - W[1], axis=1) < 0.01  # brake to v_corner, then accelerate
    v_near = math.sqrt(v_corner**2 + 2 * st.max_acceleration * 0.01)
    assert np.linalg.norm(vel[near], axis=1).max() <= v_near + 1e-9


def test_speed_profile_brakes_into_stops():
    W = np.array([[0.0, 0.0, -5.0], [20.0, 0.0, -5.0], [40.0, 0.0, -5.0]])
    st = GuidanceSettings()
    g = Guidance(W, [1], settings=st)
    s = np.linspace(0.0, 40.0, 4001)
    v = g.speed_at(s)
    assert v[0] == 0.0 and g.speed_at(20.0) == 0.0 and v[-1] == 0.0
    dist_to_stop = np.minimum(np.abs(s - 20.0), np.abs(s - 40.0))
    assert np.all(v <= np.sqrt(2 * st.max_acceleration * dist_to_stop) + 1e-12)
    assert np.all(v <= st.cruise_speed)
    assert [g.profile.speed(float(x)) for x in s[::97]] == pytest.approx(list(v[::97]), abs=1e-12)


@pytest.mark.parametrize("current,expected", [
    ((0.2, 0.0, 0.0), 0.7),  # from behind
    ((-0.2, 0.0, 0.0), 0.3),  # head-on
    ((0.0, 0.2, 0.0), math.sqrt(0.5**2 - 0.2**2)),  # across: crab, slower over ground
])
def test_cruise_speed_is_through_the_water(current, expected):
    W = np.array([[0.0, 0.0, -5.0], [60.0, 0.0, -5.0]])
    g = Guidance(W, [], current=CurrentField.uniform(current))
    assert g.speed_at(30.0) == pytest.approx(expected, rel=1e-12)
    # a depth table that is full strength below 1 m gives the same speed at 5 m depth
    shaped = CurrentField(np.array(current), profile="table", depths=(0.0, 1.0, 50.0),
                          factors=(0.0, 1.0, 1.0))
    depth = Guidance(W, [], current=shaped)
    assert depth.speed_at(30.0) == pytest.approx(expected, rel=1e-12)


def test_carrot_waits_for_a_vehicle_that_falls_behind():
    W = np.array([[0.0, 0.0, -5.0], [50.0, 0.0, -5.0]])
    st = GuidanceSettings(look_ahead=2.0)
    g = Guidance(W, [], settings=st)
    outs = fly(g, 60.0, position=W[0])  # the vehicle never moves
    assert not g.done
    assert outs[-1].path_s <= st.look_ahead + 1e-9
    assert outs[-1].path_s > 0.9 * st.look_ahead
    assert np.linalg.norm(outs[-1].velocity_ref) < 0.01


def test_a_vehicle_that_never_moves_stalls_after_the_stall_time():
    W = np.array([[0.0, 0.0, -5.0], [50.0, 0.0, -5.0]])
    st = GuidanceSettings(stall_time=20.0, stall_distance=0.5)
    g = Guidance(W, [], settings=st)
    times = []
    for k in range(int(120.0 / DT)):
        out = g.update(k * DT, W[0], np.zeros(3), 0.0)
        times.append((k * DT, out.path_s, g.stalled))
    # the carrot stops about look_ahead ahead; a stall needs 20 s with < 0.5 m gained
    k_first = next(k for k, (_, _, stalled) in enumerate(times) if stalled)
    first = times[k_first][0]
    k_mark = k_first - round(20.0 / DT)
    assert 20.0 <= first < 40.0
    assert times[k_first][1] - times[k_mark][1] < 0.5  # < 0.5 m in the last 20 s
    assert times[k_mark][1] - times[k_mark - 1][1] > 0.0  # it was still creeping then
    assert all(stalled for _, _, stalled in times[k_first:])
    g.reset()
    assert not g.stalled and g.stalled_for == 0.0


def test_a_perfect_follower_never_stalls():
    W, _, g = _hold_mission()
    worst = 0.0
    p, v, psi = W[0].copy(), np.zeros(3), g._initial_yaw
    for k in range(int(200.0 / DT)):
        out = g.update(k * DT, p, v, psi)
        worst = max(worst, g.stalled_for)
        if g.done:
            break
        p, v, psi = out.position_ref, out.velocity_ref, out.yaw_ref
    assert g.done and worst < 10.0  # braking into a stop takes a few s: far below 60 s


def test_cross_track_error_and_segment_index():
    W = np.array([[0.0, 0.0, -5.0], [10.0, 0.0, -5.0], [10.0, 10.0, -5.0]])
    g = Guidance(W, [])
    out = g.update(0.0, np.array([1.0, 0.3, -5.4]), None, 0.0)
    assert out.cross_track_error == pytest.approx(0.5, rel=1e-12)
    assert out.segment == 0
    outs = fly(g, 40.0)
    late = [o for o in outs if o.path_s > 12.0]
    assert late and all(o.segment == 1 for o in late)
    assert all(o.cross_track_error < 1e-9 for o in outs)


def test_transit_heading_follows_the_path():
    W = np.array([[0.0, 0.0, -5.0], [0.0, 20.0, -5.0]])  # due north
    g = Guidance(W, [])
    assert g._initial_yaw == pytest.approx(math.pi / 2)
    outs = fly(g, 80.0)
    assert all(o.yaw_ref == pytest.approx(math.pi / 2) for o in outs)


# =======================================================================================
# inspection holds and the end of the mission


def _hold_mission(hold_time: float = 5.0):
    W = np.array([[0.0, 0.0, -5.0], [10.0, 0.0, -5.0], [20.0, 0.0, -5.0]])
    cage = np.array([[10.0, 6.0, -5.0]])  # due north of the inspection point
    st = GuidanceSettings(hold_time=hold_time)
    return W, cage, Guidance(W, [1], look_at=cage, settings=st)


def test_hold_lasts_the_hold_time_facing_the_cage_then_continues():
    W, cage, g = _hold_mission()
    outs = fly(g, 200.0)
    assert g.done
    reached = [k for k, o in enumerate(outs) if o.reached is not None]
    done = [k for k, o in enumerate(outs) if o.inspected is not None]
    assert len(reached) == 1 and len(done) == 1
    assert outs[reached[0]].reached == 0 and outs[done[0]].inspected == 0
    # arrived already facing the cage (turned during the approach): exactly 5 s of hold
    assert (done[0] - reached[0]) * DT == pytest.approx(5.0, abs=DT + 1e-9)
    holding = outs[reached[0]:done[0]]
    assert all(o.mode == GuidanceMode.HOLD for o in holding)
    for o in holding:
        assert np.array_equal(o.position_ref, W[1]) and not o.velocity_ref.any()
        assert o.yaw_ref == pytest.approx(math.pi / 2, abs=1e-9)
    assert g.reached_count == 1 and g.inspected_count == 1


def test_hold_time_does_not_count_while_facing_away():
    """The camera must look at the net: a vehicle that never turns never finishes."""
    _, _, g = _hold_mission()
    outs = fly(g, 120.0, yaw=0.0)
    assert not g.done
    assert g.reached_count == 1 and g.inspected_count == 0
    assert outs[-1].mode == GuidanceMode.HOLD and outs[-1].hold_elapsed == 0.0
    assert g.stalled  # a hold that never counts is no progress: it stalls, never hangs


def test_hold_time_does_not_count_while_moving():
    W, _, g = _hold_mission()
    p, psi, t = W[0].copy(), 0.0, 0.0
    while g.mode != GuidanceMode.HOLD and t < 200.0:
        out = g.update(t, p, None, psi)
        p, psi, t = out.position_ref, out.yaw_ref, t + DT
    assert g.mode == GuidanceMode.HOLD
    for _ in range(300):  # in tolerance and facing the cage, but drifting at 0.3 m/s
        t += DT
        out = g.update(t, W[1], np.array([0.3, 0.0, 0.0]), math.pi / 2)
    assert out.mode == GuidanceMode.HOLD and out.hold_elapsed == 0.0
    out = g.update(t + 5.0 + DT, W[1], np.zeros(3), math.pi / 2)  # still: 5 s count
    assert out.inspected == 0


def test_vehicle_out_of_tolerance_never_arrives():
    """A vehicle that trails the reference by 0.6 m (tolerance 0.5 m) never arrives."""
    W, _, g = _hold_mission()
    offset = np.array([0.0, -0.6, 0.0])
    p, t = W[0] + offset, 0.0
    for _ in range(5000):
        out = g.update(t, p, None, None)
        p, t = out.position_ref + offset, t + DT
    assert g.reached_count == 0 and out.mode == GuidanceMode.TRANSIT
    assert out.path_s == pytest.approx(10.0)  # parked on the inspection point
    assert out.cross_track_error == pytest.approx(0.6)


def test_zero_hold_time_and_settings_from_the_scenario():
    W, cage, _ = _hold_mission()
    g = Guidance(W, [1], look_at=cage, settings=VehicleSettings(0.4, 0.0, 0.5))
    assert g.settings.cruise_speed == 0.4 and g.settings.hold_time == 0.0
    outs = fly(g, 200.0)
    assert g.done and g.inspected_count == 1
    k = next(i for i, o in enumerate(outs) if o.reached is not None)
    assert outs[k].inspected == 0  # reached and done in the same step


def test_mission_done_only_back_at_the_end_within_tolerance():
    W = np.array([[0.0, 0.0, -5.0], [10.0, 0.0, -5.0], [0.0, 0.0, -5.0]])  # out and back
    g = Guidance(W, [])
    outs = fly(g, 40.0, position=np.array([0.0, 0.0, -5.0]))  # sits at G from the start
    assert not g.done and outs[-1].path_s <= 2.0  # at G at the start is not the end
    g = Guidance(W, [])
    outs = fly(g, 200.0)
    assert g.done and np.linalg.norm(outs[-1].position_ref - W[-1]) == 0.0


# =======================================================================================
# degenerate and bad input


def test_repeated_waypoints_and_zero_length_segments():
    W = np.array([[0.0, 0.0, -5.0], [0.0, 0.0, -5.0], [10.0, 0.0, -5.0], [10.0, 0.0, -5.0],
                  [10.0, 0.0, -5.0], [20.0, 0.0, -5.0], [20.0, 0.0, -5.0]])
    cage = np.array([[10.0, -5.0, -5.0], [10.0, -5.0, -5.0]])
    g = Guidance(W, [2, 4], look_at=cage, settings=GuidanceSettings(hold_time=1.0))
    outs = fly(g, 300.0)
    assert g.done and g.inspected_count == 2
    for o in outs:
        assert np.all(np.isfinite(o.position_ref)) and np.all(np.isfinite(o.velocity_ref))
        assert math.isfinite(o.yaw_ref) and math.isfinite(o.cross_track_error)
    assert all(0 <= o.segment < len(W) - 1 for o in outs)


def test_single_waypoint_and_vertical_segments():
    g = Guidance(np.array([[1.0, 2.0, -3.0]]), [])
    out = g.update(0.0, np.array([1.0, 2.0, -3.2]), None, 0.4)
    assert out.mode == GuidanceMode.DONE and np.isfinite(out.yaw_ref)
    W = np.array([[0.0, 0.0, -5.0], [0.0, 0.0, -15.0]])
    g = Guidance(W, [], initial_yaw=0.7)
    outs = fly(g, 100.0)
    assert g.done
    assert all(o.yaw_ref == pytest.approx(0.7) for o in outs)  # no bearing: keep heading


@pytest.mark.parametrize("waypoints,idx,look_at,match", [
    (np.zeros((3, 2)), [], None, r"\(m, 3\)"),
    (np.zeros((0, 3)), [], None, r"m >= 1"),
    ([[0, 0, 0], [1, np.nan, 0]], [], None, "finite"),
    ([[0, 0, 0], [1, 0, 0]], [2], None, r"indices in \[0, 1\]"),
    ([[0, 0, 0], [1, 0, 0]], [0.5], None, "integer"),
    ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [1, 1], None, "strictly increasing"),
    ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [1], [[0, 0, 0], [1, 1, 1]], "one finite point"),
])
def test_bad_plans_are_refused(waypoints, idx, look_at, match):
    with pytest.raises(PlanFileError, match=match):
        Guidance(np.asarray(waypoints, dtype=float), idx, look_at=look_at)


def test_bad_settings_and_time_going_back():
    with pytest.raises(ValueError, match="cruise_speed must be a finite number > 0"):
        GuidanceSettings(cruise_speed=0.0)
    with pytest.raises(ValueError, match="hold_time must be a finite number >= 0"):
        GuidanceSettings(hold_time=-1.0)
    g = Guidance(np.array([[0.0, 0.0, -5.0], [5.0, 0.0, -5.0]]), [])
    g.update(1.0, np.array([0.0, 0.0, -5.0]))
    with pytest.raises(ValueError, match="time went backwards"):
        g.update(0.5, np.array([0.0, 0.0, -5.0]))
    with pytest.raises(ValueError, match="not finite"):
        g.update(2.0, np.array([0.0, np.inf, -5.0]))


def test_wrap_angle():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(0.3) == pytest.approx(0.3)


# =======================================================================================
# the per-update caches


def _outputs_bits(o) -> tuple:
    return (o.position_ref.tobytes(), o.velocity_ref.tobytes(), o.yaw_ref, o.yaw_rate_ref,
            int(o.mode), o.segment, o.cross_track_error, o.path_s, o.hold_elapsed,
            o.reached, o.inspected)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_carrot_caches_give_exactly_the_uncached_outputs(seed):
    """The point, segment and speed remembered for the carrot's last arc length are pure
    functions of it: a guidance whose caches are emptied before every update gives the
    same outputs bit for bit, over a noisy follower that lags, holds and turns."""
    rng = np.random.default_rng(seed)
    W = np.array([[0.0, 0.0, -5.0], [8.0, 0.0, -5.0], [8.0, 0.0, -5.0], [8.0, 6.0, -6.0],
                  [2.0, 9.0, -6.0], [0.0, 0.0, -5.0]])
    cages = np.array([[8.0, -4.0, -5.0], [0.0, 12.0, -6.0]])
    cur = CurrentField.uniform((0.05, -0.03, 0.0))
    kw = dict(settings=GuidanceSettings(hold_time=1.0), current=cur)
    a, b = (Guidance(W, [1, 4], look_at=cages, **kw) for _ in range(2))
    p, v, psi = W[0].copy(), np.zeros(3), a._initial_yaw
    n = 0
    for k in range(12000):
        b._ref_s = b._speed_s = math.nan
        oa = a.update(k * DT, p, v, psi)
        ob = b.update(k * DT, p, v, psi)
        assert _outputs_bits(oa) == _outputs_bits(ob)
        n += oa.mode == GuidanceMode.HOLD
        if a.done:
            break
        lag = rng.random() < 0.2  # now and then the vehicle stays put
        if not lag:
            p = oa.position_ref + rng.normal(0.0, 0.05, 3)
            v = oa.velocity_ref + rng.normal(0.0, 0.02, 3)
            psi = oa.yaw_ref + rng.normal(0.0, 0.05)
    assert a.done and a.inspected_count == 2 and n > 0


def test_the_scalar_speed_is_the_vectorized_profile_bit_for_bit():
    """``SpeedProfile.speed`` (plain floats per segment) equals ``speed_at`` (numpy) at
    random arc lengths, the vertices and past both ends."""
    W = np.array([[0.0, 0.0, -5.0], [8.0, 0.0, -5.0], [8.0, 0.0, -5.0], [8.0, 6.0, -6.0],
                  [2.0, 9.0, -6.0], [0.0, 0.0, -5.0]])
    g = Guidance(W, [1, 3], current=CurrentField.uniform((0.2, 0.1, 0.0)))
    prof = g.profile
    s = np.concatenate([np.random.default_rng(3).uniform(-2.0, g.length + 2.0, 500),
                        prof.path.s_vertex])
    vec = prof.speed_at(s)
    assert [prof.speed(float(x)) for x in s] == vec.tolist()
