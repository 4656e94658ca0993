"""Disturbance models against closed forms, and the per-run draws (DESIGN.md §10).

Statistical tests use a fixed seed and state their tolerance: a few standard errors of
the estimate, so they pass for this seed and would fail for a wrong variance, time
constant or growth law.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from auvcommon.current import CurrentField
from auvsim.disturbances import (
    NavigationEstimate,
    RunDisturbance,
    ThrusterFault,
    TurbulentCurrent,
    draw,
    gauss_markov,
    run_rng,
    run_rngs,
)
from planner.uncertainty import Uncertainty


def test_gauss_markov_stationary_variance_and_autocorrelation():
    sigma, tau, h, n = 0.05, 2.0, 0.1, 200_000
    v = gauss_markov(np.random.default_rng(0), n, sigma, tau, h)
    # about n h / (2 tau) = 5000 independent samples per axis, 3 axes: the variance's
    # relative standard error is sqrt(2 / 15000) = 1.2 %; allow 5 %
    assert v.var(axis=0).mean() == pytest.approx(sigma**2, rel=0.05)
    assert abs(v.mean()) < 4 * sigma / math.sqrt(3 * n * h / (2 * tau))
    for lag_s in (0.5, 2.0, 4.0):  # rho(lag) = exp(-lag / tau); standard error ~ 0.01
        k = round(lag_s / h)
        rho = np.mean([np.corrcoef(v[:-k, i], v[k:, i])[0, 1] for i in range(3)])
        assert rho == pytest.approx(math.exp(-lag_s / tau), abs=0.03)


def test_gauss_markov_steps_have_the_exact_conditional_spread():
    sigma, tau, h = 0.05, 30.0, 0.1
    v = gauss_markov(np.random.default_rng(1), 100_000, sigma, tau, h, dims=1)[:, 0]
    a = math.exp(-h / tau)
    innov = v[1:] - a * v[:-1]  # exactly the scaled normal draws
    assert innov.std() == pytest.approx(sigma * math.sqrt(1 - a * a), rel=0.01)
    assert gauss_markov(np.random.default_rng(1), 10, 0.0, tau, h).tolist() == [[0.0] * 3] * 10


def test_turbulent_current_is_the_mean_plus_the_interpolated_grid_in_any_query_order():
    mean = CurrentField.uniform((0.1, -0.2, 0.0))
    samples = np.array([[0.0, 0.0, 0.0], [0.02, -0.04, 0.01], [0.04, 0.0, 0.0]])
    field = TurbulentCurrent.around(mean, samples, step=0.5)
    assert not field.is_steady and mean.is_steady
    p = np.array([3.0, 4.0, -10.0])
    np.testing.assert_allclose(field.velocity_at(p, 0.5), [0.12, -0.24, 0.01])
    np.testing.assert_allclose(field.velocity_at(p, 0.75), [0.13, -0.22, 0.005])
    np.testing.assert_allclose(field.velocity_at(p, 99.0), [0.14, -0.2, 0.0])  # held
    pts = np.tile(p, (4, 1))
    assert field.velocity_at(pts, 0.25).shape == (4, 3)
    assert field.velocity_xyz(-10.0, 0.75) == pytest.approx((0.13, -0.22, 0.005))
    ts = np.linspace(0.0, 1.0, 21)
    forward = [field.velocity_at(p, t).tolist() for t in ts]
    shuffled = np.random.default_rng(3).permutation(len(ts))
    backward = {int(i): field.velocity_at(p, ts[i]).tolist() for i in shuffled}
    assert [backward[i] for i in range(len(ts))] == forward


def test_the_turbulence_follows_the_depth_profile_of_the_mean_only():
    base = CurrentField(np.array([0.2, 0.0, 0.0]), "power-law", 1 / 7, seabed_z=-50.0)
    d = RunDisturbance(Uncertainty(turbulence_sigma=0.0), 0.3, 90.0, 0, 0, None, (0, 0, 0))
    steady = d.current(base, 100.0)
    assert isinstance(steady, CurrentField) and steady.profile == "power-law"
    np.testing.assert_allclose(steady.velocity_at([0, 0, -25.0]),
                               [0.0, 0.3 * 0.5 ** (1 / 7), 0.0], atol=1e-15)
    d2 = RunDisturbance(Uncertainty(), 0.3, 90.0, 5, 0, None, (0, 0, 0))
    turb = d2.current(base, 100.0)
    assert isinstance(turb, TurbulentCurrent)
    gust = np.array(turb.turbulence(10.0))
    np.testing.assert_allclose(turb.velocity_at([0, 0, -25.0], 10.0),
                               steady.velocity_at([0, 0, -25.0]) + gust)


def _fix_errors(sigma, seconds, seed=0):
    nav = NavigationEstimate(np.random.default_rng(seed), sigma=sigma, rate_hz=1.0,
                             drift=0.05, heading_sigma_rad=0.0)
    errs = []
    for step in range(int(seconds * 25)):
        t = step * 0.04
        p, v, _ = nav.estimate(t, [10.0, 20.0, -5.0], [0.3, 0.0, 0.1], 0.5)
        if step % 25 == 0:
            errs.append(p - [10.0, 20.0, -5.0])
            assert v.tolist() == [0.3, 0.0, 0.1]
    return np.array(errs)


def test_the_error_at_a_fix_has_std_nav_sigma_and_the_depth_is_exact():
    e = _fix_errors(0.3, 4000)
    # 4000 fixes x 2 axes: relative standard error of the std 0.8 %; allow 3 %
    assert e[:, :2].std() == pytest.approx(0.3, rel=0.03)
    assert abs(e[:, :2].mean()) < 0.02
    assert np.all(e[:, 2] == 0.0)
    # fixes are independent: lag-1 correlation near 0 (standard error 0.016)
    assert abs(np.corrcoef(e[:-1, 0], e[1:, 0])[0, 1]) < 0.06


def test_the_dead_reckoning_error_variance_grows_as_drift_squared_times_t():
    drift, n = 0.05, 1500
    times = np.arange(0.0, 40.5, 0.5)
    err = np.zeros((n, len(times), 2))
    for j in range(n):
        nav = NavigationEstimate(np.random.default_rng(1000 + j), sigma=0.0, rate_hz=1e-6,
                                 drift=drift, heading_sigma_rad=0.0)
        for i, t in enumerate(times):
            err[j, i] = nav.estimate(float(t), [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.0)[0][:2]
    var = err.var(axis=(0, 2))
    assert var[0] == 0.0  # the fix at t = 0 has no noise here
    # 3000 samples per time: relative standard error sqrt(2 / 3000) = 2.6 %; allow 10 %
    for i in (20, 40, 80):
        assert var[i] == pytest.approx(drift**2 * times[i], rel=0.10)
    slope = np.polyfit(times, var, 1)[0]
    assert slope == pytest.approx(drift**2, rel=0.08)


def test_heading_noise_has_its_std_and_the_draws_repeat_for_a_seed():
    def yaws(seed):
        nav = NavigationEstimate(np.random.default_rng(seed), sigma=0.3, rate_hz=1.0,
                                 drift=0.01, heading_sigma_rad=math.radians(1.0))
        return np.array([nav.estimate(k * 0.04, [0, 0, 0], [0, 0, 0], 1.0)[2]
                         for k in range(20000)])

    y = yaws(4)
    assert (y - 1.0).std() == pytest.approx(math.radians(1.0), rel=0.03)
    assert np.array_equal(y, yaws(4)) and not np.array_equal(y, yaws(5))


def test_a_thruster_fault_scales_one_command_from_its_start_time():
    f = ThrusterFault(thruster=2, scale=0.25, t_start=10.0)
    u = np.arange(1.0, 9.0)
    assert f.apply(9.99, u).tolist() == u.tolist()
    after = f.apply(10.0, u)
    assert after[2] == 0.75 and np.delete(after, 2).tolist() == np.delete(u, 2).tolist()
    assert u[2] == 3.0  # the input is not modified


def test_run_k_is_the_kth_spawned_child_and_independent_of_the_others():
    u = Uncertainty()
    all_rngs = run_rngs(42, 10)
    drawn = [draw(u, r, 600.0) for r in all_rngs]
    assert draw(u, run_rng(42, 7), 600.0) == drawn[7]  # no need to spawn the others
    assert draw(u, run_rngs(42, 3)[2], 600.0) == drawn[2]  # nor to know n
    assert len({d.turbulence_seed for d in drawn}) == 10
    assert draw(u, run_rng(43, 7), 600.0) != drawn[7]
    # the children's streams are independent: their first draws are uncorrelated
    x = np.array([r.random() for r in run_rngs(0, 4000)])
    y = np.array([r.random() for r in run_rngs(0, 4000)[1:]] + [0.5])
    assert abs(np.corrcoef(x[:-1], y[:-1])[0, 1]) < 0.05


def test_draws_respect_the_table_and_the_fault_probability():
    u = Uncertainty(current_speed=(0.1, 0.2), current_heading_deg=(80.0, 100.0),
                    thruster_fault_probability=0.2, thruster_fault_scale=(0.3, 0.4),
                    start_sigma=0.5)
    ds = [draw(u, r, 500.0) for r in run_rngs(9, 2000)]
    assert all(0.1 <= d.current_speed <= 0.2 and 80 <= d.current_heading_deg <= 100
               for d in ds)
    faults = [d.fault for d in ds if d.fault is not None]
    # binomial(2000, 0.2): std 17.9 runs; allow 4 std
    assert abs(len(faults) - 400) < 72
    assert all(0.3 <= f.scale <= 0.4 and 0 <= f.t_start <= 500 and 0 <= f.thruster < 8
               for f in faults)
    assert {f.thruster for f in faults} == set(range(8))
    off = np.array([d.start_offset for d in ds])
    assert off.std(axis=0) == pytest.approx([0.5] * 3, rel=0.08)
    # a probability change moves no other draw
    v = Uncertainty(current_speed=(0.1, 0.2), current_heading_deg=(80.0, 100.0),
                    thruster_fault_probability=0.0, thruster_fault_scale=(0.3, 0.4),
                    start_sigma=0.5)
    d0, e0 = ds[0], draw(v, run_rngs(9, 1)[0], 500.0)
    assert (e0.current_speed, e0.start_offset, e0.nav_seed) == \
        (d0.current_speed, d0.start_offset, d0.nav_seed)


def test_the_record_round_trips_exactly_through_json():
    u = Uncertainty(thruster_fault_probability=1.0)
    d = draw(u, run_rng(0, 3), 812.5)
    back = RunDisturbance.from_json(json.loads(json.dumps(d.to_json())), u)
    assert back == d and back.fault is not None
    assert d.mean_current[2] == 0.0
    assert math.hypot(*d.mean_current[:2]) == pytest.approx(d.current_speed)
    nominal = RunDisturbance.uniform_current(0.3, 45.0)
    assert nominal.is_nominal and nominal.navigation() is None
    assert not d.is_nominal


def test_velocity_at_of_a_uniform_field_is_the_factor_formula_bit_for_bit():
    """The uniform field's fast path (the velocity itself, broadcast) equals the general
    ``factor * velocity`` for single points and arrays, and the turbulent field adds the
    same interpolated sample as its scalar ``velocity_xyz``."""
    rng = np.random.default_rng(4)
    v = rng.normal(0.0, 0.3, 3)
    field_ = CurrentField.uniform(v)
    for shape in [(3,), (5, 3), (2, 4, 3)]:
        P = rng.normal(0.0, 20.0, shape)
        ref = np.ones(shape[:-1])[..., None] * field_.velocity
        out = field_.velocity_at(P, 1.0)
        assert out.shape == shape and out.tobytes() == ref.tobytes()
    turb = TurbulentCurrent.around(field_, rng.normal(0.0, 0.1, (50, 3)), step=0.1)
    for t in rng.uniform(-1.0, 6.0, 20):
        p = rng.normal(0.0, 20.0, 3)
        assert turb.velocity_at(p, t).tolist() == list(turb.velocity_xyz(float(p[2]), t))
        assert field_.velocity_xyz(float(p[2]), t) == tuple(v.tolist())


def test_the_seen_state_is_the_estimate_with_the_heading_error_bit_for_bit():
    """``seen`` (true heading from the quaternion, the state built directly) equals the
    estimate of the state's own ``yaw`` with the quaternion turned by the error, and a
    state class with more fields keeps them (``dataclasses.replace``)."""
    import dataclasses

    from auvsim.control import VehicleState
    from auvsim.disturbances import yawed

    rng = np.random.default_rng(5)
    kw = dict(sigma=0.5, rate_hz=1.0, drift=0.05, heading_sigma_rad=0.02)
    nav_a = NavigationEstimate(np.random.default_rng(6), **kw)
    nav_b = NavigationEstimate(np.random.default_rng(6), **kw)
    for k in range(60):
        q = rng.normal(0.0, 1.0, 4)
        s = VehicleState(rng.normal(0.0, 10.0, 3), q, rng.normal(0.0, 0.3, 3),
                         rng.normal(0.0, 0.1, 3))
        t = 0.04 * k
        seen = nav_a.seen(t, s)
        pos, vel, yaw = nav_b.estimate(t, s.position, s.velocity, s.yaw)
        assert type(seen) is VehicleState
        assert seen.position.tobytes() == pos.tobytes()
        assert seen.velocity.tobytes() == vel.tobytes()
        assert seen.quaternion.tobytes() == yawed(s.quaternion, yaw - s.yaw).tobytes()
        assert seen.angular_velocity is s.angular_velocity

    @dataclasses.dataclass(frozen=True)
    class Tagged:
        position: np.ndarray
        quaternion: np.ndarray
        velocity: np.ndarray
        angular_velocity: np.ndarray
        tag: str = "x"

    seen = nav_a.seen(9.0, Tagged(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3),
                                  np.zeros(3), "kept"))
    assert type(seen) is Tagged and seen.tag == "kept"


def _estimates_three_at_a_time(seed, times, **kw):
    """The estimate with three normals drawn at each call (the definition), for
    comparison with the class's block draws."""
    rng = np.random.default_rng(seed)
    fix, t_last, ex, ey, out = -1, None, 0.0, 0.0, []
    for t in times:
        nx, ny, nh = rng.standard_normal(3).tolist()
        j = math.floor((t - 0.0) * kw["rate_hz"] + 1e-9)
        if j > fix:
            fix, ex, ey = j, kw["sigma"] * nx, kw["sigma"] * ny
        elif t_last is not None and t > t_last:
            w = kw["drift"] * math.sqrt(t - t_last)
            ex, ey = ex + w * nx, ey + w * ny
        t_last = t
        out.append((1.0 + ex, 2.0 + ey, -3.0, 0.5 + kw["heading_sigma_rad"] * nh))
    return out


def test_the_block_draws_are_the_three_at_a_time_draws_across_refills():
    kw = dict(sigma=0.3, rate_hz=1.0, drift=0.01, heading_sigma_rad=0.02)
    times = [k * 0.04 for k in range(2 * NavigationEstimate.BLOCK + 7)]
    times[100] = times[99]  # a repeated time: no drift step, the normals still taken
    nav = NavigationEstimate(np.random.default_rng(11), **kw)
    got = []
    for t in times:
        p, _, yaw = nav.estimate(t, [1.0, 2.0, -3.0], [0.0, 0.0, 0.0], 0.5)
        got.append((*p.tolist(), yaw))
    assert got == _estimates_three_at_a_time(11, times, **kw)
    assert nav.state[nav.S_NEXT] == 3 * 7  # two blocks used up, seven calls into a third
