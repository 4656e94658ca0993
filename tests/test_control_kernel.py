"""The compiled controller sample (:mod:`auvsim.control.kernel`) against the Python one.

:meth:`Controller.update` on the Python path is the reference: the compiled sample must
give every output of :class:`ControlOutput` and the PID's carried state to the last bit,
in every branch it covers (anti-windup modes, scheduling on and off, with and without the
T200 curve, saturation scaling, the dead-band, each current the feed-forward reads), hold
its output between samples as the reference does, fall back to Python where it does not
cover the configuration, and a flight must be the same either way.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import pickle
from types import SimpleNamespace

import numpy as np
import pytest

from auvcommon.current import CurrentField
from auvsim.control import Controller, VehicleState
from auvsim.control import kernel as ck
from auvsim.control.design import DesignTarget, design_gains
from auvsim.disturbances import RunDisturbance, ThrusterFault, TurbulentCurrent
from auvsim.frames import quat_to_yaw
from auvsim.guidance import GuidanceMode, GuidanceOutput, wrap_angle
from auvsim.rates import DEFAULT_CONTROL_HZ
from auvsim.thrusters import t200_curve
from auvsim.vehicle import VehicleParams, load_model, set_thrust_limits, thruster_matrix

pytestmark = pytest.mark.skipif(not ck.AVAILABLE, reason="numba is not installed")

V = np.array([0.3, -0.2, 0.05])
_TURB = np.random.default_rng(3).normal(0.0, 0.1, (20, 3))  # 2 s: the samples run past
CURRENTS = {
    "none": None,
    "uniform": CurrentField.uniform(V, seabed_z=-30.0),
    "power-law": CurrentField(V, "power-law", 1.0 / 7.0, seabed_z=-30.0, surface_z=0.0),
    "table": CurrentField(V, "table", depths=(0.0, 2.0, 6.0), factors=(1.0, 0.7, 0.2),
                          seabed_z=-30.0),
    "turbulent": TurbulentCurrent.around(CurrentField.uniform(V, seabed_z=-30.0), _TURB,
                                         step=0.1, t0=0.5),
    "turbulent-power-law": TurbulentCurrent.around(
        CurrentField(V, "power-law", 0.2, seabed_z=-30.0, surface_z=0.0), _TURB, step=0.1),
}
FIELDS = ("thrust", "wrench", "applied", "axis_command", "schedule")


@pytest.fixture(scope="module")
def vehicle() -> SimpleNamespace:
    """The flight's vehicle: parameters, thruster matrix, design (at the flights' control
    rate: the same cached design), T200 curve at 14.8 V."""
    model = load_model()
    curve = t200_curve(14.8)
    set_thrust_limits(model, curve.limits)
    params = VehicleParams.from_model(model)
    design = design_gains(params, DesignTarget(sample_rate_hz=DEFAULT_CONTROL_HZ))  # cached
    return SimpleNamespace(params=params, B=thruster_matrix(model), design=design, curve=curve)


def _pair(vehicle: SimpleNamespace, **kw: object) -> tuple[Controller, Controller]:
    make = dict(design=vehicle.design, thrusters=vehicle.curve) | kw
    a = Controller(vehicle.params, vehicle.B, **make)
    b = Controller(vehicle.params, vehicle.B, compiled=True, **make)
    assert not a.compiled and b.compiled
    return a, b


def _inputs(rng: np.random.Generator, k: int) -> tuple[VehicleState, GuidanceOutput]:
    """A state near level (a few tilted), and a reference near it, every tenth far off
    (saturation), every seventh right on it (small thrusts: the dead-band)."""
    q = rng.normal(size=4)
    if k % 4:
        q[1:3] *= 0.05
    p = np.array([*rng.uniform(-50.0, 50.0, 2), rng.uniform(-35.0, 1.0)])
    v = rng.normal(0.0, 0.1, 3)
    st = VehicleState(p, q, v, rng.normal(0.0, 0.05, 3))
    spread = 8.0 if k % 10 == 9 else (1e-4 if k % 7 == 0 else 0.05)
    yaw = quat_to_yaw(q) + float(rng.normal(0.0, spread))
    ref = GuidanceOutput(p + rng.normal(0.0, spread, 3),
                         v + rng.normal(0.0, min(spread, 0.5), 3),
                         yaw, float(rng.normal(0.0, 0.05)), GuidanceMode.TRANSIT, 0, 0.0,
                         0.0, 0.0)
    return st, ref


def _assert_same(a: Controller, b: Controller, oa: object, ob: object) -> None:
    for f in FIELDS:
        assert getattr(oa, f).tobytes() == getattr(ob, f).tobytes(), f
    assert (oa.scale, oa.t) == (ob.scale, ob.t)
    S = b._state
    assert a.pid.integral.tobytes() == S[ck._S_INT : ck._S_INT + 4].tobytes()
    assert a.pid.filtered_rate.tobytes() == S[ck._S_FR : ck._S_FR + 4].tobytes()


@pytest.mark.parametrize("current", list(CURRENTS))
@pytest.mark.parametrize("mode", ["back-calculation", "clamping", "none"])
def test_the_compiled_sample_is_the_python_sample_bit_for_bit(vehicle, current, mode) -> None:  # noqa: ANN001
    """Random states and references through saturation and the dead-band, samples on
    time, late and early (held): every output and the PID state identical to the bit."""
    rng = np.random.default_rng(sum(map(ord, current + mode)))
    for schedule, curve in ((True, vehicle.curve), (False, None)):
        a, b = _pair(vehicle, current=CURRENTS[current], anti_windup=mode, schedule=schedule,
                     thrusters=curve)
        t, scales = -0.5, []  # before, on and (turbulence) past the samples' grid
        for k in range(60):
            t += a.period * float(rng.choice([1.0, 1.0, 1.7, 0.4]))
            st, ref = _inputs(rng, k)
            oa = a.update(t, st, ref)
            thrust = b.thrust_command(t, st, ref)
            ob = b.last
            assert thrust.tobytes() == oa.thrust.tobytes()
            _assert_same(a, b, oa, ob)
            assert (a.update(t, st, ref) is oa) == (b.update(t, st, ref) is ob)  # the hold
            scales.append(oa.scale)
        assert min(scales) < 1.0 and max(scales) == 1.0  # saturated and not
    if curve is None:
        assert np.isnan(b._out[ck.O_PWM : ck.O_PWM + 8]).all()


def test_the_hold_and_reset_match_the_python_path(vehicle) -> None:  # noqa: ANN001
    a, b = _pair(vehicle, current=CURRENTS["uniform"])
    rng = np.random.default_rng(5)
    st, ref = _inputs(rng, 1)
    first = b.update(0.0, st, ref)
    assert b.update(0.01, st, ref) is first  # held: the same object, as in Python
    assert b.update(b.period, st, ref) is not first
    for c in (a, b):
        c.reset()
        assert c.last is None
    for k in range(5):
        st, ref = _inputs(rng, k)
        _assert_same(a, b, a.update(k * a.period, st, ref), b.update(k * b.period, st, ref))


def test_a_pickled_or_copied_compiled_controller_goes_on_alike(vehicle) -> None:  # noqa: ANN001
    """Mid-run, pickled and deep-copied: both copies stay compiled and give the original's
    samples to the bit, and the thrust they hand the flight loop is live (a view into
    their own output, not a stale copy)."""
    a, b = _pair(vehicle, current=CURRENTS["turbulent"])
    rng = np.random.default_rng(4)
    for k in range(5):
        st, ref = _inputs(rng, k)
        a.update(k * a.period, st, ref)
        b.update(k * b.period, st, ref)
    copies = [pickle.loads(pickle.dumps(b)), copy.deepcopy(b)]
    for k in range(5, 12):
        st, ref = _inputs(rng, k)
        t = k * a.period
        oa = a.update(t, st, ref)
        for c in copies:
            assert c.compiled
            thrust = c.thrust_command(t, st, ref)
            assert thrust.tobytes() == oa.thrust.tobytes()
            _assert_same(a, c, oa, c.last)


def test_the_angle_wrap_and_the_thruster_curve_are_their_python_references(vehicle) -> None:  # noqa: ANN001
    """wrap_angle and the T200 curve's thrust -> PWM -> thrust on their edge values (the
    dead-band, the limits, beyond them, signed zeros): the same bits. (The rotation and
    the current fields are checked through whole samples above.)"""
    rng = np.random.default_rng(9)
    angles = [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, 7.5, -7.5, 1e6, math.nan,
              *rng.uniform(-20.0, 20.0, 200).tolist()]
    for x in angles:
        assert np.float64(ck.wrap(x)).tobytes() == np.float64(wrap_angle(x)).tobytes(), x
    lk = vehicle.curve._lookup
    P = ck.pack(Controller(vehicle.params, vehicle.B, design=vehicle.design,
                           thrusters=vehicle.curve))
    lo, hi = vehicle.curve.limits
    edges = [0.0, -0.0, lo, hi, lk.f_cmd, -lk.r_cmd, 0.999 * lk.f_cmd, -0.999 * lk.r_cmd]
    for f in [*np.linspace(lo - 5.0, hi + 5.0, 2001).tolist(), *edges]:
        p = ck._pwm_for(P, f)
        assert (p, ck._thrust(P, p)) == (lk.pwm_for(f), lk.thrust(p)), f
    assert {ck._thrust(P, ck._pwm_for(P, f)) == 0.0 for f in edges} == {True, False}


def test_unsupported_configurations_keep_the_python_path(vehicle) -> None:  # noqa: ANN001
    """Learning the current, or a current field of another class: no kernel, and the
    controller still samples (the Python path)."""

    @dataclasses.dataclass(frozen=True, eq=False)
    class Shifted(CurrentField):
        def velocity_at(self, position, t=0.0):  # noqa: ANN001, ANN202
            return super().velocity_at(position, t) + 0.1

    for kw in ({"estimate_current": True},
               {"current": Shifted(V, "power-law", seabed_z=-30.0, surface_z=0.0)}):
        ctl = Controller(vehicle.params, vehicle.B, design=vehicle.design, compiled=True,
                         **kw)
        assert not ctl.compiled and ck.pack(ctl) is None
        st, ref = _inputs(np.random.default_rng(1), 1)
        assert ctl.thrust_command(0.0, st, ref) is ctl.last.thrust


def test_a_disturbed_flight_is_the_same_with_either_controller() -> None:
    """Six seconds of group-a with turbulence, navigation error, a thruster fault from
    t = 2 s and start jitter: the trajectory is identical, bit for bit, with the compiled
    controller (and compiled hydrodynamics) and with the Python controller."""
    from auvsim import flight
    from planner.scenario import load_scenario
    from planner.uncertainty import Uncertainty

    scenario = load_scenario("group-a")
    plan = SimpleNamespace(waypoints=[[5.0, 50.0, -20.0], [15.0, 50.0, -20.0]],
                           inspection_waypoints=[])
    dist = RunDisturbance(Uncertainty(), 0.25, 40.0, 11, 12, ThrusterFault(2, 0.4, 2.0),
                          (0.2, -0.1, 0.05))
    runs = []
    for compiled in (True, False):
        fl = flight.assemble(scenario, plan, time_limit=6.0, disturbance=dist,
                             compiled_hydrodynamics=compiled)
        assert fl.vehicle.controller.compiled == compiled and fl.navigation is not None
        log = flight.fly(fl)
        assert log.updates > 100
        runs.append(fl.recorder.arrays())
    for key in runs[0]:
        assert runs[0][key].tobytes() == runs[1][key].tobytes(), key
