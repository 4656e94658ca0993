"""Physical invariants of the simulated vehicle against Fossen's model, tolerances stated.

Every test runs the MuJoCo vehicle (``models/bluerov2_heavy/scene.xml``: 10 m of water)
with :class:`auvsim.hydro.Hydrodynamics` and compares with an analytic or 1-DOF
prediction from the same :class:`VehicleParams`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvcommon.current import CurrentField
from auvsim.hydro import Hydrodynamics
from auvsim.vehicle import VehicleParams, load_model, set_net_buoyancy, thruster_matrix

DT = 0.005


def _setup(net_buoyancy: float | None = None, current: CurrentField | None = None,
           depth: float = 5.0):
    model = load_model("scene.xml")
    if net_buoyancy is not None:
        set_net_buoyancy(model, net_buoyancy)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.qpos[2] = -depth
    hydro = Hydrodynamics(model, model.body("bluerov2").id, current=current)
    return model, data, hydro


def _body_velocity(data: mujoco.MjData) -> np.ndarray:
    R = data.body("bluerov2").xmat.reshape(3, 3)
    return R.T @ data.qvel[:3]


def _euler(q: np.ndarray) -> tuple[float, float, float]:
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


# ---------------------------------------------------------------------------------------
# buoyancy


def test_terminal_rise_speed_matches_net_buoyancy_and_heave_damping() -> None:
    """Zero thrust, still water: w = root of 33 w + 190 w^2 = B - W (within 5 %)."""
    model, data, hydro = _setup()
    p = hydro.params
    predicted = p.steady_speed(2, p.net_buoyancy)
    hydro.step(data, round(6.0 / DT))
    measured = data.qvel[2]
    assert predicted == pytest.approx(0.0534, abs=1e-4)
    assert measured == pytest.approx(predicted, rel=0.05)
    assert measured == pytest.approx(predicted, rel=0.002)  # what it actually reaches
    np.testing.assert_allclose(data.qvel[[0, 1, 3, 4, 5]], 0.0, atol=1e-9)


def _recovery_prediction(inertia: float, dl: float, dq: float, k: float, phi0: float):
    """1-DOF (I + A) phi'' + dl phi' + dq |phi'| phi' + k sin(phi) = 0 (Fossen 2011)."""
    def f(_t, y):
        return [y[1], -(dl * y[1] + dq * abs(y[1]) * y[1] + k * math.sin(y[0])) / inertia]

    t = np.arange(0.0, 40.0, DT)
    sol = solve_ivp(f, (0, t[-1]), [phi0, 0.0], t_eval=t, rtol=1e-10, atol=1e-12)
    return t, sol.y[0]


def _settle_time(t: np.ndarray, angle: np.ndarray, band: float) -> float:
    outside = np.flatnonzero(np.abs(angle) > band)
    return float(t[outside[-1] + 1]) if outside.size else 0.0


def _half_period(t: np.ndarray, angle: np.ndarray) -> float:
    s = np.signbit(angle)
    crossings = t[1:][s[1:] != s[:-1]]
    return float(np.mean(np.diff(crossings[:6])))


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_thirty_degree_release_recovers_in_the_predicted_time(axis: str) -> None:
    """Released at 30 deg, no thrust: back within 2 deg when B BG and damping predict.

    Tolerances: settling time within 5 %; the whole angle history within 0.5 deg of the
    1-DOF prediction; the lightly damped roll's period within 3 % of 2 pi sqrt(I / B BG).
    """
    model, data, hydro = _setup()
    p = hydro.params
    i = 0 if axis == "roll" else 1
    phi0 = math.radians(30.0)
    half = phi0 / 2
    data.qpos[3:7] = [math.cos(half), math.sin(half), 0, 0] if i == 0 else \
        [math.cos(half), 0, math.sin(half), 0]
    n = round(30.0 / DT)
    t = np.empty(n)
    angle = np.empty(n)
    for k in range(n):
        hydro.step(data, 1)
        t[k] = data.time
        angle[k] = _euler(data.qpos[3:7])[i]
    k_restore = p.buoyancy * p.cob[2]
    t_ref, phi_ref = _recovery_prediction(
        p.inertia[i] + p.added_mass[3 + i], p.linear_damping[3 + i],
        p.quadratic_damping[3 + i], k_restore, phi0)
    band = math.radians(2.0)
    t_pred = _settle_time(t_ref, phi_ref, band)
    t_sim = _settle_time(t, angle, band)
    assert 1.0 < t_pred < 25.0
    assert t_sim == pytest.approx(t_pred, rel=0.05)
    assert np.all(np.abs(angle[t >= t_pred * 1.05]) < band)
    ref = np.interp(t, t_ref, phi_ref)
    assert np.max(np.abs(angle - ref)) < math.radians(0.5)
    if axis == "roll":  # no linear damping: many swings
        small_angle = math.pi * math.sqrt((p.inertia[i] + p.added_mass[3 + i]) / k_restore)
        assert _half_period(t, angle) == pytest.approx(small_angle, rel=0.03)


# ---------------------------------------------------------------------------------------
# steady speeds under thrust


def _steady_body_velocity(ctrl: np.ndarray, seconds: float = 4.0, **kw) -> np.ndarray:
    _, data, hydro = _setup(**kw)
    data.ctrl[:] = ctrl
    hydro.step(data, round(seconds / DT))
    return _body_velocity(data)


def test_full_thrust_surge_and_heave_reach_the_benchmark_speeds() -> None:
    """4 thrusters at 40 N: 113.1 N surge -> 0.848 m/s, 160 N heave -> 0.835 m/s (3 %)."""
    model = load_model("scene.xml")
    p = VehicleParams.from_model(model)
    # 113.1 N of surge with zero pitch moment: the horizontal thrusters sit 1.1 cm below the
    # CG, so the verticals hold the pitch (as the controller's allocation does)
    ctrl = np.linalg.pinv(thruster_matrix(model)) @ np.array([160 / math.sqrt(2), 0, 0, 0, 0, 0])
    assert ctrl[:4] == pytest.approx([-40, -40, 40, 40], rel=1e-3)
    surge = _steady_body_velocity(ctrl, net_buoyancy=0.0)
    assert p.steady_speed(0, 160 / math.sqrt(2)) == pytest.approx(0.848, abs=5e-4)
    assert surge[0] == pytest.approx(p.steady_speed(0, 160 / math.sqrt(2)), rel=0.03)
    assert surge[0] == pytest.approx(0.848, rel=0.03)
    np.testing.assert_allclose(surge[1:], 0.0, atol=1e-3)
    heave = _steady_body_velocity(np.array([0, 0, 0, 0, -40, -40, -40, -40.0]), seconds=2.5,
                                  net_buoyancy=0.0, depth=6.0)
    assert heave[2] == pytest.approx(p.steady_speed(2, 160.0), rel=0.03)
    assert heave[2] == pytest.approx(0.835, rel=0.03)
    # with the model's own +2.3 N net buoyancy the analytic value moves, and so does the sim
    heave_b = _steady_body_velocity(np.array([0, 0, 0, 0, -40, -40, -40, -40.0]),
                                    seconds=2.5, depth=6.0)
    assert heave_b[2] == pytest.approx(p.steady_speed(2, 160.0 + p.net_buoyancy), rel=0.01)


def test_surge_couples_into_pitch_and_the_allocation_holds_it() -> None:
    """50 N of surge on the horizontals alone (1.1 cm below the CG) pitches the vehicle:
    sin(theta) = 0.011 X / (B BG) in steady state; with the allocation's verticals, not."""
    model = load_model("scene.xml")
    T = thruster_matrix(model)
    x = 50.0
    alone = np.linalg.pinv(T[:, :4]) @ np.array([x, 0, 0, 0, 0, 0])  # M is left over
    alone = np.concatenate([alone, np.zeros(4)])
    held = np.linalg.pinv(T) @ np.array([x, 0, 0, 0, 0, 0])
    pitches = []
    for ctrl in (alone, held):
        _, data, hydro = _setup(net_buoyancy=0.0)
        data.ctrl[:] = ctrl
        hydro.step(data, round(12.0 / DT))
        pitches.append(_euler(data.qpos[3:7])[1])
    p = VehicleParams.from_model(model)
    predicted = math.asin(0.011 * x / (p.buoyancy * p.cob[2]))  # 24 deg, bow down
    assert abs(pitches[0]) == pytest.approx(abs(predicted), rel=0.03)
    assert abs(pitches[1]) < math.radians(0.1)


def test_full_thrust_sway_matches_fossen() -> None:
    """Pure sway at the largest force the thrusters give without yaw (3 %), and 113 N."""
    model = load_model("scene.xml")
    p = VehicleParams.from_model(model)
    T = thruster_matrix(model)
    unit = np.linalg.pinv(T) @ np.array([0, 1.0, 0, 0, 0, 0])
    lo, hi = p.thrust_limits
    scale = min(hi / u if u > 0 else lo / u for u in unit if abs(u) > 1e-9)
    force = float(scale)
    assert 105.0 < force < 113.2  # asymmetric thruster x positions cost a little
    sway = _steady_body_velocity(unit * scale, net_buoyancy=0.0)
    assert sway[1] == pytest.approx(p.steady_speed(1, force), rel=0.03)
    np.testing.assert_allclose(sway[[0, 2]], 0.0, atol=1e-3)
    # the benchmark figure: 113.1 N of sway force, applied at the CG
    _, data, hydro = _setup(net_buoyancy=0.0)
    data.xfrc_applied[model.body("bluerov2").id, 1] = 160 / math.sqrt(2)
    hydro.step(data, round(4.0 / DT))
    assert _body_velocity(data)[1] == pytest.approx(0.722, rel=0.03)


# ---------------------------------------------------------------------------------------
# current


def test_drifts_with_the_current_at_zero_net_buoyancy() -> None:
    """0.3 m/s current (30 deg off the bow), no thrust: drift speed = current (2 %)."""
    az = math.radians(30.0)
    current = CurrentField(np.array([0.3 * math.cos(az), 0.3 * math.sin(az), 0.0]),
                          seabed_z=-10.0, surface_z=0.0)
    _, data, hydro = _setup(net_buoyancy=0.0, current=current)
    hydro.step(data, round(30.0 / DT))
    v = data.qvel[:3]
    assert np.linalg.norm(v[:2]) == pytest.approx(0.3, rel=0.02)
    assert np.linalg.norm(v - current.velocity) < 0.02 * 0.3
    assert abs(v[2]) < 1e-6


def test_depth_profile_current_is_what_the_damping_sees() -> None:
    """Power-law current: the vehicle drifts at the profile's speed at its depth (2 %)."""
    current = CurrentField(np.array([0.3, 0.0, 0.0]), profile="power-law", exponent=1 / 7,
                          seabed_z=-10.0, surface_z=0.0)
    _, data, hydro = _setup(net_buoyancy=0.0, current=current)
    hydro.step(data, round(15.0 / DT))
    expected = float(current.velocity_at(data.qpos[:3])[0])
    assert expected == pytest.approx(0.3 * 0.5 ** (1 / 7), rel=1e-3)
    assert data.qvel[0] == pytest.approx(expected, rel=0.02)
    np.testing.assert_allclose(hydro.water_velocity(data.qpos[2]),
                               current.velocity_at(data.qpos[:3]), rtol=1e-12)


@pytest.mark.parametrize("spec", [
    CurrentField(np.array([0.2, 0.1, 0.0])),
    CurrentField(np.array([0.2, 0.1, 0.0]), profile="power-law", exponent=0.2,
                seabed_z=-50.0, surface_z=0.0),
    CurrentField(np.array([0.2, 0.1, 0.0]), profile="table", depths=(0.0, 10.0, 30.0),
                factors=(1.0, 0.6, 0.1), seabed_z=-50.0, surface_z=0.0),
])
def test_float_current_factor_equals_the_scenario_contract(spec: CurrentField) -> None:
    z = np.linspace(-60.0, 5.0, 131)
    ours = np.array([spec.factor(float(zi)) for zi in z])
    np.testing.assert_allclose(ours, spec.factor_at(z), rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------------------------------
# added mass


@pytest.mark.parametrize(
    ("name", "yaw_deg", "world_force", "world_torque", "axis"),
    [
        ("surge", 0.0, (60, 0, 0), (0, 0, 0), 0),
        ("sway", 0.0, (0, 60, 0), (0, 0, 0), 1),
        ("heave", 0.0, (0, 0, 60), (0, 0, 0), 2),
        ("yaw", 0.0, (0, 0, 0), (0, 0, 2.0), 5),
        ("surge at 90 deg heading", 90.0, (0, 60, 0), (0, 0, 0), 0),
        ("sway at 90 deg heading", 90.0, (-60, 0, 0), (0, 0, 0), 1),
    ],
)
def test_step_force_gives_initial_acceleration_over_total_mass(
    name: str, yaw_deg: float, world_force: tuple, world_torque: tuple, axis: int
) -> None:
    """a = (F - D(v) v) / (m + m_added) in the body axis pushed (within 1 %)."""
    model, data, hydro = _setup(net_buoyancy=0.0)
    p = hydro.params
    yaw = math.radians(yaw_deg)
    data.qpos[3:7] = [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
    mujoco.mj_forward(model, data)
    b = model.body("bluerov2").id
    data.xfrc_applied[b, :3] = world_force
    data.xfrc_applied[b, 3:] = world_torque
    hydro.step(data, 2)
    nu = np.concatenate([_body_velocity(data), data.qvel[3:]])
    hydro.step(data, 1)
    R = data.body("bluerov2").xmat.reshape(3, 3)
    acc = np.concatenate([R.T @ data.qacc[:3], data.qacc[3:]])
    push = np.concatenate([R.T @ np.array(world_force, float), np.array(world_torque, float)])
    damping = (p.linear_damping[axis] + p.quadratic_damping[axis] * abs(nu[axis])) * nu[axis]
    expected = (push[axis] - damping) / p.total_mass[axis]
    assert acc[axis] == pytest.approx(expected, rel=0.01), name
    # and not the heading-blind armature: that is 1.9 % off in surge and sway
    if axis in (0, 1):
        assert abs(acc[axis] - expected) < 0.2 * abs(expected - push[axis] / (
            p.mass + 0.5 * (p.added_mass[0] + p.added_mass[1])))


@pytest.mark.parametrize("angle_deg", [10.0, 20.0, 30.0])
@pytest.mark.parametrize("tilt", ["roll", "pitch"])
def test_added_mass_is_right_in_the_body_frame_at_any_attitude(tilt: str, angle_deg: float
                                                              ) -> None:
    """A body-axis push at a tilt: a_b = (F - D v) / (m + A_i) along it, nothing across.

    The world-frame armature this replaces was 14.7 % off in body z at 30 deg of roll and
    9.5 % off in surge at 30 deg of pitch (docs/results/added_mass/before.json).
    """
    model, data, hydro = _setup(net_buoyancy=0.0)
    model.opt.timestep = 0.001
    p = hydro.params
    half = math.radians(angle_deg) / 2.0
    b = model.body("bluerov2").id
    for push in range(3):
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        data.qpos[2] = -5.0
        data.qpos[3:7] = [math.cos(half), math.sin(half) if tilt == "roll" else 0.0,
                          math.sin(half) if tilt == "pitch" else 0.0, 0.0]
        mujoco.mj_forward(model, data)
        f_b = np.zeros(3)
        f_b[push] = 50.0
        data.xfrc_applied[b, :3] = data.xmat[b].reshape(3, 3) @ f_b
        hydro.step(data, 20)
        R = data.xmat[b].reshape(3, 3)  # after mj_step: the start of the last step
        a_b = R.T @ data.qacc[:3]
        v_b = R.T @ (data.qvel[:3] - model.opt.timestep * data.qacc[:3])
        damping = (p.linear_damping[:3] + p.quadratic_damping[:3] * np.abs(v_b)) * v_b
        expected = (f_b - damping) / p.total_mass[:3]
        assert np.linalg.norm(a_b - expected) < 2e-3 * np.linalg.norm(expected), (push, a_b)


# ---------------------------------------------------------------------------------------
# the wrench itself


def test_wrench_is_fossen_damping_on_the_relative_velocity() -> None:
    current = CurrentField(np.array([0.1, -0.2, 0.05]), seabed_z=-10.0, surface_z=0.0)
    model, data, hydro = _setup(current=current)
    p = hydro.params
    yaw = 0.7
    data.qpos[3:7] = [math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]
    data.qvel[:] = [0.4, 0.1, -0.2, 0.05, -0.1, 0.3]
    data.qacc[:] = 0.0
    R = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0],
                  [0, 0, 1]])
    nu_r = np.concatenate([R.T @ (data.qvel[:3] - current.velocity), data.qvel[3:]])
    np.testing.assert_allclose(hydro.relative_velocity(data), nu_r, rtol=1e-12)
    expected = -(p.linear_damping + p.quadratic_damping * np.abs(nu_r)) * nu_r
    np.testing.assert_allclose(hydro.wrench(data), expected, rtol=1e-12, atol=1e-12)
    g = hydro.generalized_force(data)
    # the applied force is that wrench plus the body-frame added mass: each body axis of the
    # whole linear force (here damping and the net buoyancy) scaled by (a_iso - A_i)/(m + A_i)
    total = expected[:3] + R.T @ np.array([0.0, 0.0, p.net_buoyancy])
    a_iso = hydro.armature[0]
    scaled = expected[:3] + (a_iso - p.added_mass[:3]) / (p.mass + p.added_mass[:3]) * total
    np.testing.assert_allclose(g[:3], R @ scaled, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(g[3:], expected[3:], rtol=1e-12, atol=1e-12)
    hydro.apply(data)
    np.testing.assert_array_equal(data.qfrc_applied[:6], g)


def test_coriolis_option_adds_the_munk_moment() -> None:
    """C_A(nu_r) nu_r (Kirchhoff): surge u with heave w gives M = (Z_wdot - X_udot) u w."""
    model, data, _ = _setup()
    plain = Hydrodynamics(model)
    full = Hydrodynamics(model, coriolis=True)
    data.qvel[:] = [0.5, 0.0, 0.1, 0.0, 0.0, 0.0]
    data.qacc[:] = 0.0
    extra = full.wrench(data) - plain.wrench(data)
    a = plain.params.added_mass
    np.testing.assert_allclose(extra, [0, 0, 0, 0, (a[2] - a[0]) * 0.5 * 0.1, 0], atol=1e-12)


# ---------------------------------------------------------------------------------------
# the surface


def test_floats_at_the_waterline_its_buoyancy_predicts() -> None:
    """At the surface the submerged hull fraction f settles where f B = W (within 2 mm)."""
    model, data, hydro = _setup(depth=0.3)
    p = hydro.params
    hydro.step(data, round(25.0 / DT))
    f = p.weight / p.buoyancy
    h = p.hull_size[2]
    z_cg = -f * h + h / 2 - p.cob[2]
    assert data.qpos[2] == pytest.approx(z_cg, abs=2e-3)
    assert hydro.submerged_fraction(data) == pytest.approx(f, abs=0.01)
    # thrusters lose their thrust in air: full up-thrust cannot lift it out of the water
    data.ctrl[4:] = -40.0
    hydro.step(data, round(10.0 / DT))
    f_thrust = p.weight / (p.buoyancy + 160.0)
    assert data.qpos[2] == pytest.approx(-f_thrust * h + h / 2 - p.cob[2], abs=5e-3)


def test_same_inputs_give_the_same_trajectory_bit_for_bit() -> None:
    runs = []
    for _ in range(2):
        _, data, hydro = _setup()
        rng = np.random.default_rng(11)
        for _ in range(8):
            data.ctrl[:] = rng.uniform(-40, 50, 8)
            hydro.step(data, 50)
        runs.append(data.qpos.copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_wrong_body_is_refused() -> None:
    model = load_model("scene.xml")
    with pytest.raises(ValueError, match="is not the vehicle body"):
        Hydrodynamics(model, body_id=0)


def test_every_step_that_ends_in_contact_is_reported_with_its_start_time() -> None:
    """Sinking onto the seabed: ``step(n, on_contact)`` reports exactly the steps one-at-a-time
    stepping sees in contact, at the time each began, and reaches the same state, bit for bit."""
    _, data, hydro = _setup(net_buoyancy=-20.0, depth=9.7)
    seen: list[tuple[float, int]] = []
    hydro.step(data, 300, lambda d, t: seen.append((t, d.ncon)))
    _, ref, ref_hydro = _setup(net_buoyancy=-20.0, depth=9.7)
    expected = []
    for _ in range(300):
        t = ref.time
        ref_hydro.step(ref, 1)
        if ref.ncon:
            expected.append((t, ref.ncon))
    assert seen == expected
    assert 0.5 < expected[0][0] < expected[-1][0] and len(expected) < 300  # it sank onto it
    assert np.array_equal(data.qpos, ref.qpos) and np.array_equal(data.qvel, ref.qvel)
