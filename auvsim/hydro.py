"""Hydrodynamics of the vehicle: Fossen damping relative to the current, added mass, surface.

MuJoCo applies the rigid-body dynamics, gravity, the buoyancy (the float body's
``gravcomp`` at the center of buoyancy, which gives the righting moment) and the
thrusters. This module adds what MuJoCo's fluid models do not give (DESIGN.md §7), in
Fossen's 6-DOF model (Fossen 2011) with the velocity relative to the current:

    (M_RB + M_A) nu_dot + C_RB(nu) nu + [C_A(nu_r) nu_r] + D(nu_r) nu_r + g(eta) = tau

- **Added mass** M_A (diagonal in the body frame, von Benzon et al. 2022), exact at every
  attitude. The free joint's rotational dofs are body-frame: their armature carries
  K_pdot, M_qdot, N_rdot. Its linear dofs are world-frame, where only an isotropic mass is
  attitude-independent: their armature is ``a_iso = min(X_udot, Y_vdot, Z_wdot)``
  (:func:`auvsim.vehicle.armature_for`). The anisotropic remainder is exact without a
  lag: MuJoCo then gives ``(m + a_iso) a = F`` for the whole linear force F on the
  vehicle, and the body-frame dynamics want ``(m + A_i) a_i = F_i`` in each body axis,
  so this module adds ``F_i (a_iso - A_i) / (m + A_i)`` along each body axis, with F the
  sum of what acts on the vehicle this step: thrust (the actuators' activations), weight
  and buoyancy, the push from outside (``xfrc_applied``) and the forces below. Contact
  forces are not in F (they are solved inside the step): against an obstacle the
  vehicle weighs ``m + a_iso`` in every direction. docs/results/added_mass/ measures it:
  the world-frame armature this replaces was 14.7 % off in body-z acceleration at 30 deg
  of roll and 9.5 % off in surge at 30 deg of pitch; now 0.06 % at most.
- **Added-mass Coriolis and centripetal terms** C_A(nu_r) nu_r (Kirchhoff's equations),
  including the Munk moment, less what the integration above already implies
  (``(M_RB + M_A)(v_dot + w x v)`` in the linear rows, ``w x (I w)`` in the rotational
  ones): **off by default**
  (``coriolis=False``). With von Benzon's diagonal added mass the potential-flow Munk
  moment (Z_wdot - X_udot) u w makes pitch diverge in surge above
  u = sqrt(B BG / (Z_wdot - X_udot)) = 0.33 m/s, which the real vehicle does not show
  (separated flow around a bluff frame); the published steady speeds are reproduced
  without it. ``coriolis=True`` turns them on for studies.
- **Damping** D(nu_r) nu_r = (D_l + D_q |nu_r|) nu_r, diagonal, on the velocity relative
  to the water nu_r = nu - nu_c: the current is irrotational, so only the linear
  velocity is relative.
- **Current**: the flight's one :class:`auvcommon.current.CurrentField`, uniform or a
  depth profile, evaluated at the vehicle's depth every step.
- **Surface**: when the hull breaks the surface, buoyancy and damping scale with the
  submerged fraction of the hull height (a box-shaped hull's waterplane; added mass is
  left whole, an approximation that matters only at the surface); thrusters out of the
  water lose the same fraction of their thrust.

The forces go into ``data.qfrc_applied`` of the vehicle's six dofs (world-frame force at
the CG, body-frame moment), which this module owns; push the vehicle from outside with
``data.xfrc_applied``. :meth:`Hydrodynamics.step` advances the physics with them, every
step. :meth:`Hydrodynamics._generalized` is the reference, in plain float arithmetic; by
default (``compiled=True``) the same arithmetic compiled with numba
(:mod:`auvsim.hydro_kernel`) runs inside each ``mj_step`` from MuJoCo's passive callback,
so no Python runs between physics steps and the forces are the same bits (tested; the
Coriolis option and unknown time-varying fields keep the Python path).
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from typing import Any

import mujoco
import numpy as np

from auvcommon.current import CurrentField
from auvsim.vehicle import VehicleParams, armature_for, thruster_matrix, vehicle_names

__all__ = ["Hydrodynamics"]


@functools.lru_cache(maxsize=1)
def _kernel_module() -> Any:
    """:mod:`auvsim.hydro_kernel` when numba compiled it here, else None (the Python path,
    the same bits, with one warning saying why)."""
    try:
        from auvsim import hydro_kernel
    except Exception as exc:  # a numba that cannot compile here: run the reference path
        warnings.warn(f"compiled hydrodynamics unavailable ({exc}); using the Python path",
                      RuntimeWarning, stacklevel=3)
        return None
    return hydro_kernel if hydro_kernel.AVAILABLE else None


class Hydrodynamics:
    """Applies the vehicle's hydrodynamic forces every physics step.

    ``model`` must contain the vehicle (``bluerov2`` or ``<prefix>/bluerov2``);
    ``body_id`` is that body (checked), ``params`` its :class:`VehicleParams` (read
    from the model when ``None``), ``current`` the water current (still water when
    ``None``). The free joint's armature is set from the added mass (idempotent).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        body_id: int | None = None,
        params: VehicleParams | None = None,
        current: CurrentField | None = None,
        *,
        coriolis: bool = False,
        compiled: bool = True,
    ) -> None:
        names = vehicle_names(model)
        if body_id is not None and int(body_id) != names.body:
            raise ValueError(
                f"body {body_id} is not the vehicle body ({names.body}, "
                f"{mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, names.body)!r})"
            )
        self.model = model
        self.body_id = names.body
        self.params = params if params is not None else VehicleParams.from_model(model)
        self.current = current if current is not None else CurrentField.still()
        self.coriolis = bool(coriolis)
        #: forces from the compiled kernel inside mj_step (auvsim.hydro_kernel) where it
        #: covers the case; False: the Python reference path
        self.compiled = bool(compiled)
        self._qa = names.qpos_adr
        self._da = names.dof_adr

        p = self.params
        arm = armature_for(p.added_mass)
        model.dof_armature[self._da : self._da + 6] = arm
        self.armature = arm
        a = [float(x) for x in p.added_mass]
        self._a = a
        # the linear remainder as a scaling of the body-frame force (module docstring)
        m = float(p.mass)
        self._k = tuple((float(arm[i]) - a[i]) / (m + a[i]) for i in range(3))
        self._net_weight = float(p.buoyancy) - float(p.weight)  # N, up, when submerged
        self._float = names.float_body
        self._dl = [float(x) for x in p.linear_damping]
        self._dq = [float(x) for x in p.quadratic_damping]
        self._cob = [float(x) for x in p.cob]
        self._buoyancy = float(p.buoyancy)
        self._half_h = 0.5 * float(p.hull_size[2])
        c = self.current
        self._cv = [float(x) for x in c.velocity]
        self._surface = float(c.surface_z)
        self._uniform = c.is_uniform
        self._steady = c.is_steady  # a time-varying field is evaluated at data.time
        acts = names.thruster_actuators
        adr = [int(model.actuator_actadr[i]) for i in acts]
        if adr != list(range(adr[0], adr[0] + 8)):
            raise ValueError("the thrusters' activation states must be contiguous")
        self._act_adr = adr[0]
        self._tcols = [tuple(float(x) for x in col) for col in thruster_matrix(model).T]
        self._tlin = [col[:3] for col in self._tcols]
        self._bound: tuple[mujoco.MjData, tuple[np.ndarray, ...], Any] | None = None

    # ------------------------------------------------------------------------------
    def water_velocity(self, z: float) -> np.ndarray:
        """Current velocity (m/s, world frame) at height ``z``."""
        f = self.current.factor(float(z))
        return np.array([f * v for v in self._cv])

    def submerged_fraction(self, data: mujoco.MjData) -> float:
        """Fraction of the hull height below the surface (1 when fully submerged)."""
        q = data.qpos[self._qa : self._qa + 7].tolist()
        return self._fraction(q)

    def _fraction(self, q: list[float]) -> float:
        _, _, z, w, x, y, zq = q
        cx, cy, cz = self._cob
        zc = z + 2.0 * (x * zq - w * y) * cx + 2.0 * (y * zq + w * x) * cy \
            + (1.0 - 2.0 * (x * x + y * y)) * cz
        bottom = zc - self._half_h
        if bottom + 2.0 * self._half_h <= self._surface:
            return 1.0
        f = (self._surface - bottom) / (2.0 * self._half_h)
        return 0.0 if f < 0.0 else (1.0 if f > 1.0 else f)

    def _generalized(
        self, q: list[float], v: list[float], act: list[float], ext: list[float],
        data: mujoco.MjData, added_mass: bool = True,
    ) -> tuple:
        """The six generalized forces: world-frame force at the CG, body-frame moment.

        ``act``: the eight thrusters' activations (their force this step); ``ext``: the
        world force pushed on the vehicle from outside (``xfrc_applied``). Without
        ``added_mass`` the body-frame added-mass scaling is left out (the wrench alone).
        """
        _, _, z, w, x, y, zq = q
        vx, vy, vz, p, qr, r = v
        # rotation body -> world (columns: body axes in world)
        xx, yy, zz = x * x, y * y, zq * zq
        xy, xz, yz = x * y, x * zq, y * zq
        wx, wy, wz = w * x, w * y, w * zq
        r00, r01, r02 = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
        r10, r11, r12 = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
        r20, r21, r22 = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
        # velocity relative to the water, body frame
        cvx, cvy, cvz = self._cv
        if not self._steady:
            cvx, cvy, cvz = self.current.velocity_xyz(z, data.time)
        elif not self._uniform:
            f = self.current.factor(z)
            cvx, cvy, cvz = f * cvx, f * cvy, f * cvz
        ux, uy, uz = vx - cvx, vy - cvy, vz - cvz
        u = r00 * ux + r10 * uy + r20 * uz
        sv = r01 * ux + r11 * uy + r21 * uz
        wv = r02 * ux + r12 * uy + r22 * uz
        # damping D(nu_r) nu_r, diagonal
        dl, dq = self._dl, self._dq
        X = -(dl[0] + dq[0] * abs(u)) * u
        Y = -(dl[1] + dq[1] * abs(sv)) * sv
        Z = -(dl[2] + dq[2] * abs(wv)) * wv
        K = -(dl[3] + dq[3] * abs(p)) * p
        M = -(dl[4] + dq[4] * abs(qr)) * qr
        N = -(dl[5] + dq[5] * abs(r)) * r
        # submerged fraction (fast path when the hull is below the surface)
        frac = 1.0
        zc = z + r20 * self._cob[0] + r21 * self._cob[1] + r22 * self._cob[2]
        if zc + self._half_h > self._surface:
            frac = self._fraction(q)
            X, Y, Z, K, M, N = (frac * X, frac * Y, frac * Z, frac * K, frac * M, frac * N)
        if self.coriolis:
            a1, a2, a3, a4, a5, a6 = self._a
            # F = M_A (w x v_r) - w x (M_A v_r): C_A's linear rows less what the scaled
            # integration implies, (M_RB + M_A)(v_dot + w x v)
            X += (a1 - a3) * qr * wv + (a2 - a1) * r * sv
            Y += (a2 - a1) * r * u + (a3 - a2) * p * wv
            Z += (a3 - a2) * p * sv + (a1 - a3) * qr * u
            # T = -w x (M_A,rot w) - v_r x (M_A,lin v_r)   (incl. the Munk moment)
            K += -(a6 - a5) * qr * r - (a3 - a2) * sv * wv
            M += -(a4 - a6) * r * p - (a1 - a3) * u * wv
            N += -(a5 - a4) * p * qr - (a2 - a1) * u * sv
        if frac < 1.0:
            # thrusters out of the water push nothing: take back (1 - frac) of their wrench
            lost = frac - 1.0
            for i, col in enumerate(self._tcols):
                t = lost * act[i]
                X += t * col[0]
                Y += t * col[1]
                Z += t * col[2]
                K += t * col[3]
                M += t * col[4]
                N += t * col[5]
        # the body-frame added mass: scale the whole linear force on the vehicle (thrust,
        # weight and buoyancy, the push from outside, the forces above) per body axis
        dB = 0.0 if frac == 1.0 else -(1.0 - frac) * self._buoyancy
        if added_mass:
            tx = ty = tz = 0.0
            for ai, (cx, cy, cz) in zip(act, self._tlin, strict=True):
                tx += ai * cx
                ty += ai * cy
                tz += ai * cz
            ex, ey, ez = ext
            ez += self._net_weight + dB
            kx, ky, kz = self._k
            X += kx * (X + tx + r00 * ex + r10 * ey + r20 * ez)
            Y += ky * (Y + ty + r01 * ex + r11 * ey + r21 * ez)
            Z += kz * (Z + tz + r02 * ex + r12 * ey + r22 * ez)
        # to world frame (force), body frame (moment)
        Fx = r00 * X + r01 * Y + r02 * Z
        Fy = r10 * X + r11 * Y + r12 * Z
        Fz = r20 * X + r21 * Y + r22 * Z
        if frac < 1.0:
            # buoyancy lost above the surface, at the center of buoyancy
            Fz += dB
            bx, by, bz = r20 * dB, r21 * dB, r22 * dB  # the world force in body axes
            cx, cy, cz = self._cob
            K += cy * bz - cz * by
            M += cz * bx - cx * bz
            N += cx * by - cy * bx
        return Fx, Fy, Fz, K, M, N

    # ------------------------------------------------------------------------------
    def generalized_force(self, data: mujoco.MjData) -> np.ndarray:
        """(6,) what :meth:`apply` writes: world-frame force at the CG, body-frame moment."""
        return np.array(self._generalized(*self._inputs(data), data))

    def wrench(self, data: mujoco.MjData) -> np.ndarray:
        """(6,) hydrodynamic wrench in the body frame ``[X, Y, Z, K, M, N]`` (about the CG):
        damping, the Coriolis terms when on and the surface, without the added-mass scaling."""
        g = self._generalized(*self._inputs(data), data, added_mass=False)
        flat = np.zeros(9)
        mujoco.mju_quat2Mat(flat, data.qpos[self._qa + 3 : self._qa + 7])
        R = flat.reshape(3, 3)
        return np.concatenate([R.T @ np.array(g[:3]), g[3:]])

    def relative_velocity(self, data: mujoco.MjData) -> np.ndarray:
        """(6,) nu_r: body-frame velocity relative to the water, then angular velocity."""
        qa, da = self._qa, self._da
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, data.qpos[qa + 3 : qa + 7])
        vw = data.qvel[da : da + 3] - self.water_velocity(float(data.qpos[qa + 2]))
        return np.concatenate([R.reshape(3, 3).T @ vw, data.qvel[da + 3 : da + 6]])

    def apply(self, data: mujoco.MjData) -> None:
        """Write the hydrodynamic forces for the current state into ``qfrc_applied``."""
        da = self._da
        data.qfrc_applied[da : da + 6] = self._generalized(*self._inputs(data), data)

    def _inputs(self, data: mujoco.MjData
                ) -> tuple[list[float], list[float], list[float], list[float]]:
        qa, da, aa = self._qa, self._da, self._act_adr
        ext = data.xfrc_applied[self.body_id, :3] + data.xfrc_applied[self._float, :3]
        return (data.qpos[qa : qa + 7].tolist(), data.qvel[da : da + 6].tolist(),
                data.act[aa : aa + 8].tolist(), ext.tolist())

    def _views(self, data: mujoco.MjData) -> tuple[tuple[np.ndarray, ...], Any]:
        """The slices of ``data`` that :meth:`step` reads and writes (made once per data:
        views into MjData stay valid across steps) and the data's compiled binding (None
        on the Python path)."""
        bound = self._bound
        if bound is not None and bound[0] is data:
            return bound[1], bound[2]
        qa, da, aa = self._qa, self._da, self._act_adr
        views = (data.qpos[qa : qa + 7], data.qvel[da : da + 6], data.act[aa : aa + 8],
                 data.qfrc_applied[da : da + 6], data.xfrc_applied[self.body_id, :3],
                 data.xfrc_applied[self._float, :3])
        binding = None
        if self.compiled:
            hydro_kernel = _kernel_module()
            params = hydro_kernel.pack(self) if hydro_kernel is not None else None
            if params is not None:
                binding = hydro_kernel.Binding(data, params, qa, da, aa, self.body_id,
                                               self._float)
        self._bound = (data, views, binding)
        return views, binding

    def step(self, data: mujoco.MjData, n: int = 1,
             on_contact: Callable[[mujoco.MjData, float], object] | None = None) -> None:
        """Advance ``n`` physics steps, applying the hydrodynamic forces before each one.

        ``on_contact(data, t)`` is called after every step that ends with a contact
        (``data.ncon > 0``), with ``t`` the time the step started: no contact goes unseen.
        With :attr:`compiled` the forces come from :mod:`auvsim.hydro_kernel` inside each
        ``mj_step`` (the same bits), else from :meth:`_generalized` before it.
        """
        m = self.model
        (qpos, qvel, act, qfrc, xb, xf), binding = self._views(data)
        mj_step = mujoco.mj_step
        dt = m.opt.timestep
        if binding is not None and binding.active():
            arm = binding.arm
            for _ in range(n):
                arm(data.time)
                mj_step(m, data)
                if on_contact is not None and data.ncon:
                    on_contact(data, data.time - dt)
            return
        ext = (xb + xf).tolist()  # nothing else writes it during these steps
        gen = self._generalized
        for _ in range(n):
            qfrc[:] = gen(qpos.tolist(), qvel.tolist(), act.tolist(), ext, data)
            mj_step(m, data)
            if on_contact is not None and data.ncon:
                on_contact(data, data.time - dt)

    def __repr__(self) -> str:
        c = self.current
        return (
            f"Hydrodynamics(body={self.body_id}, current={list(c.velocity)} m/s "
            f"{c.profile}, coriolis={self.coriolis})"
        )
