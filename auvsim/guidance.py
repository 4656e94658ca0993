"""Path-following guidance: a carrot on the plan's polyline, inspection holds, return to G.

The reference is always a point of the planned polyline (never a heading-only command),
so a position controller that tracks it crabs into a cross current instead of drifting
downstream. The carrot moves along the path at the headway schedule's ground speed
(:mod:`auvsim.speed_profile`: the cruise speed through the water, raised into a head
current to keep ``min_ground_speed`` over ground up to the thrust the vehicle has less
a control reserve, at most the cruise speed over ground near nets), slows for corners
and stops, and waits for the vehicle when it falls behind. Corners are not cut: the
planner's detours wrap round the cages on the outside of every vertex, so a rounded
corner would pass closer to a cage than the certified polyline does.

State machine, one :meth:`Guidance.update` per control step::

    TRANSIT --(carrot parked on an inspection waypoint, vehicle within tolerance)--> HOLD
    HOLD    --(hold_time spent in tolerance, heading at the cage centre)-----------> TRANSIT
    TRANSIT --(carrot parked on the last waypoint G, vehicle within tolerance)--> DONE

Mode codes (``GuidanceMode``) are those of ``trajectory.npz``: 0 transit, 1 hold, 2 done.

This module is the mission state machine only; the path geometry (arc length, the
point at an arc length, the vehicle's projection) is :class:`auvcommon.path.Path` and the
speed along it :class:`auvsim.speed_profile.SpeedProfile`.

**Stall**: the mission progresses when the carrot gets more than ``stall_distance``
(default 0.5 m) further along the path than at the last progress, when hold time counts
at an inspection point, or when a stop is reached or finished. :attr:`Guidance.stalled`
is true after ``stall_time`` (default 60 s) without progress: the vehicle cannot reach
its reference (a current stronger than it can swim, a thruster failure), and the flight
ends with status ``stalled`` instead of spinning to its time limit. The slowest normal
carrot (creep speed 0.03 m/s at full pace) covers 0.5 m in 17 s.

**Capability**: :attr:`Guidance.exceeded` names the first segment on which the vehicle
cannot make the creep speed over ground with the control reserve kept (an
:class:`~auvsim.speed_profile.Exceeded`), and the flight ends with status
``current_exceeds_capability``. In a steady current field that is known before the
flight (from the schedule); in a time-varying one the carrot's segment is checked
against the water velocity at the carrot once every ``CAPABILITY_CHECK_S`` (1 s) of
mission time, and it counts once it has failed every check for ``CAPABILITY_TIME_S``
(10 s): a gust is not a verdict.
"""

from __future__ import annotations

import enum
import functools
import math
import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from auvcommon.current import CurrentField
from auvcommon.errors import PlanFileError
from auvcommon.path import Path, Point
from auvsim.speed_profile import NEAR_NET_DISTANCE, Capability, Exceeded, SpeedProfile
from planner.scenario import (
    DEFAULT_ARRIVAL_TOLERANCE,
    DEFAULT_CRUISE_SPEED,
    DEFAULT_HOLD_TIME,
    VehicleSettings,
)

__all__ = [
    "Guidance",
    "GuidanceMode",
    "GuidanceOutput",
    "GuidanceSettings",
    "wrap_angle",
]

STALL_TIME = 60.0  # s without progress before the mission counts as stalled
STALL_DISTANCE = 0.5  # m of carrot progress along the path that counts as progress
CAPABILITY_CHECK_S = 1.0  # s between capability checks in a time-varying current
CAPABILITY_TIME_S = 10.0  # s of failed checks before a time-varying current is beyond it


_TWO_PI = 2.0 * math.pi


def wrap_angle(a: float) -> float:
    """Wrap an angle (rad) into [-pi, pi)."""
    return (float(a) + math.pi) % _TWO_PI - math.pi


def _norm(v: np.ndarray) -> float:
    """``float(np.linalg.norm(v))`` without its overhead: the same ``sqrt(x.dot(x))`` of
    the flattened array (numpy's own path for a real vector), so the same bits."""
    a = np.asarray(v, dtype=float).ravel(order="K")
    return math.sqrt(float(a.dot(a)))


class GuidanceMode(enum.IntEnum):
    """What the guidance is doing; the integer is the ``mode`` code of trajectory.npz."""

    TRANSIT = 0
    HOLD = 1
    DONE = 2


@dataclass(frozen=True)
class GuidanceSettings:
    """Tuning of the guidance law.

    ``cruise_speed`` is through the water (m/s); ``hold_time`` (s),
    ``arrival_tolerance`` (m) and ``min_ground_speed`` (m/s; 0, the default here, keeps
    the cruise speed through the water whatever the current) come from the scenario's
    vehicle settings.
    ``look_ahead`` (m): the carrot runs at most this far from the vehicle (full speed
    up to half of it) and the transit heading points this far along the path.
    ``max_acceleration`` (m/s^2) shapes the speed profile into and out of stops and
    corners; ``corner_speed_jump`` (m/s) is the largest velocity change the reference
    makes at a vertex (a turn of angle theta is taken at ``jump / (2 sin(theta/2))``);
    ``creep_speed`` keeps the carrot moving where the profile reaches zero.
    ``yaw_rate`` (rad/s) limits the heading reference; ``yaw_tolerance`` (rad) is how
    close to the cage bearing the heading must be for hold time to count;
    ``turn_distance`` (m) before an inspection stop the heading turns towards the cage;
    hold time counts only below ``hold_speed`` (m/s) over ground.
    ``stall_time`` (s) and ``stall_distance`` (m) define a stall (module docstring).
    """

    cruise_speed: float = DEFAULT_CRUISE_SPEED
    hold_time: float = DEFAULT_HOLD_TIME
    arrival_tolerance: float = DEFAULT_ARRIVAL_TOLERANCE
    look_ahead: float = 2.0
    max_acceleration: float = 0.1
    corner_speed_jump: float = 0.1
    creep_speed: float = 0.03
    yaw_rate: float = 0.3
    yaw_tolerance: float = math.radians(10.0)
    turn_distance: float = 3.0
    hold_speed: float = 0.15
    stall_time: float = STALL_TIME
    stall_distance: float = STALL_DISTANCE
    min_ground_speed: float = 0.0

    def __post_init__(self) -> None:
        for name in ("cruise_speed", "arrival_tolerance", "look_ahead", "max_acceleration",
                     "corner_speed_jump", "creep_speed", "yaw_rate", "yaw_tolerance",
                     "hold_speed", "stall_time", "stall_distance"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise ValueError(f"GuidanceSettings.{name} must be a finite number > 0")
        for name in ("hold_time", "turn_distance", "min_ground_speed"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ValueError(f"GuidanceSettings.{name} must be a finite number >= 0")

    @classmethod
    def from_vehicle(cls, vehicle: VehicleSettings, **overrides: float) -> GuidanceSettings:
        """Settings that take cruise speed, hold time and tolerance from a scenario."""
        base = cls(cruise_speed=vehicle.cruise_speed, hold_time=vehicle.hold_time,
                   arrival_tolerance=vehicle.arrival_tolerance,
                   min_ground_speed=min(vehicle.min_ground_speed, vehicle.cruise_speed))
        return replace(base, **overrides)


@dataclass(frozen=True, eq=False)
class GuidanceOutput:
    """One guidance step.

    ``position_ref`` (world, m) is a point of the polyline; ``velocity_ref`` (world, m/s)
    is the carrot's velocity over ground from there on, a feed-forward for the controller;
    ``yaw_ref`` (rad, about world z, from +x) and ``yaw_rate_ref`` (rad/s).
    ``segment`` is the index ``k`` of the plan segment ``waypoints[k] -> waypoints[k+1]``
    nearest the vehicle; ``cross_track_error`` (m) the vehicle's distance to the path
    near its progress. ``reached`` is the index (into ``inspection_waypoints``) of an
    inspection point the vehicle arrived at in this step, ``inspected`` that of one
    whose hold finished in this step; both are None otherwise.
    """

    position_ref: np.ndarray
    velocity_ref: np.ndarray
    yaw_ref: float
    yaw_rate_ref: float
    mode: GuidanceMode
    segment: int
    cross_track_error: float
    path_s: float
    hold_elapsed: float
    reached: int | None = None
    inspected: int | None = None


_new_output = object.__new__
_MODES = tuple(GuidanceMode)  # indexed by the mode code
_HOLD = GuidanceMode.HOLD


@functools.lru_cache(maxsize=1)
def _kernel() -> Any:
    """:mod:`auvsim.guidance_kernel` where numba compiles it here, else None (the Python
    path, the same bits, with one warning saying why)."""
    try:
        from auvsim import guidance_kernel
    except Exception as exc:  # a numba that cannot compile here: run the reference path
        warnings.warn(f"compiled guidance unavailable ({exc}); using the Python path",
                      RuntimeWarning, stacklevel=3)
        return None
    return guidance_kernel


@dataclass(frozen=True)
class _Stop:
    s: float  # arc length of the stop
    position: np.ndarray
    inspection: int | None  # index into inspection_waypoints; None for the final stop

    @property
    def point(self) -> tuple[float, float, float]:
        x, y, z = (float(c) for c in self.position)
        return (x, y, z)


def _bearing(dx: float, dy: float, fallback: float) -> float:
    return math.atan2(dy, dx) if math.hypot(dx, dy) > 1e-6 else fallback


class Guidance:
    """Carrot guidance along ``waypoints`` with holds at ``inspection_waypoints``.

    ``waypoints`` is an ``(m, 3)`` array or a :class:`~auvcommon.path.Path` (shared with
    the monitor). ``look_at`` gives, per inspection waypoint, the point the vehicle faces
    during the hold (the cage centre); None keeps the heading it arrived with.
    ``current`` is the water velocity the guidance assumes (the flight's
    :class:`~auvcommon.current.CurrentField`), used to convert cruise speed through the
    water to ground speed (:class:`~auvsim.speed_profile.SpeedProfile`).
    ``capability`` (:class:`~auvsim.speed_profile.Capability`) bounds the headway
    schedule by the thrust the vehicle has; ``nets`` (``(center, radius)`` spheres) are
    the nets near which it is held to the cruise speed over ground and slows for tight
    turns. ``compiled``: each :meth:`update` runs as one compiled call
    (:mod:`auvsim.guidance_kernel`, the same bits) where the kernel covers the path; the
    flight passes its one compiled decision (:func:`auvsim.flight.assemble`).
    """

    def __init__(
        self,
        waypoints: np.ndarray | Path,
        inspection_waypoints: list[int] | tuple[int, ...] | np.ndarray = (),
        look_at: np.ndarray | None = None,
        settings: GuidanceSettings | VehicleSettings | None = None,
        *,
        current: CurrentField | None = None,
        initial_yaw: float | None = None,
        capability: Capability | None = None,
        nets: tuple[tuple[np.ndarray, float], ...] | list[tuple[np.ndarray, float]] = (),
        compiled: bool = False,
    ) -> None:
        if isinstance(waypoints, Path):
            path = waypoints
        else:
            W = np.asarray(waypoints, dtype=float)
            if W.ndim != 2 or W.shape[1] != 3 or W.shape[0] < 1:
                raise PlanFileError("waypoints must be an (m, 3) array with m >= 1")
            if not np.all(np.isfinite(W)):
                raise PlanFileError("waypoints must be finite numbers")
            path = Path(W)
        W = path.waypoints
        idx = np.asarray(inspection_waypoints, dtype=float).reshape(-1)
        if idx.size and (np.any(idx != np.round(idx)) or idx.min() < 0
                         or idx.max() > W.shape[0] - 1):
            raise PlanFileError(
                f"inspection_waypoints must be integer indices in [0, {W.shape[0] - 1}]"
            )
        idx = idx.astype(int)
        if np.any(np.diff(idx) <= 0):
            raise PlanFileError("inspection_waypoints must be strictly increasing")
        if look_at is not None:
            look_at = np.asarray(look_at, dtype=float).reshape(-1, 3)
            if look_at.shape[0] != idx.size or not np.all(np.isfinite(look_at)):
                raise PlanFileError(
                    "look_at must give one finite point per inspection waypoint"
                )
        if settings is None:
            settings = GuidanceSettings()
        elif isinstance(settings, VehicleSettings):
            settings = GuidanceSettings.from_vehicle(settings)
        self.settings: GuidanceSettings = settings
        self.path = path
        self.inspection_waypoints: tuple[int, ...] = tuple(int(i) for i in idx)
        self.look_at = look_at
        st = settings
        self.profile = SpeedProfile(
            path, self.inspection_waypoints, cruise_speed=st.cruise_speed,
            max_acceleration=st.max_acceleration, corner_speed_jump=st.corner_speed_jump,
            creep_speed=st.creep_speed, current=current,
            min_ground_speed=st.min_ground_speed, capability=capability, nets=nets,
            near_net=NEAR_NET_DISTANCE,
        )
        self.current = current
        self._steady = current is None or current.is_steady
        stops = [_Stop(float(path.s_vertex[i]), W[i].copy(), j) for j, i in enumerate(idx)]
        stops.append(_Stop(path.length, W[-1].copy(), None))
        self.stops: tuple[_Stop, ...] = tuple(stops)
        self._stop_points = [q.point for q in self.stops]
        self._last_stop = len(self.stops) - 1
        self._look_list = None if look_at is None else [
            tuple(float(c) for c in q) for q in look_at]

        if initial_yaw is None:
            initial_yaw = 0.0 if not path.has_live_segment else _bearing(
                float(path.unit[path.live[0], 0]), float(path.unit[path.live[0], 1]), 0.0)
        self._initial_yaw = float(initial_yaw)
        self._A: np.ndarray | None = None
        self.reset()
        if compiled:
            self._compile()

    @property
    def waypoints(self) -> np.ndarray:
        return self.path.waypoints

    @property
    def length(self) -> float:
        return self.path.length

    @property
    def vertex_speed(self) -> np.ndarray:
        """The speed profile's limit at each waypoint (m/s)."""
        return self.profile.vertex_speed

    def speed_at(self, s: float | np.ndarray) -> np.ndarray:
        """Planned ground speed (m/s) of the reference at arc length(s) ``s``."""
        return self.profile.speed_at(s)

    # ------------------------------------------------------------------ state machine

    def reset(self) -> None:
        """Back to the start of the mission."""
        self.mode = GuidanceMode.TRANSIT
        self._stop = 0
        self._s_ref = 0.0
        self._s_vehicle = 0.0
        self._t_prev: float | None = None
        self._yaw_ref = self._initial_yaw
        self._hold_elapsed = 0.0
        self.reached_count = 0
        self.inspected_count = 0
        self._progress_s = 0.0
        self._progress_t: float | None = None
        self.exceeded: Exceeded | None = self.profile.exceeded if self._steady else None
        self._check_t = -math.inf
        self._failing_since: float | None = None
        # the last path.locate / profile.speed asked (NaN: none yet); pure functions of s
        self._ref_s = math.nan
        self._ref: tuple[int, Point] = (0, (0.0, 0.0, 0.0))
        self._speed_s = math.nan
        self._speed = 0.0
        if self._A is not None:
            _kernel().reset(self._A, self._initial_yaw)
            self._stalled_c = 0.0

    def _compile(self) -> None:
        """Switch :meth:`update` to the compiled twin where it covers this guidance."""
        kernel = _kernel()
        A = None if kernel is None else kernel.pack(self)
        if A is None:
            return
        self._A = A
        self._S = kernel.state_offset(A)
        self._out = A[self._S + kernel.NSTATE : self._S + kernel.NSTATE + kernel.OUT]
        self._step = kernel.step
        self._stalled_c = 0.0

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Unpickled (or deep-copied): the output slots are a view into the state array
        again (pickle copies a view on its own)."""
        self.__dict__.update(state)
        A = self._A
        if A is not None:
            kernel = _kernel()
            self._out = A[self._S + kernel.NSTATE : self._S + kernel.NSTATE + kernel.OUT]

    @property
    def compiled(self) -> bool:
        """Whether :meth:`update` runs the compiled twin (:mod:`auvsim.guidance_kernel`)."""
        return self._A is not None

    def _leave_compiled(self) -> None:
        """Hand the compiled state to the Python attributes; :meth:`update` runs the
        Python path from now on (the same bits either way)."""
        A, S, k = self._A, self._S, _kernel()
        assert A is not None
        self._s_ref = float(A[S + k.S_SREF])
        self._s_vehicle = float(A[S + k.S_SVEH])
        self._t_prev = float(A[S + k.S_TPREV]) if A[S + k.S_TSET] else None
        self._yaw_ref = float(A[S + k.S_YAW])
        self._hold_elapsed = float(A[S + k.S_HOLD])
        self._progress_s = float(A[S + k.S_PROGS])
        self._progress_t = float(A[S + k.S_PROGT]) if A[S + k.S_PSET] else None
        self._check_t = float(A[S + k.S_CHECKT])
        self._ref_s = self._speed_s = math.nan
        self._A = None

    def _finish_compiled(self, code: int, t: float, position: np.ndarray, mode: int,
                         s_ref: float) -> None:
        """What the compiled update leaves to Python: its errors, the counters, the mode
        object and the capability check (the ``CODE_*`` flags of ``code``)."""
        kernel, A = _kernel(), self._A
        assert A is not None
        if code < 0:
            if code == kernel.CODE_SHAPE:  # raises as the Python path does
                np.asarray(position, dtype=float).reshape(3)
            if code == kernel.CODE_BACKWARDS:
                t_prev = float(A[self._S + kernel.S_TPREV])
                raise ValueError(f"time went backwards ({t} < {t_prev})")
            raise ValueError("vehicle position is not finite")
        if code & kernel.CODE_MODE:
            self.mode = _MODES[mode]
        if code & kernel.CODE_REACHED:
            self.reached_count += 1
        if code & kernel.CODE_INSPECTED:
            self.inspected_count += 1
            self._stop += 1
        if code & kernel.CODE_CHECK:
            self._check_capability(t, s_ref)
            if self.exceeded is not None:
                A[self._S + kernel.S_EXC] = 1.0

    @property
    def stop(self) -> _Stop:
        """The stop (inspection waypoint or G) the carrot is heading for or parked at."""
        return self.stops[min(self._stop, len(self.stops) - 1)]

    def _limit_yaw(self, target: float, dt: float) -> float:
        """Move the heading reference towards ``target`` at most ``yaw_rate`` * dt."""
        err = wrap_angle(target - self._yaw_ref)
        step = self.settings.yaw_rate * dt
        move = min(max(err, -step), step)
        self._yaw_ref = wrap_angle(self._yaw_ref + move)
        return move / dt if dt > 0 else 0.0

    def _ref_at(self, s: float) -> tuple[int, Point]:
        """``path.locate(s)``, remembered for the last ``s`` asked (the carrot's arc
        length is asked for again at the next update while it stands or holds)."""
        if s != self._ref_s:
            self._ref_s, self._ref = s, self.path.locate(s)
        return self._ref

    def _speed_at(self, s: float) -> float:
        """``profile.speed(s)``, remembered for the last ``s`` asked."""
        if s != self._speed_s:
            k, _ = self._ref_at(s)
            # locate clamps s to [0, length]; profile.speed clamps it the same way
            L = self.path.length
            sc = 0.0 if s < 0.0 else (L if s > L else s)
            self._speed_s = s
            self._speed = self.profile.speed_in(k, sc) if self.path.has_live_segment else 0.0
        return self._speed

    def update(
        self, t: float, position: np.ndarray, velocity: np.ndarray | None = None,
        yaw: float | None = None,
    ) -> GuidanceOutput:
        """Advance to time ``t`` (s) given the vehicle's position, velocity and heading.

        Hold time at an inspection point counts only while the vehicle is within
        ``arrival_tolerance``, slower than ``hold_speed`` over ground (when ``velocity``,
        world m/s, is given) and facing the cage within ``yaw_tolerance`` (when ``yaw``,
        rad, is given).
        """
        A = self._A
        if A is not None and yaw is not None:  # the compiled twin, one call
            vnorm = 0.0 if self.mode is not _HOLD else (
                -1.0 if velocity is None else _norm(velocity))
            t = float(t)
            try:
                code = self._step(A, t, position, vnorm, float(yaw))
            except TypeError:  # not a contiguous float64 array: as the Python path reads it
                position = np.ascontiguousarray(np.asarray(position, dtype=float).reshape(3))
                code = self._step(A, t, position, vnorm, float(yaw))
            return self._compiled_output(code, t, position)
        if A is not None:
            self._leave_compiled()  # the twin takes a heading; the Python path goes on
        return self._update_python(t, position, velocity, yaw)

    def _compiled_output(self, code: int, t: float, position: np.ndarray) -> GuidanceOutput:
        """After the compiled step (in :meth:`update` or the compiled flight loop,
        :mod:`auvsim.loop_kernel`): Python's part of its ``code``, the output."""
        (rx, ry, rz, vx, vy, vz, yaw_ref, yaw_rate_ref, m, seg, xte, s_ref, hold_elapsed,
         reached, inspected, self._stalled_c) = self._out.tolist()
        if code:
            self._finish_compiled(code, t, position, int(m), s_ref)
        out = _new_output(GuidanceOutput)
        out.__dict__.update(
            position_ref=np.array((rx, ry, rz)),
            velocity_ref=np.array((vx, vy, vz)),
            yaw_ref=yaw_ref,
            yaw_rate_ref=yaw_rate_ref,
            mode=_MODES[int(m)],
            segment=int(seg),
            cross_track_error=xte,
            path_s=s_ref,
            hold_elapsed=hold_elapsed,
            reached=None if reached < 0.0 else int(reached),
            inspected=None if inspected < 0.0 else int(inspected),
        )
        return out

    def _update_python(self, t: float, position: np.ndarray, velocity: np.ndarray | None,
                       yaw: float | None) -> GuidanceOutput:
        """:meth:`update` in Python (the reference)."""
        # Plain float arithmetic throughout; every min/max of the original formulation
        # is written as the comparison Python's min/max make (first argument kept on a
        # tie), so the results are the same to the bit.
        st, path = self.settings, self.path
        if (type(position) is np.ndarray and position.shape == (3,)
                and position.dtype == np.float64):
            px, py, pz = position.tolist()
        else:
            px, py, pz = (float(c) for c in np.asarray(position, dtype=float).reshape(3))
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
            raise ValueError("vehicle position is not finite")
        p = (px, py, pz)
        t = float(t)
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        if dt < 0:
            raise ValueError(f"time went backwards ({t} < {self._t_prev})")
        self._t_prev = t
        reached = inspected = None
        counted = False
        i_stop = self._stop
        if i_stop > self._last_stop:
            i_stop = self._last_stop
        stop = self.stops[i_stop]
        stop_s = stop.s
        stop_p = self._stop_points[i_stop]
        vel_ref = (0.0, 0.0, 0.0)
        yaw_ref = self._yaw_ref
        yaw_target = yaw_ref
        mode = self.mode
        look = st.look_ahead
        s_ref = self._s_ref

        if mode is GuidanceMode.TRANSIT:
            if s_ref != self._ref_s:  # _ref_at(s_ref), inlined
                self._ref_s, self._ref = s_ref, path.locate(s_ref)
            gap = math.dist(p, self._ref[1])
            w = 2.0 - 2.0 * gap / look  # min(1.0, max(0.0, w))
            w = w if w > 0.0 else 0.0
            pace = w if w < 1.0 else 1.0
            creep = st.creep_speed
            if s_ref < stop_s:
                v = self._speed if s_ref == self._speed_s else self._speed_at(s_ref)
                speed = (creep if creep > v else v) * pace
                n = s_ref + speed * dt  # min(n, stop_s)
                s_ref = stop_s if stop_s < n else n
                self._s_ref = s_ref
                if s_ref != self._ref_s:
                    self._ref_s, self._ref = s_ref, path.locate(s_ref)
            k, (hx, hy, hz) = self._ref
            if s_ref < stop_s:  # the carrot's velocity over the coming interval
                v = self._speed if s_ref == self._speed_s else self._speed_at(s_ref)
                speed = (creep if creep > v else v) * pace
                dx, dy, dz = path._unit[k]  # direction_at(s_ref) (zero rows off live ones)
                vel_ref = (speed * dx, speed * dy, speed * dz)
            a = s_ref + look  # min(a, stop_s)
            ax, ay, _ = path.point_at(stop_s if stop_s < a else a)
            yaw_target = _bearing(ax - hx, ay - hy, yaw_ref)
            if (stop.inspection is not None and self._look_list is not None
                    and stop_s - s_ref <= st.turn_distance):
                cx, cy, _ = self._look_list[stop.inspection]
                yaw_target = _bearing(cx - stop_p[0], cy - stop_p[1], yaw_target)
            if s_ref >= stop_s and math.dist(p, stop_p) <= st.arrival_tolerance:
                mode = GuidanceMode.DONE if stop.inspection is None else GuidanceMode.HOLD
                self.mode = mode
                self._hold_elapsed = 0.0
                if stop.inspection is not None:
                    reached = stop.inspection
                    self.reached_count += 1
        elif mode is GuidanceMode.HOLD:
            if self._look_list is not None and stop.inspection is not None:
                cx, cy, _ = self._look_list[stop.inspection]
                yaw_target = _bearing(cx - px, cy - py, yaw_ref)
            still = velocity is None or _norm(velocity) <= st.hold_speed
            facing = yaw is None or self._look_list is None or abs(
                wrap_angle(yaw_target - float(yaw))) <= st.yaw_tolerance
            if math.dist(p, stop_p) <= st.arrival_tolerance and still and facing:
                self._hold_elapsed += dt
                counted = dt > 0

        # _limit_yaw, inlined
        err = (yaw_target - yaw_ref + math.pi) % _TWO_PI - math.pi
        step = st.yaw_rate * dt
        lo = -step  # move = min(max(err, -step), step)
        move = lo if lo > err else err
        move = step if step < move else move
        yaw_ref = (yaw_ref + move + math.pi) % _TWO_PI - math.pi
        self._yaw_ref = yaw_ref
        yaw_rate_ref = move / dt if dt > 0 else 0.0
        hold_elapsed = self._hold_elapsed
        if mode is GuidanceMode.HOLD and hold_elapsed >= st.hold_time - 1e-12:
            inspected = stop.inspection
            self.inspected_count += 1
            self._stop += 1
            self._hold_elapsed = 0.0
            mode = self.mode = GuidanceMode.TRANSIT

        if mode is GuidanceMode.TRANSIT:
            if s_ref != self._ref_s:  # the carrot after a hold: its point at s_ref
                self._ref_s, self._ref = s_ref, path.locate(s_ref)
            position_ref = np.array(self._ref[1])
        else:
            position_ref = stop.position.copy()

        if (not self._steady and self.exceeded is None and mode is GuidanceMode.TRANSIT
                and t - self._check_t >= CAPABILITY_CHECK_S - 1e-9):
            self._check_capability(t)
        # the vehicle's progress: from its last segment to just past the carrot
        k_prev = path.segment_at(self._s_vehicle)
        s_v, xte, seg = path.project(p, path._s[k_prev], s_ref + look)
        self._s_vehicle = s_v
        if (self._progress_t is None or counted or reached is not None or inspected is not None
                or s_ref > self._progress_s + st.stall_distance):
            self._progress_s, self._progress_t = s_ref, t
        # GuidanceOutput(...) without the frozen dataclass's per-field object.__setattr__
        # (the same instance: it has no __post_init__ and stays frozen)
        out = _new_output(GuidanceOutput)
        out.__dict__.update(
            position_ref=position_ref,
            velocity_ref=np.array(vel_ref),
            yaw_ref=yaw_ref,
            yaw_rate_ref=yaw_rate_ref,
            mode=mode,
            segment=seg,
            cross_track_error=xte,
            path_s=s_ref,
            hold_elapsed=hold_elapsed,
            reached=reached,
            inspected=inspected,
        )
        return out

    def _check_capability(self, t: float, s_ref: float | None = None) -> None:
        """The carrot's segment (at ``s_ref``; default the carrot's arc length) against
        the water velocity at the carrot now (module docstring: a time-varying current)."""
        self._check_t = t
        path, current = self.path, self.current
        if current is None or not path.has_live_segment:
            return
        s = self._s_ref if s_ref is None else s_ref
        k = path.segment_at(s)
        point = np.array(path.point_at(s))
        bad = self.profile.check(k, path.unit[k], current.velocity_at(point, t))
        if bad is None:
            self._failing_since = None
        elif self._failing_since is None:
            self._failing_since = t
        elif t - self._failing_since >= CAPABILITY_TIME_S - 1e-9:
            self.exceeded = bad

    @property
    def done(self) -> bool:
        """Whether the vehicle is back at the last waypoint (G) within tolerance."""
        return self.mode == GuidanceMode.DONE

    @property
    def stalled_for(self) -> float:
        """Seconds since the mission last progressed (see the module docstring)."""
        if self._A is not None:
            return self._stalled_c  # the compiled update's, at its last update
        if self._t_prev is None or self._progress_t is None or self.done:
            return 0.0
        return self._t_prev - self._progress_t

    @property
    def stalled(self) -> bool:
        """No progress for ``stall_time`` seconds: the mission cannot go on."""
        return self.stalled_for >= self.settings.stall_time
