"""T200 thrusters from Blue Robotics' published table: dead-band, limits, inverse, power, speed."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from auvsim.control.allocation import ThrustAllocator
from auvsim.hydro import Hydrodynamics
from auvsim.runner import battery_figures
from auvsim.thrusters import KGF, NEUTRAL_PWM, SMALL, t200, t200_curve
from auvsim.vehicle import VehicleParams, load_model, thruster_matrix

C16 = t200_curve(16.0)  # a published voltage: every number below is a table entry


def test_the_table_is_the_published_one() -> None:
    table = t200()
    assert table.voltages.tolist() == [10.0, 12.0, 14.0, 16.0, 18.0, 20.0]
    assert table.pwm.tolist() == list(range(1100, 1901, 4))
    # Blue Robotics' 16 V sheet: 5.25 kgf / 23.83 A at 1900 us, -4.07 kgf / 24.30 A at 1100
    assert C16.limits == pytest.approx((-4.07 * KGF, 5.25 * KGF), rel=1e-12)
    assert C16.current_at(1900.0) == pytest.approx(23.83)
    assert C16.current_at(1100.0) == pytest.approx(24.30)


def test_dead_band_makes_no_thrust_and_loses_small_commands() -> None:
    assert C16.dead_band == (1472.0, 1528.0)  # the published zero samples at 16 V
    band = np.arange(1472.0, 1529.0, 1.0)
    assert np.all(C16.thrust(band) == 0.0) and np.all(C16.current_at(band) == 0.0)
    f_min = C16.forward.min_thrust  # 0.04 kgf at 1532 us
    assert f_min == pytest.approx(0.04 * KGF)
    assert float(C16.pwm_for(0.0)) == NEUTRAL_PWM
    assert float(C16.delivered(0.4 * f_min)) == 0.0  # below half the first sample: lost
    assert float(C16.delivered(0.6 * f_min)) == pytest.approx(f_min)  # rounded up
    assert float(C16.delivered(-0.4 * C16.reverse.min_thrust)) == 0.0


def test_inverse_curve_is_exact_and_monotone_outside_the_dead_band() -> None:
    lo, hi = C16.limits
    f = np.concatenate([np.linspace(C16.forward.min_thrust, hi, 400),
                        -np.linspace(C16.reverse.min_thrust, -lo, 400)])
    assert np.allclose(C16.delivered(f), f, rtol=1e-12, atol=1e-12)
    pwm = C16.pwm_for(np.linspace(lo, hi, 2001))
    assert np.all(np.diff(pwm) >= 0.0) and pwm.min() == 1100.0 and pwm.max() == 1900.0
    assert C16.delivered(2 * hi) == pytest.approx(hi)
    assert C16.delivered(2 * lo) == pytest.approx(lo)


def test_the_per_update_float_path_is_the_array_path_bit_for_bit() -> None:
    """Up to SMALL thrusts at a time (the allocator's and the monitor's eight) go through
    float lookups; they give the array form's bits for random and edge inputs: the
    published samples, half the first ones, the dead-band, beyond the limits, inf, NaN."""
    rng = np.random.default_rng(3)
    for c in (C16, t200_curve(14.8)):
        lo, hi = c.limits
        f = np.concatenate([rng.uniform(1.2 * lo, 1.2 * hi, 3000), rng.uniform(-1, 1, 600),
                            c.forward.thrust, -c.reverse.thrust, 0.5 * c.forward.thrust[:4],
                            -0.5 * c.reverse.thrust[:4], [0.0, -0.0, np.inf, -np.inf,
                                                          np.nan, lo, hi]])
        p = np.concatenate([rng.uniform(1050.0, 1950.0, 3000), c.pwm,
                            np.arange(1440.0, 1560.0, 0.5), [1500.0, np.nan, np.inf, -np.inf]])
        for fn, x in ((c.pwm_for, f), (c.delivered, f), (c.current_for_thrust, f),
                      (c.thrust, p), (c.current_at, p)):
            assert x.size > SMALL  # the whole array takes the array path
            parts = np.concatenate([fn(x[i : i + 8]) for i in range(0, x.size, 8)])
            assert parts.tobytes() == fn(x).tobytes(), fn.__name__
        cmd = [c.command(f[i : i + 8]) for i in range(0, f.size, 8)]
        assert np.concatenate([k[0] for k in cmd]).tobytes() == c.pwm_for(f).tobytes()
        assert np.concatenate([k[1] for k in cmd]).tobytes() == c.delivered(f).tobytes()


def test_limits_between_published_voltages_are_linear_and_asymmetric() -> None:
    c = t200_curve(14.8)  # the BlueROV2 battery's nominal voltage: 0.6 x 14 V + 0.4 x 16 V
    rev = (0.6 * 3.52 + 0.4 * 4.07) * KGF
    fwd = (0.6 * 4.52 + 0.4 * 5.25) * KGF
    assert c.limits == pytest.approx((-rev, fwd), rel=1e-12)
    assert fwd / rev == pytest.approx(1.287, abs=1e-3)  # forward is the stronger direction
    with pytest.raises(ValueError, match="10-20 V"):
        t200_curve(24.0)


def test_allocator_commands_pwm_through_the_curve_and_hover_power() -> None:
    model = load_model()
    params = VehicleParams.from_model(model)
    alloc = ThrustAllocator(thruster_matrix(model), curve=C16)
    # hover in still water: the four verticals push the +2.31 N net buoyancy down
    a = alloc.allocate(np.array([0.0, 0.0, -params.net_buoyancy, 0.0, 0.0, 0.0]))
    each = params.net_buoyancy / 4.0  # 0.578 N = 0.0589 kgf: between 1536 us and 1540 us
    assert a.thrust[4:] == pytest.approx([each] * 4, rel=1e-9)
    assert np.all(a.pwm[:4] == NEUTRAL_PWM) and np.all((a.pwm[4:] > 1536) & (a.pwm[4:] < 1540))
    # the published current there is 0.05 A on both samples: 4 x 16 V x 0.05 A = 3.2 W
    assert float(C16.power(a.thrust).sum()) == pytest.approx(3.2, rel=1e-9)


def test_full_surge_power_is_the_published_current_draw() -> None:
    model = load_model()
    alloc = ThrustAllocator(thruster_matrix(model), curve=C16)
    a = alloc.allocate(np.array([1e4, 0.0, 0.0, 0.0, 0.0, 0.0]))
    # reverse is the weaker side: T1 and T2 sit at 1100 us (4.07 kgf, 24.30 A), T3 and T4
    # give the same 4.07 kgf forward, between the 1832 (4.06 kgf, 15.40 A) and 1836 us
    # (4.15 kgf, 15.86 A) samples
    assert a.pwm[:2] == pytest.approx([1100.0, 1100.0])
    i_fwd = 15.40 + (4.07 - 4.06) / (4.15 - 4.06) * (15.86 - 15.40)
    expected = 16.0 * (2 * 24.30 + 2 * i_fwd)
    assert float(C16.power(a.thrust[:4]).sum()) == pytest.approx(expected, rel=1e-9)
    x = 4 * 4.07 * KGF / math.sqrt(2.0)
    assert a.wrench[0] == pytest.approx(x, rel=1e-9)
    # the verticals hold the pitch of surge 1.1 cm below the CG: 0.011 X over 4 x 0.118 m
    assert np.abs(a.thrust[4:]) == pytest.approx([0.011 * x / (4 * 0.118)] * 4, rel=1e-9)
    assert a.wrench[3:] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)


def test_steady_surge_speed_at_a_given_pwm() -> None:
    """1700 us forward on T3/T4, 1300 us reverse on T1/T2: X = sqrt(2) (F(1700) + |F(1300)|)."""
    model = load_model("scene.xml")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.qpos[2] = -5.0
    hydro = Hydrodynamics(model)
    pwm = np.array([1300.0, 1300.0, 1700.0, 1700.0, 1500, 1500, 1500, 1500])
    thrust = C16.thrust(pwm)
    assert thrust[2] == pytest.approx(1.82 * KGF) and thrust[0] == pytest.approx(-1.44 * KGF)
    data.ctrl[:] = thrust
    # the verticals hold the net buoyancy, and the pitch moment of the horizontals (1.1 cm
    # below the CG), so that the vehicle stays level at its depth
    T = thruster_matrix(model)
    moment = T[:, :4] @ thrust[:4]
    need = np.array([-hydro.params.net_buoyancy, -moment[3], -moment[4]])
    data.ctrl[4:] = np.linalg.pinv(T[2:5, 4:]) @ need
    hydro.step(data, int(4.0 / model.opt.timestep))
    R = data.xmat[model.body("bluerov2").id].reshape(3, 3)
    u = float((R.T @ data.qvel[:3])[0])
    x = math.sqrt(2.0) * (1.82 + 1.44) * KGF
    assert u == pytest.approx(hydro.params.steady_speed(0, x), rel=2e-3)


def test_battery_figures_closed_form() -> None:
    wh = 14.8 * 18.0
    f = battery_figures(100.0 * 3600.0, 3600.0, wh, 0.2)  # 100 Wh in one hour
    assert f["battery_fraction_used"] == pytest.approx(100.0 / wh)
    # the rest above the reserve, 0.8 x 266.4 - 100 = 113.12 Wh, at 100 W: 1.1312 h
    assert f["endurance_left_s"] == pytest.approx((0.8 * wh - 100.0) / 100.0 * 3600.0)
    assert not f["battery_below_reserve"]
    g = battery_figures(0.85 * wh * 3600.0, 3600.0, wh, 0.2)
    assert g["battery_below_reserve"] and g["endurance_left_s"] == 0.0
