"""The hydrodynamic forces compiled (numba), run by MuJoCo's passive callback.

:meth:`auvsim.hydro.Hydrodynamics._generalized` is the reference: :func:`forces` is the
same arithmetic, operation for operation in the same order, so the two give the same
bits (tested over random states, and flights are bit-identical either way). Compiled,
the forces cost well under a microsecond per physics step instead of about 15 µs of
Python, and no Python runs between MuJoCo's physics steps.

MuJoCo calls one passive callback for every ``MjData`` of the process
(``mujoco.set_mjcb_passive``), from inside ``mj_step`` after collision detection and
before the accelerations, so the forces written into ``qfrc_applied`` there enter the
step exactly as when Python writes them before it. The callback acts only on an
``MjData`` that a :class:`Binding` has *armed* for the coming step (``Binding.arm``,
which also hands it the step's start time for a time-varying current); for any other
``MjData``, or outside :meth:`auvsim.hydro.Hydrodynamics.step`, it does nothing. A
binding is released when its ``MjData`` is freed, so a new ``MjData`` at a reused
address is never mistaken for it.

Supported currents: steady fields of every profile (uniform, power-law, table) and the
envelope's :class:`auvsim.disturbances.TurbulentCurrent`; the Coriolis terms (off by
default) and any other time-varying field stay with the Python path. Without numba
(:data:`AVAILABLE` false), or when other code has replaced MuJoCo's passive callback
(:func:`active` false), everything runs the Python path.
"""

from __future__ import annotations

import threading
import weakref
from typing import Any

import mujoco
import numpy as np

try:  # numba is a dependency; the Python path stays the reference without it
    from numba import carray, cfunc, njit, types
    from numba.extending import intrinsic

    AVAILABLE = True
except ImportError:  # pragma: no cover - numba is installed with the project
    AVAILABLE = False

__all__ = ["AVAILABLE", "Binding", "active", "forces", "pack", "water"]

# parameter vector layout (float64): fixed part, then the table and the turbulence rows
_DL, _DQ, _COB, _BUOY, _HALF_H, _SURF, _NETW, _K, _TCOLS = 0, 6, 12, 15, 16, 17, 18, 19, 22
_CV, _MODE, _PROF, _EXP, _SEABED, _CSURF, _NTAB, _TSTEP, _T0, _NROWS = (
    70, 73, 74, 75, 76, 77, 78, 79, 80, 81)
_HEAD = 82
MODE_UNIFORM, MODE_PROFILE, MODE_TURBULENT = 0.0, 1.0, 2.0
PROFILE_CODE = {"uniform": 0.0, "power-law": 1.0, "table": 2.0}

NSLOT = 256  # MjData bound at once in one process
# registry row: data address, qpos, qvel, act, qfrc_applied, xfrc (vehicle), xfrc (float),
# params address, params length, armed
_R_DATA, _R_QPOS, _R_QVEL, _R_ACT, _R_QFRC, _R_XB, _R_XF, _R_PAR, _R_NPAR, _R_ARMED = range(10)
_REG = np.zeros((NSLOT, 10), dtype=np.int64)
_TIME = np.zeros(NSLOT)  # the armed step's start time (s)
_USED = np.zeros(1, dtype=np.int64)
_LOCK = threading.Lock()
_CALLBACK: Any = None


def pack(hydro: Any) -> np.ndarray | None:
    """The parameter vector of a :class:`~auvsim.hydro.Hydrodynamics`; None where the
    compiled path does not cover it (Coriolis terms on, an unknown time-varying field)."""
    from auvsim.disturbances import TurbulentCurrent

    c = hydro.current
    if hydro.coriolis or c.profile not in PROFILE_CODE:
        return None
    turbulent = isinstance(c, TurbulentCurrent)
    if not c.is_steady and not turbulent:
        return None
    depths = [float(x) for x in c.depths] if c.profile == "table" else []
    factors = [float(x) for x in c.factors] if c.profile == "table" else []
    rows = np.asarray(c.samples, dtype=float).ravel().tolist() if turbulent else []
    head = np.zeros(_HEAD)
    head[_DL : _DL + 6] = hydro._dl
    head[_DQ : _DQ + 6] = hydro._dq
    head[_COB : _COB + 3] = hydro._cob
    head[_BUOY] = hydro._buoyancy
    head[_HALF_H] = hydro._half_h
    head[_SURF] = hydro._surface
    head[_NETW] = hydro._net_weight
    head[_K : _K + 3] = hydro._k
    head[_TCOLS : _TCOLS + 48] = [x for col in hydro._tcols for x in col]
    head[_CV : _CV + 3] = hydro._cv
    head[_MODE] = MODE_TURBULENT if turbulent else (
        MODE_UNIFORM if hydro._uniform else MODE_PROFILE)
    head[_PROF] = PROFILE_CODE[c.profile]
    head[_EXP] = float(c.exponent)
    head[_SEABED] = float(c.seabed_z)
    head[_CSURF] = float(c.surface_z)
    head[_NTAB] = len(depths)
    head[_TSTEP] = float(c.step) if turbulent else 1.0
    head[_T0] = float(c.t0) if turbulent else 0.0
    head[_NROWS] = len(rows) // 3
    return np.concatenate([head, depths, factors, rows])


if AVAILABLE:
    from llvmlite import binding as _llvm

    # the compiled callback finds the registry through these process-wide symbols (set
    # before it is compiled or loaded from numba's cache)
    for _name, _arr in (("auvsim_hydro_registry", _REG), ("auvsim_hydro_times", _TIME),
                        ("auvsim_hydro_used", _USED)):
        _llvm.add_symbol(_name, int(_arr.ctypes.data))

    @njit(cache=True, error_model="numpy")
    def _factor(P: np.ndarray, z: float) -> float:  # pragma: no cover - compiled
        """:meth:`auvcommon.current.CurrentField.factor`, the same arithmetic."""
        prof = P[_PROF]
        if prof == 0.0:
            return 1.0
        if prof == 1.0:
            s = (z - P[_SEABED]) / (P[_CSURF] - P[_SEABED])
            s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
            return s ** P[_EXP]
        depth = P[_CSURF] - z
        x = 0.0 if depth < 0.0 else depth
        n = int(P[_NTAB])
        xs, ys = P[_HEAD : _HEAD + n], P[_HEAD + n : _HEAD + 2 * n]
        if x <= xs[0]:
            return ys[0]
        if x >= xs[n - 1]:
            return ys[n - 1]
        j = 0
        while j < n and xs[j] <= x:  # bisect_right
            j += 1
        x0, x1, y0, y1 = xs[j - 1], xs[j], ys[j - 1], ys[j]
        return y0 + (y1 - y0) * (x - x0) / (x1 - x0)

    @njit(cache=True, error_model="numpy")
    def _fraction(P: np.ndarray, q: np.ndarray) -> float:  # pragma: no cover - compiled
        """:meth:`auvsim.hydro.Hydrodynamics._fraction`, the same arithmetic."""
        z, w, x, y, zq = q[2], q[3], q[4], q[5], q[6]
        cx, cy, cz = P[_COB], P[_COB + 1], P[_COB + 2]
        half_h, surface = P[_HALF_H], P[_SURF]
        zc = z + 2.0 * (x * zq - w * y) * cx + 2.0 * (y * zq + w * x) * cy \
            + (1.0 - 2.0 * (x * x + y * y)) * cz
        bottom = zc - half_h
        if bottom + 2.0 * half_h <= surface:
            return 1.0
        f = (surface - bottom) / (2.0 * half_h)
        return 0.0 if f < 0.0 else (1.0 if f > 1.0 else f)

    @njit(cache=True, error_model="numpy")
    def water(P: np.ndarray, z: float,
              t: float) -> tuple[float, float, float]:  # pragma: no cover - compiled
        """The water velocity at height ``z`` and time ``t`` (world, m/s):
        :meth:`CurrentField.velocity_xyz` or :meth:`TurbulentCurrent.velocity_xyz`, the
        same arithmetic."""
        cvx, cvy, cvz = P[_CV], P[_CV + 1], P[_CV + 2]
        mode = P[_MODE]
        if mode == MODE_TURBULENT:
            f = _factor(P, z)
            base = _HEAD + 2 * int(P[_NTAB])
            nrows = int(P[_NROWS])
            xg = (t - P[_T0]) / P[_TSTEP]
            if xg <= 0.0:
                tx, ty, tz = P[base], P[base + 1], P[base + 2]
            else:
                i = int(xg)
                if i >= nrows - 1:
                    j = base + 3 * (nrows - 1)
                    tx, ty, tz = P[j], P[j + 1], P[j + 2]
                else:
                    fr = xg - i
                    a, b = base + 3 * i, base + 3 * (i + 1)
                    tx = P[a] + fr * (P[b] - P[a])
                    ty = P[a + 1] + fr * (P[b + 1] - P[a + 1])
                    tz = P[a + 2] + fr * (P[b + 2] - P[a + 2])
            cvx, cvy, cvz = f * cvx + tx, f * cvy + ty, f * cvz + tz
        elif mode == MODE_PROFILE:
            f = _factor(P, z)
            cvx, cvy, cvz = f * cvx, f * cvy, f * cvz
        return cvx, cvy, cvz

    @njit(cache=True, error_model="numpy")
    def forces(P: np.ndarray, q: np.ndarray, v: np.ndarray, act: np.ndarray,
               xb: np.ndarray, xf: np.ndarray, t: float,
               out: np.ndarray) -> None:  # pragma: no cover - compiled
        """The six generalized forces of :meth:`auvsim.hydro.Hydrodynamics._generalized`
        (added mass on, Coriolis off) into ``out``; ``xb + xf`` is the outside push."""
        z, w, x, y, zq = q[2], q[3], q[4], q[5], q[6]
        vx, vy, vz, p, qr, r = v[0], v[1], v[2], v[3], v[4], v[5]
        xx, yy, zz = x * x, y * y, zq * zq
        xy, xz, yz = x * y, x * zq, y * zq
        wx, wy, wz = w * x, w * y, w * zq
        r00, r01, r02 = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
        r10, r11, r12 = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
        r20, r21, r22 = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
        cvx, cvy, cvz = water(P, z, t)
        ux, uy, uz = vx - cvx, vy - cvy, vz - cvz
        u = r00 * ux + r10 * uy + r20 * uz
        sv = r01 * ux + r11 * uy + r21 * uz
        wv = r02 * ux + r12 * uy + r22 * uz
        X = -(P[_DL] + P[_DQ] * abs(u)) * u
        Y = -(P[_DL + 1] + P[_DQ + 1] * abs(sv)) * sv
        Z = -(P[_DL + 2] + P[_DQ + 2] * abs(wv)) * wv
        K = -(P[_DL + 3] + P[_DQ + 3] * abs(p)) * p
        M = -(P[_DL + 4] + P[_DQ + 4] * abs(qr)) * qr
        N = -(P[_DL + 5] + P[_DQ + 5] * abs(r)) * r
        frac = 1.0
        zc = z + r20 * P[_COB] + r21 * P[_COB + 1] + r22 * P[_COB + 2]
        if zc + P[_HALF_H] > P[_SURF]:
            frac = _fraction(P, q)
            X, Y, Z, K, M, N = (frac * X, frac * Y, frac * Z, frac * K, frac * M, frac * N)
        if frac < 1.0:
            lost = frac - 1.0
            for i in range(8):
                tt = lost * act[i]
                c = _TCOLS + 6 * i
                X += tt * P[c]
                Y += tt * P[c + 1]
                Z += tt * P[c + 2]
                K += tt * P[c + 3]
                M += tt * P[c + 4]
                N += tt * P[c + 5]
        dB = 0.0 if frac == 1.0 else -(1.0 - frac) * P[_BUOY]
        tx = ty = tz = 0.0
        for i in range(8):
            c = _TCOLS + 6 * i
            tx += act[i] * P[c]
            ty += act[i] * P[c + 1]
            tz += act[i] * P[c + 2]
        ex, ey, ez = xb[0] + xf[0], xb[1] + xf[1], xb[2] + xf[2]
        ez += P[_NETW] + dB
        kx, ky, kz = P[_K], P[_K + 1], P[_K + 2]
        X += kx * (X + tx + r00 * ex + r10 * ey + r20 * ez)
        Y += ky * (Y + ty + r01 * ex + r11 * ey + r21 * ez)
        Z += kz * (Z + tz + r02 * ex + r12 * ey + r22 * ez)
        Fx = r00 * X + r01 * Y + r02 * Z
        Fy = r10 * X + r11 * Y + r12 * Z
        Fz = r20 * X + r21 * Y + r22 * Z
        if frac < 1.0:
            Fz += dB
            bx, by, bz = r20 * dB, r21 * dB, r22 * dB
            cx, cy, cz = P[_COB], P[_COB + 1], P[_COB + 2]
            K += cy * bz - cz * by
            M += cz * bx - cx * bz
            N += cx * by - cy * bx
        out[0], out[1], out[2], out[3], out[4], out[5] = Fx, Fy, Fz, K, M, N

    def _pointer(dtype: Any) -> Any:
        """An intrinsic taking an int64 address as a pointer to ``dtype``."""
        @intrinsic
        def as_pointer(typingctx, addr):  # pragma: no cover
            sig = types.CPointer(dtype)(types.int64)

            def codegen(context, builder, signature, args):
                return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

            return sig, codegen

        return as_pointer

    _f64 = _pointer(types.float64)
    _i64 = _pointer(types.int64)

else:  # pragma: no cover
    forces = water = None


if AVAILABLE:
    def _symbol(sym: str) -> Any:
        """An intrinsic giving the address of the process's global ``sym``, set with
        ``llvmlite.binding.add_symbol``: the compiled code holds no address of its own,
        so it can be cached across processes."""
        from llvmlite import ir

        @intrinsic
        def address(typingctx):  # pragma: no cover
            def codegen(context, builder, signature, args):
                mod = builder.module
                gv = mod.globals.get(sym)
                if gv is None:
                    gv = ir.GlobalVariable(mod, ir.IntType(64), name=sym)
                    gv.linkage = "external"
                return builder.ptrtoint(gv, ir.IntType(64))

            return types.int64(), codegen

        return address

    _registry_address = _symbol("auvsim_hydro_registry")
    _times_address = _symbol("auvsim_hydro_times")
    _used_address = _symbol("auvsim_hydro_used")

    @cfunc(types.void(types.int64, types.int64), nopython=True, error_model="numpy",
           cache=True)
    def _passive(m: int, d: int) -> None:  # pragma: no cover - runs inside mj_step
        reg = carray(_i64(_registry_address()), (NSLOT, 10))
        times = carray(_f64(_times_address()), (NSLOT,))
        used = carray(_i64(_used_address()), (1,))[0]
        for i in range(used):
            if reg[i, 0] == d:
                if reg[i, 9] == 0:
                    return
                reg[i, 9] = 0
                P = carray(_f64(reg[i, 7]), (reg[i, 8],))
                forces(P, carray(_f64(reg[i, 1]), (7,)), carray(_f64(reg[i, 2]), (6,)),
                       carray(_f64(reg[i, 3]), (8,)), carray(_f64(reg[i, 5]), (3,)),
                       carray(_f64(reg[i, 6]), (3,)), times[i],
                       carray(_f64(reg[i, 4]), (6,)))
                return


def _install() -> None:
    global _CALLBACK
    with _LOCK:
        if _CALLBACK is None:
            _CALLBACK = _passive
            mujoco.set_mjcb_passive(_CALLBACK.ctypes)


def active() -> bool:
    """Whether MuJoCo's passive callback is this module's (someone may have replaced it)."""
    return _CALLBACK is not None and mujoco.get_mjcb_passive() is _CALLBACK.ctypes


def _release(slot: int, address: int) -> None:
    with _LOCK:
        if _REG[slot, _R_DATA] == address:
            _REG[slot, :] = 0


class Binding:
    """One ``MjData`` bound to the compiled forces of one parameter vector.

    ``arm(t)`` before each ``mj_step``: the callback then applies the forces once, for a
    step that starts at time ``t``. Released when the ``MjData`` is freed.
    """

    def __init__(self, data: mujoco.MjData, params: np.ndarray, qpos_adr: int, dof_adr: int,
                 act_adr: int, body_id: int, float_body: int) -> None:
        _install()
        self.params = np.ascontiguousarray(params, dtype=float)  # kept alive here
        address = int(data._address)
        row = [address,
               data.qpos.ctypes.data + 8 * qpos_adr,
               data.qvel.ctypes.data + 8 * dof_adr,
               data.act.ctypes.data + 8 * act_adr,
               data.qfrc_applied.ctypes.data + 8 * dof_adr,
               data.xfrc_applied.ctypes.data + 8 * 6 * body_id,
               data.xfrc_applied.ctypes.data + 8 * 6 * float_body,
               self.params.ctypes.data, len(self.params), 0]
        with _LOCK:
            n = int(_USED[0])
            slot = next((i for i in range(n) if _REG[i, _R_DATA] in (0, address)), n)
            if slot >= NSLOT:
                raise RuntimeError(f"more than {NSLOT} MjData bound to compiled "
                                   f"hydrodynamics at once")
            _REG[slot, :] = 0  # a reader never sees a half-written slot
            _REG[slot, 1:] = row[1:]
            _REG[slot, _R_DATA] = address
            _USED[0] = max(n, slot + 1)
        self.slot = slot
        self.address = address
        self._armed = _REG[slot, _R_ARMED : _R_ARMED + 1]
        self._time = _TIME[slot : slot + 1]
        weakref.finalize(data, _release, slot, address)

    @staticmethod
    def active() -> bool:
        """:func:`active`: the callback is installed and still MuJoCo's."""
        return active()

    def arm(self, t: float) -> None:
        """Apply the forces in the next physics step of the data, which starts at ``t``."""
        self._time[0] = t
        self._armed[0] = 1

    @property
    def bound(self) -> bool:
        """Whether the registry still holds this binding (False once the data was freed)."""
        return int(_REG[self.slot, _R_DATA]) == self.address
