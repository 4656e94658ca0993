"""A planned path: the polyline through a plan's waypoints, with arc length.

One home for the path geometry the planner, the guidance, the monitor and the plots
share:

- :func:`point_segment_distance`: the exact distance from points to segments,
  vectorized with numpy broadcasting (the planner's whole-swarm form; :class:`Path`
  keeps its segment vectors and evaluates the same closed form from them);
- :class:`Path`: the polyline ``waypoints[0] -> ... -> waypoints[m-1]`` with its arc
  length ``s``, the point and direction at an arc length, the segment that contains
  it, the nearest point to a query (over all segments, or over an arc-length window)
  and the distance to it.

The per-step users (guidance and monitor run every control update) call the scalar
methods, which use plain float arithmetic on lists cached at construction: no small
numpy arrays in the loop. Segments shorter than :data:`EPS` have no direction; the
arc-length queries skip them ("live" segments only), the distance queries treat them
as their point.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["EPS", "NearestCache", "Path", "point_segment_distance"]

EPS = 1e-9  # m: segments shorter than this are zero-length

Array = NDArray[np.float64]
Point = tuple[float, float, float]


def point_segment_distance(P: ArrayLike, A: ArrayLike, B: ArrayLike) -> Array:
    """Exact distance from points ``P`` to segments ``AB`` (all ``(..., 3)``, broadcast)."""
    P, A, B = (np.asarray(x, dtype=float) for x in (P, A, B))
    k = B - A
    kk = np.einsum("...i,...i->...", k, k)
    t = np.einsum("...i,...i->...", P - A, k)
    t = np.divide(t, kk, out=np.zeros(np.broadcast(t, kk).shape), where=kk > 0)
    t = np.clip(t, 0.0, 1.0)
    closest = A + t[..., None] * k
    return np.linalg.norm(P - closest, axis=-1)


class Path:
    """The polyline through ``waypoints`` (an ``(m, 3)`` array of finite numbers, m >= 1).

    Attributes: ``waypoints``; ``segment_lengths`` ``(m - 1,)``; ``s_vertex`` ``(m,)``
    the arc length at each waypoint; ``length``; ``live`` the indices of the segments
    longer than :data:`EPS`; ``unit`` their unit directions (zero rows elsewhere).
    Segment ``k`` is ``waypoints[k] -> waypoints[k + 1]``.
    """

    def __init__(self, waypoints: ArrayLike) -> None:
        W = np.asarray(waypoints, dtype=float)
        if W.ndim != 2 or W.shape[1] != 3 or W.shape[0] < 1:
            raise ValueError("waypoints must be an (m, 3) array with m >= 1")
        if not np.all(np.isfinite(W)):
            raise ValueError("waypoints must be finite numbers")
        self.waypoints = W
        seg = np.diff(W, axis=0)
        self._d = seg
        self._dd = np.einsum("ij,ij->i", seg, seg)
        self.segment_lengths = np.linalg.norm(seg, axis=1)
        self.s_vertex = np.concatenate([[0.0], np.cumsum(self.segment_lengths)])
        self.length = float(self.s_vertex[-1])
        live = self.segment_lengths > EPS
        self.live = np.flatnonzero(live)
        self.unit = np.zeros_like(seg)
        self.unit[live] = seg[live] / self.segment_lengths[live, None]
        # plain-float copies for the per-step scalar methods
        self._live = [int(k) for k in self.live]
        self._live_starts = [float(self.s_vertex[k]) for k in self.live]
        self._live_ends = [float(self.s_vertex[k + 1]) for k in self.live]
        self._s = [float(x) for x in self.s_vertex]
        self._W: list[Point] = [(float(x), float(y), float(z)) for x, y, z in W]
        self._unit: list[Point] = [(float(x), float(y), float(z)) for x, y, z in self.unit]
        self._dl: list[Point] = [(float(x), float(y), float(z)) for x, y, z in seg]
        self._ddl = [float(x) for x in self._dd]
        self._len = [float(x) for x in self.segment_lengths]
        self._n_live = len(self._live)
        # per segment k: (ax, ay, az, dx, dy, dz, |d|^2) of segment_distance and
        # (x, y, z, ux, uy, uz, s_k) of point_at, unpacked in one step
        starts = self._W[:-1]
        self._segd = [(*a, *d, dd) for a, d, dd in zip(starts, self._dl, self._ddl, strict=True)]
        self._segp = [(*a, *u, s0)
                      for a, u, s0 in zip(starts, self._unit, self._s[:-1], strict=True)]

    @property
    def n_segments(self) -> int:
        return len(self._ddl)

    @property
    def has_live_segment(self) -> bool:
        return bool(self._live)

    # ------------------------------------------------------------------ arc length

    def segments_at(self, s: ArrayLike) -> NDArray[np.intp]:
        """Index of the live segment that contains arc length(s) ``s`` (its last on ties).

        Needs at least one live segment.
        """
        s = np.asarray(s, dtype=float)
        j = np.searchsorted(self.s_vertex[self.live], s, side="right") - 1
        return self.live[np.clip(j, 0, self.live.size - 1)]

    def segment_at(self, s: float) -> int:
        """Scalar :meth:`segments_at` (0 when there is no live segment)."""
        if not self._n_live:
            return 0
        # bisect_right returns at most the list's length, so only j < 0 needs clamping
        j = bisect.bisect_right(self._live_starts, s) - 1
        return self._live[j if j > 0 else 0]

    def clamp(self, s: float) -> float:
        """``s`` clamped to ``[0, length]``."""
        return min(max(s, 0.0), self.length)

    def point_at(self, s: float) -> Point:
        """The point at arc length ``s`` (clamped to ``[0, length]``)."""
        if not self._n_live:
            return self._W[0]
        # clamp: as min(max(s, 0.0), length), NaN passing through as there
        if s < 0.0:
            s = 0.0
        elif s > self.length:
            s = self.length
        j = bisect.bisect_right(self._live_starts, s) - 1
        x, y, z, dx, dy, dz, s0 = self._segp[self._live[j if j > 0 else 0]]
        a = s - s0
        return (x + a * dx, y + a * dy, z + a * dz)

    def locate(self, s: float) -> tuple[int, Point]:
        """``(segment_at(s'), point_at(s'))`` for ``s'`` = ``s`` clamped (one lookup)."""
        if not self._n_live:
            return 0, self._W[0]
        if s < 0.0:
            s = 0.0
        elif s > self.length:
            s = self.length
        j = bisect.bisect_right(self._live_starts, s) - 1
        k = self._live[j if j > 0 else 0]
        x, y, z, dx, dy, dz, s0 = self._segp[k]
        a = s - s0
        return k, (x + a * dx, y + a * dy, z + a * dz)

    def direction_at(self, s: float) -> Point:
        """Unit direction of the path at arc length ``s`` (zero without a live segment)."""
        if not self._n_live:
            return (0.0, 0.0, 0.0)
        return self._unit[self.segment_at(self.clamp(s))]

    # ------------------------------------------------------------------ nearest point

    def segment_distance(self, k: int, p: Point) -> tuple[float, float]:
        """``(t, distance)`` from ``p`` to segment ``k``; ``t`` in [0, 1] of the nearest point."""
        ax, ay, az, dx, dy, dz, dd = self._segd[k]
        rx, ry, rz = p[0] - ax, p[1] - ay, p[2] - az
        t = (rx * dx + ry * dy + rz * dz) / dd if dd > 0.0 else 0.0
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        ex, ey, ez = rx - t * dx, ry - t * dy, rz - t * dz
        return t, math.sqrt(ex * ex + ey * ey + ez * ez)

    def distances(self, p: ArrayLike) -> Array:
        """Distance from ``p`` (3,) to every segment, ``(m - 1,)`` (a lone point: ``(1,)``).

        The vectorized form of :meth:`segment_distance` in the same arithmetic (from the
        cached segment vectors, ``|(p - a) - t d|``), so both agree to the bit.
        """
        q = np.asarray(p, dtype=float)
        W = self.waypoints
        if len(W) == 1:
            return np.array([math.dist(q.tolist(), self._W[0])])
        rel = q - W[:-1]
        t = np.einsum("ij,ij->i", rel, self._d) / np.where(self._dd > 0.0, self._dd, 1.0)
        np.clip(t, 0.0, 1.0, out=t)
        e = rel - t[:, None] * self._d
        return np.sqrt(np.einsum("ij,ij->i", e, e))

    def nearest(self, p: ArrayLike) -> tuple[float, int]:
        """Distance from ``p`` to the path and the index of the nearest segment."""
        dist = self.distances(p)
        k = int(np.argmin(dist))
        return float(dist[k]), k

    def project(self, p: Point, s_lo: float, s_hi: float) -> tuple[float, float, int]:
        """Nearest path point to ``p`` among the live segments overlapping [s_lo, s_hi].

        Returns ``(arc length, distance, segment index)``; a window that overlaps no
        live segment searches the one at ``s_lo``.
        """
        if not self._n_live:
            return 0.0, math.dist(p, self._W[0]), 0
        j0 = bisect.bisect_left(self._live_ends, s_lo - EPS)
        j1 = bisect.bisect_right(self._live_starts, s_hi + EPS) - 1
        if j1 < j0:
            j0 = j1 = self._live.index(self.segment_at(s_lo))
        live, segd = self._live, self._segd
        px, py, pz = p[0], p[1], p[2]
        best_d, best_s, best_k = math.inf, 0.0, live[j0]
        sqrt = math.sqrt
        for j in range(j0, j1 + 1):
            k = live[j]
            # segment_distance(k, p), inlined
            ax, ay, az, dx, dy, dz, dd = segd[k]
            rx, ry, rz = px - ax, py - ay, pz - az
            t = (rx * dx + ry * dy + rz * dz) / dd if dd > 0.0 else 0.0
            t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
            ex, ey, ez = rx - t * dx, ry - t * dy, rz - t * dz
            d = sqrt(ex * ex + ey * ey + ez * ez)
            if d < best_d:
                best_d, best_s, best_k = d, self._s[k] + t * self._len[k], k
        return best_s, best_d, best_k

    def nearest_cache(self) -> NearestCache:
        """A :class:`NearestCache` on this path (for a slowly moving query point)."""
        return NearestCache(self)


class NearestCache:
    """Exact distance to a :class:`Path`, cheap for a slowly moving query point.

    A full evaluation over all segments stores each segment's distance D_k at an anchor
    point p0. The distance to a segment is 1-Lipschitz in the query point, so at p, with
    δ = |p - p0|, no segment other than the anchor's nearest k* can be nearer than
    D_second - δ: if the exact distance to k* is below that, it is the answer; otherwise
    the anchor is renewed with a full evaluation.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._lone = len(path.waypoints) == 1
        self._p0: list[float] | None = None
        self._k = 0
        self._second = math.inf

    def _one(self, k: int, q: Point) -> float:
        if self._lone:
            return math.dist(q, self.path._W[0])
        return self.path.segment_distance(k, q)[1]

    def __call__(self, p: np.ndarray) -> tuple[float, int]:
        """``(distance, nearest segment)`` from ``p`` (3,) to the path."""
        x, y, z = p.tolist()
        q = (x, y, z)
        if self._p0 is not None:
            dk = self._one(self._k, q)
            if dk <= self._second - math.dist(q, self._p0):
                return dk, self._k
        dist = self.path.distances(p)
        k = int(np.argmin(dist))
        self._p0, self._k = [x, y, z], k
        if len(dist) > 1:
            dist[k] = np.inf
            self._second = float(dist.min())
        else:
            self._second = math.inf
        return self._one(k, q), k
