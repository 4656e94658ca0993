"""One controller sample compiled (numba): the exact twin of :meth:`Controller.update`.

:meth:`auvsim.control.controller.Controller.update` (with :class:`~auvsim.control.pid.PID`'s
float path, :meth:`~auvsim.control.design.GainDesign.scheduled`,
:meth:`~auvsim.control.allocation.ThrustAllocator.solve` and the T200 curve's
:meth:`~auvsim.thrusters.ThrusterCurve.command`) is the reference: :func:`update` is the
same arithmetic, operation for operation in the same order, so the two give the same bits
(tested over random and replayed inputs; flights are bit-identical either way). The
matrix products (``x.dot(x)`` of the quaternion norm, ``R[2] @ w``, ``R.T @ f``,
``pinv @ w``, ``B @ u``) go through ``np.dot``, which numba hands to BLAS as numpy does:
the same kernels, the same bits (a plain loop does *not* give them: OpenBLAS sums with
FMA).

Everything the sample reads is packed by :func:`pack` into one float64 vector (fixed
head, then the gain schedule, the thruster tables, the turbulence rows); the state that
carries over (the PID's integral and derivative filter, the last heading) lives in one
float64 vector too, and the outputs go to a third. Covered: every anti-windup mode, gain
scheduling on or off, with or without the T200 curve, and the controller's current
feed-forward for none, a steady field of every profile, and the envelope's
:class:`~auvsim.disturbances.TurbulentCurrent`. Not covered (``pack`` returns None and
the controller stays on the Python path): ``estimate_current``, any other field class.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

try:  # numba is a dependency; the Python path stays the reference without it
    from numba import njit

    AVAILABLE = True
except ImportError:  # pragma: no cover - numba is installed with the project
    AVAILABLE = False

__all__ = ["AVAILABLE", "NOUT", "NSTATE", "outputs", "pack", "update"]

ANTI_WINDUP_CODE = {"back-calculation": 0.0, "clamping": 1.0, "none": 2.0}
PROFILE_CODE = {"uniform": 0.0, "power-law": 1.0, "table": 2.0}
WATER_NONE, WATER_FIXED, WATER_FIELD = 0.0, 1.0, 2.0

# head of the parameter vector (float64)
(_DT, _BUOY, _LO, _HI, _AW, _SCHED, _WATER, _WV, _TURB, _PROF, _EXP, _SEABED, _SURF,
 _T0, _TSTEP, _ROWS, _NROWS, _TAB, _NTAB, _DL, _DQ, _LOWER, _UPPER, _ALPHA, _CURVE,
 _F_ON, _F_CMD, _R_ON, _R_CMD, _TABLES, _AXES, _PINV, _BMAT) = (
    0, 1, 2, 3, 4, 5, 6, 7, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 25, 29, 33,
    37, 41, 42, 43, 44, 45, 46, 50, 54, 102)
_HEAD = 150
# state vector: has a previous heading, the previous heading, integral (4), filtered rate
# (4), the learned current (2; zero here: estimating it is the Python path's)
_S_HAS_YAW, _S_YAW, _S_INT, _S_FR, _S_CHAT = 0, 1, 2, 6, 10
NSTATE = 12
# output vector: thrust (8), wrench (6), applied wrench (6), scale, axis command (4),
# schedule (4), PWM (8); then the sample's scratch (no allocation per sample): rotation
# (9), level-frame force (3), body force (3), error, rate error, reference and measured
# speed through the water, Kp, Ki, Kd, PID output before the limits (4 each)
O_THRUST, O_WRENCH, O_APPLIED, O_SCALE, O_AXIS, O_SCHED, O_PWM = 0, 8, 14, 20, 21, 25, 29
_W_R, _W_LVL, _W_FB, _W_E, _W_RE, _W_REF, _W_MEAS, _W_KP, _W_KI, _W_KD, _W_V = (
    37, 46, 49, 52, 56, 60, 64, 68, 72, 76, 80)
NOUT = 84


def outputs(out: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray,
                                      np.ndarray]:
    """Views of an output vector as :class:`~auvsim.control.controller.ControlOutput`'s
    fields before ``t``: thrust, wrench, applied wrench, scale, axis command, schedule."""
    return (out[O_THRUST : O_THRUST + 8], out[O_WRENCH : O_WRENCH + 6],
            out[O_APPLIED : O_APPLIED + 6], float(out[O_SCALE]), out[O_AXIS : O_AXIS + 4],
            out[O_SCHED : O_SCHED + 4])


def _interp_table(xp: list[float], fp: list[float]) -> list[float]:
    """A table of :func:`_interp1`: n, xp (n), fp (n), slopes (n - 1), as
    :func:`auvsim.thrusters._table` computes them (the same differences)."""
    n = len(xp)
    slopes = [(fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]) for j in range(n - 1)]
    return [float(n), *xp, *fp, *slopes]


def pack(controller: Any) -> np.ndarray | None:
    """The parameter vector of a :class:`~auvsim.control.controller.Controller`; None
    where the compiled sample does not cover it (module docstring)."""
    from auvcommon.current import CurrentField
    from auvsim.disturbances import TurbulentCurrent
    from auvsim.thrusters import _table

    ctl = controller
    pid = ctl.pid
    if ctl.estimate_current or pid.anti_windup not in ANTI_WINDUP_CODE:
        return None
    if len(ctl.design.axes) != 4 or ctl.allocator.B.shape != (6, 8):
        return None
    head = np.zeros(_HEAD)
    tail: list[float] = []

    def put(values: list[float]) -> int:
        at = _HEAD + len(tail)
        tail.extend(float(v) for v in values)
        return at

    c = ctl._current
    if c is None:
        head[_WATER] = WATER_NONE
    elif ctl._water_fixed is not None:
        head[_WATER] = WATER_FIXED
        head[_WV : _WV + 3] = ctl._water_fixed
    elif type(c) in (CurrentField, TurbulentCurrent) and c.profile in PROFILE_CODE:
        head[_WATER] = WATER_FIELD
        head[_WV : _WV + 3] = np.asarray(c.velocity, dtype=float)
        head[_PROF] = PROFILE_CODE[c.profile]
        head[_EXP] = float(c.exponent)
        head[_SEABED] = float(c.seabed_z)
        head[_SURF] = float(c.surface_z)
        if c.profile == "table":
            head[_TAB] = put(_interp_table([float(x) for x in c.depths],
                                           [float(x) for x in c.factors]))
        if type(c) is TurbulentCurrent:
            head[_TURB] = 1.0
            head[_T0] = float(c.t0)
            head[_TSTEP] = float(c.step)
            rows = np.asarray(c.samples, dtype=float)
            head[_NROWS] = len(rows)
            head[_ROWS] = put(rows.ravel().tolist())
    else:
        return None
    head[_DT] = pid.dt
    head[_BUOY] = ctl._buoy
    head[_LO], head[_HI] = ctl.allocator.limits
    head[_AW] = ANTI_WINDUP_CODE[pid.anti_windup]
    head[_SCHED] = 1.0 if ctl.schedule else 0.0
    head[_DL : _DL + 4] = ctl._dl_f
    head[_DQ : _DQ + 4] = ctl._dq_f
    head[_LOWER : _LOWER + 4] = pid._lower
    head[_UPPER : _UPPER + 4] = pid._upper
    head[_ALPHA : _ALPHA + 4] = pid._alpha_of(pid._tf)
    curve = ctl.allocator.curve
    if curve is not None:
        lk = curve._lookup
        head[_CURVE] = 1.0
        head[_F_ON], head[_F_CMD], head[_R_ON], head[_R_CMD] = (
            lk.f_on, lk.f_cmd, lk.r_on, lk.r_cmd)
        for k, tab in enumerate((lk.f_by_pwm, lk.f_by_thrust, lk.r_by_pwm, lk.r_by_thrust)):
            xp, fp, slopes, last = tab
            if last != len(xp) - 1 or slopes != _table(xp, fp)[2]:
                return None  # not the table this module knows how to read
            head[_TABLES + k] = put([float(len(xp)), *xp, *fp, *slopes])
    for k, (grid, table, spans, rises) in enumerate(ctl.design._segments):
        head[_AXES + k] = put([float(len(grid)), *grid, *(x for row in table for x in row),
                               *spans, *(x for row in rises for x in row)])
    head[_PINV : _PINV + 48] = np.asarray(ctl.allocator.pinv, dtype=float).ravel()
    head[_BMAT : _BMAT + 48] = np.asarray(ctl.allocator.B, dtype=float).ravel()
    return np.concatenate([head, np.array(tail)])


if AVAILABLE:
    _TWO_PI = 2.0 * math.pi  # auvsim.guidance._TWO_PI
    _PI = math.pi

    @njit(cache=True, error_model="numpy", inline="always")
    def wrap(a: float) -> float:  # pragma: no cover - compiled
        """:func:`auvsim.guidance.wrap_angle`: ``(a + pi) % 2 pi - pi``, Python's modulo."""
        return (a + _PI) % _TWO_PI - _PI

    @njit(cache=True, error_model="numpy", inline="always")
    def _bisect_right(P: np.ndarray, at: int, n: int, x: float) -> int:  # pragma: no cover
        """``bisect.bisect_right(P[at:at + n], x)`` (the same comparisons)."""
        lo, hi = 0, n
        while lo < hi:
            mid = (lo + hi) // 2
            if x < P[at + mid]:
                hi = mid
            else:
                lo = mid + 1
        return lo

    @njit(cache=True, error_model="numpy", inline="always")
    def _interp1(P: np.ndarray, at: int, x: float) -> float:  # pragma: no cover - compiled
        """:func:`auvsim.thrusters._interp1` (numpy's ``np.interp`` for one float) on the
        table packed at ``at``: n, xp, fp, slopes."""
        n = int(P[at])
        xp, fp, sl = at + 1, at + 1 + n, at + 1 + 2 * n
        last = n - 1
        if x != x:
            return x
        if x < P[xp]:
            return P[fp]
        if x > P[xp + last]:
            return P[fp + last]
        j = _bisect_right(P, xp, n, x) - 1
        if j == last or P[xp + j] == x:
            return P[fp + j]
        slope = P[sl + j]
        r = slope * (x - P[xp + j]) + P[fp + j]
        if r != r:
            r = slope * (x - P[xp + j + 1]) + P[fp + j + 1]
            if r != r and P[fp + j] == P[fp + j + 1]:
                r = P[fp + j]
        return r

    @njit(cache=True, error_model="numpy", inline="always")
    def _pwm_for(P: np.ndarray, f: float) -> float:  # pragma: no cover - compiled
        """``_Lookup.pwm_for`` of :mod:`auvsim.thrusters`."""
        if f >= P[_F_CMD]:
            return 1500.0 + _interp1(P, int(P[_TABLES + 1]), f)
        mag = -1.0 * f
        if mag >= P[_R_CMD]:
            return 1500.0 + -1.0 * _interp1(P, int(P[_TABLES + 3]), mag)
        return 1500.0

    @njit(cache=True, error_model="numpy", inline="always")
    def _thrust(P: np.ndarray, p: float) -> float:  # pragma: no cover - compiled
        """``_Lookup.thrust`` of :mod:`auvsim.thrusters`."""
        d = p - 1500.0
        if d >= P[_F_ON] and d > 0:
            return _interp1(P, int(P[_TABLES]), d)
        d = -1.0 * (p - 1500.0)
        if d >= P[_R_ON] and d > 0:
            return -1.0 * _interp1(P, int(P[_TABLES + 2]), d)
        return 0.0

    @njit(cache=True, error_model="numpy", inline="always")
    def _power(s: float, p: float) -> float:  # pragma: no cover - compiled
        """``s ** p`` as numpy's ``power`` of an array by a scalar: its fast cases
        (``fast_scalar_power``: 1, -1, 0, 0.5, 2), else ``pow``."""
        if p == 1.0:
            return s
        if p == -1.0:
            return 1.0 / s
        if p == 0.0:
            return 1.0
        if p == 0.5:
            return math.sqrt(s)
        if p == 2.0:
            return s * s
        return s**p

    @njit(cache=True, error_model="numpy", inline="always")
    def water(P: np.ndarray, z: float, t: float) -> tuple[float, float, float]:  # pragma: no cover
        """``Controller._water``: the assumed water velocity at height ``z``, time ``t``
        (:meth:`CurrentField.velocity_at`, plus :meth:`TurbulentCurrent.turbulence`)."""
        mode = P[_WATER]
        if mode == WATER_NONE:
            return 0.0, 0.0, 0.0
        vx, vy, vz = P[_WV], P[_WV + 1], P[_WV + 2]
        if mode == WATER_FIXED:
            return vx, vy, vz
        prof = P[_PROF]
        if prof != 0.0:  # factor_at(z) * velocity (uniform: the velocity itself)
            if prof == 1.0:  # np.clip((z - seabed) / h, 0, 1) ** exponent
                s = (z - P[_SEABED]) / (P[_SURF] - P[_SEABED])
                s = s if (s != s or s > 0.0) else 0.0  # np.clip: max, then min, NaN kept
                s = s if (s != s or s < 1.0) else 1.0
                f = _power(s, P[_EXP])
            else:  # np.interp(np.clip(surface - z, 0, None), depths, factors)
                d = P[_SURF] - z
                d = d if (d != d or d >= 0.0) else 0.0
                f = _interp1(P, int(P[_TAB]), d)
            vx, vy, vz = f * vx, f * vy, f * vz
        if P[_TURB] == 1.0:
            base, n = int(P[_ROWS]), int(P[_NROWS])
            x = (t - P[_T0]) / P[_TSTEP]
            if x <= 0.0:
                a = base
                return vx + P[a], vy + P[a + 1], vz + P[a + 2]
            i = int(x)
            if i >= n - 1:
                a = base + 3 * (n - 1)
                return vx + P[a], vy + P[a + 1], vz + P[a + 2]
            fr = x - i
            a, b = base + 3 * i, base + 3 * (i + 1)
            return (vx + (P[a] + fr * (P[b] - P[a])),
                    vy + (P[a + 1] + fr * (P[b + 1] - P[a + 1])),
                    vz + (P[a + 2] + fr * (P[b + 2] - P[a + 2])))
        return vx, vy, vz

    @njit(cache=True, error_model="numpy", inline="always")
    def _tracking_gain1(kp: float, ki: float, kd: float, dt: float) -> float:  # pragma: no cover
        """:func:`auvsim.control.pid._tracking_gain1`."""
        if not ki > 0:
            return 0.0
        if kd > 0:
            r_d = ki / kd
            k = dt * (math.sqrt(r_d) if r_d >= 0 else math.nan)
        else:
            k = dt * (ki / kp if kp > 0 else math.inf)
        return 1.0 if k > 1.0 else k

    @njit(cache=True, error_model="numpy", inline="always")
    def rotation(q: np.ndarray, R: np.ndarray) -> None:  # pragma: no cover - compiled
        """:func:`auvsim.frames.quat_to_mat` into ``R`` (3, 3): numpy's norm (BLAS dot,
        sqrt), then the entries in the same operations."""
        n = math.sqrt(np.dot(q, q))
        w, x, y, z = q[0] / n, q[1] / n, q[2] / n, q[3] / n
        R[0, 0] = 1 - 2 * (y * y + z * z)
        R[0, 1] = 2 * (x * y - w * z)
        R[0, 2] = 2 * (x * z + w * y)
        R[1, 0] = 2 * (x * y + w * z)
        R[1, 1] = 1 - 2 * (x * x + z * z)
        R[1, 2] = 2 * (y * z - w * x)
        R[2, 0] = 2 * (x * z - w * y)
        R[2, 1] = 2 * (y * z + w * x)
        R[2, 2] = 1 - 2 * (x * x + y * y)

    @njit(cache=True, error_model="numpy")
    def update(P: np.ndarray, S: np.ndarray, out: np.ndarray, t: float, pos: np.ndarray,
               quat: np.ndarray, vel: np.ndarray, omega: np.ndarray, pref: np.ndarray,
               vref: np.ndarray, yaw_ref: float, yr_ref: float) -> None:  # pragma: no cover
        """One sample of :meth:`Controller.update` (its body after the hold check):
        state ``S`` carried over, outputs into ``out`` (layout: the ``O_*`` offsets)."""
        R = out[_W_R : _W_R + 9].reshape((3, 3))
        rotation(quat, R)
        yaw = math.atan2(R[1, 0], R[0, 0])
        dt = P[_DT]
        if S[_S_HAS_YAW] == 1.0:  # PID.rotate_xy(wrap_angle(yaw - yaw_prev))
            ang = wrap(yaw - S[_S_YAW])
            c, s = math.cos(ang), math.sin(ang)
            for k in (_S_INT, _S_FR):
                x, y = S[k], S[k + 1]
                S[k], S[k + 1] = c * x + s * y, -s * x + c * y
        S[_S_HAS_YAW] = 1.0
        S[_S_YAW] = yaw
        c, s = math.cos(yaw), math.sin(yaw)
        px, py, pz = pos[0], pos[1], pos[2]
        vx, vy, vz = vel[0], vel[1], vel[2]
        rx, ry, rz = pref[0], pref[1], pref[2]
        ux, uy, uz = vref[0], vref[1], vref[2]
        bx, by, wz = water(P, pz, t)
        wx, wy = bx + S[_S_CHAT], by + S[_S_CHAT + 1]
        r = np.dot(R[2], omega)
        e, rate_e = out[_W_E : _W_E + 4], out[_W_RE : _W_RE + 4]
        ref_speed, meas = out[_W_REF : _W_REF + 4], out[_W_MEAS : _W_MEAS + 4]
        # level(x, y, z) = Rz^T (x, y, z): errors, and velocities through the water
        e[0], e[1], e[2] = c * (rx - px) + s * (ry - py), -s * (rx - px) + c * (ry - py), rz - pz
        rate_e[0], rate_e[1], rate_e[2] = (c * (ux - vx) + s * (uy - vy),
                                           -s * (ux - vx) + c * (uy - vy), uz - vz)
        ref_speed[0], ref_speed[1], ref_speed[2] = (c * (ux - wx) + s * (uy - wy),
                                                    -s * (ux - wx) + c * (uy - wy), uz - wz)
        meas[0], meas[1], meas[2] = (c * (vx - wx) + s * (vy - wy),
                                     -s * (vx - wx) + c * (vy - wy), vz - wz)
        e[3] = wrap(yaw_ref - yaw)
        rate_e[3] = yr_ref - r
        ref_speed[3] = yr_ref
        meas[3] = r
        sched = out[O_SCHED : O_SCHED + 4]
        for k in range(4):
            if P[_SCHED] == 1.0:
                a, b = abs(ref_speed[k]), abs(meas[k])
                sched[k] = a if (a <= b or a != a) else b
            else:
                sched[k] = 0.0
        kp, ki, kd = out[_W_KP : _W_KP + 4], out[_W_KI : _W_KI + 4], out[_W_KD : _W_KD + 4]
        for k in range(4):  # GainDesign.scheduled
            at = int(P[_AXES + k])
            n = int(P[at])
            grid, table = at + 1, at + 1 + n
            spans, rises = table + 3 * n, table + 4 * n - 1
            u = abs(sched[k])
            j = _bisect_right(P, grid, n, u) - 1
            if j >= n - 1:
                row = table + 3 * (n - 1)
                kp[k], ki[k], kd[k] = P[row], P[row + 1], P[row + 2]
            else:
                w = (u - P[grid + j]) / P[spans + j]
                lo, rr = table + 3 * j, rises + 3 * j
                kp[k] = P[lo] + w * P[rr]
                ki[k] = P[lo + 1] + w * P[rr + 1]
                kd[k] = P[lo + 2] + w * P[rr + 2]
        v = out[_W_V : _W_V + 4]
        ucmd = out[O_AXIS : O_AXIS + 4]
        for k in range(4):  # feed-forward, then PID.compute_floats
            x = ref_speed[k]
            ff = P[_DL + k] * x + P[_DQ + k] * abs(x) * x
            if k == 2:
                ff -= P[_BUOY]
            a = P[_ALPHA + k]
            fr = a * S[_S_FR + k] + (1.0 - a) * rate_e[k]
            S[_S_FR + k] = fr
            vk = ff + kp[k] * e[k] + S[_S_INT + k] + kd[k] * fr
            v[k] = vk
            lo, hi = P[_LOWER + k], P[_UPPER + k]
            m = vk if (vk != vk or vk > lo) else lo
            ucmd[k] = m if (m != m or m < hi) else hi
        fx, fy, fz = ucmd[0], ucmd[1], ucmd[2]
        lvl, force_b = out[_W_LVL : _W_LVL + 3], out[_W_FB : _W_FB + 3]
        lvl[0], lvl[1], lvl[2] = c * fx - s * fy, s * fx + c * fy, fz
        np.dot(R.T, lvl, force_b)
        wrench = out[O_WRENCH : O_WRENCH + 6]
        wrench[0], wrench[1], wrench[2] = force_b[0], force_b[1], force_b[2]
        wrench[3], wrench[4], wrench[5] = 0.0, 0.0, ucmd[3]
        # ThrustAllocator.solve
        th = out[O_THRUST : O_THRUST + 8]
        np.dot(P[_PINV : _PINV + 48].reshape((8, 6)), wrench, th)
        lo, hi = P[_LO], P[_HI]
        sc = 1.0
        for k in range(8):
            ui = th[k]
            if ui > hi:
                q = hi / ui
                sc = q if q < sc else sc  # min(sc, q)
            elif ui < lo:
                q = lo / ui
                sc = q if q < sc else sc
        if sc < 1.0:
            for k in range(8):
                th[k] = th[k] * sc
        pwm = out[O_PWM : O_PWM + 8]
        if P[_CURVE] == 1.0:
            for k in range(8):
                p = _pwm_for(P, th[k])
                pwm[k] = p
                th[k] = _thrust(P, p)
        else:
            pwm[:] = np.nan
        np.dot(P[_BMAT : _BMAT + 48].reshape((6, 8)), th, out[O_APPLIED : O_APPLIED + 6])
        out[O_SCALE] = sc
        aw = P[_AW]
        for k in range(4):  # PID.commit_floats(scale * u)
            applied = sc * ucmd[k]
            i0 = S[_S_INT + k]
            if aw == 0.0:
                tt = _tracking_gain1(kp[k], ki[k], kd[k], dt)
                S[_S_INT + k] = i0 + dt * ki[k] * e[k] + tt * (applied - v[k])
            elif aw == 1.0:
                pushing = (v[k] - applied) * e[k] > 0
                S[_S_INT + k] = i0 + (0.0 if pushing else dt * ki[k] * e[k])
            else:
                S[_S_INT + k] = i0 + dt * ki[k] * e[k]

else:  # pragma: no cover
    update = None
