"""The compiled guidance update (auvsim.guidance_kernel) against the Python reference.

Every test drives a compiled and a Python :class:`~auvsim.guidance.Guidance` with the
same inputs and asserts the outputs and the state the flight reads (mode, counters,
stall time, capability verdict) equal to the last bit.
"""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

from auvcommon.current import CurrentField
from auvsim import guidance_kernel as gk
from auvsim.disturbances import TurbulentCurrent
from auvsim.guidance import Guidance, GuidanceMode, GuidanceSettings, _bearing
from auvsim.speed_profile import Capability

DT = 0.04  # the flight's 25 Hz control update
W = np.array([[0.0, 0.0, -5.0], [8.0, 0.0, -5.0], [8.0, 0.0, -5.0], [8.0, 6.0, -6.0],
              [8.0, 6.0, -6.0], [2.0, 9.0, -6.0], [2.0, 9.0, -9.0], [0.0, 0.0, -5.0]])
CAGES = np.array([[8.0, -4.0, -5.0], [0.0, 12.0, -6.0]])
STOPS = [1, 5]


def _bits(o) -> tuple:
    return (o.position_ref.tobytes(), o.velocity_ref.tobytes(), o.yaw_ref, o.yaw_rate_ref,
            o.mode, o.segment, o.cross_track_error, o.path_s, o.hold_elapsed, o.reached,
            o.inspected, o.position_ref.dtype, o.velocity_ref.dtype, type(o.segment))


def _state(g: Guidance) -> tuple:
    return (g.mode, g.stop.s, g.reached_count, g.inspected_count, g.stalled_for, g.stalled,
            g.done, g.exceeded)


def _pair(**kw) -> tuple[Guidance, Guidance]:
    a = Guidance(W, STOPS, **kw)
    b = Guidance(W, STOPS, compiled=True, **kw)
    assert not a.compiled and b.compiled
    return a, b


def _follow(a: Guidance, b: Guidance, seed: int, steps: int, noise: float = 0.05,
            pinned: bool = False) -> dict[str, int]:
    """A noisy follower that lags now and then; both guidances see the same inputs.
    Returns how often the rarer branches were taken (the caller asserts they were)."""
    rng = np.random.default_rng(seed)
    p, v, psi = W[0].copy(), np.zeros(3), a._initial_yaw
    seen = {"hold": 0, "hold_paused": 0, "reached": 0, "inspected": 0, "waiting": 0}
    for k in range(steps):
        t = k * DT
        oa, ob = a.update(t, p, v, psi), b.update(t, p, v, psi)
        assert _bits(oa) == _bits(ob), k
        assert _state(a) == _state(b), k
        seen["hold"] += oa.mode == GuidanceMode.HOLD
        seen["reached"] += oa.reached is not None
        seen["inspected"] += oa.inspected is not None
        if a.done or a.stalled or a.exceeded is not None:
            break
        if pinned:
            continue
        if rng.random() < 0.2:  # the vehicle stays put: the carrot waits
            seen["waiting"] += 1
            continue
        if oa.mode == GuidanceMode.HOLD and rng.random() < 0.3:  # drifts, turns, moves
            seen["hold_paused"] += 1
            p = oa.position_ref + rng.normal(0.0, 0.6, 3)
            v = rng.normal(0.0, 0.3, 3)
            psi = oa.yaw_ref + rng.normal(0.0, 0.5)
            continue
        p = oa.position_ref + rng.normal(0.0, noise, 3)
        v = oa.velocity_ref + rng.normal(0.0, 0.02, 3)
        psi = oa.yaw_ref + rng.normal(0.0, 0.05)
    return seen


def test_cpythons_norm_modulo_and_bearing_bit_for_bit():
    """``math.dist`` / ``math.hypot`` (CPython's vector_norm), the float ``%`` and the
    guidance's bearing, at random magnitudes from subnormal to huge, zeros and signs."""
    rng = np.random.default_rng(7)
    scales = 10.0 ** rng.integers(-320, 300, 4000).astype(float)
    vec = rng.normal(size=(4000, 3)) * scales[:, None]
    vec[::7, 1] = 0.0
    vec[::11] = 0.0
    vec[::13, 2] = -0.0
    for x, y, z in vec.tolist():
        assert gk._norm3(x, y, z) == math.dist((x, y, z), (0.0, 0.0, 0.0))
        assert gk._hypot(x, y) == math.hypot(x, y)
    for _ in range(3000):
        p, q = rng.normal(size=3) * 30.0, rng.normal(size=3) * 30.0
        d = [a - b for a, b in zip(p.tolist(), q.tolist(), strict=True)]
        assert gk._norm3(*d) == math.dist(p.tolist(), q.tolist())
        dx, dy = (rng.normal(size=2) * 10.0 ** rng.integers(-8, 2)).tolist()
        fb = float(rng.normal())
        assert gk._bearing(dx, dy, fb) == _bearing(dx, dy, fb)
    two_pi = 2.0 * math.pi
    angles = np.concatenate([rng.normal(0.0, 10.0, 3000), [0.0, -0.0, math.pi, -math.pi,
                                                          two_pi, -two_pi, 3 * math.pi]])
    for a in angles.tolist():
        r = gk._pymod(a + math.pi, two_pi) - math.pi
        e = (a + math.pi) % two_pi - math.pi
        assert r == e and math.copysign(1.0, r) == math.copysign(1.0, e)


def test_the_path_and_profile_lookups_are_the_python_ones_bit_for_bit():
    """``locate``, ``segment_at``, the profile speed and ``project`` over random arc
    lengths (inside, at the vertices, past both ends) and random windows, including
    windows that overlap no live segment."""
    rng = np.random.default_rng(11)
    g = Guidance(W, STOPS, look_at=CAGES, compiled=True)
    A, path = g._A, g.path
    L = path.length
    s_all = np.concatenate([rng.uniform(-2.0, L + 2.0, 3000), path.s_vertex,
                            [-0.0, 0.0, L, np.nextafter(L, 0.0)]])
    for s in s_all.tolist():
        k, (x, y, z) = path.locate(s)
        assert gk._locate(A, s) == (k, x, y, z)
        assert gk._segment_at(A, s) == path.segment_at(s)
        assert gk._speed(A, s) == g.profile.speed(s)
    windows = 0
    for _ in range(3000):
        p = (rng.normal(size=3) * 6.0 + [4.0, 4.0, -6.0]).tolist()
        lo, hi = np.sort(rng.uniform(-2.0, L + 2.0, 2)).tolist()
        if rng.random() < 0.2:
            lo, hi = hi, lo  # an empty window: the segment at lo
            windows += 1
        assert gk._project(A, *p, lo, hi) == path.project(tuple(p), lo, hi)
    assert windows > 0


@pytest.mark.parametrize("seed", [0, 1])
def test_the_compiled_update_is_the_python_update_bit_for_bit(seed):
    """A lagging, noisy follower through two holds (drifting, turning away and moving
    during them), corners, repeated and vertical segments, in a steady current."""
    a, b = _pair(look_at=CAGES, settings=GuidanceSettings(hold_time=1.5),
                 current=CurrentField.uniform((0.05, -0.03, 0.0)))
    seen = _follow(a, b, seed, 8000)
    assert a.done and b.done and a.inspected_count == 2
    assert seen["hold_paused"] > 0 and seen["waiting"] > 0 and seen["reached"] == 2


def test_no_look_at_no_velocity_and_a_vehicle_that_stalls():
    """Holds keep the arrival heading without ``look_at``; an unknown velocity counts as
    still; a vehicle pinned at the start stalls at the same update both ways."""
    a, b = _pair(settings=GuidanceSettings(hold_time=1.0))
    rng = np.random.default_rng(3)
    p = W[0].copy()
    for k in range(6000):
        oa, ob = a.update(k * DT, p, None, 0.3), b.update(k * DT, p, None, 0.3)
        assert _bits(oa) == _bits(ob) and _state(a) == _state(b)
        if a.done:
            break
        p = oa.position_ref + rng.normal(0.0, 0.03, 3)
    assert a.done and a.inspected_count == 2
    a, b = _pair(settings=GuidanceSettings(stall_time=3.0))
    _follow(a, b, 0, 400, pinned=True)
    assert a.stalled and b.stalled and a.stalled_for == b.stalled_for >= 3.0


def test_a_time_varying_current_checks_capability_the_same_way():
    """The capability check of a time-varying current (Python, at the updates the twin
    reports) gives the same verdict at the same update."""
    cap = Capability(np.eye(3), (-20.0, 20.0), (10.0, 10.0, 10.0), (20.0, 20.0, 20.0))
    rows = np.zeros((400, 3))
    rows[100:, 0] = -1.5  # a gust against the first leg from t = 10 s on, then for good
    cur = TurbulentCurrent.around(CurrentField.uniform((0.0, 0.0, 0.0)), rows, step=0.1)
    a, b = _pair(look_at=CAGES, current=cur, capability=cap)
    _follow(a, b, 5, 3000)
    assert a.exceeded is not None and a.exceeded == b.exceeded


def test_the_capability_use_is_the_python_one_bit_for_bit():
    """:func:`guidance_kernel.usage_along` against ``Capability.usage_along`` on the
    standard vehicle's capability, over random directions (vertical ones too), waters
    and speeds; :func:`guidance_kernel.capable` is ``SpeedProfile.check``'s verdict."""
    from auvsim.flight import _standard_capability

    cap = _standard_capability()
    g = Guidance(W, STOPS, capability=cap, current=TurbulentCurrent.around(
        CurrentField.uniform((0.0, 0.0, 0.0)), np.zeros((4, 3))), compiled=True)
    C = gk.pack_capability(g.profile)
    assert C is not None
    rng = np.random.default_rng(3)
    dirs = [np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])] + [
        d / np.linalg.norm(d) for d in rng.normal(0.0, 1.0, (300, 3))]
    verdicts = set()
    for t in dirs:
        for _ in range(4):
            c = rng.normal(0.0, 0.5, 3)
            u = float(rng.uniform(0.0, 1.5))
            ref = cap.usage_along(t, c, u)
            got = gk.usage_along(C, *t.tolist(), *c.tolist(), u)
            assert got == ref or (math.isnan(got) and math.isnan(ref)), (t, c, u)
    for k in range(g.path.n_segments):
        if k not in g.path.live:
            continue
        s = float(g.path.s_vertex[k]) + 0.5 * float(g.path.segment_lengths[k])
        for _ in range(20):
            c = rng.normal(0.0, 0.6, 3)
            ok = g.profile.check(k, g.path.unit[k], c) is None
            assert gk.capable(C, g._A, s, *c.tolist()) == ok
            verdicts.add(ok)
    assert verdicts == {True, False}  # both outcomes were met


def test_errors_leave_the_state_as_it_was_and_any_position_array_is_read_alike():
    """Time going back, a non-finite or a 4-vector position raise the same errors and
    change nothing; a list, a strided view, float32 and a (1, 3) array give the same
    outputs as the float64 vector."""
    a, b = _pair()
    p = W[0].copy()
    for g in (a, b):
        g.update(1.0, p, np.zeros(3), 0.0)
        with pytest.raises(ValueError, match=r"time went backwards \(0.5 < 1.0\)"):
            g.update(0.5, p, np.zeros(3), 0.0)
        with pytest.raises(ValueError, match="vehicle position is not finite"):
            g.update(2.0, np.array([0.0, np.nan, -5.0]), np.zeros(3), 0.0)
        with pytest.raises(ValueError, match="cannot reshape"):
            g.update(2.0, np.zeros(4), np.zeros(3), 0.0)
    q = np.array([0.3, 0.1, -5.2])
    strided = np.zeros(6)
    strided[::2] = q
    for k, pos in enumerate([q.tolist(), strided[::2], q.astype(np.float32), q[None, :]]):
        t = 1.04 + 0.04 * k
        assert _bits(a.update(t, pos, np.zeros(3), 0.0)) == _bits(b.update(t, pos,
                                                                           np.zeros(3), 0.0))
        assert b.compiled


def test_unsupported_cases_run_the_python_path():
    """No live segment: Python from the start. No heading: the twin hands its state to
    the Python path mid-mission, which goes on exactly as if it had never compiled. A
    pickled or deep-copied compiled guidance goes on alike. ``reset`` restarts the
    compiled mission."""
    assert not Guidance(np.array([[1.0, 2.0, -3.0], [1.0, 2.0, -3.0]]), [1],
                        compiled=True).compiled
    a, b = _pair(look_at=CAGES, settings=GuidanceSettings(hold_time=1.0))
    _follow(a, b, 2, 500)
    t0 = 500 * DT
    p = W[1] + 0.01
    oa, ob = a.update(t0, p, np.zeros(3)), b.update(t0, p, np.zeros(3))
    assert not b.compiled and _bits(oa) == _bits(ob) and _state(a) == _state(b)
    e, f = _pair(look_at=CAGES)  # pickled mid-mission, the compiled one goes on alike
    _follow(e, f, 6, 200)
    e, f = pickle.loads(pickle.dumps(e)), copy.deepcopy(pickle.loads(pickle.dumps(f)))
    assert f.compiled
    for k in range(200, 260):
        p = W[0] + 0.01 * k
        assert _bits(e.update(k * DT, p, None, 0.1)) == _bits(f.update(k * DT, p, None, 0.1))
    c = Guidance(W, STOPS, look_at=CAGES, compiled=True)
    d = Guidance(W, STOPS, look_at=CAGES)
    _follow(d, c, 4, 300)
    c.reset()
    d.reset()
    assert c.compiled and c.stalled_for == 0.0
    _follow(d, c, 4, 300)


def test_a_short_flight_is_the_same_with_the_python_guidance(monkeypatch):
    """A flight's compiled decision reaches its guidance; with the compiled hydrodynamics
    on, the compiled and the Python guidance fly the same trajectory bit for bit
    (transit, the arrival, the hold)."""
    from auvsim.flight import assemble, fly
    from auvsim.planfile import parse_plan
    from planner.scenario import load_scenario

    monkeypatch.setenv("MUJOCO_GL", "disable")
    sc = load_scenario("group-a")
    plan = parse_plan({"waypoints": [[31.0, 12.0, -20.0], [31.0, 15.0, -20.0],
                                     [31.0, 15.0, -21.0]], "inspection_waypoints": [1]},
                      scenario=sc)
    runs = []
    for python in (False, True):
        fl = assemble(sc, plan, current=[0.1, 0.0, 0.0], time_limit=12.0,
                      compiled_hydrodynamics=True)
        assert fl.guidance.compiled
        if python:
            fl.guidance._leave_compiled()
        log = fly(fl)
        runs.append((log.status, log.steps, fl.recorder.arrays(), fl.guidance.reached_count))
    (sa, na, ra, ca), (sb, nb, rb, cb) = runs
    assert (sa, na, ca) == (sb, nb, cb) and ca == 1  # it reached the inspection point
    for key in ra:
        np.testing.assert_array_equal(ra[key], rb[key])
    assert 1 in ra["mode"]
