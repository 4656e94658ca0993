"""The guidance update compiled (numba): an exact twin of :meth:`auvsim.guidance.Guidance.update`.

:meth:`~auvsim.guidance.Guidance.update` in Python is the reference. :func:`step` is the
same arithmetic, operation for operation in the same order, on one float64 array that
holds the guidance's fixed parameters (the path, the speed profile, the stops and the
settings, :func:`pack`), its state and the outputs of the last update. Two pieces of
CPython are written out so that the bits agree:

- ``math.dist`` and ``math.hypot`` are CPython's ``vector_norm`` (Modules/mathmodule.c,
  3.11: the scaled, compensated sum of squares with Dekker's exact product and one
  differential correction of the square root), :func:`_norm3`;
- the float ``%`` is CPython's ``float_rem`` (``fmod``, then the sign of the divisor),
  :func:`_pymod`.

Covered: every path with at least one live segment (a segment longer than
:data:`auvcommon.path.EPS`) and the whole state machine (carrot, holds, done). The
compiled update returns a code; the Python method finishes the rare parts: the errors
(a non-finite position, time going backwards), the reached and inspected counters, the
mode object and the capability check of a time-varying current
(:meth:`~auvsim.guidance.Guidance._check_capability`). The hold's speed test takes the
velocity's norm from Python (numpy's ``dot`` of a 3-vector is not a plain sum of
products). A path without a live segment runs the Python path.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

__all__ = ["CODE_BACKWARDS", "CODE_CHECK", "CODE_INSPECTED", "CODE_MODE", "CODE_NONFINITE",
           "CODE_REACHED", "CODE_SHAPE", "NSTATE", "OUT", "capable", "pack", "pack_capability",
           "reset", "state_offset", "step", "usage_along"]

# fixed header of the array (float64): counts, offsets, settings
(_NLIVE, _NSEG, _LENGTH, _LOOK, _CREEP, _TOL, _TURN, _YAWRATE, _YAWTOL, _HOLDT, _STALLD,
 _HOLDS, _HASLOOK, _A2, _STEADY, _LASTSTOP, _O_LIVE, _O_LSTART, _O_LEND, _O_S, _O_SEGP,
 _O_SEGD, _O_LEN, _O_PROF, _O_STOP, _O_STATE) = range(26)
_HEAD = 26
# state slots (from _O_STATE)
(S_MODE, S_STOP, S_SREF, S_SVEH, S_TPREV, S_TSET, S_YAW, S_HOLD, S_PROGS, S_PROGT, S_PSET,
 S_CHECKT, S_EXC) = range(13)
NSTATE = 13
# outputs (from _O_STATE + NSTATE): position_ref, velocity_ref, yaw_ref, yaw_rate_ref,
# mode, segment, cross_track_error, path_s, hold_elapsed, reached, inspected, stalled_for
OUT = 16
_STOPW = 7  # per stop: s, x, y, z, inspection (-1: G), look-at x, y

CODE_REACHED, CODE_INSPECTED, CODE_MODE, CODE_CHECK = 1, 2, 4, 8
CODE_NONFINITE, CODE_BACKWARDS, CODE_SHAPE = -1, -2, -3

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_EPS = 1e-9  # auvcommon.path.EPS
_SPLIT = 134217729.0  # 2^27 + 1, Veltkamp's splitter
_CHECK_S = 1.0 - 1e-9  # guidance.CAPABILITY_CHECK_S - 1e-9
_HOLD_EPS = 1e-12


def pack(guidance: Any) -> np.ndarray | None:
    """The array of a :class:`~auvsim.guidance.Guidance` (parameters, a fresh state and
    the output slots); None where the compiled update does not cover it (no live
    segment)."""
    path, prof, st = guidance.path, guidance.profile, guidance.settings
    if not path.has_live_segment:
        return None
    n_live, n_seg = len(path._live), path.n_segments
    look = guidance._look_list
    stops = []
    for q in guidance.stops:
        x, y, z = q.point
        if q.inspection is None:
            stops += [q.s, x, y, z, -1.0, 0.0, 0.0]
        else:
            cx, cy = (look[q.inspection][0], look[q.inspection][1]) if look else (0.0, 0.0)
            stops += [q.s, x, y, z, float(q.inspection), cx, cy]
    parts = [
        [float(k) for k in path._live], path._live_starts, path._live_ends, path._s,
        [c for row in path._segp for c in row], [c for row in path._segd for c in row],
        path._len, [c for row in prof._seg for c in row], stops,
    ]
    head = np.zeros(_HEAD)
    offset = _HEAD
    for slot, part in zip(range(_O_LIVE, _O_STATE), parts, strict=True):
        head[slot] = offset
        offset += len(part)
    head[_O_STATE] = offset
    head[_NLIVE], head[_NSEG], head[_LENGTH] = n_live, n_seg, path.length
    head[_LOOK], head[_CREEP], head[_TOL] = st.look_ahead, st.creep_speed, st.arrival_tolerance
    head[_TURN], head[_YAWRATE], head[_YAWTOL] = st.turn_distance, st.yaw_rate, st.yaw_tolerance
    head[_HOLDT], head[_STALLD], head[_HOLDS] = st.hold_time, st.stall_distance, st.hold_speed
    head[_HASLOOK] = 0.0 if look is None else 1.0
    head[_A2] = prof._a2
    head[_STEADY] = 1.0 if guidance._steady else 0.0
    head[_LASTSTOP] = len(guidance.stops) - 1
    A = np.concatenate([head, *(np.asarray(p, dtype=float) for p in parts),
                        np.zeros(NSTATE + OUT)])
    reset(A, guidance._initial_yaw)
    return A


def reset(A: np.ndarray, initial_yaw: float) -> None:
    """Back to the start of the mission (:meth:`~auvsim.guidance.Guidance.reset`)."""
    o = int(A[_O_STATE])
    A[o:] = 0.0
    A[o + S_YAW] = initial_yaw
    A[o + S_CHECKT] = -math.inf


def state_offset(A: np.ndarray) -> int:
    """Index of the first state slot in ``A``; the outputs follow the state."""
    return int(A[_O_STATE])


@njit(cache=True, error_model="numpy")
def _pymod(x: float, w: float) -> float:  # pragma: no cover - compiled
    """CPython's ``x % w`` for floats (Objects/floatobject.c, float_rem)."""
    mod = np.fmod(x, w)  # exact: C fmod has no rounding
    if mod != 0.0:
        if (w < 0.0) != (mod < 0.0):
            mod += w
    else:
        mod = math.copysign(0.0, w)
    return mod


@njit(cache=True, error_model="numpy")
def _dl_mul(x: float, y: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """Dekker's exact product (mathmodule.c dl_mul of 3.11, with dl_split)."""
    t = x * _SPLIT
    xh = t - (t - x)
    xl = x - xh
    t = y * _SPLIT
    yh = t - (t - y)
    yl = y - yh
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    zz = p - z + q + xl * yl
    return z, zz


@njit(cache=True, error_model="numpy")
def _vector_norm(a: float, b: float, c: float, n: int,
                 mx: float) -> float:  # pragma: no cover - compiled
    """CPython 3.11 ``vector_norm`` of the ``n`` (2 or 3) magnitudes ``a, b, c`` with
    maximum ``mx`` (all finite)."""
    if mx == 0.0:
        return mx
    _, max_e = math.frexp(mx)
    if max_e < -1023:  # ldexp(1.0, -max_e) would overflow: divide by the maximum
        csum = 1.0
        frac = 0.0
        for i in range(n):
            x = a if i == 0 else (b if i == 1 else c)
            x /= mx
            x = x * x
            oldcsum = csum
            csum += x
            frac += (oldcsum - csum) + x
        return mx * math.sqrt(csum - 1.0 + frac)
    scale = math.ldexp(1.0, -max_e)
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    for i in range(n):
        x = a if i == 0 else (b if i == 1 else c)
        x *= scale
        hi, lo = _dl_mul(x, x)
        s = csum + hi
        sl = (csum - s) + hi
        csum = s
        frac1 += lo
        frac2 += sl
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _dl_mul(-h, h)
    s = csum + hi
    sl = (csum - s) + hi
    csum = s
    frac1 += lo
    frac2 += sl
    x = csum - 1.0 + (frac1 + frac2)
    h += x / (2.0 * h)
    return h / scale


@njit(cache=True, error_model="numpy")
def _norm3(x: float, y: float, z: float) -> float:  # pragma: no cover - compiled
    """``math.dist`` of two finite 3-points whose differences are ``x, y, z``."""
    a, b, c = abs(x), abs(y), abs(z)
    mx = a if a > 0.0 else 0.0
    mx = b if b > mx else mx
    mx = c if c > mx else mx
    return _vector_norm(a, b, c, 3, mx)


@njit(cache=True, error_model="numpy")
def _hypot(x: float, y: float) -> float:  # pragma: no cover - compiled
    """``math.hypot(x, y)`` of finite ``x, y``."""
    a, b = abs(x), abs(y)
    mx = a if a > 0.0 else 0.0
    mx = b if b > mx else mx
    return _vector_norm(a, b, 0.0, 2, mx)


@njit(cache=True, error_model="numpy")
def _bearing(dx: float, dy: float, fallback: float) -> float:  # pragma: no cover
    """guidance._bearing."""
    return math.atan2(dy, dx) if _hypot(dx, dy) > 1e-6 else fallback


@njit(cache=True, error_model="numpy")
def _bisect_right(A: np.ndarray, o: int, n: int, x: float) -> int:  # pragma: no cover
    """``bisect.bisect_right`` of ``A[o:o+n]``."""
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if x < A[o + mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True, error_model="numpy")
def _bisect_left(A: np.ndarray, o: int, n: int, x: float) -> int:  # pragma: no cover
    """``bisect.bisect_left`` of ``A[o:o+n]``."""
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if A[o + mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, error_model="numpy")
def _segment_at(A: np.ndarray, s: float) -> int:  # pragma: no cover - compiled
    """Path.segment_at (a path with a live segment)."""
    j = _bisect_right(A, int(A[_O_LSTART]), int(A[_NLIVE]), s) - 1
    return int(A[int(A[_O_LIVE]) + (j if j > 0 else 0)])


@njit(cache=True, error_model="numpy")
def _locate(A: np.ndarray, s: float) -> tuple[int, float, float, float]:  # pragma: no cover
    """Path.locate: the segment and the point at ``s`` (clamped)."""
    L = A[_LENGTH]
    if s < 0.0:
        s = 0.0
    elif s > L:
        s = L
    k = _segment_at(A, s)
    b = int(A[_O_SEGP]) + 7 * k
    a = s - A[b + 6]
    return k, A[b] + a * A[b + 3], A[b + 1] + a * A[b + 4], A[b + 2] + a * A[b + 5]


@njit(cache=True, error_model="numpy")
def _speed(A: np.ndarray, s: float) -> float:  # pragma: no cover - compiled
    """Guidance._speed_at: SpeedProfile.speed_in on the located segment."""
    k, _, _, _ = _locate(A, s)
    L = A[_LENGTH]
    sc = 0.0 if s < 0.0 else (L if s > L else s)
    b = int(A[_O_PROF]) + 5 * k
    s0, s1, v0v0, v1v1, cap = A[b], A[b + 1], A[b + 2], A[b + 3], A[b + 4]
    a2 = A[_A2]
    d = sc - s0
    up = math.sqrt(v0v0 + a2 * (0.0 if 0.0 > d else d))
    e = s1 - sc
    down = math.sqrt(v1v1 + a2 * (0.0 if 0.0 > e else e))
    m = down if down < up else up
    return cap if cap < m else m


@njit(cache=True, error_model="numpy")
def _project(A: np.ndarray, px: float, py: float, pz: float, s_lo: float,
             s_hi: float) -> tuple[float, float, int]:  # pragma: no cover - compiled
    """Path.project (a path with a live segment)."""
    n_live = int(A[_NLIVE])
    o_live = int(A[_O_LIVE])
    j0 = _bisect_left(A, int(A[_O_LEND]), n_live, s_lo - _EPS)
    j1 = _bisect_right(A, int(A[_O_LSTART]), n_live, s_hi + _EPS) - 1
    if j1 < j0:
        k0 = _segment_at(A, s_lo)
        j = 0
        while int(A[o_live + j]) != k0:  # live.index(k0)
            j += 1
        j0 = j1 = j
    o_segd, o_s, o_len = int(A[_O_SEGD]), int(A[_O_S]), int(A[_O_LEN])
    best_d, best_s, best_k = math.inf, 0.0, int(A[o_live + j0])
    for j in range(j0, j1 + 1):
        k = int(A[o_live + j])
        b = o_segd + 7 * k
        ax, ay, az, dx, dy, dz, dd = (A[b], A[b + 1], A[b + 2], A[b + 3], A[b + 4],
                                      A[b + 5], A[b + 6])
        rx, ry, rz = px - ax, py - ay, pz - az
        t = (rx * dx + ry * dy + rz * dz) / dd if dd > 0.0 else 0.0
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        ex, ey, ez = rx - t * dx, ry - t * dy, rz - t * dz
        d = math.sqrt(ex * ex + ey * ey + ez * ez)
        if d < best_d:
            best_d, best_s, best_k = d, A[o_s + k] + t * A[o_len + k], k
    return best_s, best_d, best_k


@njit("int64(float64[::1], float64, float64[::1], float64, float64)", cache=True,
      error_model="numpy")
def step(A: np.ndarray, t: float, position: np.ndarray, vnorm: float,
         yaw: float) -> int:  # pragma: no cover - compiled
    """One :meth:`~auvsim.guidance.Guidance.update` at time ``t`` for the vehicle at
    ``position`` (float64, contiguous; any other array is refused with TypeError by the
    signature) with heading ``yaw`` and speed over ground ``vnorm`` (read in a hold
    only; below 0 for an unknown velocity). Writes the state and the outputs into ``A``;
    returns 0 or the sum of the ``CODE_*`` flags of what Python finishes, or a negative
    code (nothing changed): ``CODE_SHAPE`` for a position of another length."""
    if position.shape[0] != 3:
        return CODE_SHAPE
    px, py, pz = position[0], position[1], position[2]
    if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
        return CODE_NONFINITE
    S = int(A[_O_STATE])
    dt = 0.0 if A[S + S_TSET] == 0.0 else t - A[S + S_TPREV]
    if dt < 0:
        return CODE_BACKWARDS
    A[S + S_TPREV] = t
    A[S + S_TSET] = 1.0
    code = 0
    reached = inspected = -1.0
    counted = False
    i_stop = int(A[S + S_STOP])
    last = int(A[_LASTSTOP])
    if i_stop > last:
        i_stop = last
    b = int(A[_O_STOP]) + _STOPW * i_stop
    stop_s, spx, spy, spz, insp = A[b], A[b + 1], A[b + 2], A[b + 3], A[b + 4]
    has_look = A[_HASLOOK] != 0.0
    vx = vy = vz = 0.0
    yaw_ref = A[S + S_YAW]
    yaw_target = yaw_ref
    mode = A[S + S_MODE]
    look = A[_LOOK]
    s_ref = A[S + S_SREF]

    if mode == 0.0:
        k, hx, hy, hz = _locate(A, s_ref)
        gap = _norm3(px - hx, py - hy, pz - hz)
        w = 2.0 - 2.0 * gap / look
        w = w if w > 0.0 else 0.0
        pace = w if w < 1.0 else 1.0
        creep = A[_CREEP]
        if s_ref < stop_s:
            v = _speed(A, s_ref)
            speed = (creep if creep > v else v) * pace
            n = s_ref + speed * dt
            s_ref = stop_s if stop_s < n else n
            A[S + S_SREF] = s_ref
            k, hx, hy, hz = _locate(A, s_ref)
        if s_ref < stop_s:
            v = _speed(A, s_ref)
            speed = (creep if creep > v else v) * pace
            u = int(A[_O_SEGP]) + 7 * k + 3
            vx, vy, vz = speed * A[u], speed * A[u + 1], speed * A[u + 2]
        a = s_ref + look
        _, ax, ay, _ = _locate(A, stop_s if stop_s < a else a)
        yaw_target = _bearing(ax - hx, ay - hy, yaw_ref)
        if insp >= 0.0 and has_look and stop_s - s_ref <= A[_TURN]:
            yaw_target = _bearing(A[b + 5] - spx, A[b + 6] - spy, yaw_target)
        if s_ref >= stop_s and _norm3(px - spx, py - spy, pz - spz) <= A[_TOL]:
            mode = 2.0 if insp < 0.0 else 1.0
            A[S + S_MODE] = mode
            code |= CODE_MODE
            A[S + S_HOLD] = 0.0
            if insp >= 0.0:
                reached = insp
                code |= CODE_REACHED
    elif mode == 1.0:
        if has_look and insp >= 0.0:
            yaw_target = _bearing(A[b + 5] - px, A[b + 6] - py, yaw_ref)
        still = vnorm <= A[_HOLDS]
        facing = (not has_look) or abs(
            _pymod(yaw_target - yaw + _PI, _TWO_PI) - _PI) <= A[_YAWTOL]
        if _norm3(px - spx, py - spy, pz - spz) <= A[_TOL] and still and facing:
            A[S + S_HOLD] += dt
            counted = dt > 0

    err = _pymod(yaw_target - yaw_ref + _PI, _TWO_PI) - _PI
    stp = A[_YAWRATE] * dt
    lo = -stp
    move = lo if lo > err else err
    move = stp if stp < move else move
    yaw_ref = _pymod(yaw_ref + move + _PI, _TWO_PI) - _PI
    A[S + S_YAW] = yaw_ref
    yaw_rate_ref = move / dt if dt > 0 else 0.0
    hold_elapsed = A[S + S_HOLD]
    if mode == 1.0 and hold_elapsed >= A[_HOLDT] - _HOLD_EPS:
        inspected = insp
        code |= CODE_INSPECTED | CODE_MODE
        A[S + S_STOP] += 1.0
        A[S + S_HOLD] = 0.0
        mode = 0.0
        A[S + S_MODE] = mode

    if mode == 0.0:
        _, rx, ry, rz = _locate(A, s_ref)
    else:
        rx, ry, rz = spx, spy, spz

    if (A[_STEADY] == 0.0 and A[S + S_EXC] == 0.0 and mode == 0.0
            and t - A[S + S_CHECKT] >= _CHECK_S):
        A[S + S_CHECKT] = t
        code |= CODE_CHECK
    k_prev = _segment_at(A, A[S + S_SVEH])
    s_v, xte, seg = _project(A, px, py, pz, A[int(A[_O_S]) + k_prev], s_ref + look)
    A[S + S_SVEH] = s_v
    if (A[S + S_PSET] == 0.0 or counted or reached >= 0.0 or inspected >= 0.0
            or s_ref > A[S + S_PROGS] + A[_STALLD]):
        A[S + S_PROGS] = s_ref
        A[S + S_PROGT] = t
        A[S + S_PSET] = 1.0
    o = S + NSTATE
    A[o], A[o + 1], A[o + 2] = rx, ry, rz
    A[o + 3], A[o + 4], A[o + 5] = vx, vy, vz
    A[o + 6], A[o + 7], A[o + 8], A[o + 9] = yaw_ref, yaw_rate_ref, mode, seg
    A[o + 10], A[o + 11], A[o + 12] = xte, s_ref, hold_elapsed
    A[o + 13], A[o + 14] = reached, inspected
    A[o + 15] = 0.0 if mode == 2.0 else t - A[S + S_PROGT]
    return code


# ---------------------------------------------------------------------------------------
# the capability check of a time-varying current (Guidance._check_capability)

# capability vector (float64): the use limit, the creep speed, the net buoyancy, the
# (reverse, forward) thrust limits, the surge/sway/heave linear and quadratic damping,
# then the allocation (n, 3) row by row
_C_LIMIT, _C_CREEP, _C_NB, _C_LO, _C_HI, _C_LIN, _C_QUAD, _C_ALLOC = 0, 1, 2, 3, 4, 5, 8, 11


def pack_capability(profile: Any) -> np.ndarray | None:
    """The capability vector of a :class:`~auvsim.speed_profile.SpeedProfile`'s
    :class:`~auvsim.speed_profile.Capability` (None without one, or with an allocation
    that is not a C-ordered float64 (n, 3) array: numpy's product would then take
    another BLAS path)."""
    cap = profile.capability
    if cap is None:
        return None
    a = cap.allocation
    if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 2
            and a.shape[1] == 3 and a.flags.c_contiguous):
        return None
    lo, hi = cap.limits
    head = [cap.limit, profile.creep_speed, cap.net_buoyancy, float(lo), float(hi),
            *cap.linear, *cap.quadratic]
    return np.concatenate([np.array(head, dtype=float), a.ravel()])


@njit(cache=True, error_model="numpy")
def usage_along(C: np.ndarray, tx: float, ty: float, tz: float, cx: float, cy: float,
                cz: float, u: float) -> float:  # pragma: no cover - compiled
    """:meth:`Capability.usage_along` (``Capability.body``, then ``usage``), the same
    arithmetic; NaN where a thruster's share is NaN (Python's ``max`` then depends on
    the order, so the caller leaves that case to Python)."""
    wx, wy, wz = u * tx - cx, u * ty - cy, u * tz - cz
    h = _hypot(tx, ty)
    if h < 1e-9:
        b0, b1, b2 = 0.0, _hypot(wx, wy), wz
    else:
        hx, hy = tx / h, ty / h
        b0, b1, b2 = wx * hx + wy * hy, -wx * hy + wy * hx, wz
    tau = np.empty(3)
    tau[0] = C[_C_LIN] * b0 + C[_C_QUAD] * b0 * abs(b0)
    tau[1] = C[_C_LIN + 1] * b1 + C[_C_QUAD + 1] * b1 * abs(b1)
    tau[2] = C[_C_LIN + 2] * b2 + C[_C_QUAD + 2] * b2 * abs(b2)
    tau[2] -= C[_C_NB]
    n = (C.shape[0] - _C_ALLOC) // 3
    f = np.dot(C[_C_ALLOC : _C_ALLOC + 3 * n].reshape((n, 3)), tau)
    lo, hi = C[_C_LO], C[_C_HI]
    m = -math.inf
    for i in range(n):
        a, b = f[i] / hi, f[i] / lo
        if a != a or b != b:
            return math.nan
        m = a if a > m else m
        m = b if b > m else m
    return m


@njit(cache=True, error_model="numpy")
def capable(C: np.ndarray, A: np.ndarray, s_ref: float, cx: float, cy: float,
            cz: float) -> bool:  # pragma: no cover - compiled
    """Whether :meth:`SpeedProfile.check` passes (returns None) for the carrot's segment
    at ``s_ref`` (``Path.segment_at``) in the water ``(cx, cy, cz)``: the creep speed
    along it with the reserve kept. False also for a NaN use (Python decides)."""
    k = _segment_at(A, s_ref)
    b = int(A[_O_SEGP]) + 7 * k
    return usage_along(C, A[b + 3], A[b + 4], A[b + 5], cx, cy, cz,
                       C[_C_CREEP]) <= C[_C_LIMIT]
