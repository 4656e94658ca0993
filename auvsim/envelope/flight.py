"""The envelope's tasks: fly run ``k`` of a job, or one nominal probe of the current
tolerance, and boil the flight down to the record that envelope.json keeps.

Both functions run on Dask workers; a :class:`Job` is what they receive (plain data,
pickled once per task). Run ``k`` draws its disturbances with
:func:`auvsim.disturbances.draw` from :func:`auvsim.disturbances.run_rng` ``(seed, k)``,
so its result depends on nothing but the job and ``k``.
"""

from __future__ import annotations

import bisect
import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from auvcommon.current import CurrentField
from auvsim.disturbances import RunDisturbance, draw, run_rng, run_seed_sequence
from auvsim.planfile import PlanInput
from planner.scenario import Scenario
from planner.uncertainty import Uncertainty

__all__ = ["Job", "disturbance_of", "fly_probe", "fly_run", "leg_labels", "run_result"]


@dataclass(frozen=True, eq=False)
class Job:
    """One envelope: the mission, what to draw, the criteria and the flight settings.

    ``time_limit_s`` is the mission's sim-time limit (None: the simulator's default);
    ``wall_time_limit_s`` the wall clock one run may take before it is recorded as an
    error; ``nominal_duration_s`` the span fault times are drawn over.
    """

    scenario: Scenario
    plan: PlanInput
    uncertainty: Uncertainty
    seed: int
    min_clearance_m: float
    nominal_duration_s: float
    time_limit_s: float | None = None
    wall_time_limit_s: float | None = None
    control_hz: float = 25.0
    current_feedforward: bool = True
    #: the compiled hydrodynamics in the workers (None: the simulator's auto rule);
    #: :func:`auvsim.envelope.core.run_envelope` sets it from the work each worker gets
    compiled_hydrodynamics: bool | None = None

    def flight_settings(self) -> dict[str, Any]:
        """What a replay must fly with (envelope.json ``flight``)."""
        return {"control_hz": self.control_hz, "time_limit_s": self.time_limit_s,
                "current_feedforward": self.current_feedforward}


def disturbance_of(job: Job, k: int) -> RunDisturbance:
    """Run ``k``'s draws."""
    return draw(job.uncertainty, run_rng(job.seed, k), job.nominal_duration_s)


def _simulate(job: Job, disturbance: RunDisturbance,
              scenario: Scenario | None = None) -> tuple[Any, Any]:
    from auvsim.runner import simulate

    return simulate(job.scenario if scenario is None else scenario, job.plan,
                    disturbance=disturbance, seed=job.seed, control_hz=job.control_hz,
                    time_limit=job.time_limit_s,
                    current_feedforward=job.current_feedforward,
                    wall_time_limit=job.wall_time_limit_s, quiet=True,
                    compiled_hydrodynamics=job.compiled_hydrodynamics)


def mission_leg(segments: np.ndarray, inspection_waypoints: tuple[int, ...]) -> np.ndarray:
    """Mission leg (0 = G to the first inspection point) of each plan segment index."""
    stops = np.asarray(inspection_waypoints, dtype=int)
    return np.searchsorted(stops, np.asarray(segments, dtype=int), side="right")


def leg_labels(record: Any, plan: PlanInput) -> list[tuple[str, str]]:
    """``(from, to)`` of each mission leg: G, the inspection points in order, and G again
    (``end`` for a hand-made plan that does not return to its start)."""
    w = np.asarray(plan.waypoints, dtype=float)
    last = "G" if np.array_equal(w[0], w[-1]) else "end"
    names = ["G"] + [p["label"] for p in record.inspection_points] + [last]
    return list(zip(names[:-1], names[1:], strict=True))


def run_result(k: int, job: Job, disturbance: RunDisturbance, record: Any,
               traj: Any) -> dict[str, Any]:
    """envelope.json's record of run ``k`` (plus ``leg_labels``, which the summary takes
    from the first run and drops)."""
    labels = leg_labels(record, job.plan)
    n_legs = len(labels)
    legs = mission_leg(traj.leg, job.plan.inspection_waypoints)
    per_leg: list[float | None] = []
    for j in range(n_legs):
        c = traj.clearance[legs == j]
        per_leg.append(float(c.min()) if c.size else None)
    contact_legs = set()
    for ev in record.contact_events:
        i = max(0, bisect.bisect_right(traj.t.tolist(), float(ev["time"])) - 1)
        contact_legs.add(int(legs[i]) if len(legs) else 0)
    measured = [(v, j) for j, v in enumerate(per_leg) if v is not None]
    ss = run_seed_sequence(job.seed, k)
    return {
        "index": int(k),
        "seed_entropy": str(ss.entropy),
        "spawn_key": list(ss.spawn_key),
        "params": disturbance.to_json(),
        "contacts": int(record.contacts),
        "min_clearance_m": record.min_clearance_m,
        "min_clearance_obstacle": record.min_clearance_obstacle,
        "completed": bool(record.completed),
        "status": record.status,
        "mission_time_s": record.mission_time_s,
        "cross_track_max_m": record.cross_track_error_m["max"],
        "electrical_energy_wh": record.electrical_energy_wh,
        "battery_fraction_used": record.battery_fraction_used,
        "battery_below_reserve": bool(record.battery_below_reserve),
        "worst_leg": min(measured)[1] if measured else None,
        "leg_min_clearance_m": per_leg,
        "contact_legs": sorted(contact_legs),
        "contact_times_s": [float(e["time"]) for e in record.contact_events],
        "error": None,
        "leg_labels": [list(p) for p in labels],
    }


def fly_run(job: Job, k: int) -> dict[str, Any]:
    """Fly run ``k`` of ``job`` (a Dask task body, through ``execute.fly_batch``)."""
    d = disturbance_of(job, k)
    record, traj = _simulate(job, d)
    return run_result(k, job, d, record, traj)


def fly_probe(job: Job, speed: float, heading_deg: float) -> dict[str, Any]:
    """The nominal flight in a uniform current of ``speed`` m/s toward ``heading_deg``:
    ``ok`` when it completes with zero contacts and clearance >= the job's criterion."""
    ws = job.scenario.workspace
    uniform = CurrentField.uniform((0.0, 0.0, 0.0), seabed_z=ws.seabed_z,
                                   surface_z=float(ws.max[2]))
    record, _ = _simulate(job, RunDisturbance.uniform_current(speed, heading_deg),
                          dataclasses.replace(job.scenario, current=uniform))
    c = record.min_clearance_m
    ok = bool(record.completed and record.contacts == 0 and c is not None
              and c >= job.min_clearance_m)
    return {"ok": ok, "min_clearance_m": c, "contacts": int(record.contacts),
            "completed": bool(record.completed), "status": record.status}
