"""The planned ground speed of the guidance reference along a :class:`~auvcommon.path.Path`.

**Cruise.** On each segment the ground speed ``u`` along the unit direction ``t`` that
keeps the cruise speed ``V`` *through the water* solves ``|u t - c| = V`` for the
current ``c`` at the segment's midpoint (from the flight's one
:class:`~auvcommon.current.CurrentField`, ``velocity_at(midpoint, 0)``):
``u_c = t·c + sqrt((t·c)² - |c|² + V²)`` (at least the creep speed).

**Headway** (issue 16). The segment's ground speed is ``u* = max(u_c, u_min)``
(``min_ground_speed``): into a head current the reference asks for more than the cruise
speed through the water rather than crawl. Within ``near_net`` of a net (a cage sphere)
it is at most ``V`` over ground, so a following current never carries the vehicle
past a net faster than in still water. With a :class:`Capability` the speed is then the
largest ``u <= u*`` whose through-water velocity ``u t - c`` the thrusters hold with
the control reserve kept (thrust use at most ``1 - reserve``). A uniform head current
``c`` on a straight leg gives the closed form ``w = min(max(V, u_min + c), w_max)``
through the water and ``u = w - c`` over ground, ``w_max`` the capability's surge speed.
When not even the creep speed can be made, the segment is beyond the vehicle's
capability (:attr:`SpeedProfile.exceeded`).

**Vertex limits.** Zero at the ends and at the stops; at a turn of angle θ,
``jump / (2 sin(θ/2))`` so the velocity changes by at most ``jump``; at a vertex within
``near_net`` of a net, also ``sqrt(a R)`` with ``R = min(L_a, L_b) / (2 sin(θ/2))`` the
radius of the circle through a turn between chords of the shorter adjacent length (a
polygon inscribed in a circle of radius R): the centripetal acceleration of a tight
turn near a net stays within ``max_acceleration`` ``a``. A backward and a forward pass
then bound the speed by ``sqrt(v² + 2 a Δs)``, so the reference can always brake into
the next limit at ``max_acceleration`` and never accelerates faster than it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from auvcommon.current import CurrentField
from auvcommon.path import EPS, Path

__all__ = ["CONTROL_RESERVE", "NEAR_NET_DISTANCE", "Capability", "Exceeded", "SpeedProfile"]

# Fraction of the thrust the schedule leaves to the controller: cross-track and heading
# corrections, the thrusters' 0.1 s lag and turbulence all draw on it. At 75 % use a
# disturbance a third as large as the steady wrench can still be met. In surge it keeps
# 0.73 of the 0.85 m/s the vehicle reaches at full thrust.
CONTROL_RESERVE = 0.25
# m: within this of a net a following current may not carry the reference faster than
# the cruise speed and tight turns slow down; the reference brakes from the vehicle's
# top speed (0.85 m/s) to rest in 0.85^2 / (2 x 0.1) = 3.6 m at max_acceleration.
NEAR_NET_DISTANCE = 4.0


@dataclass(frozen=True, eq=False)
class Capability:
    """What the thrusters can hold: the share of thrust a through-water velocity needs.

    ``allocation`` ``(n, 3)``: thrust of each thruster per newton of body X, Y and Z
    force (the surge, sway and heave columns of the controller's pseudo-inverse
    allocation, :class:`auvsim.control.ThrustAllocator`); ``limits`` its (reverse,
    forward) thrust; ``linear`` / ``quadratic`` the surge, sway and heave damping of
    :class:`auvsim.vehicle.VehicleParams`, whose force ``d_l v + d_q v|v|`` holds a speed
    (:meth:`~auvsim.vehicle.VehicleParams.damping_force`); ``net_buoyancy`` (N, up) the
    heave thrust also has to cancel. The vehicle flies level, heading along the path.
    """

    allocation: np.ndarray
    limits: tuple[float, float]
    linear: tuple[float, float, float]
    quadratic: tuple[float, float, float]
    net_buoyancy: float = 0.0
    reserve: float = CONTROL_RESERVE

    @classmethod
    def of(cls, params: Any, allocator: Any, reserve: float = CONTROL_RESERVE) -> Capability:
        """From :class:`~auvsim.vehicle.VehicleParams` and a ``ThrustAllocator``."""
        lin = tuple(float(x) for x in params.linear_damping[:3])
        quad = tuple(float(x) for x in params.quadratic_damping[:3])
        lo, hi = (float(x) for x in allocator.limits)
        return cls(np.array(allocator.pinv[:, :3], dtype=float), (lo, hi),
                   (lin[0], lin[1], lin[2]), (quad[0], quad[1], quad[2]),
                   float(params.net_buoyancy), float(reserve))

    @property
    def limit(self) -> float:
        """The largest share of any thruster's range the schedule may use."""
        return 1.0 - self.reserve

    def usage(self, w_body: Sequence[float]) -> float:
        """Largest thrust / limit over the thrusters to hold body velocity ``w_body``
        (surge, sway, heave, m/s through the water) against damping and net buoyancy."""
        tau = [self.linear[i] * w_body[i] + self.quadratic[i] * w_body[i] * abs(w_body[i])
               for i in range(3)]
        tau[2] -= self.net_buoyancy
        lo, hi = self.limits
        f = self.allocation @ np.array(tau)
        return float(max(np.max(f / hi), np.max(f / lo)))

    @staticmethod
    def body(t: Sequence[float] | np.ndarray, w: Sequence[float] | np.ndarray
             ) -> tuple[float, float, float]:
        """World velocity ``w`` in the level body frame of a vehicle heading along ``t``
        (the whole horizontal part as sway, the weaker axis, on a vertical segment)."""
        hx, hy = float(t[0]), float(t[1])
        h = math.hypot(hx, hy)
        wx, wy, wz = float(w[0]), float(w[1]), float(w[2])
        if h < 1e-9:
            return (0.0, math.hypot(wx, wy), wz)
        hx, hy = hx / h, hy / h
        return (wx * hx + wy * hy, -wx * hy + wy * hx, wz)

    def usage_along(self, t: np.ndarray, c: np.ndarray, u: float) -> float:
        """Thrust use at ground speed ``u`` along unit ``t`` in the current ``c``."""
        tx, ty, tz = np.asarray(t, dtype=float).reshape(3).tolist()
        cx, cy, cz = np.asarray(c, dtype=float).reshape(3).tolist()
        # u * t - c in plain floats (the same products and differences as numpy's)
        return self.usage(self.body((tx, ty, tz), (u * tx - cx, u * ty - cy, u * tz - cz)))

    def max_ground_speed(self, t: np.ndarray, c: np.ndarray, u_target: float) -> float:
        """The largest ground speed ``u`` in [0, ``u_target``] along ``t`` with thrust use
        at most :attr:`limit` (-1 when none): a coarse scan down from ``u_target`` to the
        first feasible speed, then bisection (1e-6 m/s) towards the infeasible one above.
        Each thruster's share is V-shaped in the surge force, which grows monotonically
        with ``u`` (sway and heave do not change with it), so thrust use is quasi-convex
        in ``u`` and the feasible speeds are one interval."""
        lim = self.limit
        if self.usage_along(t, c, u_target) <= lim:
            return float(u_target)
        n = 32
        hi = float(u_target)
        for k in range(1, n + 1):
            u = u_target * (1.0 - k / n)
            if self.usage_along(t, c, u) <= lim:
                lo = u
                while hi - lo > 1e-6:
                    mid = 0.5 * (lo + hi)
                    if self.usage_along(t, c, mid) <= lim:
                        lo = mid
                    else:
                        hi = mid
                return lo
            hi = u
        return -1.0

    def available_speed(self, t: np.ndarray, w: np.ndarray) -> float:
        """Through-water speed the thrusters hold in the direction of ``w`` (heading along
        ``t``) at thrust use :attr:`limit` (bisection to 1e-6 m/s)."""
        n = float(np.linalg.norm(w))
        if n == 0.0:
            return math.inf
        d = np.asarray(w, dtype=float) / n
        lo, hi = 0.0, 10.0
        while hi - lo > 1e-6:
            mid = 0.5 * (lo + hi)
            if self.usage(self.body(t, mid * d)) <= self.limit:
                lo = mid
            else:
                hi = mid
        return lo


@dataclass(frozen=True)
class Exceeded:
    """A segment the vehicle cannot make headway on: the through-water speed ``required``
    to move at ``ground_speed`` along it and the speed ``available`` in that direction
    (m/s), in the water velocity ``current`` (m/s, world)."""

    segment: int
    required: float
    available: float
    ground_speed: float
    current: tuple[float, float, float]


class SpeedProfile:
    """Ground speed (m/s) of the reference at each arc length of ``path``.

    ``stops``: waypoint indices where the reference comes to rest (besides both ends);
    ``current``: the water velocity the profile assumes (still water when None).
    ``min_ground_speed`` (m/s), ``capability`` (a :class:`Capability`; None: no thrust
    limit) and ``nets`` (``(center, radius)`` spheres; ``near_net`` m) shape the headway
    schedule of the module docstring; with their defaults the profile is the cruise
    profile alone. ``vertex_speed`` ``(m,)`` holds the limit at each waypoint, ``cap``
    ``(m - 1,)`` the ground speed of each segment, ``near`` ``(m - 1,)`` whether it passes
    within ``near_net`` of a net; ``exceeded`` the first segment the vehicle cannot make
    the creep speed on (None when it can on all).
    """

    def __init__(
        self,
        path: Path,
        stops: Sequence[int] = (),
        *,
        cruise_speed: float,
        max_acceleration: float,
        corner_speed_jump: float,
        creep_speed: float,
        current: CurrentField | None = None,
        min_ground_speed: float = 0.0,
        capability: Capability | None = None,
        nets: Sequence[tuple[ArrayLike, float]] = (),
        near_net: float = NEAR_NET_DISTANCE,
    ) -> None:
        self.path = path
        self.cruise_speed = float(cruise_speed)
        self.max_acceleration = float(max_acceleration)
        self.creep_speed = float(creep_speed)
        self.min_ground_speed = float(min_ground_speed)
        self.capability = capability
        self._current = current
        m = path.waypoints.shape[0]
        W, L, unit = path.waypoints, path.segment_lengths, path.unit
        near = np.zeros(m - 1, dtype=bool)
        near_v = np.zeros(m, dtype=bool)
        A, AB = W[:-1], W[1:] - W[:-1]
        den = np.einsum("ij,ij->i", AB, AB)
        for centre, radius in nets:
            c0 = np.asarray(centre, dtype=float).reshape(3)
            r = float(radius)
            x = np.einsum("ij,ij->i", c0 - A, AB)
            x = np.where(den > 0.0, np.clip(x / np.where(den > 0.0, den, 1.0), 0.0, 1.0), 0.0)
            d_seg = np.linalg.norm(c0 - (A + x[:, None] * AB), axis=1)
            near |= np.abs(d_seg - r) < near_net
            near_v |= np.abs(np.linalg.norm(W - c0, axis=1) - r) < near_net
        self.near = near
        cap = np.full(m - 1, self.cruise_speed)
        self.exceeded: Exceeded | None = None
        for j in path.live:
            mid = 0.5 * (W[j] + W[j + 1])
            cap[j] = self.segment_speed(int(j), unit[j], self._water(mid), bool(near[j]))
        self.cap = cap
        vlim = np.full(m, np.inf)
        vlim[0] = 0.0
        vlim[-1] = 0.0
        for i in stops:
            vlim[i] = 0.0
        # turn angle between the live segments before and after each vertex
        prev_live = [-1] * m
        next_live = [-1] * m
        last = -1
        for v in range(m):
            prev_live[v] = last
            if v < m - 1 and L[v] > EPS:
                last = v
        nxt = -1
        for v in range(m - 1, -1, -1):
            if v < m - 1 and L[v] > EPS:
                nxt = v
            next_live[v] = nxt
        for v in range(m):
            a, b = prev_live[v], next_live[v]
            if a >= 0:
                vlim[v] = min(vlim[v], cap[a])
            if b >= 0:
                vlim[v] = min(vlim[v], cap[b])
            if a >= 0 and b >= 0:
                cos_t = float(np.clip(unit[a] @ unit[b], -1.0, 1.0))
                sin_half = math.sqrt(max(0.0, 0.5 * (1.0 - cos_t)))
                if sin_half > 1e-12:
                    vlim[v] = min(vlim[v], corner_speed_jump / (2.0 * sin_half))
                    if near_v[v]:  # a tight turn near a net: centripetal a <= max_acc
                        radius = min(float(L[a]), float(L[b])) / (2.0 * sin_half)
                        vlim[v] = min(vlim[v], math.sqrt(self.max_acceleration * radius))
        vlim[~np.isfinite(vlim)] = 0.0
        a2 = 2.0 * self.max_acceleration
        vs = vlim.copy()
        for k in range(m - 2, -1, -1):  # backward: able to stop/turn in time
            vs[k] = min(vs[k], math.sqrt(vs[k + 1] ** 2 + a2 * L[k]))
        for k in range(m - 1):  # forward: reachable from the previous vertex
            vs[k + 1] = min(vs[k + 1], math.sqrt(vs[k] ** 2 + a2 * L[k]))
        self.vertex_speed = vs
        self._v = [float(x) for x in vs]
        self._cap = [float(x) for x in cap]
        self._a2 = 2.0 * self.max_acceleration
        # per segment k: (s_k, s_k+1, v_k^2, v_k+1^2, cap_k) of speed()
        sv, vv = path._s, self._v
        self._seg = [(sv[k], sv[k + 1], vv[k] * vv[k], vv[k + 1] * vv[k + 1], c)
                     for k, c in enumerate(self._cap)]

    def _water(self, point: np.ndarray) -> np.ndarray:
        c = self._current
        return np.zeros(3) if c is None else c.velocity_at(point, 0.0)

    def ground_speed(self, t: np.ndarray, c: np.ndarray) -> float:
        """Ground speed u along unit ``t`` with |u t - c| = cruise speed through the water."""
        V = self.cruise_speed
        tc = float(t @ c)
        disc = tc * tc - float(c @ c) + V * V
        u = tc + math.sqrt(disc) if disc > 0 else tc
        return max(u, self.creep_speed)

    def segment_speed(self, j: int, t: np.ndarray, c: np.ndarray, near: bool) -> float:
        """The headway schedule's ground speed on segment ``j`` (module docstring); the
        first segment that cannot make the creep speed is kept in :attr:`exceeded`."""
        u = self.ground_speed(t, c)
        if self.min_ground_speed > u:
            u = self.min_ground_speed
        if near and u > self.cruise_speed:
            u = self.cruise_speed
        cap = self.capability
        if cap is None:
            return u
        best = cap.max_ground_speed(t, c, u)
        if best >= self.creep_speed:
            return best
        if self.exceeded is None:
            self.exceeded = self.check(j, t, c)
        return self.creep_speed

    def check(self, j: int, t: np.ndarray, c: np.ndarray) -> Exceeded | None:
        """None when the creep speed can be made along ``t`` in ``c`` with the reserve
        kept; else the :class:`Exceeded` of segment ``j``."""
        cap = self.capability
        if cap is None or cap.usage_along(t, c, self.creep_speed) <= cap.limit:
            return None
        w = self.creep_speed * np.asarray(t, dtype=float) - np.asarray(c, dtype=float)
        cx, cy, cz = (float(x) for x in c)
        return Exceeded(int(j), float(np.linalg.norm(w)), cap.available_speed(t, w),
                        self.creep_speed, (cx, cy, cz))

    def mission_time(self) -> float:
        """Time (s) to fly the path at the segments' ground speeds (``sum L / cap``)."""
        L = self.path.segment_lengths
        total = 0.0
        for j in self.path.live:
            total += float(L[j]) / float(self.cap[j])
        return total

    def speed_at(self, s: ArrayLike) -> np.ndarray:
        """Planned ground speed (m/s) of the reference at arc length(s) ``s``."""
        path = self.path
        s = np.clip(np.asarray(s, dtype=float), 0.0, path.length)
        if path.live.size == 0:
            return np.zeros_like(s)
        k = path.segments_at(s)
        a2 = 2.0 * self.max_acceleration
        s0, s1 = path.s_vertex[k], path.s_vertex[k + 1]
        v0, v1 = self.vertex_speed[k], self.vertex_speed[k + 1]
        up = np.sqrt(v0**2 + a2 * np.clip(s - s0, 0.0, None))
        down = np.sqrt(v1**2 + a2 * np.clip(s1 - s, 0.0, None))
        return np.minimum(np.minimum(up, down), self.cap[k])

    def speed(self, s: float) -> float:
        """Scalar :meth:`speed_at` in plain float arithmetic (the per-update fast path)."""
        path = self.path
        if not path.has_live_segment:
            return 0.0
        s = path.clamp(s)
        return self.speed_in(path.segment_at(s), s)

    def speed_in(self, k: int, s: float) -> float:
        """:meth:`speed` at ``s`` in ``[0, length]`` on its segment ``k``
        (``path.segment_at(s)``), for a caller that has located ``s`` already."""
        s0, s1, v0v0, v1v1, cap = self._seg[k]
        a2 = self._a2
        d = s - s0  # max(d, 0.0), max(e, 0.0) and the 3-way min, as comparisons
        up = math.sqrt(v0v0 + a2 * (0.0 if 0.0 > d else d))
        e = s1 - s
        down = math.sqrt(v1v1 + a2 * (0.0 if 0.0 > e else e))
        m = down if down < up else up
        return cap if cap < m else m
