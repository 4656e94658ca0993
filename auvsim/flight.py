"""Assemble a flight, then fly it: the simulator's core, one function each.

:func:`assemble` turns a scenario and a plan into a :class:`Flight`: the farm world
(:func:`auvsim.world.build_world`, the only source of ids, the start pose, the
obstacles and the inspection targets), a fresh ``MjData`` at its start keyframe, the
:class:`Vehicle` (parameters, hydrodynamics, controller; :func:`assemble_vehicle` is the
same assembly for any model with the vehicle), the guidance and the monitor on one
shared :class:`~auvcommon.path.Path`, and the :class:`Recorder`. :func:`fly` runs
three rates on one integer step grid (:class:`Rates`):

- physics every ``timestep`` (default 10 ms): :meth:`auvsim.hydro.Hydrodynamics.step`;
- control at ``control_hz`` (default 25 Hz): :class:`auvsim.monitor.Monitor` observes,
  then :class:`auvsim.guidance.Guidance` gives the reference and
  :class:`auvsim.control.Controller` the eight thrust commands (held between samples);
  the PID gains are designed for that sample rate (``DesignTarget.sample_rate_hz``);
- recording at ``record_hz`` (default 20 Hz): one row of the trajectory.

Why 25 Hz / 10 ms: the Python guidance and controller cost about 150 µs per update, so
at 50 Hz / 5 ms a mission ran at roughly half the speed for the same answer (group-a:
min clearance, cross-track and energy equal to 3 digits, scripts/plan_then_simulate.py).
10 ms is well inside the vehicle's fastest time scales (thruster lag 0.1 s, roll/pitch
period about 3.6 s) and MuJoCo's default contact time constant (0.02 s = 2 steps); the
crossover of the slowest-sampled loop (yaw, 2 rad/s) is 0.08 of the 25 Hz sample rate.

Before each observation or record the kinematics and collisions are recomputed for the
state just integrated (``mj_kinematics`` + ``mj_collision``; this does not change the
physics, ``mj_step`` recomputes both), so positions, distances and contacts belong to
the same instant as ``data.time``. Physics steps one at a time, and every step with a
contact is shown to the monitor: no contact goes unseen.

Where every stage runs its compiled twin (and any water the monitor is given is the
turbulence of a uniform profile), the loop itself runs compiled
(:mod:`auvsim.loop_kernel`), an envelope run's navigation estimate, thruster fault and
turbulence included: many updates per Python call, and back to the Python code below
for each rare event (a contact, a stop, a guidance code, a row for Python, the next
block of navigation normals, and every second of mission for the progress bar and the
wall-clock limit, every :data:`QUIET_PROGRESS_S` when quiet), so the flight is the same
bits. Its wall time is ``FlightLog.stage_s["fast"]``; the other keys keep the Python
stages' time.

The flight ends when the guidance reports the mission done (status ``"completed"``),
when it stalls (``"stalled"``: no progress along the path for the guidance's
``stall_time``, see :mod:`auvsim.guidance`), when the current is beyond what the
vehicle can stem on some leg (``"current_exceeds_capability"``: before the first step
in a steady current, as soon as the guidance knows in a time-varying one; the message
names the leg and the required and available speeds through the water), or early on a
non-finite state, a MuJoCo warning or the time limit (see
:meth:`auvsim.monitor.Monitor.check`).

The default time limit (:func:`default_time_limit`) is three times the scheduled
mission time plus 60 s: the path at the headway schedule's ground speeds of the flight's
current (:func:`scheduled_mission_time`) plus the holds. The factor 3 covers the
accelerations, corners and stops the segment speeds leave out and the slack of a
vehicle that lags its reference; it is the margin of the still-water limit before.
"""

from __future__ import annotations

import ctypes
import dataclasses
import functools
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from auvcommon.current import CurrentField
from auvcommon.errors import UserError
from auvcommon.path import Path
from auvcommon.progress import progress
from auvsim.control import (
    Controller,
    DesignTarget,
    ThrustAllocator,
    VehicleState,
    design_gains,
)
from auvsim.disturbances import NavigationEstimate, RunDisturbance, ThrusterFault, TurbulentCurrent
from auvsim.guidance import Guidance, GuidanceMode, GuidanceOutput, GuidanceSettings
from auvsim.hydro import Hydrodynamics
from auvsim.monitor import Monitor
from auvsim.planfile import PlanInput, plan_input
from auvsim.rates import DEFAULT_CONTROL_HZ, DEFAULT_RECORD_HZ, DEFAULT_TIMESTEP, Rates
from auvsim.speed_profile import Capability, Exceeded
from auvsim.thrusters import ThrusterCurve, t200_curve
from auvsim.vehicle import VehicleParams, set_thrust_limits, thruster_matrix
from auvsim.world import World, build_world, start_pose
from planner.scenario import DEFAULT_BATTERY_VOLTAGE, Scenario

__all__ = [
    "DEFAULT_CONTROL_HZ",
    "DEFAULT_RECORD_HZ",
    "DEFAULT_TIMESTEP",
    "STAGES",
    "STATUS_COMPLETED",
    "STATUS_EXCEEDS_CAPABILITY",
    "STATUS_STALLED",
    "COMPILED_MIN_STEPS",
    "Flight",
    "FlightLog",
    "Rates",
    "Recorder",
    "Vehicle",
    "assemble",
    "assemble_vehicle",
    "current_field",
    "default_time_limit",
    "fly",
    "scheduled_mission_time",
    "use_compiled_hydrodynamics",
]

STATUS_COMPLETED = "completed"
STATUS_STALLED = "stalled"
STATUS_EXCEEDS_CAPABILITY = "current_exceeds_capability"
STAGES = ("physics", "monitor", "guidance", "control", "record")  # FlightLog.stage_s keys


# ---------------------------------------------------------------------------------------
# the pieces


@dataclass(eq=False)
class Vehicle:
    """The vehicle on a compiled model: parameters, hydrodynamics, controller, thrusters."""

    params: VehicleParams
    hydro: Hydrodynamics
    controller: Controller
    thrusters: ThrusterCurve


def assemble_vehicle(
    model: mujoco.MjModel,
    current: CurrentField | None = None,
    *,
    control_hz: float = DEFAULT_CONTROL_HZ,
    feedforward: bool = True,
    supply_voltage: float = DEFAULT_BATTERY_VOLTAGE,
    compiled: bool = True,
) -> Vehicle:
    """Parameters from ``model``, hydrodynamics in ``current``, a controller for ``control_hz``.

    The controller's gains are designed for the sample rate (cached per process); with
    ``feedforward`` it is told the current (as a DVL/INS estimate would), else its
    integrators alone fight it. The thrusters are T200s at ``supply_voltage`` (V): their
    actuators' ``ctrlrange`` becomes the curve's limits (set on ``model``) and the
    controller commands them through the curve (:mod:`auvsim.thrusters`). ``compiled``:
    the hydrodynamic forces from :mod:`auvsim.hydro_kernel` and the controller's samples
    from :mod:`auvsim.control.kernel` (the same bits, faster).
    """
    curve = t200_curve(supply_voltage)
    set_thrust_limits(model, curve.limits)
    params = VehicleParams.from_model(model)
    hydro = Hydrodynamics(model, None, params, current, compiled=compiled)
    design = design_gains(params, DesignTarget(sample_rate_hz=float(control_hz)))
    controller = Controller(params, thruster_matrix(model), design=design,
                            current=current if feedforward else None, thrusters=curve,
                            compiled=compiled)
    return Vehicle(params, hydro, controller, curve)


class Recorder:
    """Trajectory rows (docs/ARCHITECTURE.md keys) of one flight, preallocated in blocks.

    A row is written straight into the arrays from views into ``MjData`` (bound once per
    data object); its clearance and cross-track error come from
    :meth:`Monitor.clearance_and_cross_track`, which reuses the monitor's values when it
    has just observed the same state. ``compiled`` (with a compiled monitor): a row but
    its leg, mode and reference is written by :func:`auvsim.monitor_kernel.record`, the
    same bits.
    """

    KEYS = ("t", "qpos", "qvel", "ctrl", "pos", "speed", "clearance", "cross_track",
            "leg", "mode", "thrust", "pos_ref", "yaw")

    def __init__(self, world: World, monitor: Monitor, capacity: int = 4096,
                 compiled: bool = False) -> None:
        model = world.model
        self._qa, self._da = world.qpos_adr, world.dof_adr
        self._acts = np.asarray(world.thruster_actuators, dtype=int)
        self._monitor = monitor
        nu = len(self._acts)
        self._shapes = {"t": (), "qpos": (model.nq,), "qvel": (model.nv,), "ctrl": (nu,),
                        "pos": (3,), "speed": (), "clearance": (), "cross_track": (),
                        "leg": (), "mode": (), "thrust": (nu,), "pos_ref": (3,), "yaw": ()}
        self._dtypes = {"leg": np.int32, "mode": np.int8}
        self._buf = {k: np.zeros((max(int(capacity), 1), *s),
                                 dtype=self._dtypes.get(k, float))
                     for k, s in self._shapes.items()}
        self._cols = tuple(self._buf[k] for k in self.KEYS)
        self._data: mujoco.MjData | None = None
        self.n = 0
        a0 = int(self._acts[0]) if nu else 0
        # the compiled row: the monitor's twin and contiguous thrusters (as the monitor's)
        self._rec: np.ndarray | None = (
            np.zeros(23, dtype=np.int64)
            if compiled and monitor._kernel is not None and nu
            and np.array_equal(self._acts, np.arange(a0, a0 + nu)) else None)

    def _point(self) -> None:
        """The compiled row's addresses: the bound data's arrays and the columns."""
        r, data = self._rec, self._data
        if r is None or data is None:
            return
        a0 = int(self._acts[0])
        r[1:10] = [len(data.qpos), len(data.qvel), len(self._acts), data.qpos.ctypes.data,
                   data.qvel.ctypes.data, data.ctrl.ctypes.data + 8 * a0,
                   data.actuator_force.ctypes.data + 8 * a0, self._qa, self._da]
        b = self._buf
        r[10:23] = [b[k].ctypes.data for k in ("t", "qpos", "qvel", "ctrl", "pos", "speed",
                                               "clearance", "cross_track", "thrust", "yaw",
                                               "leg", "mode", "pos_ref")]
        r[0] = len(b["t"])  # the capacity
        self._ref_col = b["pos_ref"]

    def _python_clearance(self, data: mujoco.MjData, n: int) -> None:
        """Row ``n``'s clearance where the twin leaves it to Python (NumPy's min over
        every obstacle)."""
        self._buf["clearance"][n] = float(np.array(self._monitor._clearance(data)).min())

    def _bind(self, data: mujoco.MjData) -> None:
        qa, da, acts = self._qa, self._da, self._acts
        self._data = data
        self._v_qpos, self._v_qvel = data.qpos, data.qvel
        self._v_pos, self._v_quat = data.qpos[qa : qa + 3], data.qpos[qa + 3 : qa + 7]
        self._v_vel = data.qvel[da : da + 3]
        a0 = int(acts[0]) if len(acts) else 0
        if np.array_equal(acts, np.arange(a0, a0 + len(acts))):
            self._v_ctrl = data.ctrl[a0 : a0 + len(acts)]
            self._v_thrust = data.actuator_force[a0 : a0 + len(acts)]
        else:
            self._v_ctrl = self._v_thrust = None
        self._point()

    def _grow(self) -> None:
        self._buf = {k: np.concatenate([v, np.zeros_like(v)]) for k, v in self._buf.items()}
        self._cols = tuple(self._buf[k] for k in self.KEYS)
        self._point()

    def sample(self, data: mujoco.MjData, ref: GuidanceOutput | None, mode: int) -> None:
        """One row: the state in ``data``, the last guidance reference and mode."""
        rec, mon, t = self._rec, self._monitor, data.time
        if rec is not None and data is self._data and data is mon._data and self.n < rec[0]:
            n = self.n
            pk = mon._kernel
            # the twin writes the row but pos_ref (leg -1: no reference, pos_ref = pos)
            if mon._mk.record(pk.N, pk.F, rec, n, t,
                              -1 if ref is None else ref.segment, mode):
                self._python_clearance(data, n)
            if ref is not None:
                self._ref_col[n] = ref.position_ref
            self.n = n + 1
            return
        if data is not self._data:
            self._bind(data)
        n = self.n
        if n == len(self._cols[0]):
            self._grow()
        (t_, qpos_, qvel_, ctrl_, pos_, speed_, clear_, ct_, leg_, mode_, thrust_, ref_,
         yaw_) = self._cols
        pos = self._v_pos
        if rec is not None:  # the data was new, or the arrays full: now the twin's row
            if data is not mon._data:
                mon._bind(data)
            self.sample(data, ref, mode)
            return
        clearance, ct = self._monitor.clearance_and_cross_track(data)
        q0, q1, q2, q3 = self._v_quat.tolist()
        v = self._v_vel
        t_[n] = data.time
        qpos_[n] = self._v_qpos
        qvel_[n] = self._v_qvel
        if self._v_ctrl is not None:
            ctrl_[n] = self._v_ctrl
            thrust_[n] = self._v_thrust
        else:
            ctrl_[n] = data.ctrl[self._acts]
            thrust_[n] = data.actuator_force[self._acts]
        pos_[n] = pos
        speed_[n] = math.sqrt(v.dot(v))  # np.linalg.norm of a vector: sqrt(x . x)
        clear_[n] = clearance
        ct_[n] = ct
        leg_[n] = 0 if ref is None else int(ref.segment)
        mode_[n] = mode
        ref_[n] = pos if ref is None else ref.position_ref
        yaw_[n] = math.atan2(2.0 * (q0 * q3 + q1 * q2), 1.0 - 2.0 * (q2**2 + q3**2))
        self.n = n + 1

    def arrays(self) -> dict[str, np.ndarray]:
        """The rows so far, one array per key (copies)."""
        return {k: v[: self.n].copy() for k, v in self._buf.items()}


# physics steps after which the compiled flight pays back: its one-off load (numba and
# every cached kernel, 2.02 s) over its saving per step (134.4 us), 15 061 steps on this
# machine (docs/results/fast-flight/kernel_cost.json, "flight"), with a third to spare
COMPILED_MIN_STEPS = 20_000


def use_compiled_hydrodynamics(requested: bool | None, steps: float) -> bool:
    """Whether a flight of about ``steps`` physics steps is compiled.

    Compiled (the name is historical: the hydrodynamics were compiled first), the
    hydrodynamics run inside ``mj_step`` (:mod:`auvsim.hydro_kernel`), the monitor,
    recorder, guidance and controller run their compiled twins, and a flight they all
    cover runs in the compiled loop (:mod:`auvsim.loop_kernel`): the same bits as the
    Python path, about 134 µs a physics step faster, for a one-off load of about 2 s per
    process (docs/results/fast-flight/kernel_cost.json). ``None`` (auto) compiles when
    this process has loaded the kernels already or the flight is long enough to pay for
    the load (:data:`COMPILED_MIN_STEPS`); the envelope decides for its workers from the
    runs each flies (:func:`auvsim.envelope.core.compiled_for`). The first compiled
    flight after an install also compiles the kernels into numba's cache (tens of
    seconds, once).
    """
    if requested is not None:
        return bool(requested)
    return "auvsim.hydro_kernel" in sys.modules or steps >= COMPILED_MIN_STEPS


def current_field(scenario: Scenario, current: Any = None) -> CurrentField:
    """The water current of a run: the scenario's, or a uniform override ``(vx, vy, vz)``."""
    if current is None:
        return scenario.current
    if isinstance(current, CurrentField):
        return current
    v = np.asarray(current, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise UserError("the current must be three finite numbers VX VY VZ (m/s)")
    ws = scenario.workspace
    return CurrentField.uniform(v, seabed_z=ws.seabed_z, surface_z=float(ws.max[2]))


def nominal_mission_time(plan: PlanInput, scenario: Scenario) -> float:
    """Plan length / cruise speed + the holds (s)."""
    v = scenario.vehicle
    return plan.length_m / v.cruise_speed + len(plan.inspection_waypoints) * v.hold_time


@functools.lru_cache(maxsize=4)
def _standard_capability(supply_voltage: float = DEFAULT_BATTERY_VOLTAGE) -> Capability:
    """The :class:`Capability` of the standard vehicle model with T200 thrusters at
    ``supply_voltage`` (V), as :func:`assemble_vehicle` sets them (cached per process)."""
    from auvsim.vehicle import load_model

    model = load_model()
    set_thrust_limits(model, t200_curve(supply_voltage).limits)
    params = VehicleParams.from_model(model)
    return Capability.of(params, ThrustAllocator(thruster_matrix(model), params.thrust_limits))


def nets_of(scenario: Scenario) -> list[tuple[np.ndarray, float]]:
    """The nets as ``(center, radius)`` spheres (the cages of the scenario)."""
    return [(np.asarray(c.center, dtype=float), float(c.radius)) for c in scenario.cages]


def _schedule(plan: PlanInput, scenario: Scenario, current: CurrentField,
              capability: Capability | None = None) -> Guidance:
    return Guidance(Path(np.asarray(plan.waypoints, dtype=float)),
                    list(plan.inspection_waypoints), None,
                    GuidanceSettings.from_vehicle(scenario.vehicle), current=current,
                    capability=capability or _standard_capability(
                        float(scenario.vehicle.battery_voltage)), nets=nets_of(scenario))


def scheduled_mission_time(plan: PlanInput, scenario: Scenario, current: Any = None,
                           *, guidance: Guidance | None = None) -> float:
    """Path time at the headway schedule's segment ground speeds + the holds (s).

    ``current``: the flight's field (default: the scenario's; a uniform ``(vx, vy, vz)``
    is accepted). When every segment is flown at the cruise speed (still water) this is
    :func:`nominal_mission_time` exactly.
    """
    g = guidance or _schedule(plan, scenario, current_field(scenario, current))
    prof = g.profile
    live = prof.path.live
    if live.size == 0 or bool(np.all(prof.cap[live] == prof.cruise_speed)):
        return nominal_mission_time(plan, scenario)
    v = scenario.vehicle
    return prof.mission_time() + len(plan.inspection_waypoints) * v.hold_time


def default_time_limit(plan: PlanInput, scenario: Scenario, current: Any = None,
                       *, guidance: Guidance | None = None) -> float:
    """Three times the scheduled mission time (:func:`scheduled_mission_time`) + 60 s."""
    return 3.0 * scheduled_mission_time(plan, scenario, current, guidance=guidance) + 60.0


def exceeded_message(flight: Flight, bad: Exceeded) -> str:
    """One line: the leg (between which stops), its plan segment and the speeds."""
    from auvsim.envelope.flight import mission_leg

    stops = tuple(flight.plan.inspection_waypoints)
    leg = int(mission_leg(np.array([bad.segment]), stops)[0])
    names = ["G", *flight.world.inspection_labels]
    last = "G" if np.array_equal(flight.path.waypoints[0], flight.path.waypoints[-1]) \
        else "end"
    names.append(last)
    cx, cy, cz = bad.current
    cap = flight.guidance.profile.capability
    reserve = cap.reserve if cap is not None else _standard_capability().reserve
    return (f"the current ({cx:.3g}, {cy:.3g}, {cz:.3g}) m/s exceeds the vehicle's capability "
            f"on leg {leg} ({names[leg]} to {names[leg + 1]}, plan segment {bad.segment}): "
            f"{bad.required:.3f} m/s through the water needed to make {bad.ground_speed:g} m/s "
            f"over ground, {bad.available:.3f} m/s available with the "
            f"{round(100 * reserve)} % control reserve")


# ---------------------------------------------------------------------------------------
# assemble


@dataclass(eq=False)
class Flight:
    """Everything one flight needs, assembled by :func:`assemble` and flown by :func:`fly`.

    ``scenario`` is the scenario as given (it names the run); ``world.scenario`` carries
    the flight's ``current``. ``seed`` is recorded in run.json: the nominal flight draws
    no random numbers (same inputs, same flight, bit for bit); it is the seed the
    disturbance draws of the uncertainty studies (navigation error, turbulence) use.
    """

    scenario: Scenario
    plan: PlanInput
    current: CurrentField
    world: World
    data: mujoco.MjData
    vehicle: Vehicle
    path: Path
    guidance: Guidance
    monitor: Monitor
    recorder: Recorder
    rates: Rates
    time_limit: float
    feedforward: bool
    seed: int
    setup_s: float = 0.0  # wall clock of the assembly
    disturbance: RunDisturbance | None = None  # an envelope run's draws (DESIGN.md §10)
    navigation: NavigationEstimate | None = None  # what guidance and control see


def assemble(
    scenario: Scenario,
    plan: Any,
    *,
    current: Any = None,
    seed: int = 0,
    control_hz: float = DEFAULT_CONTROL_HZ,
    record_hz: float = DEFAULT_RECORD_HZ,
    time_limit: float | None = None,
    timestep: float = DEFAULT_TIMESTEP,
    current_feedforward: bool = True,
    disturbance: RunDisturbance | None = None,
    compiled_hydrodynamics: bool | None = None,
) -> Flight:
    """Build the :class:`Flight` of ``plan`` (a :class:`PlanInput`, a ``Plan`` or a path).

    See :func:`auvsim.runner.simulate` for the arguments. A ``disturbance`` replaces the
    current with its own field (mean and turbulence), offsets the start position and
    gives the flight its navigation estimate and thruster fault.
    ``compiled_hydrodynamics``: see :func:`use_compiled_hydrodynamics` (None: auto).
    """
    setup0 = time.perf_counter()
    plan = plan_input(plan, scenario)
    spec = current_field(scenario, current)
    wp = np.asarray(plan.waypoints, dtype=float)
    start = None
    if disturbance is not None:
        pos, yaw = start_pose(scenario, wp)
        start = [*(pos + np.asarray(disturbance.start_offset)), yaw]
    world = build_world(dataclasses.replace(scenario, current=spec), waypoints=wp,
                        inspection_points=plan.inspection_positions, timestep=timestep,
                        vehicle_start=start)
    model = world.model
    set_thrust_limits(model, t200_curve(scenario.vehicle.battery_voltage).limits)
    params = VehicleParams.from_model(model)
    capability = Capability.of(params, ThrustAllocator(thruster_matrix(model),
                                                       params.thrust_limits))
    nets = nets_of(scenario)
    # the default time limit: the schedule in the run's mean current (before turbulence)
    mean = spec if disturbance is None else dataclasses.replace(
        spec, velocity=disturbance.mean_current)
    schedule = _schedule(plan, scenario, mean, capability)
    default_limit = default_time_limit(plan, scenario, mean, guidance=schedule)
    compiled = use_compiled_hydrodynamics(
        compiled_hydrodynamics,
        scheduled_mission_time(plan, scenario, mean, guidance=schedule) / timestep)
    limit = default_limit if time_limit is None else float(time_limit)
    if not (math.isfinite(limit) and limit > 0):
        raise UserError(f"the time limit must be a positive number of seconds, got {limit}")
    if disturbance is not None:
        spec = disturbance.current(spec, limit + 1.0)
    rates = Rates.of(float(model.opt.timestep), control_hz, record_hz)
    data = world.make_data()
    vehicle = assemble_vehicle(model, spec, control_hz=control_hz,
                               feedforward=current_feedforward,
                               supply_voltage=scenario.vehicle.battery_voltage,
                               compiled=compiled)
    path = Path(wp)
    qa, da = world.qpos_adr, world.dof_adr
    state0 = VehicleState.from_qpos_qvel(data.qpos[qa : qa + 7], data.qvel[da : da + 6])
    guidance = Guidance(
        path, list(plan.inspection_waypoints), world.inspection_look_at,
        GuidanceSettings.from_vehicle(scenario.vehicle),
        current=spec if current_feedforward else None,
        initial_yaw=state0.yaw, capability=capability, nets=nets, compiled=compiled,
    )
    monitor = Monitor(
        model,
        vehicle_body=world.vehicle_body,
        hull_geoms=list(world.hull_geoms),
        obstacles=world.obstacle_geoms,
        thruster_actuators=world.thruster_actuators,
        waypoints=path,
        inspection_waypoints=list(plan.inspection_waypoints),
        inspection_labels=world.inspection_labels,
        arrival_tolerance=scenario.vehicle.arrival_tolerance,
        current=spec,
        time_limit=limit,
        thrusters=vehicle.thrusters,
        hotel_load_w=scenario.vehicle.hotel_load,
        compiled=compiled,
    )
    monitor.start(data)
    rows = min(limit, 4 * default_limit) * rates.record_hz
    recorder = Recorder(world, monitor, capacity=int(rows) + 16, compiled=compiled)
    return Flight(scenario, plan, spec, world, data, vehicle, path, guidance, monitor,
                  recorder, rates, limit, bool(current_feedforward), int(seed),
                  time.perf_counter() - setup0, disturbance,
                  None if disturbance is None else disturbance.navigation())


# ---------------------------------------------------------------------------------------
# fly


@dataclass
class FlightLog:
    """How a flight ended: status and message, physics steps and controller updates,
    the mission clock at the end (s), the loop's wall clock (s) and its split by stage
    (:data:`STAGES`, and ``"fast"``: the compiled loop's time, where it ran)."""

    status: str
    message: str
    steps: int
    updates: int
    t_end: float
    wall_s: float
    stage_s: dict[str, float] = field(default_factory=dict)


# s of mission between the compiled loop's returns for the progress bar and the wall-clock
# limit (1 s with a bar; quiet, the limit is checked every 10 s: ~10-20 ms of wall time)
QUIET_PROGRESS_S = 10.0


def _fault_of(flight: Flight) -> ThrusterFault | None:
    """The flight's thruster fault (None: none)."""
    return None if flight.disturbance is None else flight.disturbance.fault


class _FastLoop:
    """The Python side of the compiled flight loop (:mod:`auvsim.loop_kernel`) for one
    flight: its arguments, packed once, and the state it shares with the Python stages
    (the guidance's mode, the controller's hold, the recorder's row count)."""

    def __init__(self, flight: Flight, lk: Any) -> None:
        world, data = flight.world, flight.data
        model = world.model
        hydro, controller = flight.vehicle.hydro, flight.vehicle.controller
        mon, rec, guidance = flight.monitor, flight.recorder, flight.guidance
        self.lk, self.data, self.flight = lk, data, flight
        _, binding = hydro._views(data)
        self.binding = binding
        acts = np.asarray(world.thruster_actuators, dtype=np.int64)
        iv = np.zeros(lk.NI, dtype=np.int64)
        iv[lk.I_MODEL], iv[lk.I_DATA] = int(model._address), int(data._address)
        iv[lk.I_TIME] = data.energy.ctypes.data - 8  # mjData: time, then energy[2]
        # mjData: ncon follows warning[] and timer[] (its 16-byte mjTimerStat)
        iv[lk.I_NCON] = data.timer.duration.ctypes.data + 16 * len(data.timer)
        iv[lk.I_QPOS] = data.qpos.ctypes.data + 8 * world.qpos_adr
        iv[lk.I_QVEL] = data.qvel.ctypes.data + 8 * world.dof_adr
        iv[lk.I_CTRL] = data.ctrl.ctypes.data
        iv[lk.I_NU] = len(data.ctrl)
        iv[lk.I_ARMED] = binding._armed.ctypes.data
        iv[lk.I_HTIME] = binding._time.ctypes.data
        iv[lk.I_NCTRL], iv[lk.I_NREC] = flight.rates.control_steps, flight.rates.record_steps
        iv[lk.I_GS] = guidance._S
        iv[lk.I_NACT] = len(acts)
        fv = np.zeros(lk.NF)
        fv[lk.F_CDT] = flight.rates.control_dt
        fv[lk.F_PERIOD] = controller.period
        fv[lk.F_STALL] = guidance.settings.stall_time
        fv[lk.F_EVERY] = 1.0
        nav, fault = flight.navigation, _fault_of(flight)
        iv[lk.I_FAULT] = -1 if fault is None else fault.thruster
        if fault is not None:
            fv[lk.F_FSCALE], fv[lk.F_FSTART] = fault.scale, fault.t_start
        pk = mon._kernel
        hp = binding.params if binding is not None else np.zeros(1)
        # the water of the turbulence of a uniform profile: the hydrodynamics' parameters
        # hold it (mean velocity and turbulence rows) for the monitor and the guidance
        from auvsim import guidance_kernel, hydro_kernel
        from auvsim.monitor_kernel import _O_WATER

        def turbulent_uniform(c: Any) -> bool:
            return bool(binding is not None and c is hydro.current
                        and isinstance(c, TurbulentCurrent) and c.profile == "uniform"
                        and hp[hydro_kernel._MODE] == hydro_kernel.MODE_TURBULENT
                        and hp[hydro_kernel._PROF] == 0.0)

        iv[lk.I_WATER] = int(pk.F[_O_WATER]) if pk.given_water else -1
        water_ok = not pk.given_water or turbulent_uniform(mon.current)
        # the capability check once a second in that water, where it passes
        cap = guidance_kernel.pack_capability(guidance.profile)
        check = cap is not None and turbulent_uniform(guidance.current)
        iv[lk.I_CHECK] = 1 if check else 0
        self.capability = cap if cap is not None and check else np.zeros(1)
        self.guidance = guidance
        self.nav = nav
        iv[lk.I_NAV] = 0 if nav is None else 1
        self.estimate = np.zeros(7)  # the estimate seen at the last update: pos, quat
        self.iv, self.fv, self.acts = iv, fv, acts
        self.args = (pk.N, pk.F, guidance._A, controller.kernel_params, controller._state,
                     controller._out, rec._rec, acts, hp)
        self._no_nav = (np.zeros(5), np.zeros(6), np.zeros(3))
        self.controller, self.monitor, self.recorder = controller, mon, rec
        # the two fields found by the layout above, checked against the bindings' own
        # (ncon and the four counts after it): else the per-update loop
        counts = np.ctypeslib.as_array((ctypes.c_int * 5).from_address(int(iv[lk.I_NCON])))
        self.ok = (water_ok
                   and ctypes.c_double.from_address(int(iv[lk.I_TIME])).value == data.time
                   and counts.tolist() == [data.ncon, data.ne, data.nf, data.nl, data.nefc])

    @staticmethod
    def covers(flight: Flight) -> Any:
        """:mod:`auvsim.loop_kernel` where it covers ``flight`` (every stage on its twin;
        the water the monitor is given only a uniform profile's turbulence, checked when
        the loop is packed), else None (the per-update loop)."""
        from auvsim import hydro_kernel, loop_kernel

        v, mon = flight.vehicle, flight.monitor
        if not (loop_kernel.AVAILABLE and v.hydro.compiled and hydro_kernel.AVAILABLE
                and mon._kernel is not None
                and flight.guidance._A is not None and v.controller._kernel is not None
                and flight.recorder._rec is not None
                and len(flight.world.thruster_actuators) == 8):
            return None
        return loop_kernel

    def seen(self, data: mujoco.MjData) -> VehicleState:
        """The state guidance and control saw at the compiled loop's last update: the
        truth, or with a navigation estimate the estimate it took
        (:meth:`NavigationEstimate.seen`)."""
        qa, da = self.flight.world.qpos_adr, self.flight.world.dof_adr
        state = VehicleState.from_qpos_qvel(data.qpos[qa : qa + 7], data.qvel[da : da + 6])
        if self.nav is None:
            return state
        e = self.estimate
        return VehicleState(position=e[0:3].copy(), quaternion=e[3:7].copy(),
                            velocity=state.velocity, angular_velocity=state.angular_velocity)

    def ready(self, data: mujoco.MjData) -> bool:
        """Whether the twins are bound to ``data`` now (the first update binds them)."""
        b = self.binding
        return (b is not None and b.active() and self.monitor._data is data
                and self.recorder._data is data and b.bound)

    def run(self, step: int, shown: float, mode: int, has_g: bool, updates: int) -> int:
        """:func:`auvsim.loop_kernel.run` from grid ``step``: its ``RET_*`` code."""
        lk, iv, fv, c = self.lk, self.iv, self.fv, self.controller
        iv[lk.I_STEP], iv[lk.I_MODE], iv[lk.I_HAS_G] = step, mode, has_g
        iv[lk.I_UPDATES], iv[lk.I_ROW], iv[lk.I_SAMPLES] = updates, self.recorder.n, 0
        fv[lk.F_SHOWN] = shown
        fv[lk.F_TNEXT] = math.nan if c._t_next is None else c._t_next
        fv[lk.F_TOUT] = c._t_out
        nav = self.nav
        iv[lk.I_FAILING] = 0 if self.guidance._failing_since is None else 1
        ret = int(lk.run(iv, fv, *self.args, *(
            (nav.params, nav.state, nav.normals) if nav is not None else self._no_nav),
            self.estimate, self.capability))
        c._t_next = None if fv[lk.F_TNEXT] != fv[lk.F_TNEXT] else float(fv[lk.F_TNEXT])
        c._t_out = float(fv[lk.F_TOUT])
        if iv[lk.I_SAMPLES]:
            c._last = None
        self.recorder.n = int(iv[lk.I_ROW])
        return ret


def fly(flight: Flight, *, quiet: bool = True,
        wall_time_limit: float | None = None) -> FlightLog:
    """Fly ``flight`` from its start to the end of the mission (module docstring).

    With a disturbance, guidance and control get the navigation estimate of the state
    (the monitor and the recorder keep the truth) and the thruster fault scales the
    applied commands. ``wall_time_limit`` (s of wall clock) raises TimeoutError when
    the loop runs longer (checked at each update, and in the compiled loop at each
    second of mission).
    """
    model, data = flight.world.model, flight.data
    hydro, controller = flight.vehicle.hydro, flight.vehicle.controller
    guidance, monitor, rec = flight.guidance, flight.monitor, flight.recorder
    qa, da = flight.world.qpos_adr, flight.world.dof_adr
    acts = np.asarray(flight.world.thruster_actuators, dtype=int)
    nav = flight.navigation
    fault = _fault_of(flight)
    dt = flight.rates.timestep
    n_ctrl, n_rec = flight.rates.control_steps, flight.rates.record_steps
    control_dt = flight.rates.control_dt
    t0 = float(data.time)  # the mission clock is t0 + steps * dt (MuJoCo may reset its own)
    status, message = STATUS_COMPLETED, "the mission completed"
    step = 0
    g = None
    mode = int(GuidanceMode.TRANSIT)
    estimate = scheduled_mission_time(flight.plan, flight.scenario, guidance=guidance)
    bar = progress(total=round(estimate), desc=f"simulate {flight.scenario.name}", unit="s",
                   quiet=quiet)
    shown = 0
    updates = 0
    clock = time.perf_counter
    spent = dict.fromkeys(STAGES, 0.0)
    wall0 = clock()
    fast_k = _FastLoop.covers(flight)
    fast = None if fast_k is None else _FastLoop(flight, fast_k)
    if fast is not None and not fast.ok:
        fast = None
    if fast is not None and quiet:  # no bar to move: back to Python less often
        fast.fv[fast_k.F_EVERY] = QUIET_PROGRESS_S
    phase, code, stop = 0, 0, None
    try:
        while True:
            if fast is not None and fast.ready(data):
                # the compiled loop, until something rare: that one event in Python below
                c = clock()
                before = updates
                ret = fast.run(step, shown, mode, g is not None, updates)
                spent["fast"] = spent.get("fast", 0.0) + clock() - c
                iv = fast.iv
                step, updates, code = int(iv[fast_k.I_STEP]), int(iv[fast_k.I_UPDATES]), int(
                    iv[fast_k.I_CODE])
                phase = 0
                if ret == fast_k.RET_NAV:  # the next block of normals, then on
                    assert nav is not None
                    nav.refill()
                    continue
                if ret == fast_k.RET_GUIDANCE:
                    state = fast.seen(data)
                    g = guidance._compiled_output(code, data.time, state.position)
                    phase = 2
                elif updates > before:
                    g = guidance._compiled_output(0, data.time, data.qpos[qa : qa + 3])
                    mode = int(g.mode)
                if ret == fast_k.RET_PROGRESS:
                    bar.update(int(data.time - shown))
                    shown = int(data.time)
                    if wall_time_limit is not None and clock() - wall0 > wall_time_limit:
                        raise TimeoutError(f"the flight exceeded its wall-clock limit of "
                                           f"{wall_time_limit:g} s at t = {data.time:.1f} s")
                    continue
                if ret == fast_k.RET_CONTACT:  # the rest of hydro.step's chunk, in Python
                    monitor.observe_contacts(data, data.time - model.opt.timestep)
                    nxt = int(iv[fast_k.I_NEXT])
                    c4 = clock()
                    hydro.step(data, nxt - step, monitor.observe_contacts)
                    spent["physics"] += clock() - c4
                    step = nxt
                    if data.time - shown >= 1.0:
                        bar.update(int(data.time - shown))
                        shown = int(data.time)
                    continue
                phase = {fast_k.RET_MONITOR: 1, fast_k.RET_GUIDANCE: 2, fast_k.RET_RECORD: 3,
                         fast_k.RET_CLEAR: 4}[ret]
            at_ctrl = step % n_ctrl == 0
            at_rec = step % n_rec == 0
            if at_ctrl and phase <= 2:
                c0 = c1 = clock()
                if phase <= 1:
                    if phase == 0:
                        if step > 0:
                            mujoco.mj_kinematics(model, data)
                            mujoco.mj_collision(model, data)
                        # the start is observed too (a vehicle placed inside a cage is a
                        # contact)
                        stop = monitor.observe_check(data, control_dt if step > 0 else 0.0)
                    else:  # the compiled loop's observation, finished in Python
                        stop = monitor._observed(data, data.time, data.ncon, code)
                    c1 = clock()
                    spent["monitor"] += c1 - c0
                    if stop is not None:
                        status, message = stop
                        break
                    state = VehicleState.from_qpos_qvel(data.qpos[qa : qa + 7],
                                                        data.qvel[da : da + 6])
                    if nav is not None:  # guidance and control see the navigation estimate
                        state = nav.seen(data.time, state)
                    g = guidance.update(data.time, state.position, state.velocity, state.yaw)
                assert g is not None
                mode = int(g.mode)
                c2 = clock()
                spent["guidance"] += c2 - c1
                if g.mode == GuidanceMode.DONE:
                    rec.sample(data, g, mode)
                    break
                if guidance.exceeded is not None:
                    rec.sample(data, g, mode)
                    status = STATUS_EXCEEDS_CAPABILITY
                    message = exceeded_message(flight, guidance.exceeded)
                    break
                if guidance.stalled:
                    rec.sample(data, g, mode)
                    status, message = STATUS_STALLED, (
                        f"no progress along the path for {guidance.settings.stall_time:g} s "
                        f"(at t = {data.time:.1f} s, {g.path_s:.1f} of "
                        f"{guidance.length:.1f} m flown)"
                    )
                    break
                thrust = controller.thrust_command(data.time, state, g)
                data.ctrl[acts] = thrust if fault is None else fault.apply(data.time, thrust)
                if wall_time_limit is not None and clock() - wall0 > wall_time_limit:
                    raise TimeoutError(f"the flight exceeded its wall-clock limit of "
                                       f"{wall_time_limit:g} s at t = {data.time:.1f} s")
                updates += 1
                spent["control"] += clock() - c2
            elif at_rec and phase == 0:
                mujoco.mj_kinematics(model, data)
                mujoco.mj_collision(model, data)
            if at_rec and phase <= 3:
                c3 = clock()
                rec.sample(data, g, mode)
                spent["record"] += clock() - c3
            elif phase == 4:  # the compiled loop wrote the row but its clearance
                rec._python_clearance(data, rec.n - 1)
            phase = 0
            nxt = min((step // n_ctrl + 1) * n_ctrl, (step // n_rec + 1) * n_rec)
            c4 = clock()
            # every step with a contact is shown to the monitor: no contact goes unseen
            hydro.step(data, nxt - step, monitor.observe_contacts)
            spent["physics"] += clock() - c4
            step = nxt
            if data.time - shown >= 1.0:
                bar.update(int(data.time - shown))
                shown = int(data.time)
    finally:
        bar.close()
    wall = clock() - wall0
    return FlightLog(status, message, step, updates, t0 + step * dt, wall, spent)
