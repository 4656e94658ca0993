"""The leg search's inner loops compiled (numba): the same bits as :mod:`planner.legframe`.

:class:`planner.legframe.LegFrame` keeps the numpy reference of each: the boundary
absorption (eq. 30, ``LegFrame._absorb``), the penalized length of a swarm (eqs. 27-28
and 31-33, ``LegFrame.cost``) and the taut-path refinement (``LegFrame.tighten``). The
functions here are the same arithmetic, operation for operation in the same order, so
both give the same bits (tested over random swarms and every built-in leg; plans are
bit-identical either way):

* element by element, an array expression of numpy is the same IEEE operations on each
  element, so a loop over the elements repeats it exactly; :func:`_maximum` and
  :func:`_minimum` are numpy's ``maximum``/``minimum`` on non-NaN floats (the second
  operand on a tie, so ``maximum(-0.0, 0.0)`` is ``0.0`` as in numpy);
* sums over an axis (a path's segment lengths, its penetrations) stay numpy's
  ``sum(axis=1)`` over arrays of the reference's shape and layout;
* ``np.hypot`` and ``math.hypot`` in numba both call the C library's ``hypot``.

Nothing here draws random numbers: the optimizer's draws stay in numpy, from the same
``Generator`` in the same order. Every function is ``@njit(cache=True)`` over plain
arrays, without ``fastmath``. Without numba (:data:`AVAILABLE` false) the planner runs the
numpy reference.
"""

from __future__ import annotations

import math

import numpy as np

from planner.legframe import CENTER_EPS, DIR_EPS, KK_FLOOR  # the reference's constants

try:  # numba is a dependency; the numpy path stays the reference without it
    from numba import njit

    AVAILABLE = True
except ImportError:  # pragma: no cover - numba is installed with the project
    AVAILABLE = False

__all__ = ["AVAILABLE", "absorb_nodes", "swarm_terms", "tighten_sweeps"]


if AVAILABLE:

    @njit(cache=True)
    def _maximum(a: float, b: float) -> float:  # pragma: no cover - compiled
        """``np.maximum`` on non-NaN floats: ``b`` on a tie (``-0.0, 0.0 -> 0.0``)."""
        return a if a > b else b

    @njit(cache=True)
    def _minimum(a: float, b: float) -> float:  # pragma: no cover - compiled
        """``np.minimum`` on non-NaN floats: ``b`` on a tie."""
        return a if a < b else b

    @njit(cache=True)
    def absorb_nodes(V: np.ndarray, k0: int, dk: int, cx: np.ndarray, cy: np.ndarray,
                     cr: np.ndarray, hi: np.ndarray, lo: np.ndarray, safe: np.ndarray,
                     e1: np.ndarray, e2: np.ndarray) -> None:  # pragma: no cover - compiled
        """``LegFrame._absorb`` (eq. 30) in place on the nodes ``V`` ``(N, 2)``: node ``i``
        lies on plane ``k0 + i dk`` (modulo the ``n`` planes: a swarm ``(P, 2 n)`` is
        ``N = P n`` nodes with ``k0 = 0, dk = 1``).

        ``cx``, ``cy``, ``cr`` ``(n, c)``: the circles on each plane (radius 0 where a
        circle does not cut the plane: no node is inside), in the reference's order;
        ``hi``, ``lo`` ``(n, 3)``: the room from each plane's axis point to the box;
        ``safe`` ``(n,)``: the squared distance to its nearest wall.
        """
        n = cr.shape[0]
        nc = cr.shape[1]
        k = k0
        for i in range(V.shape[0]):
            x = V[i, 0]
            y = V[i, 1]
            for j in range(nc):  # one obstacle after the other, as in eq. 30
                r = cr[k, j]
                dx = x - cx[k, j]
                dy = y - cy[k, j]
                q = dx * dx
                q += dy * dy
                if q < r * r:
                    d = math.hypot(dx, dy)
                    if d < CENTER_EPS:  # dead center: push along e1 (up)
                        dx = 1.0
                        dy = 0.0
                        d = 1.0
                    scale = r / d
                    dx *= scale
                    dx += cx[k, j]
                    dy *= scale
                    dy += cy[k, j]
                    x = dx
                    y = dy
            q = x * x
            q += y * y
            if q > safe[k]:  # may be outside the box: back along the ray from Q
                f = np.inf
                for c in range(3):
                    dd = x * e1[c]
                    dd += y * e2[c]
                    pos = dd > DIR_EPS
                    if pos or dd < -DIR_EPS:
                        lam = (hi[k, c] if pos else lo[k, c]) / dd
                    else:
                        lam = np.inf
                    f = lam if c == 0 else _minimum(f, lam)
                f = _minimum(_maximum(f, 0.0), 1.0)
                x = x * f
                y = y * f
            V[i, 0] = x
            V[i, 1] = y
            k += dk
            if k >= n:
                k -= n

    @njit(cache=True)
    def tighten_sweeps(o: np.ndarray, cx: np.ndarray, cy: np.ndarray, cr: np.ndarray,
                       hi: np.ndarray, lo: np.ndarray, safe: np.ndarray, e1: np.ndarray,
                       e2: np.ndarray, s2: float, omega: float, tol: float,
                       sweeps: int) -> None:  # pragma: no cover - compiled
        """``LegFrame.tighten``'s sweeps in place on the offsets ``o`` ``(m + 1, 2)``
        (both ends 0): odd nodes, then even ones, each over-relaxed and absorbed into the
        circles ``cr`` of its plane ``k - 1``, until no node moves ``tol`` or more."""
        m = o.shape[0] - 1
        z_odd = np.empty((m // 2, 2))  # nodes 1, 3, ... < m
        z_even = np.empty(((m - 1) // 2, 2))  # nodes 2, 4, ... < m
        for _ in range(sweeps):
            moved = 0.0
            for first in (1, 2):
                if first >= m:
                    continue
                z = z_odd if first == 1 else z_even
                g = 0
                for k in range(first, m, 2):
                    c0 = o[k, 0]
                    c1 = o[k, 1]
                    pa0 = c0 - o[k - 1, 0]
                    pa1 = c1 - o[k - 1, 1]
                    nb0 = o[k + 1, 0] - c0
                    nb1 = o[k + 1, 1] - c1
                    wa = 1.0 / math.sqrt(s2 + (pa0 * pa0 + pa1 * pa1))
                    wb = 1.0 / math.sqrt(s2 + (nb0 * nb0 + nb1 * nb1))
                    w = wa + wb
                    z0 = (wa * o[k - 1, 0] + wb * o[k + 1, 0]) / w
                    z1 = (wa * o[k - 1, 1] + wb * o[k + 1, 1]) / w
                    z[g, 0] = c0 + omega * (z0 - c0)
                    z[g, 1] = c1 + omega * (z1 - c1)
                    g += 1
                absorb_nodes(z, first - 1, 2, cx, cy, cr, hi, lo, safe, e1, e2)
                g = 0
                for k in range(first, m, 2):
                    moved = max(moved, abs(z[g, 0] - o[k, 0]), abs(z[g, 1] - o[k, 1]))
                    o[k, 0] = z[g, 0]
                    o[k, 1] = z[g, 1]
                    g += 1
            if moved < tol:
                break

    @njit(cache=True)
    def swarm_terms(nodes: np.ndarray, A: np.ndarray, B: np.ndarray, pair_seg: np.ndarray,
                    pair_c: np.ndarray, pair_r: np.ndarray, seg: np.ndarray,
                    pen: np.ndarray) -> None:  # pragma: no cover - compiled
        """``LegFrame.cost``'s terms for the polylines through ``nodes`` ``(P, m - 1, 3)``
        from ``A`` to ``B``: ``seg`` ``(P, m)`` gets the segment lengths (eqs. 27-28),
        ``pen`` ``(P, n)`` the penetration of each tested (segment, sphere) pair (eqs.
        31-33). The caller sums them over the last axis as the reference does."""
        P = nodes.shape[0]
        m = nodes.shape[1] + 1
        p = np.empty((m + 1, 3))
        s = np.empty((m, 3))
        sq = np.empty(m)
        for i in range(P):
            for c in range(3):
                p[0, c] = A[c]
                p[m, c] = B[c]
            for j in range(m - 1):
                for c in range(3):
                    p[j + 1, c] = nodes[i, j, c]
            for j in range(m):
                for c in range(3):
                    s[j, c] = p[j + 1, c] - p[j, c]
                v = s[j, 0] * s[j, 0] + s[j, 2] * s[j, 2]  # as _sum3: (x + z) + y
                v += s[j, 1] * s[j, 1]
                sq[j] = v
                seg[i, j] = math.sqrt(v)
            for q in range(pair_seg.shape[0]):
                j = pair_seg[q]
                a0 = pair_c[q, 0] - p[j, 0]
                a1 = pair_c[q, 1] - p[j, 1]
                a2 = pair_c[q, 2] - p[j, 2]
                t = a0 * s[j, 0] + a2 * s[j, 2]
                t += a1 * s[j, 1]
                t = t / _maximum(sq[j], KK_FLOOR)
                t = _minimum(_maximum(t, 0.0), 1.0)
                a0 -= s[j, 0] * t
                a1 -= s[j, 1] * t
                a2 -= s[j, 2] * t
                e = a0 * a0 + a2 * a2
                e += a1 * a1
                pen[i, q] = _maximum(pair_r[q] - math.sqrt(e), 0.0)


def _load() -> bool:
    """Compile (or load from numba's cache) every kernel for the argument types the
    planner passes, once, when this module is imported: a plan's timings then hold no
    compilation. False, with one warning, where numba cannot compile here (the planner
    then runs the numpy reference)."""
    if not AVAILABLE:  # pragma: no cover - numba is installed with the project
        return False
    try:
        one = np.zeros((1, 1))
        room = np.ones((1, 3))
        e1, e2 = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
        absorb_nodes(np.zeros((1, 2)), 0, 1, one, one, one, room, -room, np.ones(1), e1, e2)
        tighten_sweeps(np.zeros((3, 2)), one, one, one, room, -room, np.ones(1), e1, e2,
                       1.0, 1.8, 1e-7, 1)
        swarm_terms(np.zeros((1, 1, 3)), np.zeros(3), np.ones(3),
                    np.zeros(1, dtype=np.int64), np.zeros((1, 3)), np.ones(1),
                    np.empty((1, 2)), np.empty((1, 1)))
    except Exception as exc:  # pragma: no cover - a numba that cannot compile here
        import warnings

        warnings.warn(f"compiled leg planner unavailable ({exc}); using the numpy path",
                      RuntimeWarning, stacklevel=2)
        return False
    return True


AVAILABLE = _load()
