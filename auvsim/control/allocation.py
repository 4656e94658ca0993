"""Thrust allocation: body wrench to thruster forces (runtime).

The pseudo-inverse of the 6x8 thruster matrix (Fossen 2011, eq. 11.2, tau = T u), then,
when a thruster would exceed its range (reverse 40 N, forward 50 N), the whole thrust
vector is scaled so that the most saturated one sits at its limit: the wrench keeps its
direction.

With a thruster curve (:class:`auvsim.thrusters.ThrusterCurve`, the T200 at the supply
voltage) each thrust is then commanded as a PWM through the curve's inverse, and the
allocation carries that PWM and the thrust it makes: the same thrust except in the
dead-band, where a small command is lost (or rounded up to the smallest thrust the ESC
makes). The limits are then the curve's thrust at 1100 and 1900 µs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from auvsim.thrusters import ThrusterCurve

__all__ = ["ThrustAllocation", "ThrustAllocator"]


@dataclass(frozen=True, eq=False)
class ThrustAllocation:
    """Thrusts (8,) in N, the wrench they make (6,), and the saturation scale (<= 1).

    ``pwm`` (8,) µs: the ESC commands, when the allocator has a thruster curve.
    """

    thrust: np.ndarray
    wrench: np.ndarray
    scale: float
    pwm: np.ndarray | None = None

    @property
    def saturated(self) -> bool:
        return self.scale < 1.0


class ThrustAllocator:
    """Body wrench ``[X, Y, Z, K, M, N]`` -> thruster forces, through ``B^+``.

    ``B`` is the 6 x n thruster configuration matrix (column i: the body force and
    moment about the center of gravity per newton of thruster i). The minimum-norm
    solution ``u = B^+ tau`` is exact when every thruster is within ``limits``
    (reverse, forward); otherwise ``u`` is scaled by the largest factor that brings all
    thrusters inside, which keeps the wrench's direction.
    """

    def __init__(self, B: np.ndarray, limits: tuple[float, float] = (-40.0, 50.0), *,
                 curve: ThrusterCurve | None = None) -> None:
        B = np.asarray(B, dtype=float)
        if B.ndim != 2 or B.shape[0] != 6 or not np.all(np.isfinite(B)):
            raise ValueError("the thruster matrix must be a finite 6 x n array")
        rank = np.linalg.matrix_rank(B)
        if rank < 6:
            raise ValueError(f"the thruster matrix has rank {rank}: the vehicle is not "
                             "fully actuated in 6 DOF")
        if curve is not None:
            limits = curve.limits
        lo, hi = float(limits[0]), float(limits[1])
        if not lo < 0.0 < hi:
            raise ValueError("thrust limits must be (reverse < 0, forward > 0)")
        self.B = B
        self.pinv = np.linalg.pinv(B)
        self.limits = (lo, hi)
        self.curve = curve

    def _scale(self, u: np.ndarray) -> np.ndarray:
        lo, hi = self.limits
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(u > hi, hi / u, np.where(u < lo, lo / u, 1.0))
        return np.min(r, axis=-1)

    def allocate(self, wrench: np.ndarray) -> ThrustAllocation:
        """Thrusts for one body wrench (6,)."""
        return ThrustAllocation(*self.solve(wrench))

    def solve(self, wrench: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, float, np.ndarray | None]:
        """:meth:`allocate` as a plain tuple ``(thrust, wrench, scale, pwm)`` (hot loops)."""
        w = wrench if type(wrench) is np.ndarray and wrench.shape == (6,) \
            and wrench.dtype == np.float64 else np.asarray(wrench, dtype=float).reshape(6)
        u = self.pinv @ w
        lo, hi = self.limits
        s = 1.0
        for ui in u.tolist():
            if ui > hi:
                s = min(s, hi / ui)
            elif ui < lo:
                s = min(s, lo / ui)
        if s < 1.0:
            u = u * s
        if self.curve is None:
            return u, self.B @ u, s, None
        pwm, u = self.curve.command(u)
        return u, self.B @ u, s, pwm

    def allocate_many(self, wrenches: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Thrusts (n, 8) and scales (n,) for a batch of wrenches (n, 6)."""
        W = np.asarray(wrenches, dtype=float).reshape(-1, 6)
        U = W @ self.pinv.T
        s = self._scale(U)
        return U * s[:, None], s

    def axis_limits(self) -> np.ndarray:
        """(6, 2): the most negative and positive wrench along each body axis alone."""
        out = np.empty((6, 2))
        for j in range(6):
            e = np.zeros(6)
            e[j] = 1.0
            _, s_pos = self.allocate_many(e * 1e6)
            _, s_neg = self.allocate_many(-e * 1e6)
            out[j] = (-1e6 * s_neg[0], 1e6 * s_pos[0])
        return out

