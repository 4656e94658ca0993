"""The search space of one leg: its planes and offsets, cost and absorption (Sec. IV-C).

A leg from A to B is a polyline through ``n_segments - 1`` intermediate nodes, one on each
of the evenly spaced planes that split the leg (Fig. 13). The paper's planes are
perpendicular to the x axis; here they are perpendicular to the leg's own direction
``u = (B - A) / |B - A|``, so a leg along y (or a vertical one) is split just as well.
Each node has two free coordinates in its plane, along ``e1`` (perpendicular to ``u``,
as vertical as possible) and ``e2`` (horizontal), so a particle is a vector of
``2 (n_segments - 1)`` offsets from the straight leg. The path is therefore a graph over
the leg's axis: it can swerve but never double back along the leg.

The obstacles (:class:`Obstacles`) are the cages inflated by the required clearance
(default :data:`~planner.vehicle.DEFAULT_CLEARANCE`: the vehicle's bounding radius plus a
safety margin), the seabed and the workspace walls (pulled in by the same clearance).

* Cost (eqs. 27-28): the polyline's length, plus 100 per metre that a segment enters an
  inflated cage (the segment test of eqs. 31-33, as an exact penetration depth, only for
  the segment-cage pairs whose extents along the leg overlap). The paper re-selects
  colliding points until none collides; a graded penalty lets the swarm cross the
  infeasible region instead, and the shortest collision-free path it ever evaluated is
  kept, so the optimizer's answer is always a collision-free path when it found one.
* Boundary absorption (eq. 30), applied in each node's plane so the node stays on it:
  a node inside an obstacle's cross-section circle is moved radially onto the circle,
  and a node outside the workspace is pulled back along its ray from the leg's axis
  onto the boundary.
* Refinement (:meth:`LegFrame.tighten`): projected Weiszfeld sweeps that pull a path
  taut around the obstacles over the same nodes.

The absorption, the cost's terms and the refinement's sweeps also run compiled
(:mod:`planner.legkernel`, numba, the same bits; :data:`COMPILED`, :func:`kernels`):
the numpy code here is their reference.

:mod:`planner.legs` runs the optimizer over this space.
"""

from __future__ import annotations

import functools
import math
import time
import warnings
from dataclasses import dataclass
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.geometry import point_segment_distance, segment_sphere_clearance
from planner.scenario import Scenario
from planner.vehicle import DEFAULT_CLEARANCE

__all__ = ["COMPILED", "PLANNING_EPS", "LegFrame", "Obstacles", "kernels", "load_kernels"]

Array = NDArray[np.float64]

# The optimizer plans against obstacles this much larger than required, so that the
# certification (exact, at the required clearance) never fails on rounding.
PLANNING_EPS = 1e-6
# Penalty per metre of penetration into an inflated cage, and the extra radius the cost
# uses: a proportional penalty leaves the optimum a few micrometres inside its spheres.
_PENALTY_PER_M = 100.0
_COST_EPS = 1e-3
# Local refinement: sweeps per round, convergence tolerance (m),
# successive over-relaxation factor (1.8 converged in a quarter of the sweeps of 1.0).
_BAND_SWEEPS = 400
_BAND_TOL = 1e-7
_BAND_OMEGA = 1.8
# Absorption: a node this close to a circle's center is pushed along e1; a ray component
# below this does not reach a wall. Closest point: floor of a segment's squared length.
CENTER_EPS = 1e-12
DIR_EPS = 1e-12
KK_FLOOR = 1e-300
#: Whether a new :class:`LegFrame` runs its absorption, cost and refinement compiled
#: (:mod:`planner.legkernel`, the same bits as the numpy reference here) by default.
COMPILED: bool = True


@functools.lru_cache(maxsize=1)
def kernels() -> ModuleType | None:
    """:mod:`planner.legkernel`, imported on first use (numba's import and its cached
    kernels: about a second, once per process, docs/notes/plan-fast.md); None where
    numba cannot compile here (the numpy reference then runs, with one warning)."""
    try:
        from planner import legkernel
    except Exception as exc:  # pragma: no cover - a numba that cannot compile here
        warnings.warn(f"compiled leg planner unavailable ({exc}); using the numpy path",
                      RuntimeWarning, stacklevel=3)
        return None
    return legkernel if legkernel.AVAILABLE else None


def load_kernels() -> float:
    """Load :func:`kernels` now if :data:`COMPILED` asks for them; the seconds it took
    (0 once loaded): :func:`planner.mission.plan_mission` keeps this one-off cost of the
    process out of a plan's ``total_s`` and reports it as ``kernel_load_s``."""
    if not COMPILED or kernels.cache_info().currsize:
        return 0.0
    t0 = time.perf_counter()
    kernels()
    return time.perf_counter() - t0


@dataclass(frozen=True, eq=False)
class Obstacles:
    """What a leg must keep ``clearance`` away from: cage spheres and the workspace box."""

    centers: Array  # (k, 3)
    radii: Array  # (k,) cage radii, not inflated
    names: tuple[str, ...]
    lo: Array  # workspace min (its z is the seabed)
    hi: Array  # workspace max
    clearance: float

    @classmethod
    def from_scenario(cls, scenario: Scenario, clearance: float = DEFAULT_CLEARANCE) -> Obstacles:
        return cls(
            centers=np.asarray(scenario.centers, dtype=float).reshape(-1, 3),
            radii=np.asarray(scenario.radii, dtype=float),
            names=tuple(c.name for c in scenario.cages),
            lo=np.asarray(scenario.workspace.min, dtype=float),
            hi=np.asarray(scenario.workspace.max, dtype=float),
            clearance=float(clearance),
        )

    @property
    def inflated(self) -> Array:
        """Cage radii grown by the clearance: the spheres a path's center must avoid."""
        return self.radii + self.clearance

    @property
    def box_lo(self) -> Array:
        return self.lo + self.clearance

    @property
    def box_hi(self) -> Array:
        return self.hi - self.clearance

    def point_problem(self, p: ArrayLike) -> str | None:
        """Why a leg cannot start or end at ``p`` (None if it can)."""
        p = np.asarray(p, dtype=float)
        gap = np.linalg.norm(self.centers - p, axis=1) - self.radii
        if len(gap) and gap.min() < self.clearance:
            k = int(np.argmin(gap))
            return (f"is {gap[k]:.3g} m from {self.names[k]}'s surface, closer than the "
                    f"required clearance {self.clearance:.3g} m")
        wall = np.minimum(p - self.lo, self.hi - p)
        if wall.min() < self.clearance:
            return (f"is {wall.min():.3g} m from the workspace boundary, closer than the "
                    f"required clearance {self.clearance:.3g} m")
        return None



class LegFrame:
    """The coordinates of one leg's search space, with its vectorized cost and repair.

    Node ``k`` (``k = 1 .. m-1``) lies on the plane through ``Q_k = A + (k/m)(B - A)``
    perpendicular to ``u``; its offset ``(s, t)`` places it at ``Q_k + s e1 + t e2``.
    An inflated cage cuts that plane in a circle (center ``circ_c``, radius
    ``√(ρ² - h²)`` for a plane at distance ``h`` from the cage's center).
    """

    best_free: Array | None  # the shortest collision-free offsets evaluated (reset_archive)
    best_free_length: float

    def __init__(self, A: Array, B: Array, obstacles: Obstacles, n_segments: int, *,
                 compiled: bool | None = None) -> None:
        #: the compiled twins of _absorb, cost and tighten (planner.legkernel), or None
        self._kernel = kernels() if (COMPILED if compiled is None else compiled) else None
        self.compiled = self._kernel is not None
        self.A, self.B = A, B
        self.m = n_segments
        self.L = float(np.linalg.norm(B - A))
        self.u = (B - A) / self.L
        e2 = np.cross(self.u, np.array([0.0, 0.0, 1.0]))
        if np.linalg.norm(e2) < 1e-9:  # vertical leg: any horizontal pair will do
            e2 = np.cross(self.u, np.array([1.0, 0.0, 0.0]))
        self.e2 = e2 / np.linalg.norm(e2)
        self.e1 = np.cross(self.e2, self.u)
        self.E = np.stack([self.e1, self.e2])  # (2, 3)
        self.tau = np.arange(1, n_segments) / n_segments
        self.Q = A + self.tau[:, None] * (B - A)  # (m-1, 3) plane origins on the axis
        self.step = self.L / n_segments  # spacing of the planes

        r_all = obstacles.inflated + PLANNING_EPS
        blocking = segment_sphere_clearance(A, B, obstacles.centers, r_all) < 0
        r_block = float(r_all[blocking].max()) if blocking.any() else 0.0
        self.reach = max(5.0, 2.0 * r_block + 2.0)  # the offset bound W
        dist = point_segment_distance(obstacles.centers, A, B)
        near = dist < r_all + self.reach * math.sqrt(2.0) + 1.0
        self.centers = obstacles.centers[near]
        self.radii = r_all[near]
        self.lo, self.hi = obstacles.box_lo, obstacles.box_hi
        rel = self.centers[None, :, :] - self.Q[:, None, :]  # (m-1, k, 3)
        self.h = rel @ self.u  # (m-1, k) signed distance of each plane from each center
        self.circ_c = rel @ self.E.T  # (m-1, k, 2)
        # Absorbed nodes land outside the circles by the sagitta of a chord two plane
        # spacings long, so that chords between absorbed neighbours mostly clear.
        self.absorb_extra = _COST_EPS + (self.step**2 / (2.0 * self.radii) if len(self.radii)
                                         else 0.0)
        self.circ_r = self._circle_radii(self.absorb_extra)
        self.cost_r = self.radii + _COST_EPS
        # Only spheres that cut some plane can hold a node (absorption) ...
        self.cut = np.flatnonzero((self.circ_r > 0).any(axis=0)) if len(self.radii) else \
            np.zeros(0, dtype=int)
        # ... and a segment between planes k and k+1 can only meet a sphere whose extent
        # along u overlaps [k, k+1] * step: the (segment, sphere) pairs worth testing.
        s_c = (self.centers - A) @ self.u
        seg_lo = np.arange(n_segments) * self.step
        pairs = ((seg_lo[:, None] + self.step >= s_c - self.cost_r)
                 & (seg_lo[:, None] <= s_c + self.cost_r))
        self.pair_seg, self.pair_sph = np.nonzero(pairs)
        self.pair_c = self.centers[self.pair_sph]
        self.pair_r = self.cost_r[self.pair_sph]
        self.pair_c3 = np.ascontiguousarray(self.pair_c.T)[:, None, :]  # (3, 1, n)
        self.reset_archive()
        self.rep_circles = self._circles(self.circ_c[:, self.cut], self.circ_r[:, self.cut])
        self.room_hi = self.hi - self.Q  # (m-1, 3)
        self.room_lo = self.lo - self.Q
        self.safe = np.minimum(self.room_hi, -self.room_lo).min(axis=1).clip(0.0) ** 2
        self.dim = 2 * (n_segments - 1)
        self.bounds = np.tile([-self.reach, self.reach], (self.dim, 1))
        # the compiled kernels' operands: C-contiguous float64 (one compiled signature)
        self._kc = np.ascontiguousarray(self.circ_c[:, self.cut, 0])
        self._ky = np.ascontiguousarray(self.circ_c[:, self.cut, 1])
        self._kr = np.ascontiguousarray(self.circ_r[:, self.cut])
        self._kA = np.ascontiguousarray(A, dtype=float)
        self._kB = np.ascontiguousarray(B, dtype=float)
        self._k_pair_seg = np.ascontiguousarray(self.pair_seg, dtype=np.int64)
        self._k_pair_c = np.ascontiguousarray(self.pair_c, dtype=float)
        self._k_pair_r = np.ascontiguousarray(self.pair_r, dtype=float)

    def _circle_radii(self, extra: float | Array) -> Array:
        return np.sqrt(np.maximum((self.radii + extra) ** 2 - self.h**2, 0.0))

    # positions ---------------------------------------------------------------------

    def paths(self, X: Array) -> Array:
        """Offsets ``(P, dim)`` -> polylines ``(P, m+1, 3)`` from A to B."""
        P = len(X)
        nodes = self.Q + X.reshape(P, self.m - 1, 2) @ self.E
        out = np.empty((P, self.m + 1, 3))
        out[:, 0] = self.A
        out[:, 1:-1] = nodes
        out[:, -1] = self.B
        return out

    # eq. 30 --------------------------------------------------------------------------

    @staticmethod
    def _circles(cc: Array, cr: Array) -> tuple[tuple[slice, Array, Array, Array, Array], ...]:
        """Circles ``cc`` ``(n, k, 2)``, ``cr`` ``(n, k)`` in the form :meth:`_absorb`
        takes: per circle, the range of planes it cuts (elsewhere its radius is 0 and no
        node is inside) and its ``(cx, cy, r, r²)`` on those planes, contiguous."""
        out = []
        for j in range(cc.shape[-2]):
            cut = np.flatnonzero(cr[:, j] > 0)
            if not len(cut):
                continue
            sl = slice(int(cut[0]), int(cut[-1]) + 1)
            r = np.ascontiguousarray(cr[sl, j])
            out.append((sl, np.ascontiguousarray(cc[sl, j, 0]),
                        np.ascontiguousarray(cc[sl, j, 1]), r, r * r))
        return tuple(out)

    def _absorb(self, off: Array,
                circles: tuple[tuple[slice, Array, Array, Array, Array], ...],
                hi: Array, lo: Array, safe: Array) -> Array:
        """Move offsets ``(..., n, 2)`` out of the circles of their planes (``circles``:
        see :meth:`_circles`) and into the box (``lo``, ``hi``: room ``(n, 3)`` from
        each plane's axis point ``Q`` to the box; ``safe``: the squared distance from Q to
        the nearest wall, within which no node can be outside).

        A node inside a circle is moved radially onto it (circle after circle); a node
        outside the workspace is pulled back along its ray from ``Q``.
        """
        off = np.asarray(off, dtype=float)
        shape = off.shape
        n = shape[-2]
        # Work on the two coordinates as separate contiguous arrays, masked rather than
        # gathered: the same arithmetic element by element, with less indexing overhead.
        sx = off[..., 0].copy()
        sy = off[..., 1].copy()
        for sl, cx, cy, r, r2 in circles:  # one obstacle after the other, as in eq. 30
            px = sx[..., sl]
            py = sy[..., sl]
            dx = px - cx
            dy = py - cy
            q = dx * dx
            q += dy * dy
            inside = q < r2
            if inside.any():
                d = np.hypot(dx, dy, out=q, where=inside)
                center = d < CENTER_EPS  # dead center: push along e1 (up)
                center &= inside
                if center.any():
                    dx[center] = 1.0
                    dy[center] = 0.0
                    d[center] = 1.0
                scale = np.divide(r, d, out=d, where=inside)
                dx *= scale
                dx += cx
                dy *= scale
                dy += cy
                np.copyto(px, dx, where=inside)
                np.copyto(py, dy, where=inside)
        # Only nodes farther from Q than the distance to the nearest wall can be outside.
        q = sx * sx
        q += sy * sy
        far = (q > safe).reshape(-1).nonzero()[0]
        if len(far):
            fx = sx.reshape(-1)
            fy = sy.reshape(-1)
            ux, uy = fx[far], fy[far]
            plane = far % n
            dd = np.multiply.outer(ux, self.e1)  # (h, 3)
            dd += np.multiply.outer(uy, self.e2)
            pos = dd > DIR_EPS
            wall = dd < -DIR_EPS
            room = np.where(pos, hi.take(plane, axis=0), lo.take(plane, axis=0))
            wall |= pos
            lam = np.divide(room, dd, out=np.full(dd.shape, np.inf), where=wall)
            f = lam.min(axis=-1)
            np.maximum(f, 0.0, out=f)
            np.minimum(f, 1.0, out=f)
            fx[far] = ux * f
            fy[far] = uy * f
        out = np.empty(shape)
        out[..., 0] = sx
        out[..., 1] = sy
        return out

    def repair(self, X: Array) -> Array:
        """Boundary absorption (eq. 30) in each node's plane, for a swarm ``(P, dim)``."""
        if self._kernel is not None:
            Y = np.array(X, dtype=float, order="C")  # a copy, absorbed in place
            self._kernel.absorb_nodes(Y.reshape(-1, 2), 0, 1, self._kc, self._ky, self._kr,
                                   self.room_hi, self.room_lo, self.safe, self.e1, self.e2)
            return Y
        off = np.asarray(X, dtype=float).reshape(len(X), self.m - 1, 2)
        out = self._absorb(off, self.rep_circles, self.room_hi, self.room_lo,
                           self.safe)
        return out.reshape(len(X), self.dim)

    # eqs. 27-28 and 31-33 ------------------------------------------------------------

    def violation(self, paths: Array, seg: Array | None = None,
                  seg_sq: Array | None = None) -> Array:
        """Total penetration (m) of each path's segments into the inflated cages.

        The closest point of segment ``a + t k`` (``t`` in [0, 1]) to a center ``c`` is at
        ``t = clip((c - a)·k / |k|²)``; only the (segment, sphere) pairs that can meet
        are tested. ``seg`` and ``seg_sq`` (the segment vectors and their squared
        lengths) may be passed in when already known.
        """
        if not len(self.pair_seg):
            return np.zeros(len(paths))
        p3 = np.moveaxis(np.asarray(paths, dtype=float), -1, 0)  # (3, P, m+1)
        s3 = None if seg is None else np.moveaxis(np.asarray(seg, dtype=float), -1, 0)
        return self._violation3(p3, s3, seg_sq)

    def _violation3(self, p3: Array, s3: Array | None, seg_sq: Array | None) -> Array:
        """:meth:`violation` on coordinate-first arrays: ``p3`` ``(3, P, m+1)`` nodes,
        ``s3`` ``(3, P, m)`` segment vectors (or None), ``seg_sq`` ``(P, m)``."""
        if s3 is None or seg_sq is None:
            s3 = p3[:, :, 1:] - p3[:, :, :-1]
            seg_sq = _sum3(s3 * s3)
        ps = self.pair_seg
        ca = self.pair_c3 - p3.take(ps, axis=2)  # (3, P, n)
        k = s3.take(ps, axis=2)
        kk = seg_sq.take(ps, axis=1)
        t = _sum3(ca * k) / np.maximum(kk, KK_FLOOR)
        np.maximum(t, 0.0, out=t)
        np.minimum(t, 1.0, out=t)
        k *= t
        ca -= k
        ca *= ca
        d = np.sqrt(_sum3(ca))
        np.subtract(self.pair_r, d, out=d)
        np.maximum(d, 0.0, out=d)
        return d.sum(axis=1)

    def cost(self, X: Array) -> Array:
        """Path length (eqs. 27-28) plus the collision penalty, for a whole swarm.

        Also keeps the shortest collision-free path evaluated so far (``best_free``):
        the swarm's best by cost may still graze a cage, and the paper's scheme only
        ever accepts collision-free paths.
        """
        P = len(X)
        # Coordinate-first polylines (3, P, m+1): one vectorized op covers all three.
        nodes = self.Q + X.reshape(P, self.m - 1, 2) @ self.E  # (P, m-1, 3)
        if self._kernel is not None:
            seg = np.empty((P, self.m))
            pen = np.empty((P, len(self.pair_seg)))
            self._kernel.swarm_terms(nodes, self._kA, self._kB, self._k_pair_seg,
                                  self._k_pair_c, self._k_pair_r, seg, pen)
            v = pen.sum(axis=1) if len(self.pair_seg) else np.zeros(P)
            return self._archived(X, v, seg.sum(axis=1))
        p3 = np.empty((3, P, self.m + 1))
        p3[:, :, 0] = self.A[:, None]
        p3[:, :, 1:-1] = nodes.transpose(2, 0, 1)
        p3[:, :, -1] = self.B[:, None]
        s3 = p3[:, :, 1:] - p3[:, :, :-1]
        seg_sq = _sum3(s3 * s3)
        length = np.sqrt(seg_sq).sum(axis=1)
        v = self._violation3(p3, s3, seg_sq) if len(self.pair_seg) else np.zeros(P)
        return self._archived(X, v, length)

    def _archived(self, X: Array, v: Array, length: Array) -> Array:
        """The cost ``length + 100 v`` from the swarm's lengths and penetrations ``v``
        (overwritten), after keeping the shortest collision-free one (``best_free``)."""
        free = np.where(v == 0, length, np.inf)
        i = int(np.argmin(free))
        if free[i] < self.best_free_length:
            self.best_free_length = float(free[i])
            self.best_free = np.array(X[i], dtype=float)
        v *= _PENALTY_PER_M
        v += length
        return v

    def reset_archive(self) -> None:
        """Forget the shortest collision-free path seen (before a new optimizer run)."""
        self.best_free = None
        self.best_free_length = np.inf

    def initial(self, pop_size: int, rng: np.random.Generator) -> Array:
        """The starting swarm: the straight leg, then smooth random detours.

        Particle 0 is the straight leg; the others are half-sine bumps
        ``sin(π τ) · a`` with a random direction in the section planes and a random
        amplitude in ``[0.2, 1] · W`` (W the offset bound), plus small per-node noise,
        all absorbed (eq. 30). A random path through 2 · 29 independent uniform
        coordinates (eq. 14) zig-zags so much that 400 iterations rarely smooth it out.
        """
        P = pop_size
        ang = rng.uniform(0.0, 2.0 * np.pi, P)
        amp = rng.uniform(0.2, 1.0, P) * self.reach
        a = np.stack([np.cos(ang), np.sin(ang)], axis=-1) * amp[:, None]  # (P, 2)
        bump = np.sin(np.pi * self.tau)[None, :, None] * a[:, None, :]
        noise = rng.normal(0.0, 0.02 * self.reach, size=bump.shape)
        off = np.clip(bump + noise, -self.reach, self.reach)
        off[0] = 0.0
        return self.repair(off.reshape(P, self.dim))

    # local refinement -----------------------------------------------------------------

    def tighten(self, x: Array, extra: float, sweeps: int = _BAND_SWEEPS) -> Array:
        """Pull a path taut around the obstacles (projected Weiszfeld sweeps).

        With the planes evenly spaced, the length is stationary in node ``k`` when its
        offset is the average of its neighbours' weighted by the inverse lengths of the
        two segments. Odd and even nodes are updated in turn (over-relaxed), each update
        followed by the absorption (eq. 30) into circles grown by ``extra`` (room for
        the chords). A fixed point is a stationary point of the length with the nodes
        kept outside the circles.
        """
        o = np.zeros((self.m + 1, 2))
        o[1:-1] = x.reshape(self.m - 1, 2)
        cr = self._circle_radii(extra)[:, self.cut]
        s2 = self.step * self.step
        if self._kernel is not None:
            self._kernel.tighten_sweeps(o, self._kc, self._ky, np.ascontiguousarray(cr),
                                        self.room_hi, self.room_lo, self.safe, self.e1,
                                        self.e2, s2, _BAND_OMEGA, _BAND_TOL, int(sweeps))
            return o[1:-1].reshape(self.dim)
        groups = []
        for first in (1, 2):
            if first < self.m:
                # nodes first, first + 2, ... (views: the same values as index arrays)
                k = slice(first, self.m, 2)
                p = slice(first - 1, self.m - 1, 2)
                groups.append((o[k], o[first - 1:self.m - 1:2], o[first + 1:self.m + 1:2],
                               self._circles(self.circ_c[p][:, self.cut], cr[p]),
                               self.room_hi[p], self.room_lo[p], self.safe[p]))
        for _ in range(sweeps):
            moved = 0.0
            for cur, prev, nxt, circles, hi, lo, safe in groups:
                wa = 1.0 / np.sqrt(s2 + ((cur - prev) ** 2).sum(axis=1))
                wb = 1.0 / np.sqrt(s2 + ((nxt - cur) ** 2).sum(axis=1))
                z = (wa[:, None] * prev + wb[:, None] * nxt) / (wa + wb)[:, None]
                z = self._absorb(cur + _BAND_OMEGA * (z - cur), circles, hi, lo, safe)
                moved = max(moved, float(np.abs(z - cur).max()))
                cur[...] = z
            if moved < _BAND_TOL:
                break
        return o[1:-1].reshape(self.dim)


def _sum3(a: Array) -> Array:
    """``a[0] + a[1] + a[2]``, summed as ``einsum`` sums its 3-vector dot products
    (``(a[0] + a[2]) + a[1]``), so the results are bit-identical to the einsum form."""
    out = a[0] + a[2]
    out += a[1]
    return out
