"""The monitor's and the recorder's per-update work compiled (numba), an exact twin.

:class:`auvsim.monitor.Monitor` (``observe``, ``check``, ``clearance_and_cross_track``)
and :class:`auvsim.flight.Recorder` (``sample``) are the reference: the functions here do
the same arithmetic, operation for operation in the same order, so they give the same
bits (``tests/test_monitor_kernel.py`` checks them over random walks and a flight, and
the six flight digests are unchanged). The state of a compiled monitor lives in two
arrays, ``N`` (int64) and ``F`` (float64), packed by :func:`pack`; the compiled code
reads ``MjData`` through pointers kept in ``N`` and calls MuJoCo's ``mj_geomDistance``
through its C symbol (resolved in ``libmujoco`` of the installed ``mujoco`` package).

The twins of NumPy and CPython operations, each checked by test on this machine:

- ``math.dist`` (3-D): CPython 3.11's ``vector_norm`` (scaled, lossless squares and
  sums, one correction step), :func:`dist3`;
- ``numpy.einsum("ij,ij->i")`` and ``"nij,nj->ni"`` over 3 terms: ``(a0 b0 + a2 b2) +
  a1 b1`` (the order NumPy's SIMD loop sums them in here);
- ``axis @ water`` and ``v.dot(v)``: ``np.dot`` (BLAS, as NumPy);
- ``sum`` of a float64 vector: NumPy's pairwise summation (:func:`auvsim.monitor.pairwise_sum`);
- the T200 current of a thrust: :class:`auvsim.thrusters._Lookup` (``pwm_for``,
  ``current_at``, ``_interp1``).

What stays in Python: the contact list (``data.ncon > 0``) and the contact events, a
negative clearance (the backstop events), stop messages, a trajectory row's clearance
whose minimum is zero or non-finite (NumPy's ``min`` decides signed-zero ties and NaN),
the water velocity of a non-uniform or time-varying current (``velocity_at``, handed to
the kernel in an array). :func:`pack` returns None (the monitor then runs in Python)
without numba, for thruster actuators that are not one contiguous run, for more than 128
thrusters, and in moving water for thruster sites that are not one contiguous run.
"""

from __future__ import annotations

import ctypes
import glob
import math
import os
from typing import Any

import mujoco
import numpy as np

try:  # numba is a dependency; the Python monitor stays the reference without it
    from llvmlite import binding as _llvm
    from llvmlite import ir
    from numba import carray, njit, types
    from numba.core import cgutils
    from numba.extending import intrinsic

    from auvsim.hydro_kernel import _f64, _i64, _pointer

    AVAILABLE = True
except ImportError:  # pragma: no cover - numba is installed with the project
    AVAILABLE = False

__all__ = ["AVAILABLE", "NO_OBSTACLE", "dist3", "pack"]

NO_OBSTACLE = -(1 << 40)  # N[_MINK] before any observation ("" in the Python monitor)

# --- int header (N) --------------------------------------------------------------------
(_MODEL, _DATA, _XPOS, _XQUAT, _QPOS, _NQ, _QVEL, _NV, _QACC, _WARN, _NWARN, _WSTRIDE,
 _FORCE, _SPEED, _CTRL, _NU, _SXMAT, _SXPOS, _GXPOS, _GXMAT, _FROMTO, _NOBS, _NHULL,
 _O_HULL, _O_OBSG, _NBALL, _O_BALLS, _NPLANE, _O_PLANES, _NALWAYS, _O_ALWAYS, _PRUNABLE,
 _ANCHOR, _NORDER, _O_ORDER, _O_SEEN, _NSEG, _LONE, _NC_HAS, _NC_K, _NINSP, _WATER, _LAST,
 _LAST_HASC, _O_LASTQ, _O_WARN0, _N, _MINK, _HAS_TL, _HAS_PREV, _OUT_K, _OUT_SEG, _O_FSKIP,
 _ELEC_ON, _IHEAD) = range(55)

# --- float header (F): _PREV, _ANCH and _NC_P0 hold three values each ------------------
(_TL, _RHULL, _TOL2, _VOLT, _HOTELW, _LO1, _HI1, _TOBS, _PATH, _PREV, _MINC, _MINC_T,
 _CTSQ, _CTMAX, _ENERGY, _IMPULSE, _ELEC, _HOTEL, _SATANY, _TOK, _ANCH, _NC_P0,
 _NC_SEC, _LAST_C, _LAST_CT, _OUT_C, _OUT_CT, _FON, _RON, _FCMD, _RCMD,
 _O_BY, _O_LB, _O_RAD, _O_SPOS, _O_SEENC, _O_CLO, _O_CHI, _O_GEAR, _O_SAT, _O_IPOS,
 _O_IMIN, _O_IWITHIN, _O_IREACH, _O_SEGD, _O_W0, _O_TF, _NTF, _O_TR, _NTR, _O_TC, _NTC,
 _O_WATER, _O_VEL, _O_FB, _FHEAD) = (
    0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 25,
    28, 29, 30, 31, 32, 33, 34, 35, 36,
    37, 38, 39, 40, 41, 42, 43, 44, 45, 46,
    47, 48, 49, 50, 51, 52, 53, 54, 55, 56, 57,
    58, 59, 60, 61)

WATER_STILL, WATER_UNIFORM, WATER_GIVEN = 0, 1, 2
CHECK_OK, CHECK_DIVERGED, CHECK_WARNING, CHECK_TIME = 0, 1, 2, 3
DISTANCE_CAP = 1.0e4  # auvsim.monitor.DISTANCE_CAP
PRUNE_RADIUS = 0.5  # auvsim.monitor.PRUNE_RADIUS
BOUND_SLACK = 1.0e-6  # auvsim.monitor.BOUND_SLACK
NEUTRAL_PWM = 1500.0  # auvsim.thrusters.NEUTRAL_PWM
MAX_THRUSTERS = 128  # the pairwise sums below cover n <= 128 (one block)


def _libmujoco() -> str:
    """Path of the MuJoCo shared library the ``mujoco`` package loaded."""
    here = os.path.dirname(mujoco.__file__)
    found = sorted(glob.glob(os.path.join(here, "libmujoco.so*")))
    if not found:  # pragma: no cover - another packaging of MuJoCo
        raise ImportError("libmujoco not found in the mujoco package")
    return found[0]


if AVAILABLE:
    try:
        _LIB = ctypes.CDLL(_libmujoco())
        _llvm.add_symbol("mj_geomDistance",
                         ctypes.cast(_LIB.mj_geomDistance, ctypes.c_void_p).value)
        # libm's pow under a name LLVM does not know, so that x**2 stays pow(x, 2), as
        # CPython computes it (LLVM would make it x*x, which differs in the last bit)
        _llvm.add_symbol("auvsim_libm_pow",
                         ctypes.cast(ctypes.CDLL(None).pow, ctypes.c_void_p).value)
    except (OSError, ImportError, AttributeError):  # pragma: no cover
        AVAILABLE = False

if AVAILABLE:
    _i32 = _pointer(types.int32)
    _i8 = _pointer(types.int8)

    @intrinsic
    def _geom_distance(typingctx, m, d, g1, g2, distmax, fromto):  # pragma: no cover
        """``mj_geomDistance(m, d, g1, g2, distmax, fromto)`` on int64 addresses."""
        sig = types.float64(types.int64, types.int64, types.int64, types.int64,
                            types.float64, types.int64)

        def codegen(context, builder, signature, args):
            i8p, dbl, i32 = ir.IntType(8).as_pointer(), ir.DoubleType(), ir.IntType(32)
            fnty = ir.FunctionType(dbl, [i8p, i8p, i32, i32, dbl, dbl.as_pointer()])
            fn = cgutils.get_or_insert_function(builder.module, fnty, "mj_geomDistance")
            a = args
            return builder.call(fn, [builder.inttoptr(a[0], i8p), builder.inttoptr(a[1], i8p),
                                     builder.trunc(a[2], i32), builder.trunc(a[3], i32), a[4],
                                     builder.inttoptr(a[5], dbl.as_pointer())])

        return sig, codegen

    @intrinsic
    def _pow(typingctx, x, y):  # pragma: no cover
        """libm ``pow(x, y)`` (what CPython's ``float.__pow__`` calls)."""
        sig = types.float64(types.float64, types.float64)

        def codegen(context, builder, signature, args):
            dbl = ir.DoubleType()
            fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(dbl, [dbl, dbl]),
                                                "auvsim_libm_pow")
            return builder.call(fn, list(args))

        return sig, codegen

    _jit = njit(cache=True, error_model="numpy")

    # ------------------------------------------------------------------ float twins

    @_jit
    def _split(x: float) -> tuple[float, float]:  # pragma: no cover - compiled
        t = x * 134217729.0  # Veltkamp: 2**27 + 1
        hi = t - (t - x)
        return hi, x - hi

    @_jit
    def _dl_mul(x: float, y: float) -> tuple[float, float]:  # pragma: no cover
        """Dekker's exact product: ``x * y = hi + lo``."""
        xh, xl = _split(x)
        yh, yl = _split(y)
        p = xh * yh
        q = xh * yl + xl * yh
        z = p + q
        zz = p - z + q + xl * yl
        return z, zz

    @_jit
    def _norm_scaled(a: float, b: float, c: float, mx: float) -> float:  # pragma: no cover
        """CPython 3.11 ``vector_norm`` of three non-negative finite values (max ``mx``)."""
        _, e = math.frexp(mx)
        scale = math.ldexp(1.0, -e)
        csum, frac1, frac2 = 1.0, 0.0, 0.0
        for x in (a, b, c):
            x *= scale
            hi, lo = _dl_mul(x, x)
            s = csum + hi  # dl_fast_sum(csum, hi)
            z = s - csum
            frac2 += hi - z
            csum = s
            frac1 += lo
        h = math.sqrt(csum - 1.0 + (frac1 + frac2))
        hi, lo = _dl_mul(-h, h)
        s = csum + hi
        z = s - csum
        frac2 += hi - z
        csum = s
        frac1 += lo
        x = csum - 1.0 + (frac1 + frac2)
        h += x / (2.0 * h)
        return h / scale

    @_jit
    def dist3(px: float, py: float, pz: float, qx: float, qy: float,
              qz: float) -> float:  # pragma: no cover - compiled
        """``math.dist((px, py, pz), (qx, qy, qz))`` bit for bit (CPython 3.11)."""
        a, b, c = abs(px - qx), abs(py - qy), abs(pz - qz)
        nan = a != a or b != b or c != c
        mx = 0.0
        for x in (a, b, c):
            if x > mx:
                mx = x
        if math.isinf(mx):
            return mx
        if nan:
            return math.nan
        if mx == 0.0:
            return mx
        _, e = math.frexp(mx)
        if e < -1023:  # subnormal: scaled by DBL_MIN first
            dmin = 2.2250738585072014e-308
            return dmin * _norm_scaled(a / dmin, b / dmin, c / dmin, mx / dmin)
        return _norm_scaled(a, b, c, mx)

    @_jit
    def _pairwise8(x: np.ndarray, n: int) -> float:  # pragma: no cover - compiled
        """``0.0 + numpy.add.reduce(x[:n])`` for n <= 128 (:func:`monitor.pairwise_sum`)."""
        if n < 8:
            res = 0.0
            for i in range(n):
                res += x[i]
            return 0.0 + res
        r0, r1, r2, r3 = x[0], x[1], x[2], x[3]
        r4, r5, r6, r7 = x[4], x[5], x[6], x[7]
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
        return 0.0 + res

    @_jit
    def _interp1(x: float, F: np.ndarray, o: int, n: int) -> float:  # pragma: no cover
        """:func:`auvsim.thrusters._interp1` on the table at ``F[o:]`` (xp, fp, slopes)."""
        last = n - 1
        if x != x:
            return x
        if x < F[o]:
            return F[o + n]
        if x > F[o + last]:
            return F[o + n + last]
        lo, hi = 0, n  # bisect_right
        while lo < hi:
            mid = (lo + hi) // 2
            if x < F[o + mid]:
                hi = mid
            else:
                lo = mid + 1
        j = lo - 1
        if j == last or F[o + j] == x:
            return F[o + n + j]
        slope = F[o + 2 * n + j]
        r = slope * (x - F[o + j]) + F[o + n + j]
        if r != r:
            r = slope * (x - F[o + j + 1]) + F[o + n + j + 1]
            if r != r and F[o + n + j] == F[o + n + j + 1]:
                r = F[o + n + j]
        return r

    @_jit
    def _current_for_thrust(F: np.ndarray, f: float) -> float:  # pragma: no cover
        """``_Lookup.current_at(_Lookup.pwm_for(f))`` (:mod:`auvsim.thrusters`)."""
        if f >= F[_FCMD]:
            p = NEUTRAL_PWM + _interp1(f, F, int(F[_O_TF]), int(F[_NTF]))
        else:
            mag = -1.0 * f
            if mag >= F[_RCMD]:
                p = NEUTRAL_PWM + -1.0 * _interp1(mag, F, int(F[_O_TR]), int(F[_NTR]))
            else:
                p = NEUTRAL_PWM
        cur = _interp1(p, F, int(F[_O_TC]), int(F[_NTC]))
        d = p - NEUTRAL_PWM
        if d >= F[_FON] and d > 0:
            return cur
        d = -1.0 * (p - NEUTRAL_PWM)
        if d >= F[_RON] and d > 0:
            return cur
        return 0.0

    # ------------------------------------------------------------------ clearance

    @_jit
    def _distance(N: np.ndarray, j: int) -> float:  # pragma: no cover - compiled
        """``Monitor._distance``: min over the hull geoms (Python ``min``)."""
        og = N[N[_O_OBSG] + j]
        oh = N[_O_HULL]
        best = _geom_distance(N[_MODEL], N[_DATA], N[oh], og, DISTANCE_CAP, N[_FROMTO])
        for i in range(1, N[_NHULL]):
            c = _geom_distance(N[_MODEL], N[_DATA], N[oh + i], og, DISTANCE_CAP, N[_FROMTO])
            if c < best:
                best = c
        return best

    @_jit
    def _bounds_at(N: np.ndarray, F: np.ndarray, x: float, y: float,
                   z: float) -> bool:  # pragma: no cover - compiled
        """``Monitor._bounds_at``: renew the anchor at ``(x, y, z)``."""
        ngeom_x = carray(_f64(N[_GXPOS]), (1 << 30,))
        ngeom_m = carray(_f64(N[_GXMAT]), (1 << 30,))
        r = F[_RHULL]
        lb, rad, spos = int(F[_O_LB]), int(F[_O_RAD]), int(F[_O_SPOS])
        og = N[_O_OBSG]
        for b in range(N[_NBALL]):
            j = N[N[_O_BALLS] + b]
            g = N[og + j]
            cx, cy, cz = ngeom_x[3 * g], ngeom_x[3 * g + 1], ngeom_x[3 * g + 2]
            if not (cx == F[spos + 3 * j] and cy == F[spos + 3 * j + 1]
                    and cz == F[spos + 3 * j + 2]):
                N[_ANCHOR] = 0
                return False
            v = dist3(x, y, z, cx, cy, cz) - F[rad + j] - r - BOUND_SLACK
            F[lb + j] = DISTANCE_CAP if DISTANCE_CAP < v else v
        for b in range(N[_NPLANE]):
            j = N[N[_O_PLANES] + b]
            g = N[og + j]
            px, py, pz = ngeom_x[3 * g], ngeom_x[3 * g + 1], ngeom_x[3 * g + 2]
            if not (px == F[spos + 3 * j] and py == F[spos + 3 * j + 1]
                    and pz == F[spos + 3 * j + 2]):
                N[_ANCHOR] = 0
                return False
            v = (x - px) * ngeom_m[9 * g + 2] + (y - py) * ngeom_m[9 * g + 5] \
                + (z - pz) * ngeom_m[9 * g + 8]
            v = v - r - BOUND_SLACK
            F[lb + j] = DISTANCE_CAP if DISTANCE_CAP < v else v
        nb = N[_NBALL] + N[_NPLANE]
        keys = np.empty(nb, dtype=np.int64)  # the bounded obstacles, balls then planes
        vals = np.empty(nb)
        for b in range(N[_NBALL]):
            keys[b] = N[N[_O_BALLS] + b]
        for b in range(N[_NPLANE]):
            keys[N[_NBALL] + b] = N[N[_O_PLANES] + b]
        for i in range(nb):
            vals[i] = F[lb + keys[i]]
        # sorted(): stable, nearest bound first (insertion sort: a few tens of obstacles)
        order = np.arange(nb)
        for i in range(1, nb):
            o, v = order[i], vals[order[i]]
            m = i - 1
            while m >= 0 and vals[order[m]] > v:
                order[m + 1] = order[m]
                m -= 1
            order[m + 1] = o
        for i in range(nb):
            N[N[_O_ORDER] + i] = keys[order[i]]
        N[_NORDER] = nb
        F[_ANCH], F[_ANCH + 1], F[_ANCH + 2] = x, y, z
        N[_ANCHOR] = 1
        return True

    @_jit
    def _fresh_bounds(N: np.ndarray, F: np.ndarray, x: float, y: float,
                      z: float) -> None:  # pragma: no cover - compiled
        """Each bounded obstacle's lower bound at ``(x, y, z)`` (as :func:`_bounds_at`, the
        anchor's static positions) into ``F[_O_FB:]``, and ``N[_O_FSKIP + j] = 1`` where
        it exceeds max(its minimum so far, 0)."""
        gm = carray(_f64(N[_GXMAT]), (1 << 30,))
        r = F[_RHULL]
        rad, spos, by, fb = int(F[_O_RAD]), int(F[_O_SPOS]), int(F[_O_BY]), int(F[_O_FB])
        og, fskip = N[_O_OBSG], N[_O_FSKIP]
        for b in range(N[_NBALL] + N[_NPLANE]):
            if b < N[_NBALL]:
                j = N[N[_O_BALLS] + b]
                v = dist3(x, y, z, F[spos + 3 * j], F[spos + 3 * j + 1],
                          F[spos + 3 * j + 2]) - F[rad + j] - r - BOUND_SLACK
            else:
                j = N[N[_O_PLANES] + b - N[_NBALL]]
                g = N[og + j]
                v = (x - F[spos + 3 * j]) * gm[9 * g + 2] \
                    + (y - F[spos + 3 * j + 1]) * gm[9 * g + 5] \
                    + (z - F[spos + 3 * j + 2]) * gm[9 * g + 8]
                v = v - r - BOUND_SLACK
            v = DISTANCE_CAP if DISTANCE_CAP < v else v
            F[fb + j] = v
            m = F[by + j]
            if 0.0 > m:
                m = 0.0
            if v > m:
                N[fskip + j] = 1

    @_jit
    def _pose_finite(N: np.ndarray, x: float, y: float,
                     z: float) -> bool:  # pragma: no cover - compiled
        q = carray(_f64(N[_XQUAT]), (4,))
        return math.isfinite(x + y + z + q[0] + q[1] + q[2] + q[3])

    @_jit
    def _min_clearance(N: np.ndarray, F: np.ndarray) -> tuple[float, bool]:  # pragma: no cover
        """``Monitor._min_clearance``; ``(value, True)`` where Python must decide it
        (NumPy's min of a zero or a non-finite minimum)."""
        p = carray(_f64(N[_XPOS]), (3,))
        x, y, z = p[0], p[1], p[2]
        delta = math.inf
        if N[_PRUNABLE] and _pose_finite(N, x, y, z):
            if N[_ANCHOR]:
                delta = dist3(x, y, z, F[_ANCH], F[_ANCH + 1], F[_ANCH + 2])
            if not delta <= PRUNE_RADIUS:
                delta = 0.0 if _bounds_at(N, F, x, y, z) else math.inf
        if delta <= PRUNE_RADIUS:
            best = math.inf
            for i in range(N[_NALWAYS]):
                c = _distance(N, N[N[_O_ALWAYS] + i])
                if c < best:
                    best = c
            lb = int(F[_O_LB])
            for i in range(N[_NORDER]):
                j = N[N[_O_ORDER] + i]
                if F[lb + j] - delta > best:
                    break
                c = _distance(N, j)
                if c < best:
                    best = c
            if best != 0.0 and math.isfinite(best):
                return best, False
            return best, True
        # every obstacle; NumPy's min where it is non-zero and finite with no NaN
        best = math.inf
        nan = False
        for j in range(N[_NOBS]):
            c = _distance(N, j)
            if c != c:
                nan = True
            if c < best:
                best = c
        if nan or best == 0.0 or not math.isfinite(best):
            return best, True
        return best, False

    # ------------------------------------------------------------------ cross-track

    @_jit
    def _seg_dist(F: np.ndarray, k: int, px: float, py: float,
                  pz: float) -> float:  # pragma: no cover - compiled
        """``Path.segment_distance(k, p)[1]``."""
        o = int(F[_O_SEGD]) + 7 * k
        ax, ay, az, dx, dy, dz, dd = F[o], F[o + 1], F[o + 2], F[o + 3], F[o + 4], \
            F[o + 5], F[o + 6]
        rx, ry, rz = px - ax, py - ay, pz - az
        t = (rx * dx + ry * dy + rz * dz) / dd if dd > 0.0 else 0.0
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        ex, ey, ez = rx - t * dx, ry - t * dy, rz - t * dz
        return math.sqrt(ex * ex + ey * ey + ez * ez)

    @_jit
    def _one(N: np.ndarray, F: np.ndarray, k: int, x: float, y: float,
             z: float) -> float:  # pragma: no cover - compiled
        if N[_LONE]:
            w = int(F[_O_W0])
            return dist3(x, y, z, F[w], F[w + 1], F[w + 2])
        return _seg_dist(F, k, x, y, z)

    @_jit
    def _cross_track(N: np.ndarray, F: np.ndarray, x: float, y: float,
                     z: float) -> tuple[float, int]:  # pragma: no cover - compiled
        """``NearestCache.__call__`` (:mod:`auvcommon.path`), its state in N and F."""
        if N[_NC_HAS]:
            k = N[_NC_K]
            dk = _one(N, F, k, x, y, z)
            if dk <= F[_NC_SEC] - dist3(x, y, z, F[_NC_P0], F[_NC_P0 + 1], F[_NC_P0 + 2]):
                return dk, k
        nseg = N[_NSEG]
        if N[_LONE]:
            k = 0
            second = math.inf
        else:
            # Path.distances: einsum sums (a0 b0 + a2 b2) + a1 b1; argmin, then min of the rest
            o = int(F[_O_SEGD])
            k = -1
            best = math.inf
            nan_k = -1
            d = np.empty(nseg)
            for s in range(nseg):
                q = o + 7 * s
                ax, ay, az, dx, dy, dz, dd = F[q], F[q + 1], F[q + 2], F[q + 3], F[q + 4], \
                    F[q + 5], F[q + 6]
                rx, ry, rz = x - ax, y - ay, z - az
                t = ((rx * dx + rz * dz) + ry * dy) / (dd if dd > 0.0 else 1.0)
                if t < 0.0:
                    t = 0.0
                elif t > 1.0:
                    t = 1.0
                ex, ey, ez = rx - t * dx, ry - t * dy, rz - t * dz
                v = math.sqrt((ex * ex + ez * ez) + ey * ey)
                d[s] = v
                if v != v:
                    if nan_k < 0:
                        nan_k = s
                elif k < 0 or v < best:
                    best, k = v, s
            if nan_k >= 0:
                k = nan_k
            if nseg > 1:
                second = math.inf
                for s in range(nseg):
                    if s != k:
                        v = d[s]
                        if v != v:
                            second = v
                            break
                        if v < second:
                            second = v
            else:
                second = math.inf
        N[_NC_HAS] = 1
        N[_NC_K] = k
        F[_NC_P0], F[_NC_P0 + 1], F[_NC_P0 + 2] = x, y, z
        F[_NC_SEC] = second
        return _one(N, F, k, x, y, z), k

    # ------------------------------------------------------------------ observe

    @_jit
    def observe(N: np.ndarray, F: np.ndarray, t: float, dt: float,
                checking: int) -> int:  # pragma: no cover - compiled
        """``Monitor.observe`` but the contacts: 1 where the clearance is negative (the
        backstop's measured obstacles are flagged in ``N[_O_SEEN:]``), else 0; with
        ``checking``, then :func:`check` of the same state, ``+ 4 * its code``."""
        pv = carray(_f64(N[_XPOS]), (3,))
        x, y, z = pv[0], pv[1], pv[2]
        N[_N] += 1
        F[_TOBS] += dt
        if N[_HAS_PREV]:
            F[_PATH] += dist3(x, y, z, F[_PREV], F[_PREV + 1], F[_PREV + 2])
        F[_PREV], F[_PREV + 1], F[_PREV + 2] = x, y, z
        N[_HAS_PREV] = 1

        # clearance (Monitor._observe_clearance)
        finite = _pose_finite(N, x, y, z)
        by, seen, seenc = int(F[_O_BY]), N[_O_SEEN], int(F[_O_SEENC])
        nobs = N[_NOBS]
        pruned = finite and N[_PRUNABLE] != 0
        delta = 0.0
        if pruned:
            delta = math.inf
            if N[_ANCHOR]:
                delta = dist3(x, y, z, F[_ANCH], F[_ANCH + 1], F[_ANCH + 2])
            if not delta <= PRUNE_RADIUS:
                pruned = _bounds_at(N, F, x, y, z)
                delta = 0.0
        # The anchor is kept as the Python monitor keeps it (rows use it), but the skip is
        # decided on each obstacle's bound at this very position, b_j(x) (the anchor's
        # proof with rho = 0): skipped while b_j(x) > max(its minimum so far, 0), so
        # neither its minimum nor the backstop can change; a skipped obstacle is measured
        # where b_j(x) <= the minimum so far, so the overall minimum (its value and its
        # first obstacle on ties) is that of all obstacles: the Python monitor's, which
        # measures a superset of these.
        fskip, fb = N[_O_FSKIP], int(F[_O_FB])
        for j in range(nobs):
            N[seen + j] = 0
            N[fskip + j] = 0
        if pruned:
            _fresh_bounds(N, F, x, y, z)
        c_min = math.inf
        k = -1
        first = True
        for j in range(nobs):
            if N[fskip + j]:
                continue
            c = _distance(N, j)
            N[seen + j] = 1
            F[seenc + j] = c
            if c < F[by + j]:
                F[by + j] = c
            if first or c < c_min:  # Python's min, and the first index of its value
                c_min, k = c, j
                first = False
        if pruned:
            while True:  # the skipped ones that could be below it, nearest bound first
                jb = -1
                for j in range(nobs):
                    if N[fskip + j] == 1 and F[fb + j] <= c_min and (
                            jb < 0 or F[fb + j] < F[fb + jb]):
                        jb = j
                if jb < 0:
                    break
                N[fskip + jb] = 2  # measured
                c = _distance(N, jb)
                if c < c_min or (c == c_min and jb < k):
                    c_min, k = c, jb
        if c_min < F[_MINC]:
            F[_MINC], F[_MINC_T] = c_min, t
            N[_MINK] = k

        # cross-track
        ct, seg = _cross_track(N, F, x, y, z)
        F[_CTSQ] += ct * ct
        if ct > F[_CTMAX]:
            F[_CTMAX] = ct

        # inspection points
        ni = N[_NINSP]
        if ni:
            ip, imin = int(F[_O_IPOS]), int(F[_O_IMIN])
            d2 = np.empty(ni)
            for j in range(ni):
                rx, ry, rz = F[ip + 3 * j] - x, F[ip + 3 * j + 1] - y, F[ip + 3 * j + 2] - z
                v = (rx * rx + rz * rz) + ry * ry
                d2[j] = v
                m = F[imin + j]
                if m == m and (v != v or v < m):  # np.minimum: NaN wins
                    F[imin + j] = v
            lo = d2[0]
            for j in range(1, ni):
                if d2[j] < lo:
                    lo = d2[j]
            tol2 = F[_TOL2]
            if lo <= tol2:
                iw, ir = int(F[_O_IWITHIN]), int(F[_O_IREACH])
                for j in range(ni):
                    if d2[j] <= tol2:
                        F[iw + j] += dt
                        if F[ir + j] != F[ir + j]:
                            F[ir + j] = t

        # energy and saturation
        nu = N[_NU]
        force = carray(_f64(N[_FORCE]), (nu,))
        speed = carray(_f64(N[_SPEED]), (nu,))
        ctrl = carray(_f64(N[_CTRL]), (nu,))
        u = np.empty(nu)
        water = N[_WATER]
        if water == WATER_STILL:
            for i in range(nu):
                u[i] = speed[i]
        else:
            sx = carray(_f64(N[_SXMAT]), (nu, 3, 3))
            g = int(F[_O_GEAR])
            axis = np.empty((nu, 3))
            for i in range(nu):
                g0, g1, g2 = F[g + 3 * i], F[g + 3 * i + 1], F[g + 3 * i + 2]
                for r in range(3):
                    axis[i, r] = (sx[i, r, 0] * g0 + sx[i, r, 2] * g2) + sx[i, r, 1] * g1
            if water == WATER_UNIFORM:
                wv = F[int(F[_O_VEL]) : int(F[_O_VEL]) + 3].copy()
                along = np.dot(axis, wv)
                for i in range(nu):
                    u[i] = speed[i] - along[i]
            else:
                w = int(F[_O_WATER])
                for i in range(nu):
                    a0, a1, a2 = axis[i, 0], axis[i, 1], axis[i, 2]
                    u[i] = speed[i] - ((a0 * F[w + 3 * i] + a2 * F[w + 3 * i + 2])
                                       + a1 * F[w + 3 * i + 1])
        tmp = np.empty(nu)
        for i in range(nu):
            tmp[i] = abs(force[i] * u[i])
        F[_ENERGY] += _pairwise8(tmp, nu) * dt
        for i in range(nu):
            tmp[i] = abs(force[i])
        F[_IMPULSE] += _pairwise8(tmp, nu) * dt
        if N[_ELEC_ON]:
            for i in range(nu):
                tmp[i] = _current_for_thrust(F, force[i])
            amps = _pairwise8(tmp, nu)
            F[_ELEC] += F[_VOLT] * amps * dt
        F[_HOTEL] += F[_HOTELW] * dt
        if nu:
            lo, hi = ctrl[0], ctrl[0]
            for i in range(1, nu):
                if ctrl[i] < lo:
                    lo = ctrl[i]
                if ctrl[i] > hi:
                    hi = ctrl[i]
            if not (F[_LO1] < lo and hi < F[_HI1]):
                clo, chi, sat = int(F[_O_CLO]), int(F[_O_CHI]), int(F[_O_SAT])
                anyv = False
                for i in range(nu):
                    if ctrl[i] <= F[clo + i] or ctrl[i] >= F[chi + i]:
                        anyv = True
                if anyv:
                    F[_SATANY] += dt
                    for i in range(nu):
                        s = ctrl[i] <= F[clo + i] or ctrl[i] >= F[chi + i]
                        F[sat + i] += (1.0 if s else 0.0) * dt

        # what a trajectory row of this state records
        qpos = carray(_i64(N[_QPOS]), (N[_NQ],))
        lq = N[_O_LASTQ]
        for i in range(N[_NQ]):
            N[lq + i] = qpos[i]
        N[_LAST] = 1
        N[_LAST_HASC] = 1 if (finite and c_min != 0.0 and math.isfinite(c_min)) else 0
        F[_LAST_C], F[_LAST_CT] = c_min, ct
        F[_OUT_C], F[_OUT_CT] = c_min, ct
        N[_OUT_K], N[_OUT_SEG] = k, seg
        negative = 1 if c_min < 0.0 else 0
        return negative + 4 * check(N, F, t) if checking else negative

    @_jit
    def check(N: np.ndarray, F: np.ndarray, t: float) -> int:  # pragma: no cover
        """``Monitor.check``'s decision: a CHECK_* code (0: go on)."""
        for addr, n in ((N[_QPOS], N[_NQ]), (N[_QVEL], N[_NV]), (N[_QACC], N[_NV])):
            a = carray(_f64(addr), (n,))
            for i in range(n):
                if not math.isfinite(a[i]):
                    return CHECK_DIVERGED
        w = carray(_i32(N[_WARN]), (N[_NWARN] * N[_WSTRIDE],))
        w0 = N[_O_WARN0]
        for i in range(N[_NWARN]):
            if w[i * N[_WSTRIDE]] > N[w0 + i]:
                return CHECK_WARNING
        if N[_HAS_TL] and t >= F[_TL]:
            return CHECK_TIME
        F[_TOK] = t
        return CHECK_OK

    @_jit
    def row_values(N: np.ndarray, F: np.ndarray) -> tuple[float, float, bool]:  # pragma: no cover
        """``Monitor.clearance_and_cross_track``: ``(clearance, cross-track, python)``;
        ``python``: the clearance is NumPy's min of every obstacle, left to Python."""
        qpos = carray(_i64(N[_QPOS]), (N[_NQ],))
        same = N[_LAST] != 0
        if same:
            lq = N[_O_LASTQ]
            for i in range(N[_NQ]):
                if qpos[i] != N[lq + i]:
                    same = False
                    break
        if same:
            if N[_LAST_HASC]:
                return F[_LAST_C], F[_LAST_CT], False
            c, py = _min_clearance(N, F)
            return c, F[_LAST_CT], py
        p = carray(_f64(N[_XPOS]), (3,))
        ct, _ = _cross_track(N, F, p[0], p[1], p[2])
        c, py = _min_clearance(N, F)
        return c, ct, py

    @_jit
    def record(N: np.ndarray, F: np.ndarray, R: np.ndarray, n: int, t: float, leg: int,
               mode: int) -> bool:  # pragma: no cover - compiled
        """One trajectory row (``Recorder.sample``) through the column addresses in ``R``,
        but pos_ref where ``leg >= 0`` (a guidance reference: Python writes it; ``leg < 0``:
        none, leg 0 and pos_ref = pos); True where Python must set the clearance."""
        c, ct, py = row_values(N, F)
        nq, nv, nu = R[1], R[2], R[3]
        qpos = carray(_f64(R[4]), (nq,))
        qvel = carray(_f64(R[5]), (nv,))
        ctrl = carray(_f64(R[6]), (nu,))
        thrust = carray(_f64(R[7]), (nu,))
        qa, da = R[8], R[9]
        carray(_f64(R[10]), (n + 1,))[n] = t
        col = carray(_f64(R[11]), ((n + 1) * nq,))
        for i in range(nq):
            col[n * nq + i] = qpos[i]
        col = carray(_f64(R[12]), ((n + 1) * nv,))
        for i in range(nv):
            col[n * nv + i] = qvel[i]
        col = carray(_f64(R[13]), ((n + 1) * nu,))
        col2 = carray(_f64(R[18]), ((n + 1) * nu,))
        for i in range(nu):
            col[n * nu + i] = ctrl[i]
            col2[n * nu + i] = thrust[i]
        col = carray(_f64(R[14]), ((n + 1) * 3,))
        for i in range(3):
            col[3 * n + i] = qpos[qa + i]
        v = np.empty(3)
        v[0], v[1], v[2] = qvel[da], qvel[da + 1], qvel[da + 2]
        carray(_f64(R[15]), (n + 1,))[n] = math.sqrt(np.dot(v, v))
        carray(_f64(R[16]), (n + 1,))[n] = c
        carray(_f64(R[17]), (n + 1,))[n] = ct
        q0, q1, q2, q3 = qpos[qa + 3], qpos[qa + 4], qpos[qa + 5], qpos[qa + 6]
        carray(_f64(R[19]), (n + 1,))[n] = math.atan2(2.0 * (q0 * q3 + q1 * q2),
                                                      1.0 - 2.0 * (_pow(q2, 2.0) + _pow(q3, 2.0)))
        carray(_i32(R[20]), (n + 1,))[n] = leg if leg >= 0 else 0
        carray(_i8(R[21]), (n + 1,))[n] = mode
        if leg < 0:
            col = carray(_f64(R[22]), ((n + 1) * 3,))
            for i in range(3):
                col[3 * n + i] = qpos[qa + i]
        return py

else:  # pragma: no cover
    observe = check = row_values = record = dist3 = None


def _addr(a: np.ndarray) -> int:
    return int(a.ctypes.data)


class Packed:
    """The compiled state of one :class:`~auvsim.monitor.Monitor` (arrays ``N`` and
    ``F``), bound to one ``MjData`` at a time."""

    def __init__(self, N: np.ndarray, F: np.ndarray, keep: list[np.ndarray],
                 water: int) -> None:
        self.N, self.F = N, F
        self.keep = keep  # arrays whose addresses N holds
        self.water = water
        self.given_water = water == WATER_GIVEN
        self.data: mujoco.MjData | None = None
        self.out_f = F[_OUT_C : _OUT_CT + 1]  # the last observation's clearance, cross-track
        self.out_i = N[_OUT_K : _OUT_SEG + 1]  # and its nearest obstacle and segment


def pack(mon: Any) -> Packed | None:
    """The compiled state of monitor ``mon`` at its start (accumulators reset); None where
    the compiled path does not cover it (see the module docstring)."""
    if not AVAILABLE:
        return None
    if not isinstance(mon._act, slice) or len(mon.actuators) > MAX_THRUSTERS:
        return None
    cur = mon.current
    if mon._moving_water and cur is not None:
        if mon._site_slice is None:
            return None
        water = WATER_UNIFORM if cur.is_uniform else WATER_GIVEN  # as Monitor.observe
    else:
        water = WATER_STILL
    nobs, nhull, nu = len(mon.obstacle_geoms), len(mon.hull_geoms), len(mon.actuators)
    model = mon.model
    nq, nv = int(model.nq), int(model.nv)
    nwarn = len(mon._warn0)
    path = mon.path
    lone = len(path.waypoints) == 1
    nseg = 1 if lone else path.n_segments
    ninsp = len(mon._insp)

    ints: list[int] = [0] * _IHEAD
    def iblock(vals: list[int]) -> int:
        o = len(ints)
        ints.extend(int(v) for v in vals)
        return o

    ints[_O_HULL] = iblock(list(mon.hull_geoms))
    ints[_O_OBSG] = iblock(list(mon.obstacle_geoms))
    ints[_O_BALLS] = iblock(mon._balls)
    ints[_O_PLANES] = iblock(mon._planes)
    ints[_O_ALWAYS] = iblock(mon._always)
    ints[_O_ORDER] = iblock([0] * nobs)
    ints[_O_SEEN] = iblock([0] * nobs)
    ints[_O_FSKIP] = iblock([0] * nobs)
    ints[_O_LASTQ] = iblock([0] * nq)
    ints[_O_WARN0] = iblock([0] * nwarn)
    ints[_NQ], ints[_NV], ints[_NU], ints[_NOBS], ints[_NHULL] = nq, nv, nu, nobs, nhull
    ints[_NBALL], ints[_NPLANE], ints[_NALWAYS] = (len(mon._balls), len(mon._planes),
                                                    len(mon._always))
    ints[_PRUNABLE] = int(mon._prunable)
    ints[_NSEG], ints[_LONE], ints[_NINSP], ints[_WATER] = nseg, int(lone), ninsp, water
    ints[_NWARN] = nwarn
    ints[_HAS_TL] = int(mon.time_limit is not None)
    ints[_ELEC_ON] = int(mon.thrusters is not None)

    fl: list[float] = [0.0] * _FHEAD
    def fblock(vals: Any) -> int:
        o = len(fl)
        fl.extend(float(v) for v in vals)
        return o

    fl[_TL] = float(mon.time_limit) if mon.time_limit is not None else math.inf
    fl[_RHULL], fl[_TOL2] = mon._r_hull, mon._tol2
    fl[_HOTELW] = mon.hotel_load_w
    fl[_LO1], fl[_HI1] = mon._lo_hi1
    fl[_O_BY] = fblock([math.inf] * nobs)
    fl[_O_LB] = fblock([0.0] * nobs)
    fl[_O_RAD] = fblock([mon._radius.get(j, 0.0) for j in range(nobs)])
    fl[_O_SPOS] = fblock([v for j in range(nobs) for v in mon._static_pos.get(j, [0.0] * 3)])
    fl[_O_SEENC] = fblock([0.0] * nobs)
    fl[_O_FB] = fblock([0.0] * nobs)
    fl[_O_CLO] = fblock(mon._ctrl_lo.tolist())
    fl[_O_CHI] = fblock(mon._ctrl_hi.tolist())
    fl[_O_GEAR] = fblock(mon._gear_lin.ravel().tolist())
    fl[_O_SAT] = fblock([0.0] * nu)
    fl[_O_IPOS] = fblock(mon._insp_pos.ravel().tolist())
    fl[_O_IMIN] = fblock([math.inf] * ninsp)
    fl[_O_IWITHIN] = fblock([0.0] * ninsp)
    fl[_O_IREACH] = fblock([math.nan] * ninsp)
    fl[_O_SEGD] = fblock([] if lone else [v for s in path._segd for v in s])
    fl[_O_W0] = fblock(path._W[0])
    fl[_O_WATER] = fblock([0.0] * (3 * nu))
    fl[_O_VEL] = fblock(list(cur.velocity) if water == WATER_UNIFORM and cur is not None
                        else [0.0] * 3)
    if mon.thrusters is not None:
        lk = mon.thrusters._lookup
        fl[_VOLT] = float(mon.thrusters.voltage)
        fl[_FON], fl[_RON], fl[_FCMD], fl[_RCMD] = lk.f_on, lk.r_on, lk.f_cmd, lk.r_cmd
        for o_key, n_key, table in ((_O_TF, _NTF, lk.f_by_thrust), (_O_TR, _NTR, lk.r_by_thrust),
                                    (_O_TC, _NTC, lk.current)):
            xp, fp, slopes, last = table
            fl[o_key] = fblock([*xp, *fp, *slopes, 0.0])
            fl[n_key] = float(last + 1)
    N = np.array(ints, dtype=np.int64)
    F = np.array(fl, dtype=np.float64)
    fromto = np.zeros(6)
    N[_FROMTO] = _addr(fromto)
    packed = Packed(N, F, [fromto], water)
    reset(packed)
    return packed


def reset(pk: Packed) -> None:
    """Forget every observation (``Monitor._reset_accumulators``)."""
    N, F = pk.N, pk.F
    for k in (_N, _ANCHOR, _LAST, _LAST_HASC, _HAS_PREV, _NORDER):
        N[k] = 0
    N[_MINK] = NO_OBSTACLE
    for k in (_TOBS, _PATH, _MINC_T, _CTSQ, _CTMAX, _ENERGY, _IMPULSE, _ELEC, _HOTEL,
              _SATANY):
        F[k] = 0.0
    F[_MINC] = math.inf
    nobs, nu, ni = int(N[_NOBS]), int(N[_NU]), int(N[_NINSP])
    F[int(F[_O_BY]) : int(F[_O_BY]) + nobs] = math.inf
    F[int(F[_O_SAT]) : int(F[_O_SAT]) + nu] = 0.0
    F[int(F[_O_IMIN]) : int(F[_O_IMIN]) + ni] = math.inf
    F[int(F[_O_IWITHIN]) : int(F[_O_IWITHIN]) + ni] = 0.0
    F[int(F[_O_IREACH]) : int(F[_O_IREACH]) + ni] = math.nan


def bind(pk: Packed, mon: Any, data: mujoco.MjData) -> None:
    """Point ``pk`` at ``data`` (its buffers never move); the anchor is renewed on it."""
    N = pk.N
    body, act = mon.vehicle_body, mon._act
    N[_MODEL], N[_DATA] = int(mon.model._address), int(data._address)
    N[_XPOS] = _addr(data.xpos) + 8 * 3 * body
    N[_XQUAT] = _addr(data.xquat) + 8 * 4 * body
    N[_QPOS], N[_QVEL], N[_QACC] = _addr(data.qpos), _addr(data.qvel), _addr(data.qacc)
    w = data.warning.number
    N[_WARN], N[_WSTRIDE] = _addr(w), w.strides[0] // 4
    N[_FORCE] = _addr(data.actuator_force) + 8 * act.start
    N[_SPEED] = _addr(data.actuator_velocity) + 8 * act.start
    N[_CTRL] = _addr(data.ctrl) + 8 * act.start
    ss = mon._site_slice
    if ss is not None:
        N[_SXMAT] = _addr(data.site_xmat) + 8 * 9 * ss.start
        N[_SXPOS] = _addr(data.site_xpos) + 8 * 3 * ss.start
    N[_GXPOS], N[_GXMAT] = _addr(data.geom_xpos), _addr(data.geom_xmat)
    N[_ANCHOR] = 0
    N[_LAST] = 0
    pk.data = data


def start(pk: Packed, warn0: np.ndarray, t_ok: float, prev: list[float]) -> None:
    """``Monitor.start``: reset, the warning baseline, the first position."""
    reset(pk)
    N, F = pk.N, pk.F
    o = int(N[_O_WARN0])
    N[o : o + len(warn0)] = warn0
    F[_TOK] = t_ok
    F[_PREV : _PREV + 3] = prev
    N[_HAS_PREV] = 1


def set_water(pk: Packed, water: np.ndarray) -> None:
    """The water velocity at each thruster site (``velocity_at``), for WATER_GIVEN."""
    o = int(pk.F[_O_WATER])
    pk.F[o : o + water.size] = water.ravel()


def seen(pk: Packed) -> list[tuple[int, float]]:
    """The obstacles the last observation measured for its minima, with their distances."""
    N, F = pk.N, pk.F
    n = int(N[_NOBS])
    flags = N[int(N[_O_SEEN]) : int(N[_O_SEEN]) + n].tolist()
    vals = F[int(F[_O_SEENC]) : int(F[_O_SEENC]) + n].tolist()
    return [(j, vals[j]) for j in range(n) if flags[j]]


def state(pk: Packed) -> dict[str, Any]:
    """The accumulators as the Python monitor keeps them (for ``result``)."""
    N, F = pk.N, pk.F
    nobs, nu, ni = int(N[_NOBS]), int(N[_NU]), int(N[_NINSP])
    def fs(key: int, n: int) -> list[float]:
        o = int(F[key])
        return F[o : o + n].tolist()
    return {
        "n": int(N[_N]), "t_obs": float(F[_TOBS]), "path": float(F[_PATH]),
        "min_clear": float(F[_MINC]), "min_clear_t": float(F[_MINC_T]),
        "min_clear_k": int(N[_MINK]), "by": fs(_O_BY, nobs), "ct_sq": float(F[_CTSQ]),
        "ct_max": float(F[_CTMAX]), "energy": float(F[_ENERGY]),
        "impulse": float(F[_IMPULSE]), "elec": float(F[_ELEC]), "hotel": float(F[_HOTEL]),
        "sat_any": float(F[_SATANY]), "sat": fs(_O_SAT, nu), "insp_min2": fs(_O_IMIN, ni),
        "insp_within": fs(_O_IWITHIN, ni), "insp_reached": fs(_O_IREACH, ni),
        "t_ok": float(F[_TOK]),
    }
