"""Mission monitor: contacts, clearance, tracking, inspection, energy, health.

The runner calls :meth:`Monitor.observe` once per control interval, after the physics
steps of that interval. The monitor reads only MuJoCo state and the plan; it does not
trust the guidance or the controller, so it can catch their mistakes:

- **Contacts**: every active ``data.contact`` between a hull geom and an obstacle geom
  (a cage or the seabed), at every observation and, through
  :meth:`Monitor.observe_contacts`, after every physics step that has any contact; and
  every observation where the signed hull-obstacle distance is negative (so a broken
  collision filter cannot hide a cut through a cage). Contact
  with the same obstacle in observations less than ``merge_gap_s`` apart is one
  :class:`ContactEvent` (time, deepest contact point, obstacle, maximum penetration).
- **Clearance**: exact signed distance from every hull geom to every obstacle geom with
  ``mujoco.mj_geomDistance`` (about 0.3 µs a pair here), per obstacle and overall. An
  obstacle is left out of an observation only where a bounding-ball lower bound proves
  its distance could change neither of the two minima nor the contact backstop (see
  :class:`Monitor`); the minima are the same, bit for bit.
- **Cross-track error**: exact distance from the vehicle origin to the planned polyline
  (nearest point over all segments, :class:`auvcommon.path.NearestCache`); RMS and
  maximum over all observations.
- **Inspection points**: a point is reached when the vehicle origin comes within the
  arrival tolerance; the first time and the time spent within it are kept.
- **Energy** (``ENERGY_MODEL``): mechanical thrust power, ∫ Σ_i |F_i · u_i| dt, with
  F_i the thruster's actual (lagged) force ``data.actuator_force`` and u_i the velocity
  of its site through the water along its thrust axis (``data.actuator_velocity`` minus
  the current projected on the axis). It is the work done against the water, not the
  battery energy: it is zero for a thruster pushing against nothing that moves. The
  thrust impulse ∫ Σ_i |F_i| dt is kept beside it as the effort measure that holding
  station in still water still registers.
- **Electrical energy** (``ELECTRICAL_MODEL``, with a thruster curve): ∫ (V Σ_i I_i + P_hotel)
  dt, I_i the published T200 current (:mod:`auvsim.thrusters`) of the PWM that makes the
  thruster's actual (lagged) force, V the supply (battery) voltage and P_hotel the hotel
  load (electronics, camera, lights); the battery's share of it is in run.json.
- **Path flown**: the length of the vehicle origin's track, sampled at the control rate.
- **Saturation**: time during which any thruster command sits at its ``ctrlrange``.
- **Health**: :meth:`Monitor.check` returns a stop status on a non-finite state
  (``"diverged"``), a new MuJoCo warning (``"mujoco_warning"``; MuJoCo resets the state
  after a bad acceleration, so a run must not go on silently) or the time limit
  (``"time_limit"``).
"""

from __future__ import annotations

import dataclasses
import math
import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

try:  # what np.einsum calls without ``optimize``: the same C routine, less wrapping
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # pragma: no cover - another NumPy layout
    _einsum = np.einsum

from auvcommon.current import CurrentField
from auvcommon.path import Path
from auvsim.thrusters import ThrusterCurve

__all__ = [
    "ELECTRICAL_MODEL",
    "ENERGY_MODEL",
    "ContactEvent",
    "InspectionRecord",
    "Monitor",
    "MonitorResult",
    "Sample",
]

ENERGY_MODEL = (
    "mechanical thrust power: integral over time of sum_i |F_i * u_i|, F_i the actual "
    "thruster force, u_i its site's velocity through the water along the thrust axis"
)
ELECTRICAL_MODEL = (
    "electrical energy: integral over time of V * sum_i I_i + P_hotel, I_i the published "
    "T200 current at the PWM that makes thruster i's actual force, V the battery voltage"
)
DISTANCE_CAP = 1.0e4  # m; mj_geomDistance clips at distmax, far above any farm size
PRUNE_RADIUS = 0.5  # m: the vehicle moves this far before the clearance bounds are renewed
BOUND_SLACK = 1.0e-6  # m taken off every clearance lower bound, far above its rounding


def pairwise_sum(x: Sequence[float]) -> float:
    """``numpy.add.reduce`` of a contiguous float64 vector, bit for bit, on plain floats.

    NumPy's pairwise summation, added to its identity 0.0: fewer than 8 terms in order;
    up to 128 eight running sums combined as ((r0 + r1) + (r2 + r3)) + ((r4 + r5) +
    (r6 + r7)) and the rest added in order; above that the halves (the first a multiple
    of 8), recursively. ``tests/test_monitor.py`` checks it against NumPy.
    """
    return 0.0 + _pairwise(x)


def _pairwise(x: Sequence[float]) -> float:
    n = len(x)
    if n < 8:
        res = 0.0
        for v in x:
            res += v
        return res
    if n <= 128:
        r0, r1, r2, r3, r4, r5, r6, r7 = x[:8]
        i = 8
        end = n - n % 8
        while i < end:
            r0 += x[i]
            r1 += x[i + 1]
            r2 += x[i + 2]
            r3 += x[i + 3]
            r4 += x[i + 4]
            r5 += x[i + 5]
            r6 += x[i + 6]
            r7 += x[i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += x[i]
            i += 1
        return res
    half = n // 2
    half -= half % 8
    return _pairwise(x[:half]) + _pairwise(x[half:])


@dataclass
class ContactEvent:
    """One contact between the hull and an obstacle, possibly lasting many steps."""

    obstacle: str
    time: float  # s, first observation in contact
    t_end: float  # s, last observation in contact
    position: list[float]  # contact point of the deepest penetration (world, m)
    vehicle_position: list[float]  # vehicle origin at the deepest penetration
    penetration_m: float  # maximum penetration depth (>= 0)
    observations: int = 1

    @property
    def duration_s(self) -> float:
        return self.t_end - self.time

    def to_json(self) -> dict[str, object]:
        return {
            "obstacle": self.obstacle,
            "time": round(self.time, 6),
            "t_end": round(self.t_end, 6),
            "duration_s": round(self.duration_s, 6),
            "position": [round(v, 6) for v in self.position],
            "vehicle_position": [round(v, 6) for v in self.vehicle_position],
            "penetration_m": round(self.penetration_m, 6),
            "observations": self.observations,
        }


@dataclass
class InspectionRecord:
    """How close the vehicle came to one inspection waypoint."""

    waypoint_index: int
    label: str
    position: list[float]
    min_distance_m: float = math.inf
    t_reached: float | None = None
    time_within_s: float = 0.0

    @property
    def reached(self) -> bool:
        return self.t_reached is not None

    def to_json(self) -> dict[str, object]:
        return {
            "waypoint_index": self.waypoint_index,
            "label": self.label,
            "position": self.position,
            "reached": self.reached,
            "t_reached": None if self.t_reached is None else round(self.t_reached, 6),
            "min_distance_m": round(self.min_distance_m, 6),
            "time_within_s": round(self.time_within_s, 6),
        }


@dataclass(frozen=True, slots=True)
class Sample:
    """What the monitor saw in one observation (the recorder stores some of it)."""

    t: float
    position: np.ndarray
    clearance: float  # min signed hull distance to any obstacle (m)
    nearest_obstacle: str
    cross_track: float  # distance to the planned polyline (m)
    segment: int  # index of the nearest plan segment
    in_contact: bool


_SAMPLE_SET = tuple(getattr(Sample, f.name).__set__ for f in dataclasses.fields(Sample))


def _sample(t: float, position: np.ndarray, clearance: float, nearest_obstacle: str,
            cross_track: float, segment: int, in_contact: bool) -> Sample:
    """``Sample(...)`` without the frozen dataclass's ``object.__setattr__`` per field."""
    s = object.__new__(Sample)
    st, sp, sc, sn, sx, sg, si = _SAMPLE_SET
    st(s, t)
    sp(s, position)
    sc(s, clearance)
    sn(s, nearest_obstacle)
    sx(s, cross_track)
    sg(s, segment)
    si(s, in_contact)
    return s


@dataclass
class MonitorResult:
    """Everything the monitor concluded over the run (the core of run.json)."""

    contact_events: list[ContactEvent]
    min_clearance_m: float
    min_clearance_time_s: float
    min_clearance_obstacle: str
    clearance_by_obstacle: dict[str, float]
    cross_track_rms_m: float
    cross_track_max_m: float
    inspections: list[InspectionRecord]
    energy_j: float
    thrust_impulse_ns: float
    saturation_time_s: float
    saturation_by_thruster_s: list[float]
    observed_time_s: float
    observations: int
    path_length_m: float = 0.0
    max_penetration_m: float = 0.0
    warnings: dict[str, int] = field(default_factory=dict)
    thruster_electrical_j: float = 0.0  # V * sum_i I_i integrated (0 without a curve)
    hotel_electrical_j: float = 0.0  # hotel load integrated

    @property
    def electrical_energy_j(self) -> float:
        """Electrical energy drawn from the battery (J): thrusters plus hotel load."""
        return self.thruster_electrical_j + self.hotel_electrical_j

    @property
    def contacts(self) -> int:
        return len(self.contact_events)

    @property
    def inspection_points_reached(self) -> int:
        return sum(r.reached for r in self.inspections)


class Monitor:
    """Watches a running simulation; see the module docstring for what it measures.

    The per-observation work is kept to plain floats and views into ``MjData`` bound
    once per data object (:meth:`_bind`). The clearance skips an obstacle only where a
    lower bound (below) proves that its exact distance could change nothing recorded:

    - the bound: every hull geom lies in a ball of radius r about the vehicle body's
      origin x (r = max |geom offset| + ``geom_rbound``), and every static obstacle in
      its own bounding ball (centre c, radius R = ``geom_rbound``) or, for a plane, below
      it; so d ≥ |x - c| - R - r (d ≥ n·(x - p) - r for a plane), which is 1-Lipschitz
      in x. At an anchor x0 the bounds b_j are taken once (less ``BOUND_SLACK``); within
      ``PRUNE_RADIUS`` ρ of x0, d_j ≥ b_j - ρ;
    - an observation skips obstacle j only while b_j - ρ > max(its minimum so far, 0)
      (so its per-obstacle minimum and the negative-distance backstop cannot change);
      a skipped obstacle whose bound b_j - |x - x0| does not exceed the minimum over
      the measured ones is measured too (nearest bound first), so the overall minimum
      and its obstacle (the first on ties) are those of all obstacles. A non-finite
      vehicle pose, or data whose kinematics have not run, measures every obstacle;
    - a trajectory row needs only the overall minimum: it measures the obstacles in
      the order of their bounds and stops at the first bound above the minimum so far
      (:meth:`clearance_and_cross_track`; at the state of the last observation it is
      that observation's value).

    The obstacles with a bound are primitive solids and planes on the world body (the
    model is not edited during a run); the others are measured at every observation.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        vehicle_body: int,
        hull_geoms: Sequence[int],
        obstacles: Mapping[str, int],
        thruster_actuators: Sequence[int],
        waypoints: np.ndarray | Path,
        inspection_waypoints: Sequence[int] = (),
        inspection_labels: Sequence[str] | None = None,
        arrival_tolerance: float = 0.5,
        current: CurrentField | None = None,
        time_limit: float | None = None,
        merge_gap_s: float = 0.25,
        thrusters: ThrusterCurve | None = None,
        hotel_load_w: float = 0.0,
        compiled: bool = False,
    ) -> None:
        if not hull_geoms:
            raise ValueError("the monitor needs at least one hull geom")
        if not obstacles:
            raise ValueError("the monitor needs at least one obstacle geom")
        self.model = model
        self.vehicle_body = int(vehicle_body)
        self.hull_geoms = tuple(int(g) for g in hull_geoms)
        self.obstacle_names = tuple(obstacles)
        self.obstacle_geoms = tuple(int(obstacles[n]) for n in self.obstacle_names)
        self._hull_set = frozenset(self.hull_geoms)
        self._obstacle_of = dict(zip(self.obstacle_geoms, self.obstacle_names, strict=True))
        self.actuators = np.asarray(thruster_actuators, dtype=int)
        trn = model.actuator_trntype[self.actuators]
        if np.any(trn != int(mujoco.mjtTrn.mjTRN_SITE)):
            raise ValueError("thruster actuators must use a site transmission")
        self._sites = model.actuator_trnid[self.actuators, 0].copy()
        a0 = int(self.actuators[0]) if len(self.actuators) else 0
        contiguous = np.array_equal(self.actuators, np.arange(a0, a0 + len(self.actuators)))
        self._act: slice | np.ndarray = (
            slice(a0, a0 + len(self.actuators)) if contiguous else self.actuators
        )
        s0 = int(self._sites[0]) if len(self._sites) else 0
        self._site_slice: slice | None = (
            slice(s0, s0 + len(self._sites))
            if np.array_equal(self._sites, np.arange(s0, s0 + len(self._sites))) else None
        )
        self._gear_lin = model.actuator_gear[self.actuators, :3].copy()  # (n, 3) site frame
        rng = model.actuator_ctrlrange[self.actuators]
        limited = model.actuator_ctrllimited[self.actuators].astype(bool)
        span = np.abs(rng[:, 1] - rng[:, 0])
        eps = 1e-6 * np.maximum(span, 1.0)
        self._ctrl_lo = np.where(limited, rng[:, 0] + eps, -np.inf)
        self._ctrl_hi = np.where(limited, rng[:, 1] - eps, np.inf)
        # the quick saturation test: above every lower and below every upper limit
        self._lo_hi1 = (float(self._ctrl_lo.max(initial=-np.inf)),
                        float(self._ctrl_hi.min(initial=np.inf)))
        self.current = current
        self._moving_water = current is not None and not current.is_still
        self.time_limit = time_limit
        self.merge_gap_s = float(merge_gap_s)
        self.thrusters = thrusters
        self.hotel_load_w = float(hotel_load_w)

        self.path = waypoints if isinstance(waypoints, Path) else Path(
            np.asarray(waypoints, dtype=float).reshape(-1, 3))
        w = self.path.waypoints
        self._ct = self.path.nearest_cache()
        labels = list(inspection_labels or [f"P{j + 1}" for j in range(len(inspection_waypoints))])
        if len(labels) != len(inspection_waypoints):
            raise ValueError("inspection_labels must match inspection_waypoints")
        self.arrival_tolerance = float(arrival_tolerance)
        self._insp = [
            InspectionRecord(int(i), labels[j], [float(v) for v in w[int(i)]])
            for j, i in enumerate(inspection_waypoints)
        ]
        self._insp_pos = w[list(inspection_waypoints)].reshape(-1, 3)
        self._insp_rel = np.empty_like(self._insp_pos)
        self._insp_d2 = np.empty(len(self._insp))

        self._fromto = np.zeros(6)
        self._warn0 = np.zeros(len(mujoco.MjData(model).warning.number), dtype=np.int32)
        self._warn0_bytes = self._warn0.tobytes()
        self._tol2 = self.arrival_tolerance**2
        self._t_ok = 0.0
        self._setup_bounds(model)
        self._data: mujoco.MjData | None = None
        # compiled: the per-update work as its exact twin (auvsim.monitor_kernel), where
        # that covers this monitor; None runs the Python below
        self._kernel: Any = None
        if compiled:
            from auvsim import monitor_kernel

            self._mk: Any = monitor_kernel
            self._kernel = monitor_kernel.pack(self)
        self._reset_accumulators()

    def _setup_bounds(self, model: mujoco.MjModel) -> None:
        """The clearance bounds of the class docstring: which obstacles have one."""
        body = self.vehicle_body
        hulls = self.hull_geoms
        self._one_hull = len(hulls) == 1
        gt = mujoco.mjtGeom
        solid = {int(gt.mjGEOM_SPHERE), int(gt.mjGEOM_CAPSULE), int(gt.mjGEOM_ELLIPSOID),
                 int(gt.mjGEOM_CYLINDER), int(gt.mjGEOM_BOX)}  # inside their rbound ball
        plane = int(gt.mjGEOM_PLANE)
        bounded = all(int(model.geom_bodyid[h]) == body and int(model.geom_type[h]) in solid
                      for h in hulls)
        self._r_hull = max(
            math.hypot(*model.geom_pos[h].tolist()) + float(model.geom_rbound[h]) for h in hulls
        ) if bounded else math.inf
        self._balls: list[int] = []  # obstacle indices bounded by a ball
        self._planes: list[int] = []  # obstacle indices that are static planes
        self._always: list[int] = []  # obstacle indices measured at every observation
        self._radius: dict[int, float] = {}
        self._static_pos: dict[int, list[float]] = {}  # geom_xpos once kinematics ran
        for j, g in enumerate(self.obstacle_geoms):
            kind = int(model.geom_type[g])
            if bounded and int(model.geom_bodyid[g]) == 0 and kind in (solid | {plane}):
                (self._planes if kind == plane else self._balls).append(j)
                self._radius[j] = float(model.geom_rbound[g])
                self._static_pos[j] = model.geom_pos[g].tolist()
            else:
                self._always.append(j)
        self._prunable = bool(self._balls or self._planes)
        self._all = list(range(len(self.obstacle_geoms)))

    # -----------------------------------------------------------------------------------

    def _reset_accumulators(self) -> None:
        self._events: list[ContactEvent] = []
        self._open: dict[str, ContactEvent] = {}
        self._min_clear = math.inf
        self._min_clear_t = 0.0
        self._min_clear_obs = ""
        self._by = [math.inf] * len(self.obstacle_names)  # per obstacle, obstacle order
        self._ct_sq = 0.0
        self._ct_max = 0.0
        self._n = 0
        self._t_obs = 0.0
        self._energy = 0.0
        self._impulse = 0.0
        self._elec = 0.0
        self._hotel = 0.0
        self._sat_any = 0.0
        self._sat = np.zeros(len(self.actuators))
        self._max_pen = 0.0
        self._path = 0.0
        self._prev_pos: list[float] | None = None
        self._insp_min2 = np.full(len(self._insp), np.inf)
        self._anchor: list[float] | None = None
        self._last: tuple[mujoco.MjData, bytes, float | None, float] | None = None
        if self._kernel is not None:
            self._mk.reset(self._kernel)

    def _bind(self, data: mujoco.MjData) -> None:
        """Views into ``data`` read at every observation (its buffers never move)."""
        self._data = data
        self._anchor = None  # the bounds are renewed on this data's kinematics
        act = self._act
        self._v_pos = data.xpos[self.vehicle_body]
        self._v_quat = data.xquat[self.vehicle_body]
        self._v_qpos, self._v_qvel, self._v_qacc = data.qpos, data.qvel, data.qacc
        self._v_warn = data.warning.number
        if isinstance(act, slice):
            self._v_force = data.actuator_force[act]
            self._v_speed = data.actuator_velocity[act]
            self._v_ctrl = data.ctrl[act]
        ss = self._site_slice
        if ss is not None:
            self._v_site_xmat = data.site_xmat[ss].reshape(-1, 3, 3)
            self._v_site_xpos = data.site_xpos[ss]
        if self._kernel is not None:
            self._mk.bind(self._kernel, self, data)

    def start(self, data: mujoco.MjData) -> None:
        """Begin a run: forget earlier observations and take the warning baseline."""
        self._reset_accumulators()
        self._warn0 = data.warning.number.copy()
        self._warn0_bytes = self._warn0.tobytes()
        self._t_ok = float(data.time)
        self._prev_pos = data.xpos[self.vehicle_body].tolist()
        for r in self._insp:
            r.min_distance_m, r.t_reached, r.time_within_s = math.inf, None, 0.0
        if self._kernel is not None:
            self._mk.start(self._kernel, self._warn0, self._t_ok, self._prev_pos)

    def check(self, data: mujoco.MjData) -> tuple[str, str] | None:
        """A stop ``(status, message)`` if the run must end now, else ``None``."""
        if data is not self._data:
            self._bind(data)
        if self._kernel is not None:
            return self._check_compiled(data)
        isfinite = math.isfinite
        if not (
            all(map(isfinite, self._v_qpos.tolist())) and all(map(isfinite, self._v_qvel.tolist()))
            and all(map(isfinite, self._v_qacc.tolist()))
        ):
            return "diverged", f"the simulation state became non-finite at t = {data.time:.3f} s"
        counts = self._v_warn
        if counts.tobytes() != self._warn0_bytes and (counts > self._warn0).any():
            new = np.flatnonzero(counts > self._warn0)
            name = mujoco.mjtWarning(int(new[0])).name
            # MuJoCo resets the state (and its clock) on a bad acceleration: report the
            # last time this check saw a healthy state
            return "mujoco_warning", (
                f"MuJoCo raised {name} after t = {self._t_ok:.3f} s (the simulation became "
                "unstable)"
            )
        if self.time_limit is not None and data.time >= self.time_limit:
            return "time_limit", (
                f"the mission did not finish within its time limit of {self.time_limit:.1f} s"
            )
        self._t_ok = float(data.time)
        return None

    def warnings(self, data: mujoco.MjData) -> dict[str, int]:
        """MuJoCo warnings raised since :meth:`start`, by name."""
        out = {}
        for i, n in enumerate(data.warning.number - self._warn0):
            if n > 0:
                out[mujoco.mjtWarning(i).name] = int(n)
        return out

    # -----------------------------------------------------------------------------------

    def clearance(self, data: mujoco.MjData) -> np.ndarray:
        """Signed distance (m) from the hull to each obstacle, in ``obstacle_names`` order."""
        return np.array(self._clearance(data))

    def _clearance(self, data: mujoco.MjData) -> list[float]:
        m, ft, dist, cap = self.model, self._fromto, mujoco.mj_geomDistance, DISTANCE_CAP
        hulls = self.hull_geoms
        if len(hulls) == 1:
            h = hulls[0]
            return [dist(m, data, h, og, cap, ft) for og in self.obstacle_geoms]
        return [min(dist(m, data, h, og, cap, ft) for h in hulls) for og in self.obstacle_geoms]

    def _distance(self, data: mujoco.MjData, j: int) -> float:
        """Signed distance (m) from the hull to obstacle ``j``, as :meth:`_clearance`."""
        m, ft, dist, og = self.model, self._fromto, mujoco.mj_geomDistance, self.obstacle_geoms[j]
        if self._one_hull:
            return dist(m, data, self.hull_geoms[0], og, DISTANCE_CAP, ft)
        return min(dist(m, data, h, og, DISTANCE_CAP, ft) for h in self.hull_geoms)

    def _bounds_at(self, data: mujoco.MjData, p: list[float]) -> bool:
        """Renew the anchor at the vehicle origin ``p``: bounds, skip list and floor.

        False (and no anchor) while ``data`` has not had its kinematics computed: the
        world's geoms are not yet where the model puts them.
        """
        x, y, z = p
        r, slack, cap = self._r_hull, BOUND_SLACK, DISTANCE_CAP
        gx, gm = data.geom_xpos, data.geom_xmat
        lb: dict[int, float] = {}
        for j in self._balls:
            c = gx[self.obstacle_geoms[j]].tolist()
            if c != self._static_pos[j]:
                self._anchor = None
                return False
            lb[j] = min(math.dist(p, c) - self._radius[j] - r - slack, cap)
        for j in self._planes:
            g = self.obstacle_geoms[j]
            px, py, pz = c = gx[g].tolist()
            if c != self._static_pos[j]:
                self._anchor = None
                return False
            mat = gm[g].tolist()  # the plane's normal is its frame's z axis
            b = (x - px) * mat[2] + (y - py) * mat[5] + (z - pz) * mat[8]
            lb[j] = min(b - r - slack, cap)
        rho, by = PRUNE_RADIUS, self._by
        skip = {j for j, b in lb.items() if b - rho > max(by[j], 0.0)}
        self._active = [j for j in range(len(by)) if j not in skip]
        self._lb = lb
        self._order = sorted(lb, key=lb.__getitem__)  # nearest bound first
        self._skipped = [j for j in self._order if j in skip]
        self._floor = lb[self._skipped[0]] if skip else math.inf  # the smallest skipped bound
        self._anchor = [x, y, z]
        return True

    def _pose_finite(self, p: list[float]) -> bool:
        """The vehicle origin ``p`` and attitude are finite (a sum overflows only far
        beyond any farm: then this says no, and every obstacle is measured)."""
        q0, q1, q2, q3 = self._v_quat.tolist()
        return math.isfinite(p[0] + p[1] + p[2] + q0 + q1 + q2 + q3)

    def _min_clearance(self, data: mujoco.MjData) -> float:
        """``float(np.min(self.clearance(data)))``, exact, measuring the obstacles nearest
        by the bounds first and stopping where the next bound exceeds the minimum so far."""
        if data is not self._data:
            self._bind(data)
        p = self._v_pos.tolist()
        if self._prunable and self._pose_finite(p):
            a = self._anchor
            delta = math.dist(p, a) if a is not None else math.inf
            if not delta <= PRUNE_RADIUS:
                delta = 0.0 if self._bounds_at(data, p) else math.inf
        else:
            delta = math.inf
        if delta <= PRUNE_RADIUS:
            best = math.inf
            for j in self._always:
                c = self._distance(data, j)
                if c < best:
                    best = c
            lb = self._lb
            for j in self._order:
                if lb[j] - delta > best:
                    break
                c = self._distance(data, j)
                if c < best:
                    best = c
            if best != 0.0 and math.isfinite(best):  # a zero may be a signed tie: NumPy's
                return best
        return float(np.array(self._clearance(data)).min())

    def clearance_and_cross_track(self, data: mujoco.MjData) -> tuple[float, float]:
        """``(min clearance, cross-track error)`` of the state in ``data`` for a trajectory
        row: ``float(np.min(clearance(data)))`` and ``cross_track`` of the vehicle origin.

        When ``data`` holds the state of the last observation (same ``qpos``), both are
        that observation's values, else they are measured (the clearance pruned as in
        :meth:`_min_clearance`).
        """
        if data is not self._data:
            self._bind(data)
        if self._kernel is not None:
            pk = self._kernel
            c, ct, python = self._mk.row_values(pk.N, pk.F)
            if python:  # a zero or non-finite minimum: NumPy's min decides
                c = float(np.array(self._clearance(data)).min())
            return c, ct
        last = self._last
        if last is not None and last[0] is data and last[1] == self._v_qpos.tobytes():
            c = last[2]
            return (self._min_clearance(data) if c is None else c), last[3]
        ct, _ = self._ct(self._v_pos)
        return self._min_clearance(data), ct

    def cross_track(self, position: np.ndarray) -> tuple[float, int]:
        """Distance (m) from ``position`` to the planned polyline, and the nearest segment."""
        return self._ct(np.asarray(position, dtype=float))

    def _contacts(self, data: mujoco.MjData) -> dict[str, tuple[float, np.ndarray]]:
        """Active hull-obstacle contacts: obstacle -> (deepest penetration, point)."""
        found: dict[str, tuple[float, np.ndarray]] = {}
        if data.ncon == 0:
            return found
        con = data.contact
        for i in range(data.ncon):
            if con.exclude[i] != 0:
                continue
            g1, g2 = int(con.geom[i, 0]), int(con.geom[i, 1])
            if g1 in self._hull_set:
                other = g2
            elif g2 in self._hull_set:
                other = g1
            else:
                continue
            name = self._obstacle_of.get(other)
            if name is None:
                continue
            pen = max(0.0, -float(con.dist[i]))
            if name not in found or pen > found[name][0]:
                found[name] = (pen, con.pos[i].copy())
        return found

    def _fold_contacts(self, touching: dict[str, tuple[float, np.ndarray]], t: float,
                       pos: np.ndarray) -> None:
        for name, (pen, point) in touching.items():
            self._max_pen = max(self._max_pen, pen)
            ev = self._open.get(name)
            if ev is not None and t - ev.t_end <= self.merge_gap_s + 1e-9:
                ev.t_end = max(ev.t_end, t)
                ev.observations += 1
                if pen > ev.penetration_m:
                    ev.penetration_m = pen
                    ev.position = point.tolist()
                    ev.vehicle_position = pos.tolist()
            else:
                ev = ContactEvent(name, t, t, point.tolist(), pos.tolist(), pen)
                self._events.append(ev)
                self._open[name] = ev

    def observe_contacts(self, data: mujoco.MjData, t: float) -> bool:
        """Fold in ``data.contact`` between observations (e.g. after every physics step).

        ``t`` is the time of the state the contacts belong to: after ``mj_step`` that is
        ``data.time - timestep`` (collisions are found before integrating). Returns
        whether a hull-obstacle contact was found. The runner calls this only when
        ``data.ncon > 0``, which the world's collision filter makes rare.
        """
        touching = self._contacts(data)
        if touching:
            body = self.vehicle_body
            self._fold_contacts(touching, float(t), data.xpos[body].copy())
        return bool(touching)

    def _observe_clearance(self, data: mujoco.MjData, p: list[float], finite: bool
                           ) -> tuple[float, int, list[int], list[float]]:
        """Fold the clearance of one observation into the minima (class docstring).

        Returns the minimum, its obstacle index (the first on ties, as ``min`` over all)
        and the obstacle indices measured for the minima (in obstacle order) with their
        distances. A skipped obstacle nearer by its bound than that minimum is measured
        after them, nearest bound first: it can only lower the overall minimum.
        """
        by = self._by
        pruned = finite and self._prunable
        delta = 0.0
        if pruned:
            a = self._anchor
            delta = math.dist(p, a) if a is not None else math.inf
            if not delta <= PRUNE_RADIUS:
                pruned = self._bounds_at(data, p)
                delta = 0.0
        active = self._active if pruned else self._all
        if self._one_hull:
            m, h, ft, dist, cap = self.model, self.hull_geoms[0], self._fromto, \
                mujoco.mj_geomDistance, DISTANCE_CAP
            geoms = self.obstacle_geoms
            vals = [dist(m, data, h, geoms[j], cap, ft) for j in active]
        else:
            vals = [self._distance(data, j) for j in active]
        for j, c in zip(active, vals, strict=True):
            if c < by[j]:
                by[j] = c
        if vals:
            c_min = min(vals)
            k = active[vals.index(c_min)]
        else:
            c_min, k = math.inf, -1
        if pruned and not self._floor - delta > c_min:
            lb = self._lb
            for j in self._skipped:  # nearest bound first; each bound is > 0 and > by[j]
                if lb[j] - delta > c_min:
                    break
                c = self._distance(data, j)
                if c < c_min or (c == c_min and j < k):
                    c_min, k = c, j
        return c_min, k, active, vals

    def observe(self, data: mujoco.MjData, dt: float) -> Sample:
        """Fold in the state at the end of a control interval of length ``dt`` (s)."""
        if data is not self._data:
            self._bind(data)
        if self._kernel is not None:
            return self._observe_compiled(data, dt)
        t = float(data.time)
        pos = self._v_pos.copy()
        p = pos.tolist()
        self._n += 1
        self._t_obs += dt
        if self._prev_pos is not None:
            self._path += math.dist(p, self._prev_pos)
        self._prev_pos = p

        # clearance, per obstacle and overall
        finite = self._pose_finite(p)
        c_min, k, seen, seen_c = self._observe_clearance(data, p, finite)
        if c_min < self._min_clear:
            self._min_clear, self._min_clear_t = c_min, t
            self._min_clear_obs = self.obstacle_names[k]

        # contacts: MuJoCo's contact list, and negative signed distance as a backstop
        touching = self._contacts(data)
        if c_min < 0.0:
            for j, c in zip(seen, seen_c, strict=True):
                name = self.obstacle_names[j]
                if c < 0.0 and (name not in touching or -c > touching[name][0]):
                    touching[name] = (-c, pos.copy())
        self._fold_contacts(touching, t, pos)

        # cross-track error to the planned polyline
        ct, seg = self._ct(pos)
        self._ct_sq += ct * ct
        if ct > self._ct_max:
            self._ct_max = ct

        # inspection points (records are touched only when the vehicle is within tolerance)
        if len(self._insp):
            rel, d2 = self._insp_rel, self._insp_d2
            np.subtract(self._insp_pos, pos, out=rel)
            _einsum("ij,ij->i", rel, rel, out=d2)
            np.minimum(self._insp_min2, d2, out=self._insp_min2)
            d2l = d2.tolist()
            tol2 = self._tol2
            # all NaN with a NaN position (then none is near), else none: min is exact
            if min(d2l) <= tol2:
                for j, v in enumerate(d2l):
                    if v <= tol2:
                        r = self._insp[j]
                        r.time_within_s += dt
                        if r.t_reached is None:
                            r.t_reached = t

        # energy and saturation
        act = self._act
        if isinstance(act, slice):
            force, speed, ctrl = self._v_force, self._v_speed, self._v_ctrl
        else:
            force, speed = data.actuator_force[act], data.actuator_velocity[act]
            ctrl = data.ctrl[act]
        cur = self.current
        if self._moving_water and cur is not None:
            if self._site_slice is not None:
                xmat, xpos = self._v_site_xmat, self._v_site_xpos
            else:
                xmat = data.site_xmat[self._sites].reshape(-1, 3, 3)
                xpos = data.site_xpos[self._sites]
            axis = _einsum("nij,nj->ni", xmat, self._gear_lin)
            if cur.is_uniform:
                water = cur.velocity
                speed = speed - axis @ water
            else:
                water = cur.velocity_at(xpos, data.time)
                speed = speed - _einsum("ni,ni->n", axis, water)
        # sum|F u| and sum|F| as NumPy sums them (pairwise_sum), on plain floats
        f = force.tolist()
        self._energy += pairwise_sum(list(map(abs, map(operator.mul, f, speed.tolist())))) * dt
        self._impulse += pairwise_sum(list(map(abs, f))) * dt
        if self.thrusters is not None:
            amps = float(self.thrusters.current_for_thrust(force).sum())
            self._elec += self.thrusters.voltage * amps * dt
        self._hotel += self.hotel_load_w * dt
        cl = ctrl.tolist()
        lo1, hi1 = self._lo_hi1
        # min/max skip NaN after the first element; a NaN first fails the quick test
        if cl and not (lo1 < min(cl) and max(cl) < hi1):
            sat = (ctrl <= self._ctrl_lo) | (ctrl >= self._ctrl_hi)
            if sat.any():
                self._sat_any += dt
                self._sat += sat * dt

        # what a trajectory row of this same state records (clearance_and_cross_track):
        # the minimum is NumPy's minimum too unless a NaN or a signed zero could differ
        same = finite and c_min != 0.0 and math.isfinite(c_min)
        self._last = (data, self._v_qpos.tobytes(), c_min if same else None, ct)
        return _sample(t, pos, c_min, self.obstacle_names[k], ct, seg, bool(touching))

    def _observe_compiled(self, data: mujoco.MjData, dt: float) -> Sample:
        """:meth:`observe` by the compiled twin (:func:`auvsim.monitor_kernel.observe`);
        the contacts, and the events of a negative clearance, are folded in here."""
        mk, pk = self._mk, self._kernel
        t = float(data.time)
        if pk.given_water and self.current is not None:
            mk.set_water(pk, self.current.velocity_at(self._v_site_xpos, data.time))
        negative = mk.observe(pk.N, pk.F, t, dt, 0)
        c_min, ct = pk.out_f.tolist()
        k, seg = pk.out_i.tolist()
        touching = self._compiled_contacts(data, t, negative)
        return _sample(t, self._v_pos.copy(), c_min, self.obstacle_names[k], ct, seg,
                       touching)

    def observe_check(self, data: mujoco.MjData, dt: float) -> tuple[str, str] | None:
        """:meth:`observe` (its :class:`Sample` not made) then :meth:`check`: what the
        flight loop does at every control update, in one call of the compiled twin."""
        pk = self._kernel
        t, ncon = data.time, data.ncon
        if pk is None or data is not self._data:
            self.observe(data, dt)
            return self.check(data)
        if pk.given_water and self.current is not None:
            self._mk.set_water(pk, self.current.velocity_at(self._v_site_xpos, t))
        return self._observed(data, t, ncon, self._mk.observe(pk.N, pk.F, t, dt, 1))

    def _observed(self, data: mujoco.MjData, t: float, ncon: int,
                  code: int) -> tuple[str, str] | None:
        """Python's part of the twin's observe + check ``code`` (here, or in the compiled
        flight loop, :mod:`auvsim.loop_kernel`): the contacts, the stop."""
        if code & 1 or ncon:
            self._compiled_contacts(data, t, code & 1)
        return None if code < 4 else self._check_message(data, code >> 2)

    def _compiled_contacts(self, data: mujoco.MjData, t: float, negative: int) -> bool:
        """After the twin's observation: the contact list and the backstop's events."""
        pos = self._v_pos.copy()  # what the twin read
        touching = self._contacts(data)
        if negative:  # the backstop, over the obstacles measured for the minima
            for j, c in self._mk.seen(self._kernel):
                name = self.obstacle_names[j]
                if c < 0.0 and (name not in touching or -c > touching[name][0]):
                    touching[name] = (-c, pos.copy())
        if touching:
            self._fold_contacts(touching, t, pos)
        return bool(touching)

    def _check_compiled(self, data: mujoco.MjData) -> tuple[str, str] | None:
        """:meth:`check` by the compiled twin."""
        pk = self._kernel
        code = self._mk.check(pk.N, pk.F, data.time)
        return None if code == 0 else self._check_message(data, code)

    def _check_message(self, data: mujoco.MjData, code: int) -> tuple[str, str]:
        """The stop of a non-zero CHECK_* code of the twin."""
        mk, pk = self._mk, self._kernel
        if code == mk.CHECK_DIVERGED:
            return "diverged", f"the simulation state became non-finite at t = {data.time:.3f} s"
        if code == mk.CHECK_WARNING:
            new = np.flatnonzero(data.warning.number > self._warn0)
            name = mujoco.mjtWarning(int(new[0])).name
            t_ok = mk.state(pk)["t_ok"]
            return "mujoco_warning", (
                f"MuJoCo raised {name} after t = {t_ok:.3f} s (the simulation became "
                "unstable)"
            )
        return "time_limit", (
            f"the mission did not finish within its time limit of {self.time_limit:.1f} s"
        )

    def _pull(self) -> None:
        """The compiled twin's accumulators into this object's (for :meth:`result`)."""
        mk = self._mk
        st = mk.state(self._kernel)
        self._n, self._t_obs, self._path = st["n"], st["t_obs"], st["path"]
        self._min_clear, self._min_clear_t = st["min_clear"], st["min_clear_t"]
        k = st["min_clear_k"]
        self._min_clear_obs = "" if k == mk.NO_OBSTACLE else self.obstacle_names[k]
        self._by = st["by"]
        self._ct_sq, self._ct_max = st["ct_sq"], st["ct_max"]
        self._energy, self._impulse = st["energy"], st["impulse"]
        self._elec, self._hotel = st["elec"], st["hotel"]
        self._sat_any, self._sat = st["sat_any"], np.array(st["sat"])
        self._insp_min2 = np.array(st["insp_min2"])
        self._t_ok = st["t_ok"]
        for r, within, reached in zip(self._insp, st["insp_within"], st["insp_reached"],
                                      strict=True):
            r.time_within_s = within
            r.t_reached = None if reached != reached else reached

    def result(self, data: mujoco.MjData | None = None) -> MonitorResult:
        """The run's conclusions so far (call after the last observation)."""
        if self._kernel is not None:
            self._pull()
        n = max(self._n, 1)
        for r, d2 in zip(self._insp, self._insp_min2, strict=True):
            r.min_distance_m = math.sqrt(float(d2))
        return MonitorResult(
            contact_events=list(self._events),
            min_clearance_m=self._min_clear,
            min_clearance_time_s=self._min_clear_t,
            min_clearance_obstacle=self._min_clear_obs,
            clearance_by_obstacle=dict(zip(self.obstacle_names, self._by, strict=True)),
            cross_track_rms_m=math.sqrt(self._ct_sq / n),
            cross_track_max_m=self._ct_max,
            inspections=list(self._insp),
            energy_j=self._energy,
            thrust_impulse_ns=self._impulse,
            saturation_time_s=self._sat_any,
            saturation_by_thruster_s=[float(v) for v in self._sat],
            observed_time_s=self._t_obs,
            observations=self._n,
            path_length_m=self._path,
            max_penetration_m=self._max_pen,
            warnings={} if data is None else self.warnings(data),
            thruster_electrical_j=self._elec,
            hotel_electrical_j=self._hotel,
        )
