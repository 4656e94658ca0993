"""Fly a plan in MuJoCo and say with evidence whether it is safe: run.json.

:func:`simulate` is assemble-then-fly: :func:`auvsim.flight.assemble` builds the
:class:`~auvsim.flight.Flight` (world, vehicle, guidance, monitor, recorder on one step
grid) and :func:`auvsim.flight.fly` flies it (the module docstring of
:mod:`auvsim.flight` gives the rates and the ways a flight ends); this module turns the
outcome into :class:`RunRecord`, run.json (DESIGN.md §5 keys plus those of
docs/ARCHITECTURE.md), and the :class:`Trajectory`. :func:`save_run` writes both
atomically, trajectory first, so a run.json never names a file that is not there.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from auvcommon import __version__
from auvcommon.io import to_jsonable
from auvsim.disturbances import RunDisturbance
from auvsim.flight import (
    DEFAULT_CONTROL_HZ,
    DEFAULT_RECORD_HZ,
    DEFAULT_TIMESTEP,
    STATUS_COMPLETED,
    Flight,
    FlightLog,
    assemble,
    current_field,
    default_time_limit,
    fly,
)
from auvsim.monitor import ELECTRICAL_MODEL, ENERGY_MODEL
from auvsim.rundir import (
    TRAJECTORY_KEYS,
    WALL_CLOCK_KEYS,
    Trajectory,
    load_trajectory,
    read_run,
    save_run,
)
from planner.scenario import Scenario, builtin_names

__all__ = [
    "DEFAULT_CONTROL_HZ",
    "DEFAULT_RECORD_HZ",
    "DEFAULT_TIMESTEP",
    "TRAJECTORY_KEYS",
    "WALL_CLOCK_KEYS",
    "RunRecord",
    "battery_figures",
    "finish_run",
    "Trajectory",
    "current_field",
    "default_time_limit",
    "load_trajectory",
    "read_run",
    "save_run",
    "simulate",
]



# ---------------------------------------------------------------------------------------
# results




@dataclass(eq=False)
class RunRecord:
    """run.json: what happened when a plan was flown (DESIGN.md §5 + ARCHITECTURE.md)."""

    scenario: str
    status: str
    status_message: str
    completed: bool
    contacts: int
    contact_events: list[dict[str, Any]]
    min_clearance_m: float | None
    min_clearance_obstacle: str
    min_clearance_time_s: float | None
    clearance_by_obstacle: dict[str, float | None]
    cross_track_error_m: dict[str, float]
    inspection_points_reached: int
    inspection_points_total: int
    inspection_points: list[dict[str, Any]]
    mission_time_s: float
    energy_j: float
    energy_model: str
    thrust_impulse_ns: float
    thruster_saturation_s: float
    thruster_saturation_by_thruster_s: list[float]
    max_penetration_m: float
    path_length_planned_m: float
    path_length_flown_m: float
    depth_range_m: list[float]
    current: list[float]
    current_feedforward: bool
    seed: int
    sim_steps: int
    control_steps: int  # controller updates
    physics_timestep_s: float
    control_hz: float
    record_hz: float
    time_limit_s: float
    wall_time_s: float
    real_time_factor: float
    mujoco_warnings: dict[str, int]
    plan: dict[str, Any]
    setup_time_s: float = 0.0  # wall clock: world build, gain design (cached per process)
    loop_time_s: dict[str, float] = field(default_factory=dict)  # wall clock, by stage
    plan_file: str | None = None
    trajectory_file: str | None = None
    version: str = f"auvsim {__version__}"
    extra: dict[str, Any] = field(default_factory=dict)
    # electrical energy and the battery (auvsim.monitor.ELECTRICAL_MODEL); energy_j above
    # stays the mechanical figure
    electrical_energy_wh: float = 0.0
    thruster_energy_wh: float = 0.0
    hotel_energy_wh: float = 0.0
    electrical_model: str = ELECTRICAL_MODEL
    battery_wh: float = 0.0
    battery_voltage_v: float = 0.0
    battery_reserve: float = 0.0
    battery_fraction_used: float = 0.0
    endurance_left_s: float | None = None  # the usable rest above the reserve, at mean power
    battery_below_reserve: bool = False

    @property
    def success(self) -> bool:
        """True only for a completed mission with zero contacts that leaves the battery's
        reserve (exit code 0)."""
        return self.completed and self.contacts == 0 and not self.battery_below_reserve

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        extra = d.pop("extra")
        d.update(extra)
        return to_jsonable(d)


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


# ---------------------------------------------------------------------------------------
# the simulation


def simulate(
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
    quiet: bool = True,
    disturbance: RunDisturbance | None = None,
    wall_time_limit: float | None = None,
    compiled_hydrodynamics: bool | None = None,
) -> tuple[RunRecord, Trajectory]:
    """Fly ``plan`` (a :class:`PlanInput`, a planner ``Plan`` or a plan.json path).

    ``current`` overrides the scenario's current (a uniform ``(vx, vy, vz)`` in m/s or a
    :class:`CurrentField`). ``current_feedforward`` gives the guidance and the controller
    the current (as a DVL/INS estimate would); when False the controller's integrators
    alone fight it. ``seed`` is recorded in run.json: the nominal flight draws no random
    numbers (same inputs, same run, bit for bit); it is the seed of the disturbance draws
    (navigation error, turbulent currents) that the uncertainty studies add.
    ``time_limit`` defaults to :func:`auvsim.flight.default_time_limit`.
    :func:`auvsim.flight.assemble` builds the flight, :func:`auvsim.flight.fly` flies it.

    ``disturbance`` (an envelope run, :class:`auvsim.disturbances.RunDisturbance`) flies
    the plan in its drawn current (mean and turbulence, through the one field), with the
    guidance and controller seeing its navigation estimate (contacts and clearance use
    the truth), its thruster fault on the applied commands and its start offset;
    run.json then records it under ``disturbance``. ``wall_time_limit`` (s of wall
    clock) raises TimeoutError when the flight runs longer. ``compiled_hydrodynamics``:
    :func:`auvsim.flight.use_compiled_hydrodynamics` (None: auto; the same run either way).
    """
    flight = assemble(scenario, plan, current=current, seed=seed, control_hz=control_hz,
                      record_hz=record_hz, time_limit=time_limit, timestep=timestep,
                      current_feedforward=current_feedforward, disturbance=disturbance,
                      compiled_hydrodynamics=compiled_hydrodynamics)
    log = fly(flight, quiet=quiet, wall_time_limit=wall_time_limit)
    return finish_run(flight, log)


def finish_run(flight: Flight, log: FlightLog) -> tuple[RunRecord, Trajectory]:
    """The :class:`RunRecord` and :class:`Trajectory` of ``flight`` flown (``log``)."""
    traj = Trajectory(**flight.recorder.arrays())
    record = _make_record(flight, log, traj)
    if flight.disturbance is not None:
        record.extra["disturbance"] = flight.disturbance.to_json()
    return record, traj


def scenario_key(scenario: Scenario) -> str:
    """How run.json names the scenario: the built-in name, or the TOML file's absolute path."""
    src = scenario.source
    if not src or src in builtin_names():
        return src or scenario.name
    path = Path(src)
    return str(path.resolve()) if path.exists() else src


def battery_figures(electrical_j: float, mission_s: float, battery_wh: float,
                    reserve: float) -> dict[str, Any]:
    """The battery's share of a mission: fraction used, endurance left, below the reserve.

    ``fraction = E / (V C)``; the endurance left is the usable rest above the reserve,
    ``(1 - reserve - fraction) V C``, at the mission's mean power ``E / t`` (None for a
    mission that drew nothing); below the reserve when ``fraction > 1 - reserve``.
    """
    wh = electrical_j / 3600.0
    used = wh / battery_wh if battery_wh > 0 else math.inf
    rest_j = max(0.0, 1.0 - reserve - used) * battery_wh * 3600.0
    mean_w = electrical_j / mission_s if mission_s > 0 else 0.0
    return {
        "battery_fraction_used": used,
        "endurance_left_s": rest_j / mean_w if mean_w > 0 else None,
        "battery_below_reserve": used > 1.0 - reserve,
    }


def _make_record(flight: Flight, log: FlightLog, traj: Trajectory) -> RunRecord:
    """run.json of a flown flight and its trajectory."""
    res = flight.monitor.result(flight.data)
    plan, rates = flight.plan, flight.rates
    depth = -traj.pos[:, 2] if len(traj) else np.zeros(1)
    vs = flight.scenario.vehicle
    battery = battery_figures(res.electrical_energy_j, log.t_end, vs.battery_wh,
                              vs.battery_reserve)
    return RunRecord(
        scenario=scenario_key(flight.scenario),
        status=log.status,
        status_message=log.message,
        completed=log.status == STATUS_COMPLETED,
        contacts=res.contacts,
        contact_events=[e.to_json() for e in res.contact_events],
        min_clearance_m=_finite(res.min_clearance_m),
        min_clearance_obstacle=res.min_clearance_obstacle,
        min_clearance_time_s=_finite(res.min_clearance_time_s) if res.observations else None,
        clearance_by_obstacle={k: _finite(v) for k, v in res.clearance_by_obstacle.items()},
        cross_track_error_m={"rms": res.cross_track_rms_m, "max": res.cross_track_max_m},
        inspection_points_reached=res.inspection_points_reached,
        inspection_points_total=len(res.inspections),
        inspection_points=[r.to_json() for r in res.inspections],
        mission_time_s=log.t_end,
        energy_j=res.energy_j,
        energy_model=ENERGY_MODEL,
        thrust_impulse_ns=res.thrust_impulse_ns,
        thruster_saturation_s=res.saturation_time_s,
        thruster_saturation_by_thruster_s=res.saturation_by_thruster_s,
        max_penetration_m=res.max_penetration_m,
        path_length_planned_m=plan.length_m,
        path_length_flown_m=res.path_length_m,
        depth_range_m=[float(depth.min()), float(depth.max())],
        current=[float(v) for v in flight.current.velocity],
        current_feedforward=flight.feedforward,
        seed=flight.seed,
        sim_steps=int(log.steps),
        control_steps=int(log.updates),
        physics_timestep_s=rates.timestep,
        control_hz=rates.control_hz,
        record_hz=rates.record_hz,
        time_limit_s=flight.time_limit,
        wall_time_s=log.wall_s,
        real_time_factor=log.t_end / log.wall_s if log.wall_s > 0 else math.inf,
        mujoco_warnings=res.warnings,
        plan={
            "source": plan.source,
            "scenario": plan.scenario,
            "algorithm": plan.algorithm,
            "seed": plan.seed,
            "waypoints": len(plan.waypoints),
            "declared_length_m": plan.declared_length_m,
            "min_clearance_m": plan.min_clearance_m,
        },
        setup_time_s=flight.setup_s,
        loop_time_s={k: round(v, 6) for k, v in log.stage_s.items()},
        electrical_energy_wh=res.electrical_energy_j / 3600.0,
        thruster_energy_wh=res.thruster_electrical_j / 3600.0,
        hotel_energy_wh=res.hotel_electrical_j / 3600.0,
        battery_wh=vs.battery_wh,
        battery_voltage_v=vs.battery_voltage,
        battery_reserve=vs.battery_reserve,
        **battery,
    )
