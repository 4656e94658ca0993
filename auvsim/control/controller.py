"""The runtime controller: guidance reference to eight thrust commands.

Four loops, surge, sway, heave and yaw, run at their own sample rate (50 Hz by default,
slower than the physics step) with the gains scheduled by a :class:`GainDesign`. Roll and
pitch are held by the allocation: it is asked for zero roll and pitch moment, so the
vertical thrusters cancel the moment of the horizontal ones (1.1 cm below the CG: surge
X pitches by M = -0.011 X otherwise) and the thrusters never tilt the vehicle; outside
disturbances of roll and pitch are left to the righting moment of the buoyancy (B * BG,
about 1.35 N m/rad).

No python-control here: the design is made offline (:mod:`auvsim.control.design`) and
only looked up at run time.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from auvcommon.current import CurrentField
from auvsim.control.allocation import ThrustAllocator
from auvsim.control.axes import AXIS_DOF, ControlParams, axis_models
from auvsim.control.pid import PID
from auvsim.frames import mat_to_yaw, quat_to_mat
from auvsim.guidance import GuidanceOutput, wrap_angle

if TYPE_CHECKING:
    from auvsim.control.design import GainDesign
    from auvsim.thrusters import ThrusterCurve

__all__ = ["ControlOutput", "Controller", "VehicleState"]


@functools.lru_cache(maxsize=1)
def _kernel_module() -> Any:
    """:mod:`auvsim.control.kernel` when numba compiles it here, else None (the Python
    path, the same bits, with one warning saying why)."""
    try:
        from auvsim.control import kernel
    except Exception as exc:  # a numba that cannot compile here: run the reference path
        warnings.warn(f"compiled control unavailable ({exc}); using the Python path",
                      RuntimeWarning, stacklevel=2)
        return None
    return kernel if kernel.AVAILABLE else None


def _net_buoyancy(params: Any) -> float:
    return float(getattr(params, "net_buoyancy", 0.0))


@dataclass(frozen=True, eq=False)
class VehicleState:
    """The vehicle's state as a free joint gives it.

    ``position`` (world, m), ``quaternion`` (w, x, y, z; body to world), ``velocity``
    (world, m/s) and ``angular_velocity`` (body frame, rad/s): MuJoCo's ``qpos`` and
    ``qvel`` layout of a free joint.
    """

    position: np.ndarray
    quaternion: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray

    @classmethod
    def from_qpos_qvel(cls, qpos: np.ndarray, qvel: np.ndarray) -> VehicleState:
        qpos = np.asarray(qpos, dtype=float)
        qvel = np.asarray(qvel, dtype=float)
        return cls(qpos[:3].copy(), qpos[3:7].copy(), qvel[:3].copy(), qvel[3:6].copy())

    # computed once per state and kept in the instance dict (a plain dict lookup: cheaper
    # per state than functools.cached_property, which takes a lock on Python 3.11)
    @property
    def rotation(self) -> np.ndarray:
        """Body-to-world rotation matrix."""
        R: np.ndarray | None = self.__dict__.get("_rotation")
        if R is None:
            R = self.__dict__["_rotation"] = quat_to_mat(np.asarray(self.quaternion,
                                                                    dtype=float))
        return R

    @property
    def yaw(self) -> float:
        """Heading (rad): the body x axis about world z, from world +x."""
        yaw: float | None = self.__dict__.get("_yaw")
        if yaw is None:
            yaw = self.__dict__["_yaw"] = mat_to_yaw(self.rotation)
        return yaw

    @property
    def yaw_rate(self) -> float:
        """Angular velocity about world z (rad/s)."""
        r: float | None = self.__dict__.get("_yaw_rate")
        if r is None:
            r = self.__dict__["_yaw_rate"] = float(self.rotation[2] @ self.angular_velocity)
        return r


@dataclass(frozen=True, eq=False)
class ControlOutput:
    """One control sample.

    ``thrust`` (8,) N, the actuator commands; ``wrench`` (6,) the body wrench asked for;
    ``applied`` (6,) the wrench the thrusts make (``scale`` times ``wrench``);
    ``axis_command`` (4,) surge, sway, heave force and yaw moment in the level frame
    (heading-aligned, z up) before saturation; ``schedule`` (4,) the speeds the gains
    were looked up at.
    """

    thrust: np.ndarray
    wrench: np.ndarray
    applied: np.ndarray
    scale: float
    axis_command: np.ndarray
    schedule: np.ndarray
    t: float

    @property
    def saturated(self) -> bool:
        return self.scale < 1.0


class Controller:
    """Guidance reference -> eight thrust commands, at its own sample rate.

    Position and velocity errors are formed in the world frame and turned into the level
    frame (heading-aligned, z up); the surge/sway integral is kept world-fixed (turned
    back as the heading changes) so the force that holds against a current survives a
    turn. Feed-forward: damping at the reference's through-water velocity, and the net
    buoyancy in heave. The level-frame command becomes a body wrench through the full
    attitude (roll and pitch moments zero), then thrusts through :class:`ThrustAllocator`;
    the applied wrench feeds the anti-windup.

    ``current`` is the water velocity the controller assumes (the flight's
    :class:`~auvcommon.current.CurrentField`); None assumes
    still water and leaves any current to the integrators. ``thrusters`` (the T200 curve at
    the supply voltage) makes the allocator command each thruster as a PWM through it.
    ``estimate_current`` learns the horizontal current on top of that from the force balance (see
    :meth:`_learn_current`), for a vehicle that is not told it. :meth:`update` may be called
    every physics step: it recomputes only when a sample is due and holds the last
    output in between (zero-order hold).

    ``compiled`` runs each sample as one call of :func:`auvsim.control.kernel.update`, the
    same arithmetic compiled (the same bits); the PID's integral and derivative filter then
    live in the kernel's state vector, and :attr:`last` is built from its output vector
    when read. A configuration the kernel does not cover (``estimate_current``, a current
    field of another class; see :func:`auvsim.control.kernel.pack`) keeps this Python path,
    the reference, as does a missing numba.
    """

    def __init__(self, params: ControlParams, thruster_matrix: np.ndarray, *,
                 design: GainDesign | None = None, current: CurrentField | None = None,
                 anti_windup: str = "back-calculation", schedule: bool = True,
                 estimate_current: bool = False, estimate_time_constant: float = 20.0,
                 thrusters: ThrusterCurve | None = None, compiled: bool = False) -> None:
        if not (math.isfinite(estimate_time_constant) and estimate_time_constant > 0):
            raise ValueError("estimate_time_constant must be a positive number of seconds")
        self.params = params
        self.estimate_current = bool(estimate_current)
        self.estimate_time_constant = float(estimate_time_constant)
        if design is None:  # the offline design (python-control), cached per input
            from auvsim.control.design import design_gains

            design = design_gains(params)
        self.design = design
        self.allocator = ThrustAllocator(thruster_matrix, params.thrust_limits,
                                         curve=thrusters)
        self.period = self.design.sample_time
        self.schedule = schedule
        self._current = current
        lim = self.allocator.axis_limits()[list(AXIS_DOF)]
        self.models = axis_models(params)
        self._dl = np.array([m.linear_damping for m in self.models])
        self._dq = np.array([m.quadratic_damping for m in self.models])
        self._buoy = _net_buoyancy(params)
        self._mass = [m.inertia for m in self.models[:2]]
        self._dl_f: list[float] = self._dl.tolist()
        self._dq_f: list[float] = self._dq.tolist()
        # a uniform field's velocity_at is the same three numbers everywhere, always
        self._water_fixed: list[float] | None = (
            current.velocity_at(np.zeros(3), 0.0).tolist()
            if type(current) is CurrentField and current.is_uniform else None)
        self.pid = PID(self.design.gains(np.zeros(4)), self.period, lower=lim[:, 0],
                       upper=lim[:, 1], anti_windup=anti_windup)
        #: the compiled sample's parameters (:mod:`auvsim.control.kernel`), None on the
        #: Python path (not asked for, numba missing, or a configuration it does not cover)
        self.kernel_params: np.ndarray | None = None
        self._kernel: Any = None
        if compiled:
            kernel = _kernel_module()
            packed = kernel.pack(self) if kernel is not None else None
            if packed is not None:
                self.kernel_params = packed
                self._state = np.zeros(kernel.NSTATE)
                self._out = np.zeros(kernel.NOUT)
                self._bind_kernel()
        self.reset()

    def _bind_kernel(self) -> None:
        """The compiled function, and the thrust as a view into the output vector."""
        kernel = _kernel_module()
        self._kernel = kernel.update
        self._outputs = kernel.outputs
        self._thrust = self._out[kernel.O_THRUST : kernel.O_THRUST + 8]

    def __getstate__(self) -> dict[str, Any]:
        """Pickled (or deep-copied) without the compiled function and the thrust view
        (pickle would copy the view on its own); :meth:`__setstate__` binds them again."""
        state = dict(self.__dict__)
        for name in ("_kernel", "_outputs", "_thrust"):
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._kernel = None
        if self.kernel_params is not None:
            self._bind_kernel()

    @property
    def compiled(self) -> bool:
        """Whether :meth:`update` runs the compiled sample (:mod:`auvsim.control.kernel`)."""
        return self._kernel is not None

    def reset(self) -> None:
        self.pid.reset()
        self._t_next: float | None = None
        self._yaw_prev: float | None = None
        self._v_prev: tuple[float, float] | None = None
        self._c_hat = [0.0, 0.0]
        self._last: ControlOutput | None = None
        self._t_out = math.nan  # the compiled path's last sample time (NaN: none yet)
        if self._kernel is not None:
            self._state[:] = 0.0

    @property
    def last(self) -> ControlOutput | None:
        """The latest sample (None before the first); on the compiled path built from
        the kernel's output vector when first read after a sample."""
        out = self._last
        if out is None and self._t_out == self._t_out:
            thrust, wrench, applied, scale, axis, sched = self._outputs(self._out.copy())
            out = self._last = ControlOutput(thrust, wrench, applied, scale, axis, sched,
                                             self._t_out)
        return out

    @property
    def current_estimate(self) -> np.ndarray:
        """The horizontal water velocity (world, m/s) learned on top of ``current``."""
        return np.array([self._c_hat[0], self._c_hat[1], 0.0])

    def _learn_current(self, c: float, s: float, applied: Sequence[float],
                       v: tuple[float, float], base: tuple[float, float]) -> None:
        """Low-pass the horizontal current that explains the applied force.

        In each level axis the hydrodynamic balance is ``F - M a = d_l x + d_q |x| x``
        with ``x`` the velocity through the water; inverting it for ``x`` from the
        applied force and the measured acceleration gives the current as ground velocity
        minus ``x``. The estimate is a first-order filter (``estimate_time_constant``)
        of that, so accelerations and thruster lag average out. Whatever is needed at
        the moment still comes from the integrators; the estimate moves the steady part
        into the damping feed-forward, which carries over to holds and turns.
        """
        vx, vy = v
        if self._v_prev is None:
            self._v_prev = v
            return
        ax, ay = ((vx - self._v_prev[0]) / self.period, (vy - self._v_prev[1]) / self.period)
        self._v_prev = v
        acc_l = (c * ax + s * ay, -s * ax + c * ay)
        vel_l = (c * vx + s * vy, -s * vx + c * vy)
        implied = []
        for i in range(2):
            f = float(applied[i]) - self._mass[i] * acc_l[i]
            dl, dq = float(self._dl[i]), float(self._dq[i])
            if dq > 0:
                x = (-dl + math.sqrt(dl * dl + 4.0 * dq * abs(f))) / (2.0 * dq)
            else:
                x = abs(f) / dl if dl > 0 else 0.0
            implied.append(vel_l[i] - math.copysign(x, f))
        cw = (c * implied[0] - s * implied[1] - base[0], s * implied[0] + c * implied[1] - base[1])
        k = min(self.period / self.estimate_time_constant, 1.0)
        self._c_hat[0] += k * (cw[0] - self._c_hat[0])
        self._c_hat[1] += k * (cw[1] - self._c_hat[1])

    def _water(self, position: np.ndarray, t: float) -> list[float]:
        c = self._current
        if c is None:
            return [0.0, 0.0, 0.0]
        if self._water_fixed is not None:
            return self._water_fixed
        return c.velocity_at(position, t).tolist()

    def update(self, t: float, state: VehicleState, ref: GuidanceOutput) -> ControlOutput:
        """Thrust commands at time ``t`` (s) for the reference ``ref``."""
        if self._kernel is not None:
            self._sample_compiled(t, state, ref)
            out = self.last
            assert out is not None
            return out
        if self._last is not None and self._t_next is not None and t < self._t_next - 1e-9:
            return self._last
        self._t_next = (t if self._t_next is None else self._t_next) + self.period
        if self._t_next <= t:
            self._t_next = t + self.period
        R = state.rotation
        yaw = state.yaw
        if self._yaw_prev is not None:
            self.pid.rotate_xy(wrap_angle(yaw - self._yaw_prev))
        self._yaw_prev = yaw
        c, s = math.cos(yaw), math.sin(yaw)
        px, py, pz = state.position.tolist()
        vx, vy, vz = state.velocity.tolist()
        rx, ry, rz = ref.position_ref.tolist()
        ux, uy, uz = ref.velocity_ref.tolist()
        bx, by, wz = self._water(state.position, t)
        wx, wy = bx + self._c_hat[0], by + self._c_hat[1]
        r = state.yaw_rate

        def level(x: float, y: float, z: float) -> tuple[float, float, float]:
            return (c * x + s * y, -s * x + c * y, z)  # Rz^T (x, y, z)

        e_l = level(rx - px, ry - py, rz - pz)
        ve_l = level(ux - vx, uy - vy, uz - vz)
        vr_l = level(ux - wx, uy - wy, uz - wz)  # reference through the water
        vm_l = level(vx - wx, vy - wy, vz - wz)  # measured through the water
        # per axis (surge, sway, heave, yaw), in floats: numpy's elementwise arithmetic
        yr_ref = float(ref.yaw_rate_ref)
        e = [*e_l, wrap_angle(ref.yaw_ref - yaw)]
        rate_e = [*ve_l, yr_ref - r]
        ref_speed = [*vr_l, yr_ref]
        meas_speed = [*vm_l, r]
        if self.schedule:  # np.minimum(|ref|, |meas|), NaN kept
            pairs = ((abs(x), abs(y)) for x, y in zip(ref_speed, meas_speed, strict=True))
            sched = [a if (a <= b or a != a) else b for a, b in pairs]
        else:
            sched = [0.0, 0.0, 0.0, 0.0]
        self.pid.schedule(*self.design.scheduled(sched))
        ff = [dl * x + dq * abs(x) * x
              for dl, dq, x in zip(self._dl_f, self._dq_f, ref_speed, strict=True)]
        ff[2] -= self._buoy
        u = self.pid.compute_floats(e, rate_e, ff)
        fx, fy, fz = u[0], u[1], u[2]
        force_b = (R.T @ np.array([c * fx - s * fy, s * fx + c * fy, fz])).tolist()
        # yaw moment about body z; roll and pitch are left to the righting moment
        wrench = np.array([force_b[0], force_b[1], force_b[2], 0.0, 0.0, u[3]])
        thrust, applied_w, scale, _ = self.allocator.solve(wrench)
        applied = [scale * x for x in u]
        self.pid.commit_floats(applied)
        if self.estimate_current:
            self._learn_current(c, s, applied, (vx, vy), (bx, by))
        out = self._last = ControlOutput(thrust, wrench, applied_w, scale, np.array(u),
                                         np.array(sched), float(t))
        return out

    def thrust_command(self, t: float, state: VehicleState, ref: GuidanceOutput) -> np.ndarray:
        """``update(t, state, ref).thrust`` (N, 8) for the flight loop, which copies it
        into the actuators at once: on the compiled path the kernel's own output, valid
        until the next update, without building the :class:`ControlOutput` (:attr:`last`
        still gives it)."""
        if self._kernel is None:
            return self.update(t, state, ref).thrust
        self._sample_compiled(t, state, ref)
        return self._thrust

    def _sample_compiled(self, t: float, state: VehicleState, ref: GuidanceOutput) -> None:
        """:meth:`update` through :func:`auvsim.control.kernel.update`: the hold, then one
        compiled call (the same bits) that leaves the sample in the output vector."""
        t_next = self._t_next
        if t_next is not None and t < t_next - 1e-9 and self._t_out == self._t_out:
            return
        t_next = (t if t_next is None else t_next) + self.period
        self._t_next = t_next if t_next > t else t + self.period
        self._kernel(self.kernel_params, self._state, self._out, float(t), state.position,
                     state.quaternion, state.velocity, state.angular_velocity,
                     ref.position_ref, ref.velocity_ref, float(ref.yaw_ref),
                     float(ref.yaw_rate_ref))
        self._t_out = float(t)
        self._last = None


