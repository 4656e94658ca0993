"""The whole flight loop compiled (numba): many control updates per Python call.

:func:`auvsim.flight.fly` is the reference loop. :func:`run` walks the same integer step
grid and, at each grid point, does what one iteration of ``fly`` does, through the
compiled twins the flight already holds, in the same order:

- kinematics and collision (``mj_kinematics``/``mj_collision`` through their C symbols
  in ``libmujoco``, as :mod:`auvsim.monitor_kernel` calls ``mj_geomDistance``);
- the monitor's observe + check (:func:`auvsim.monitor_kernel.observe`);
- with a turbulent current of a uniform profile, the water at the thruster sites that
  the monitor is given (:func:`auvsim.hydro_kernel.water`, as
  :meth:`~auvsim.disturbances.TurbulentCurrent.velocity_at`);
- with a navigation estimate, the state guidance and control see
  (:meth:`~auvsim.disturbances.NavigationEstimate.seen`, from the estimate's own arrays
  and block of normals);
- the guidance step (:func:`auvsim.guidance_kernel.step`, with the heading of
  ``VehicleState.yaw`` and the hold's speed as :meth:`~auvsim.guidance.Guidance.update`
  computes them), and in the turbulence of a uniform profile its capability check once a
  second (:func:`auvsim.guidance_kernel.capable`) where it passes and has nothing to
  reset;
- the controller's hold and sample (:func:`auvsim.control.kernel.update`) and the
  actuator write (with a thruster fault, :meth:`~auvsim.disturbances.ThrusterFault.apply`);
- the trajectory row (:func:`auvsim.monitor_kernel.record`, and the reference's
  ``pos_ref``);
- the physics steps to the next grid point (``mj_step`` through its C symbol, each armed
  for the compiled hydrodynamics exactly as :meth:`auvsim.hydro_kernel.Binding.arm`).

It returns to Python with a ``RET_*`` code whenever something rare happens, at a point
where the Python loop can finish that one event with its own code and go on (module
:mod:`auvsim.flight`, ``_FastLoop``): a monitor code (a contact at the update, a
negative clearance, a stop), a guidance code (the counters, a mode change, the
capability check), the guidance done or stalled, a row that needs Python (the arrays
full, the clearance of every obstacle), a contact after a physics step, the estimate's
normals used up, and every ``fv[F_EVERY]`` s of mission (the progress bar and the
wall-clock limit). So every flight is the
same bits as the per-update loop. ``nogil``: flights in threads run it in parallel.
"""

from __future__ import annotations

import ctypes
import math
from typing import Any

import numpy as np

from auvsim.disturbances import NavigationEstimate

try:  # numba is a dependency; the per-update loop stays the reference without it
    from llvmlite import binding as _llvm
    from llvmlite import ir
    from numba import carray, njit, types
    from numba.core import cgutils
    from numba.extending import intrinsic

    from auvsim import guidance_kernel, monitor_kernel
    from auvsim.control import kernel as control_kernel
    from auvsim.hydro_kernel import _f64, _i64, _pointer
    from auvsim.hydro_kernel import water as _water

    AVAILABLE = bool(monitor_kernel.AVAILABLE and control_kernel.AVAILABLE)
except ImportError:  # pragma: no cover - numba is installed with the project
    AVAILABLE = False

__all__ = ["AVAILABLE", "RET_CLEAR", "RET_CONTACT", "RET_GUIDANCE", "RET_MONITOR",
           "RET_NAV", "RET_PROGRESS", "RET_RECORD", "run"]

# return codes: where the Python loop takes over (auvsim.flight._FastLoop)
RET_PROGRESS, RET_MONITOR, RET_GUIDANCE, RET_RECORD, RET_CLEAR, RET_CONTACT, RET_NAV = range(
    1, 8)

# int vector iv (run's first argument)
(I_MODEL, I_DATA, I_TIME, I_NCON, I_QPOS, I_QVEL, I_CTRL, I_ARMED, I_HTIME, I_STEP,
 I_NCTRL, I_NREC, I_MODE, I_UPDATES, I_ROW, I_CODE, I_SAMPLES, I_NEXT, I_GS, I_HAS_G,
 I_NACT, I_NU, I_NAV, I_WATER, I_FAULT, I_CHECK, I_FAILING) = range(27)
NI = 27
# float vector fv
F_CDT, F_SHOWN, F_TNEXT, F_TOUT, F_PERIOD, F_STALL, F_FSCALE, F_FSTART, F_EVERY = range(9)
NF = 9
# the navigation estimate's arrays: their layout is NavigationEstimate's own
_NP_SIGMA, _NP_RATE, _NP_DRIFT, _NP_HEADING, _NP_T0 = (
    NavigationEstimate.P_SIGMA, NavigationEstimate.P_RATE, NavigationEstimate.P_DRIFT,
    NavigationEstimate.P_HEADING, NavigationEstimate.P_T0)
_NS_NEXT, _NS_FIX, _NS_HAS_T, _NS_T_LAST, _NS_EX, _NS_EY = (
    NavigationEstimate.S_NEXT, NavigationEstimate.S_FIX, NavigationEstimate.S_HAS_T,
    NavigationEstimate.S_T_LAST, NavigationEstimate.S_EX, NavigationEstimate.S_EY)

_HOLD = 1.0  # GuidanceMode.HOLD
_DONE = 2  # GuidanceMode.DONE

if AVAILABLE:
    try:
        for _name in ("mj_step", "mj_kinematics", "mj_collision"):
            _llvm.add_symbol(_name, ctypes.cast(getattr(monitor_kernel._LIB, _name),
                                                ctypes.c_void_p).value)
    except AttributeError:  # pragma: no cover - another MuJoCo build
        AVAILABLE = False

if AVAILABLE:
    _i32 = _pointer(types.int32)

    def _mj_call(sym: str) -> Any:
        """An intrinsic calling MuJoCo's ``void sym(const mjModel*, mjData*)`` on int64
        addresses (the symbol resolved by name: the compiled code caches across
        processes)."""
        @intrinsic
        def call(typingctx, m, d):  # pragma: no cover
            sig = types.void(types.int64, types.int64)

            def codegen(context, builder, signature, args):
                i8p = ir.IntType(8).as_pointer()
                fn = cgutils.get_or_insert_function(
                    builder.module, ir.FunctionType(ir.VoidType(), [i8p, i8p]), sym)
                builder.call(fn, [builder.inttoptr(args[0], i8p),
                                  builder.inttoptr(args[1], i8p)])
                return context.get_dummy_value()

            return sig, codegen

        return call

    _mj_step = _mj_call("mj_step")
    _mj_kinematics = _mj_call("mj_kinematics")
    _mj_collision = _mj_call("mj_collision")

    _observe = monitor_kernel.observe
    _record = monitor_kernel.record
    _gstep = guidance_kernel.step
    _cupdate = control_kernel.update
    _rotation = control_kernel.rotation
    _G_MODE, _G_NSTATE = guidance_kernel.S_MODE, guidance_kernel.NSTATE
    _CODE_CHECK = guidance_kernel.CODE_CHECK
    _capable = guidance_kernel.capable

    @njit(cache=True, nogil=True, error_model="numpy")
    def _seen(nP: np.ndarray, nS: np.ndarray, nZ: np.ndarray, t: float, pos: np.ndarray,
              quat: np.ndarray, yaw0: float, pe: np.ndarray,
              qe: np.ndarray) -> None:  # pragma: no cover - compiled
        """:meth:`auvsim.disturbances.NavigationEstimate.seen` of the true ``pos`` and
        ``quat`` (heading ``yaw0``, as ``quat_to_yaw`` gives it) into ``pe``, ``qe``: the
        same normals and state, the same arithmetic."""
        k = int(nS[_NS_NEXT])
        nx, ny, nh = nZ[k], nZ[k + 1], nZ[k + 2]
        ex, ey = nS[_NS_EX], nS[_NS_EY]
        j = math.floor((t - nP[_NP_T0]) * nP[_NP_RATE] + 1e-9)
        if j > nS[_NS_FIX]:
            nS[_NS_FIX] = j
            ex, ey = nP[_NP_SIGMA] * nx, nP[_NP_SIGMA] * ny
        elif nS[_NS_HAS_T] != 0.0 and t > nS[_NS_T_LAST]:
            w = nP[_NP_DRIFT] * math.sqrt(t - nS[_NS_T_LAST])
            ex += w * nx
            ey += w * ny
        nS[_NS_NEXT], nS[_NS_HAS_T], nS[_NS_T_LAST] = k + 3, 1.0, t
        nS[_NS_EX], nS[_NS_EY] = ex, ey
        pe[0], pe[1], pe[2] = pos[0] + ex, pos[1] + ey, pos[2]
        delta = (yaw0 + nP[_NP_HEADING] * nh) - yaw0  # auvsim.disturbances.yawed
        c, s = math.cos(0.5 * delta), math.sin(0.5 * delta)
        w0, x0, y0, z0 = quat[0], quat[1], quat[2], quat[3]
        qe[0], qe[1] = c * w0 - s * z0, c * x0 - s * y0
        qe[2], qe[3] = c * y0 + s * x0, c * z0 + s * w0

    @njit(cache=True, nogil=True, error_model="numpy")
    def run(iv: np.ndarray, fv: np.ndarray, mN: np.ndarray, mF: np.ndarray, gA: np.ndarray,
            cP: np.ndarray, cS: np.ndarray, cO: np.ndarray, R: np.ndarray,
            acts: np.ndarray, hP: np.ndarray, nP: np.ndarray, nS: np.ndarray,
            nZ: np.ndarray, nE: np.ndarray, cC: np.ndarray) -> int:  # pragma: no cover
        """Fly from grid step ``iv[I_STEP]`` until the next ``RET_*`` event (module
        docstring); the loop's counters stay in ``iv`` and ``fv``. ``hP``: the
        hydrodynamics' parameters (the water the monitor is given, at ``iv[I_WATER]``
        of ``mF`` when that is not -1); ``nP``, ``nS``, ``nZ``: the navigation estimate's
        parameters, state and normals (with ``iv[I_NAV]``), ``nE`` the estimate seen
        (position, quaternion); ``iv[I_FAULT]``: the faulty thruster (-1: none); ``cC``:
        the guidance's capability vector (with ``iv[I_CHECK]``: the capability check of
        the turbulence of a uniform profile, in the water of ``hP``)."""
        m, d = iv[I_MODEL], iv[I_DATA]
        tm = carray(_f64(iv[I_TIME]), (1,))
        ncon = carray(_i32(iv[I_NCON]), (1,))
        pos = carray(_f64(iv[I_QPOS]), (3,))
        quat = carray(_f64(iv[I_QPOS] + 24), (4,))
        vel = carray(_f64(iv[I_QVEL]), (3,))
        omega = carray(_f64(iv[I_QVEL] + 24), (3,))
        nact = iv[I_NACT]
        ctrl = carray(_f64(iv[I_CTRL]), (iv[I_NU],))
        armed = carray(_i64(iv[I_ARMED]), (1,))
        htime = carray(_f64(iv[I_HTIME]), (1,))
        S = iv[I_GS]
        o = S + _G_NSTATE
        Rm = np.empty((3, 3))
        v = np.empty(3)
        pref, vref = np.empty(3), np.empty(3)  # contiguous: the controller's own signature
        n_ctrl, n_rec = iv[I_NCTRL], iv[I_NREC]
        nav, wat, fault = iv[I_NAV] != 0, iv[I_WATER], iv[I_FAULT]
        pe, qe = nE[0:3], nE[3:7]
        step = iv[I_STEP]
        while True:
            at_ctrl = step % n_ctrl == 0
            at_rec = step % n_rec == 0
            if at_ctrl:
                if nav and nS[_NS_NEXT] + 3.0 > nZ.shape[0]:
                    iv[I_STEP] = step  # the next normals: NavigationEstimate.refill
                    return RET_NAV
                if step > 0:
                    _mj_kinematics(m, d)
                    _mj_collision(m, d)
                t = tm[0]
                if wat >= 0:  # TurbulentCurrent.velocity_at at each site: mean + turbulence
                    wx, wy, wz = _water(hP, pos[2], t)
                    for i in range(nact):
                        mF[wat + 3 * i], mF[wat + 3 * i + 1], mF[wat + 3 * i + 2] = wx, wy, wz
                code = _observe(mN, mF, t, fv[F_CDT] if step > 0 else 0.0, 1)
                if code != 0 or ncon[0] != 0:
                    iv[I_STEP], iv[I_CODE] = step, code
                    return RET_MONITOR
                # Guidance.update: the hold's speed over ground, VehicleState.yaw
                vnorm = 0.0
                if gA[S + _G_MODE] == _HOLD:
                    v[0], v[1], v[2] = vel[0], vel[1], vel[2]
                    vnorm = math.sqrt(np.dot(v, v))
                _rotation(quat, Rm)
                yaw = math.atan2(Rm[1, 0], Rm[0, 0])
                gp, gq = pos, quat
                if nav:  # NavigationEstimate.seen: guidance and control see the estimate
                    _seen(nP, nS, nZ, t, pos, quat, yaw, pe, qe)
                    _rotation(qe, Rm)
                    yaw = math.atan2(Rm[1, 0], Rm[0, 0])
                    gp, gq = pe, qe
                gcode = _gstep(gA, t, gp, vnorm, yaw)
                if gcode == _CODE_CHECK and iv[I_CHECK] != 0 and iv[I_FAILING] == 0:
                    # Guidance._check_capability, where it passes with nothing to reset
                    cx, cy, cz = _water(hP, 0.0, t)
                    if _capable(cC, gA, gA[o + 11], cx, cy, cz):
                        gcode = 0
                mode = int(gA[o + 8])
                iv[I_MODE], iv[I_HAS_G] = mode, 1
                if gcode != 0 or mode == _DONE or gA[o + 15] >= fv[F_STALL]:
                    iv[I_STEP], iv[I_CODE] = step, gcode
                    return RET_GUIDANCE
                # Controller.thrust_command: the hold, then one sample
                t_next = fv[F_TNEXT]  # NaN: None
                if not (t_next == t_next and t < t_next - 1e-9 and fv[F_TOUT] == fv[F_TOUT]):
                    t_next = (t if t_next != t_next else t_next) + fv[F_PERIOD]
                    fv[F_TNEXT] = t_next if t_next > t else t + fv[F_PERIOD]
                    for i in range(3):
                        pref[i], vref[i] = gA[o + i], gA[o + 3 + i]
                    _cupdate(cP, cS, cO, t, gp, gq, vel, omega, pref, vref, gA[o + 6],
                             gA[o + 7])
                    fv[F_TOUT] = t
                    iv[I_SAMPLES] += 1
                for i in range(nact):
                    ctrl[acts[i]] = cO[i]
                if fault >= 0 and t >= fv[F_FSTART]:  # ThrusterFault.apply
                    ctrl[acts[fault]] = cO[fault] * fv[F_FSCALE]
                iv[I_UPDATES] += 1
            elif at_rec:
                _mj_kinematics(m, d)
                _mj_collision(m, d)
            if at_rec:
                n = iv[I_ROW]
                if n >= R[0]:
                    iv[I_STEP] = step
                    return RET_RECORD
                g = iv[I_HAS_G] != 0
                py = _record(mN, mF, R, n, tm[0], int(gA[o + 9]) if g else -1, iv[I_MODE])
                if g:
                    col = carray(_f64(R[22]), ((n + 1) * 3,))
                    col[3 * n], col[3 * n + 1], col[3 * n + 2] = gA[o], gA[o + 1], gA[o + 2]
                iv[I_ROW] = n + 1
                if py:
                    iv[I_STEP] = step
                    return RET_CLEAR
            a = (step // n_ctrl + 1) * n_ctrl
            b = (step // n_rec + 1) * n_rec
            nxt = a if a < b else b
            while step < nxt:
                htime[0] = tm[0]  # Binding.arm(data.time)
                armed[0] = 1
                _mj_step(m, d)
                step += 1
                if ncon[0] != 0:
                    iv[I_STEP], iv[I_NEXT] = step, nxt
                    return RET_CONTACT
            if tm[0] - fv[F_SHOWN] >= fv[F_EVERY]:
                iv[I_STEP] = step
                return RET_PROGRESS

else:  # pragma: no cover
    run = None
