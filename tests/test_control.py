"""Control: gain design (python-control), PID, thrust allocation, the controller.

The design and allocation tests use a fixture with the DESIGN.md §9 numbers and a
synthetic BlueROV2 Heavy layout (four horizontal thrusters at 45 deg at the CG height,
four vertical ones), so they check the method, not one model file; the MuJoCo tests at
the end fly the real model (auvsim.vehicle / auvsim.hydro).
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass, replace
from pathlib import Path

import control as ct
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from auvcommon.current import CurrentField
from auvsim.control import (
    PID,
    AxisModel,
    Controller,
    DesignTarget,
    PIDGains,
    ThrustAllocator,
    VehicleState,
    axis_models,
    closed_loop,
    design_gains,
    plant,
)
from auvsim.control.allocation import ThrustAllocation
from auvsim.control.design import _solve_point
from auvsim.control.pid import ANTI_WINDUP
from auvsim.frames import yaw_to_quat
from auvsim.guidance import Guidance, GuidanceMode, GuidanceOutput, GuidanceSettings
from auvsim.hydro import Hydrodynamics
from auvsim.vehicle import (
    VehicleNames,
    VehicleParams,
    load_model,
    thruster_matrix,
    vehicle_names,
)


@dataclass(frozen=True)
class Params:
    """The attributes of auvsim.vehicle.VehicleParams that control reads (DESIGN.md §9)."""

    mass: float = 13.5
    inertia: tuple = (0.26, 0.23, 0.37)
    added_mass: tuple = (6.36, 7.12, 18.68, 0.189, 0.135, 0.222)
    linear_damping: tuple = (13.7, 0.0, 33.0, 0.0, 0.8, 0.0)
    quadratic_damping: tuple = (141.0, 217.0, 190.0, 1.19, 0.47, 1.5)
    thrust_limits: tuple = (-40.0, 50.0)
    thruster_time_constant: float = 0.1
    net_buoyancy: float = 2.31


def heavy_matrix() -> np.ndarray:
    """6x8 thruster matrix of a Heavy layout: column = [direction; r x direction]."""
    pos = np.array([[0.14, -0.092, 0], [0.14, 0.092, 0], [-0.15, -0.092, 0], [-0.15, 0.092, 0],
                    [0.118, -0.215, 0.053], [0.118, 0.215, 0.053], [-0.118, -0.215, 0.053],
                    [-0.118, 0.215, 0.053]])
    d = np.array([[-1, -1, 0], [-1, 1, 0], [1, -1, 0], [1, 1, 0],
                  [0, 0, -1], [0, 0, -1], [0, 0, -1], [0, 0, -1]], dtype=float)
    d /= np.linalg.norm(d, axis=1)[:, None]
    return np.vstack([d.T, np.cross(pos, d).T])


PARAMS = Params()
B = heavy_matrix()


@pytest.fixture(scope="module")
def design():
    return design_gains(PARAMS)


@pytest.fixture(scope="module")
def allocator() -> ThrustAllocator:
    """The allocator of the synthetic layout with the published limits (stateless)."""
    return ThrustAllocator(B)


@pytest.fixture
def ctrl() -> Controller:
    """A fresh controller for the §9 numbers, still water assumed."""
    return Controller(PARAMS, B)


@pytest.fixture
def neutral_ctrl() -> Controller:
    """As ``ctrl`` for a neutrally buoyant vehicle: no heave trim in the wrench."""
    return Controller(replace(PARAMS, net_buoyancy=0.0), B)


# =======================================================================================
# layout


def test_runtime_modules_import_neither_python_control_nor_the_design():
    """axes, pid, allocation and controller run without the offline design's toolbox:
    no module-level import of python-control or of auvsim.control.design (the controller
    takes a finished design and only looks gains up)."""
    import auvsim.control

    root = Path(auvsim.control.__file__).parent
    for name in ("axes", "pid", "allocation", "controller"):
        tree = ast.parse((root / f"{name}.py").read_text())
        imported = [a.name for n in tree.body if isinstance(n, ast.Import) for a in n.names]
        imported += [n.module or "" for n in tree.body if isinstance(n, ast.ImportFrom)]
        assert imported, name
        for mod in imported:
            assert mod.split(".")[0] != "control", (name, mod)
            assert mod != "auvsim.control.design", (name, mod)


# =======================================================================================
# gain design


def test_axis_models_sum_rigid_body_and_added_mass():
    m = {a.name: a for a in axis_models(PARAMS)}
    assert m["surge"].inertia == pytest.approx(13.5 + 6.36)
    assert m["sway"].inertia == pytest.approx(13.5 + 7.12)
    assert m["heave"].inertia == pytest.approx(13.5 + 18.68)
    assert m["yaw"].inertia == pytest.approx(0.37 + 0.222)
    assert m["sway"].damping_at(0.0) == 0.0  # von Benzon: no linear sway damping
    assert m["surge"].damping_at(-0.5) == pytest.approx(13.7 + 2 * 141 * 0.5)


def test_every_axis_meets_the_phase_margin_over_the_envelope(design):
    """PM >= 45 deg at every schedule point and between them, with and without lag."""
    for a in design.axes:
        assert a.min_phase_margin_deg >= 45.0, a.name
        assert a.min_phase_margin_lag_deg >= 45.0, a.name
        for p in a.points:
            assert p.phase_margin_deg == pytest.approx(60.0, abs=1e-6)
            assert p.crossover == pytest.approx(a.crossover_target, rel=1e-6)
            assert p.kp > 0 and p.ki > 0 and p.kd >= 0


def test_placement_is_exact_at_the_crossover(design):
    """|C G| = 1 and arg C G = -120 deg at wc, evaluated by hand (no python-control)."""
    for a in design.axes:
        wc = a.crossover_target
        for p in a.points:
            s = 1j * wc
            C = p.kp + p.ki / s + p.kd * s / (p.tf * s + 1)
            G = 1.0 / (a.model.inertia * s * s + a.model.damping_at(p.speed) * s)
            assert abs(C * G) == pytest.approx(1.0, rel=1e-9)
            assert math.degrees(np.angle(C * G)) == pytest.approx(-120.0, abs=1e-7)


def test_design_tracks_the_vehicle_numbers():
    """Doubling the sway mass of the double integrator doubles all three gains."""
    heavier = replace(PARAMS, mass=2 * 13.5 + 7.12)  # sway: 2 (13.5 + 7.12)
    target = DesignTarget()
    base = _solve_point(axis_models(PARAMS)[1], 0.0, 1.0, target)
    double = _solve_point(axis_models(heavier)[1], 0.0, 1.0, target)
    assert double[:3] == pytest.approx(tuple(2 * g for g in base[:3]), rel=1e-12)
    assert double[3] == base[3]  # the filter time constant depends on wc only


def test_schedule_switches_to_pi_where_damping_gives_the_phase(design):
    """Kd falls linearly to 0 at the breakpoint; above it the design is a PI."""
    for name in ("surge", "sway", "heave"):
        pts = design.axis(name).points
        kinds = [p.structure for p in pts]
        assert kinds[0] == "PID" and kinds[-1] == "PI"
        switch = [p for p in pts if p.structure == "PID"][-1]
        assert switch.kd == pytest.approx(0.0, abs=1e-9)


def test_interpolated_gains_equal_a_fresh_design(design):
    """Gains are affine in the damping within a branch, so interpolation is exact."""
    target = design.target
    for i, a in enumerate(design.axes):
        for u in (0.02, 0.37, 1.1):
            kp, ki, kd = (float(x) for x in a.gains_at(u))
            ref = _solve_point(a.model, u, a.crossover_target, target)
            assert (kp, ki, kd) == pytest.approx(ref[:3], rel=1e-9, abs=1e-9), (a.name, u)
            g = design.gains(np.where(np.arange(4) == i, u, 0.0))
            assert (g.kp[i], g.ki[i], g.kd[i]) == pytest.approx((kp, ki, kd), rel=1e-12)


def test_step_figures_agree_with_python_control(design):
    """Reported overshoot, rise time and bandwidth are those of the closed loop."""
    a = design.axis("heave")
    p = a.points[0]
    T = closed_loop(a.model, 0.0, p.kp, p.ki, p.kd, p.tf)
    t = np.linspace(0.0, 40.0, 40001)
    _, y = ct.step_response(T, t)
    assert y.max() - 1.0 == pytest.approx(p.overshoot_pct / 100.0, abs=2e-3)
    i10, i90 = np.argmax(y >= 0.1), np.argmax(y >= 0.9)
    assert t[i90] - t[i10] == pytest.approx(p.rise_time_s, abs=0.03)
    mag = abs(T(1j * p.bandwidth))
    assert 20 * math.log10(mag) == pytest.approx(-3.0, abs=0.05)


def test_design_target_rejects_bad_numbers():
    with pytest.raises(ValueError, match="phase_margin_deg"):
        DesignTarget(phase_margin_deg=95.0)
    with pytest.raises(ValueError, match="crossover"):
        DesignTarget(crossover=(1.0, 1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="speeds must start at 0"):
        DesignTarget(speeds=(0.1, 0.5))


# =======================================================================================
# PID


def _gains(kp, ki, kd, tf=0.1):
    return PIDGains(np.array([kp]), np.array([ki]), np.array([kd]), np.array([tf]))


def _loop(pid: PID, model: AxisModel, setpoint: float, n: int) -> np.ndarray:
    """Outputs y_k of ``pid`` closing the loop around the zero-order-hold sampled plant
    of ``model`` (at the PID's dt), from rest, for a constant ``setpoint``."""
    sysd = ct.ss(ct.c2d(plant(model, 0.0), pid.dt, "zoh"))
    A, Bm, C = np.asarray(sysd.A), np.asarray(sysd.B), np.asarray(sysd.C)
    x = np.zeros((A.shape[0], 1))
    ys = np.empty(n)
    for k in range(n):
        y = float((C @ x)[0, 0])
        ys[k] = y
        x = A @ x + Bm * float(pid.update(np.array([setpoint]), np.array([y]))[0])
    return ys


def test_discrete_pid_matches_its_transfer_function():
    """The PID in a loop with a ZOH plant equals python-control's discrete closed loop."""
    dt, kp, ki, kd, tf = 0.02, 20.0, 4.0, 15.0, 0.1
    model = AxisModel("surge", 19.86, 13.7, 0.0)
    n = 600
    y_sim = _loop(PID(_gains(kp, ki, kd, tf), dt), model, 1.0, n)
    z = ct.tf([1.0, 0.0], [1.0], dt)
    a = math.exp(-dt / tf)
    C_pi = kp + ki * dt / (z - 1)
    C_full = C_pi + kd * (1 - a) / dt * (z - 1) / (z - a)
    Gd = ct.ss(ct.c2d(plant(model, 0.0), dt, "zoh"))
    T = ct.feedback(Gd, ct.ss(C_full)) * ct.ss(C_pi)  # state space: no tf cancellation
    _, y_tf = ct.step_response(T, np.arange(n) * dt)
    assert np.max(np.abs(y_sim - y_tf)) < 1e-9


def test_discrete_pid_realises_the_continuous_design(design):
    """At 50 Hz the sampled loop's rise time is the continuous design's within 3 %."""
    a = design.axis("surge")
    p = a.points[0]
    dt = design.sample_time
    ys = _loop(PID(_gains(p.kp, p.ki, p.kd, p.tf), dt), a.model, 1.0, 1500)
    t = np.arange(ys.size) * dt
    rise = t[np.argmax(ys >= 0.9)] - t[np.argmax(ys >= 0.1)]
    assert rise == pytest.approx(p.rise_time_s, rel=0.03)
    assert ys.max() - 1 == pytest.approx(p.overshoot_pct / 100, abs=0.03)


def test_back_calculation_holds_the_integral_at_its_closed_form():
    """Saturated with constant error e: I -> u_max + Tt Ki e - Kp e, Tt = sqrt(Ti Td)."""
    kp, ki, kd, e, u_max = 10.0, 2.0, 5.0, 3.0, 20.0
    pid = PID(_gains(kp, ki, kd), 0.02, lower=-u_max, upper=u_max)
    for _ in range(5000):
        u = pid.step(np.array([e]), np.array([0.0]))
    tt = math.sqrt((kp / ki) * (kd / kp))
    assert float(u[0]) == u_max
    assert float(pid.integral[0]) == pytest.approx(u_max + tt * ki * e - kp * e, rel=1e-9)


def test_without_anti_windup_the_integral_grows_without_bound():
    pid = PID(_gains(10.0, 2.0, 5.0), 0.02, lower=-20.0, upper=20.0, anti_windup="none")
    for _ in range(5000):
        pid.step(np.array([3.0]), np.array([0.0]))
    assert float(pid.integral[0]) == pytest.approx(5000 * 0.02 * 2.0 * 3.0, rel=1e-12)


def test_clamping_stops_integrating_while_saturated():
    pid = PID(_gains(10.0, 2.0, 0.0), 0.02, lower=-20.0, upper=20.0, anti_windup="clamping")
    pid.step(np.array([1.0]), np.array([0.0]))  # 10 N: not saturated, integrates
    i1 = float(pid.integral[0])
    assert i1 == pytest.approx(0.02 * 2.0)
    for _ in range(100):  # 30 N wanted: saturated, error pushes further: frozen
        pid.step(np.array([3.0]), np.array([0.0]))
    assert float(pid.integral[0]) == i1
    pid.step(np.array([-1.0]), np.array([0.0]))  # error reverses: integrates again
    assert float(pid.integral[0]) == pytest.approx(i1 - 0.02 * 2.0)


def test_anti_windup_cuts_the_overshoot_after_saturation():
    """A large step into a saturated actuator: back-calculation overshoots far less."""
    model = AxisModel("sway", 20.62, 0.0, 0.0)
    peaks = {}
    for mode in ("back-calculation", "none"):
        pid = PID(_gains(8.4, 1.05, 19.1), 0.02, lower=-10.0, upper=10.0, anti_windup=mode)
        peaks[mode] = _loop(pid, model, 5.0, 4000).max() - 5.0
    assert peaks["back-calculation"] < 0.5 * peaks["none"]


def test_derivative_on_measurement_is_first_order_filtered():
    """Ramp y = v t: D = -Kd v (1 - a^k), a = exp(-dt/Tf); no kick on a setpoint step."""
    dt, kd, tf, v = 0.02, 4.0, 0.1, 0.5
    pid = PID(_gains(0.0, 0.0, kd, tf), dt)
    a = math.exp(-dt / tf)
    out = [float(pid.update(np.array([7.0]), np.array([v * k * dt]))[0]) for k in range(50)]
    expected = [0.0] + [-kd * v * (1 - a**k) for k in range(1, 50)]
    assert out == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_integral_is_world_fixed_when_the_frame_turns():
    pid = PID(PIDGains(*(np.ones(4) for _ in range(3)), np.full(4, 0.1)), 0.02)
    pid.integral[:] = [3.0, 0.0, 1.0, 0.5]
    pid.rotate_xy(math.pi / 2)  # vehicle turned left 90 deg: world +x is now body -y
    assert pid.integral == pytest.approx([0.0, -3.0, 1.0, 0.5], abs=1e-12)


@pytest.mark.parametrize("mode", ANTI_WINDUP)
def test_float_pid_sample_is_the_array_sample_bit_for_bit(mode):
    """The controller's float path (schedule, compute_floats, commit_floats) gives the same
    bits as compute/commit on arrays: outputs, integral and filter state, through
    saturation, gain changes (PI, PID, Kp = 0) and frame turns."""
    rng = np.random.default_rng(7)
    tf = np.array([0.05, 0.1, 0.2, 0.07])
    lo, hi = np.array([-5.0, -6.0, -7.0, -3.0]), np.array([8.0, 6.0, 9.0, 2.0])
    g0 = PIDGains(np.ones(4), np.ones(4), np.ones(4), tf)
    a = PID(g0, 0.04, lower=lo, upper=hi, anti_windup=mode)
    b = PID(g0, 0.04, lower=lo, upper=hi, anti_windup=mode)
    saturated = 0
    for k in range(300):
        on = rng.random((3, 4)) > np.array([[0.1], [0.2], [0.5]])
        kp, ki, kd = rng.uniform(0.0, 10.0, (3, 4)) * on
        a.gains = PIDGains(kp, ki, kd, tf)
        b.schedule(kp.tolist(), ki.tolist(), kd.tolist())
        e, r, ff = rng.normal(0.0, 3.0, (3, 4))
        ua = a.compute(e, r, ff)
        ub = b.compute_floats(e.tolist(), r.tolist(), ff.tolist())
        scale = min(1.0, float(rng.uniform(0.3, 1.5)))
        a.commit(scale * ua)
        b.commit_floats([scale * x for x in ub])
        if k % 50 == 7:
            a.rotate_xy(0.3)
            b.rotate_xy(0.3)
        assert ua.tobytes() == np.array(ub).tobytes()
        saturated += int(np.any((ua == lo) | (ua == hi)))
        assert a.integral.tobytes() == b.integral.tobytes()
        assert a.filtered_rate.tobytes() == b.filtered_rate.tobytes()
    assert b.gains.kp.tobytes() == a.gains.kp.tobytes()
    assert saturated > 30  # the limits and the anti-windup were exercised


def test_pid_rejects_bad_configuration():
    with pytest.raises(ValueError, match="anti_windup"):
        PID(_gains(1, 1, 1), 0.02, anti_windup="magic")
    with pytest.raises(ValueError, match="lower < upper"):
        PID(_gains(1, 1, 1), 0.02, lower=5.0, upper=5.0)
    with pytest.raises(ValueError, match="tf must be > 0"):
        _gains(1, 1, 1, tf=0.0)


def _gain(top: float) -> st.SearchStrategy[float]:
    """0 (the term off) or a gain in [1e-3, top]."""
    return st.one_of(st.just(0.0), st.floats(1e-3, top))


@settings(deadline=None, max_examples=60)
@given(kp=_gain(100.0), ki=_gain(50.0), kd=_gain(50.0),
       tf=st.floats(0.01, 1.0), dt=st.floats(0.005, 0.1), lo=st.floats(-100.0, -0.1),
       hi=st.floats(0.1, 100.0), e_max=st.floats(0.0, 50.0), r_max=st.floats(0.0, 50.0),
       ff_max=st.floats(0.0, 50.0), bias=st.floats(-1.0, 1.0), seed=st.integers(0, 2**32),
       mode=st.sampled_from(["back-calculation", "clamping"]))
def test_anti_windup_bounds_the_integral_for_any_bounded_error(
        kp, ki, kd, tf, dt, lo, hi, e_max, r_max, ff_max, bias, seed, mode):
    """No windup: whatever the error sequence (|e| <= E, |rate error| <= R, |ff| <= F), the
    output stays within the limits and the integral within
    ``L + F + Kp E + Kd R + dt Ki E / k`` (L the larger limit; k = dt/Tt, at most 1, for
    back-calculation; k = 1 for clamping). Without anti-windup a steady error grows the
    integral past any bound (test above)."""
    pid = PID(_gains(kp, ki, kd, tf), dt, lower=lo, upper=hi, anti_windup=mode)
    k = 1.0
    if mode == "back-calculation" and ki > 0:
        tt = math.sqrt(kd / ki) if kd > 0 else (kp / ki if kp > 0 else 0.0)
        k = min(dt / tt, 1.0) if tt > 0 else 1.0
    bound = max(-lo, hi) + ff_max + kp * e_max + kd * r_max + (dt * ki * e_max / k
                                                               if ki > 0 else 0.0)
    rng = np.random.default_rng(seed)
    # a steady push (``bias``) plus noise: long saturated stretches as well as reversals
    e = e_max * np.clip(bias + 0.5 * rng.standard_normal(150), -1.0, 1.0)
    r = r_max * rng.uniform(-1.0, 1.0, 150)
    ff = ff_max * rng.uniform(-1.0, 1.0, 150)
    for ek, rk, fk in zip(e, r, ff, strict=True):
        u = float(pid.step(np.array([ek]), np.array([rk]), np.array([fk]))[0])
        assert lo <= u <= hi
        assert abs(float(pid.integral[0])) <= bound * (1.0 + 1e-9) + 1e-9


# =======================================================================================
# thrust allocation


def test_allocation_is_exact_when_unsaturated(allocator):
    rng = np.random.default_rng(5)
    for w in rng.normal(0.0, [10, 10, 10, 0.5, 0.5, 1.0], size=(50, 6)):
        r = allocator.allocate(w)
        assert r.scale == 1.0 and not r.saturated
        assert r.wrench == pytest.approx(w, abs=1e-10)
        assert np.allclose(B @ r.thrust, w, atol=1e-10)
        # the minimum-norm solution: no component in B's null space
        null = np.linalg.svd(B)[2][6:]
        assert np.abs(null @ r.thrust).max() < 1e-10


def test_saturated_allocation_keeps_the_wrench_direction(allocator):
    rng = np.random.default_rng(6)
    for w in rng.normal(0.0, [200, 200, 300, 10, 10, 40], size=(50, 6)):
        r = allocator.allocate(w)
        assert r.saturated
        assert np.all(r.thrust >= -40 - 1e-9) and np.all(r.thrust <= 50 + 1e-9)
        assert min(abs(r.thrust.min() + 40), abs(r.thrust.max() - 50)) < 1e-9
        assert r.wrench == pytest.approx(r.scale * w, abs=1e-9)
        cos = r.wrench @ w / (np.linalg.norm(r.wrench) * np.linalg.norm(w))
        assert cos == pytest.approx(1.0, abs=1e-12)


_unit = st.floats(-1.0, 1.0, allow_nan=False)
directions = st.tuples(*[_unit] * 6).map(np.array).filter(lambda d: np.abs(d).max() > 1e-3)
thrust_limits = st.tuples(st.floats(-100.0, -1.0), st.floats(1.0, 100.0))


def _reach(d: np.ndarray, lo: float, hi: float) -> float:
    """Largest s for which the minimum-norm thrusts of the wrench s d (``lstsq``, not the
    allocator's pseudo-inverse) are inside [lo, hi]."""
    u = np.linalg.lstsq(B, d, rcond=None)[0].tolist()
    return min(hi / x if x > 0 else lo / x for x in u if x != 0.0)


def _within(r: ThrustAllocation, lo: float, hi: float) -> bool:
    return bool(np.all(r.thrust >= lo - 1e-9) and np.all(r.thrust <= hi + 1e-9))


@settings(deadline=None, max_examples=100)
@given(directions, st.floats(0.0, 0.999), thrust_limits)
def test_allocation_property_inside_the_limits_is_exact(d, fraction, limits):
    """A wrench the thrusters can make unsaturated is made exactly: B u = tau to 1e-9."""
    lo, hi = limits
    w = fraction * _reach(d, lo, hi) * d
    r = ThrustAllocator(B, limits).allocate(w)
    assert r.scale == 1.0 and not r.saturated
    assert np.abs(B @ r.thrust - w).max() < 1e-9
    assert np.abs(r.wrench - w).max() < 1e-9
    assert _within(r, lo, hi)


@settings(deadline=None, max_examples=100)
@given(directions, st.floats(1.001, 1e3), thrust_limits)
def test_allocation_property_outside_the_limits_scales_along_the_request(d, excess, limits):
    """Beyond the limits the achieved wrench is the request scaled along its own direction,
    by exactly the factor that puts the most loaded thruster at its limit."""
    lo, hi = limits
    w = excess * _reach(d, lo, hi) * d
    r = ThrustAllocator(B, limits).allocate(w)
    assert 0.0 < r.scale <= 1.0 and r.saturated
    assert r.scale == pytest.approx(1.0 / excess, rel=1e-9)
    assert np.abs(B @ r.thrust - r.scale * w).max() < 1e-9  # parallel to the request
    assert r.wrench @ w > 0.0
    assert _within(r, lo, hi)
    assert min(np.abs(r.thrust - lo).min(), np.abs(r.thrust - hi).min()) < 1e-9 * max(-lo, hi)


def test_asymmetric_limits_give_the_published_maxima(allocator):
    """Surge: 4 x 40 N reverse at 45 deg = 113.1 N; heave: 160 N up, 200 N down."""
    lim = allocator.axis_limits()
    assert lim[0] == pytest.approx([-4 * 40 / math.sqrt(2), 4 * 40 / math.sqrt(2)])
    assert lim[2] == pytest.approx([-200.0, 160.0])


def test_allocation_batch_matches_single(allocator):
    W = np.random.default_rng(7).normal(0.0, 80.0, size=(20, 6))
    U, s = allocator.allocate_many(W)
    for w, u, sk in zip(W, U, s, strict=True):
        r = allocator.allocate(w)
        assert u == pytest.approx(r.thrust, abs=1e-12) and sk == pytest.approx(r.scale)


def test_allocator_rejects_an_underactuated_layout():
    flat = B.copy()
    flat[5] = 0.0  # no thruster makes a yaw moment
    with pytest.raises(ValueError, match="rank 5"):
        ThrustAllocator(flat)
    with pytest.raises(ValueError, match="reverse < 0"):
        ThrustAllocator(B, (10.0, 50.0))


# =======================================================================================
# controller


def _state(p=(0.0, 0.0, -5.0), yaw=0.0, v=(0.0, 0.0, 0.0), r=0.0):
    return VehicleState(np.array(p, float), np.array(yaw_to_quat(yaw)), np.array(v, float),
                        np.array([0.0, 0.0, r]))


def _ref(p=(0.0, 0.0, -5.0), v=(0.0, 0.0, 0.0), yaw=0.0):
    return GuidanceOutput(np.array(p, float), np.array(v, float), yaw, 0.0,
                          GuidanceMode.HOLD, 0, 0.0, 0.0, 0.0)


def test_controller_at_rest_on_the_reference_trims_the_buoyancy(ctrl):
    out = ctrl.update(0.0, _state(), _ref())
    assert out.wrench == pytest.approx([0, 0, -PARAMS.net_buoyancy, 0, 0, 0], abs=1e-12)
    assert B @ out.thrust == pytest.approx(out.wrench, abs=1e-10)


def test_controller_feeds_forward_the_damping_through_the_water(neutral_ctrl):
    """Cruising on the reference in still water: surge thrust = d_l u + d_q u^2."""
    out = neutral_ctrl.update(0.0, _state(v=(0.5, 0, 0)), _ref(v=(0.5, 0, 0)))
    assert out.applied[0] == pytest.approx(13.7 * 0.5 + 141 * 0.25, rel=1e-12)
    # a 0.2 m/s current from the left (+y, vehicle heading +x) known to the controller
    ctrl = Controller(replace(PARAMS, net_buoyancy=0.0), B,
                      current=CurrentField.uniform([0, 0.2, 0]))
    out = ctrl.update(0.0, _state(v=(0.5, 0, 0)), _ref(v=(0.5, 0, 0)))
    assert out.applied[1] == pytest.approx(-217 * 0.04, rel=1e-12)


def test_controller_turns_world_errors_into_body_forces(neutral_ctrl):
    """Heading north (+y) with the reference 1 m east: the push is to the body's right."""
    out = neutral_ctrl.update(0.0, _state(yaw=math.pi / 2),
                              _ref(p=(1.0, 0, -5), yaw=math.pi / 2))
    kp = neutral_ctrl.design.axis("sway").points[0].kp
    assert out.wrench[:3] == pytest.approx([0.0, -kp, 0.0], abs=1e-9)


def test_controller_holds_its_output_between_samples(ctrl):
    first = ctrl.update(0.0, _state(), _ref(p=(1, 0, -5)))
    for t in (0.005, 0.01, 0.015):
        assert ctrl.update(t, _state(p=(0.5, 0, -5)), _ref(p=(1, 0, -5))) is first
    assert ctrl.update(0.02, _state(p=(0.5, 0, -5)), _ref(p=(1, 0, -5))) is not first


def _planar_run(current, known, T=60.0, estimate=False, W=None, after=10.0):
    """A level 4-DOF vehicle (surge, sway, heave, yaw) with the §9 damping vs current.

    Returns the distance to the path ``W`` (default: 20 m due east) after ``after`` s
    of transit, the guidance and the controller.
    """
    W = np.array([[0.0, 0.0, -10.0], [20.0, 0.0, -10.0]]) if W is None else W
    field = CurrentField.uniform(current) if known else None
    g = Guidance(W, [], settings=GuidanceSettings(), current=field)
    ctrl = Controller(PARAMS, B, current=field,
                      estimate_current=estimate)
    M = np.array([19.86, 20.62, 32.18, 0.592])
    dl, dq = np.array([13.7, 0, 33, 0]), np.array([141.0, 217, 190, 1.5])
    p, v, psi, r, thr = W[0].copy(), np.zeros(3), 0.0, 0.0, np.zeros(8)
    h, xte, t, n = 0.005, [], 0.0, 0
    lag = 1 - math.exp(-h / PARAMS.thruster_time_constant)
    while t < T and not g.done:
        if n % 4 == 0:
            st = _state(p, psi, v, r)
            ref = g.update(t, p, v, psi)
            u = ctrl.update(t, st, ref).thrust
            if t > after and ref.mode == GuidanceMode.TRANSIT:
                xte.append(ref.cross_track_error)
        thr += (u - thr) * lag
        w = B @ thr
        c, s = math.cos(psi), math.sin(psi)
        Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        nu = np.r_[Rz.T @ (v - current), r]
        F = np.array([w[0], w[1], w[2], w[5]]) - dl * nu - dq * np.abs(nu) * nu
        F[2] += PARAMS.net_buoyancy
        a = F / M
        v = v + h * (Rz @ a[:3])
        r += h * a[3]
        p = p + h * v
        psi += h * r
        t += h
        n += 1
    return np.array(xte), g, ctrl


def test_tracks_the_path_in_a_cross_current():
    """0.2 m/s across the path, known to guidance and controller: crabs, stays on the line."""
    xte, g, _ = _planar_run(np.array([0.0, 0.2, 0.0]), known=True)
    assert xte.size > 100 and g.done
    assert xte.max() < 0.05


def test_an_unknown_current_is_absorbed_by_the_integrators():
    """Told nothing of the current, the vehicle is pushed off at first, then the
    world-fixed integral brings it back (with the hover Kp of 8.4 N/m alone, the 8.7 N of
    drag would hold it 1 m downstream)."""
    xte, g, _ = _planar_run(np.array([0.0, 0.2, 0.0]), known=False)
    assert g.done
    assert xte.max() < 0.6
    assert xte[-xte.size // 10:].max() < 0.2


def test_an_unknown_current_is_learned_from_the_force_balance():
    """With estimate_current the controller finds the 0.2 m/s current on a path that
    turns through it (east, north, west) and then tracks as if it had been told."""
    current = np.array([0.0, 0.2, 0.0])
    W = np.array([[0.0, 0.0, -10.0], [20.0, 0.0, -10.0], [20.0, 15.0, -10.0],
                  [0.0, 15.0, -10.0]])
    xte, g, ctrl = _planar_run(current, known=False, estimate=True, W=W, T=150.0,
                               after=30.0)
    assert g.done
    assert ctrl.current_estimate == pytest.approx(current, abs=0.005)
    assert xte.max() < 0.1  # the two 90 deg corners; 0.108 m when told the current
    plain, _, _ = _planar_run(current, known=False, W=W, T=150.0, after=30.0)
    assert plain.max() > 3 * xte.max()  # the integrators alone do much worse
    with pytest.raises(ValueError, match="estimate_time_constant"):
        Controller(PARAMS, B, estimate_current=True, estimate_time_constant=0.0)


# =======================================================================================
# the MuJoCo vehicle


@dataclass(frozen=True)
class Vehicle:
    """The MuJoCo vehicle alone: model, parameters, hydrodynamics, names, thruster matrix."""

    model: mujoco.MjModel
    params: VehicleParams
    hydro: Hydrodynamics
    names: VehicleNames
    B: np.ndarray


@pytest.fixture(scope="module")
def vehicle() -> Vehicle:
    """Built once per module; each flight makes its own MjData and Controller."""
    model = load_model()
    params = VehicleParams.from_model(model)
    return Vehicle(model, params, Hydrodynamics(model, params=params), vehicle_names(model),
                   thruster_matrix(model))


def _mujoco_step(vehicle: Vehicle, axis: int, step: float, settle: float = 3.0,
                 T: float = 12.0):
    model, params, hydro, names = vehicle.model, vehicle.params, vehicle.hydro, vehicle.names
    ctrl = Controller(params, vehicle.B)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    qa, da = names.qpos_adr, names.dof_adr
    acts = list(names.thruster_actuators)
    n_sub = int(round(ctrl.period / model.opt.timestep))
    p0 = data.qpos[qa : qa + 3].copy()
    hold, stepped = _ref(p0), _ref(p0 + step * np.eye(3)[axis])
    ts, ys = [], []
    while data.time < settle + T:
        state = VehicleState.from_qpos_qvel(data.qpos[qa : qa + 7], data.qvel[da : da + 6])
        data.ctrl[acts] = ctrl.update(data.time, state,
                                      hold if data.time < settle else stepped).thrust
        if data.time >= settle:
            ts.append(data.time - settle)
            ys.append((data.qpos[qa + axis] - p0[axis]) / step)
        hydro.step(data, n_sub)
    return np.array(ts), np.array(ys), ctrl, params


def _rise(t: np.ndarray, y: np.ndarray) -> float:
    def cross(level: float) -> float:
        i = int(np.argmax(y >= level))
        return float(t[i - 1] + (level - y[i - 1]) * (t[i] - t[i - 1]) / (y[i] - y[i - 1]))

    return cross(0.9) - cross(0.1)


@pytest.mark.parametrize("axis,name", [(0, "surge"), (2, "heave")])
def test_mujoco_step_response_matches_the_linear_design(vehicle, axis, name):
    """A 2 cm step (where the quadratic damping is small): rise time within 10 %.

    The linear reference is the designed loop with the model's thruster lag and the
    half-sample delay of the 50 Hz zero-order hold (``closed_loop(lag=, delay=)``).
    """
    t, y, ctrl, params = _mujoco_step(vehicle, axis, 0.02)
    a = ctrl.design.axis(name)
    p = a.points[0]
    T = closed_loop(a.model, 0.0, p.kp, p.ki, p.kd, p.tf,
                    lag=params.thruster_time_constant, delay=0.5 * ctrl.period)
    tt = np.linspace(0.0, 12.0, 12001)
    _, y_lin = ct.step_response(T, tt)
    assert _rise(t, y) == pytest.approx(_rise(tt, y_lin), rel=0.10)
    assert y.max() - 1 == pytest.approx(y_lin.max() - 1, abs=0.05)
    assert y[-1] == pytest.approx(1.0, abs=0.05)
