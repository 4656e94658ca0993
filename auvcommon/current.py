"""The water current: one field, ``velocity_at(position, t)``, for the whole flight.

Hydrodynamics, guidance, control and the monitor all ask this object for the water
velocity; none evaluates a profile of its own. The scenario's ``[current]`` table
(DESIGN.md §3) parses into a :class:`CurrentField`; a uniform override
(``auvsim simulate --current VX VY VZ``) is :meth:`CurrentField.uniform`.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["PROFILES", "CurrentField"]

PROFILES = ("uniform", "power-law", "table")


@dataclass(frozen=True, eq=False)
class CurrentField:
    """Water velocity (m/s, world frame): a surface velocity, optionally shaped with depth.

    ``profile`` is ``"uniform"`` (the velocity everywhere), ``"power-law"`` (the
    velocity at the surface, decaying towards the seabed as
    ``((z - z_bed) / (z_surface - z_bed)) ** exponent``, the 1/7 law of tidal boundary
    layers by default) or ``"table"`` (the velocity scaled by ``factors`` linearly
    interpolated over ``depths``, metres below the surface, increasing). The field is
    steady: ``t`` is accepted everywhere so that time-varying fields share the call.
    """

    velocity: np.ndarray
    profile: str = "uniform"
    exponent: float = 1.0 / 7.0
    depths: tuple[float, ...] = ()
    factors: tuple[float, ...] = ()
    seabed_z: float = -50.0
    surface_z: float = 0.0

    @classmethod
    def uniform(cls, velocity: ArrayLike, *, seabed_z: float = -50.0,
                surface_z: float = 0.0) -> CurrentField:
        """A uniform current ``velocity`` (3 finite numbers, m/s)."""
        v = np.array(velocity, dtype=float).reshape(3)
        if not np.all(np.isfinite(v)):
            raise ValueError("the current must be three finite numbers (m/s)")
        v.setflags(write=False)
        return cls(v, seabed_z=float(seabed_z), surface_z=float(surface_z))

    @classmethod
    def still(cls) -> CurrentField:
        """No current."""
        return cls.uniform((0.0, 0.0, 0.0))

    @property
    def is_still(self) -> bool:
        return not np.any(self.velocity)

    @property
    def is_steady(self) -> bool:
        """True: this field does not change in time (the envelope's turbulence does)."""
        return True

    @property
    def is_uniform(self) -> bool:
        """The same velocity at every depth (and time)."""
        return self.profile == "uniform"

    def factor_at(self, z: np.ndarray | float) -> np.ndarray:
        """Scale factor of the surface velocity at height(s) ``z`` (world z, up)."""
        z = np.asarray(z, dtype=float)
        if self.profile == "uniform":
            return np.ones_like(z)
        if self.profile == "power-law":
            h = self.surface_z - self.seabed_z
            s = np.clip((z - self.seabed_z) / h, 0.0, 1.0)
            return s**self.exponent
        depth = np.clip(self.surface_z - z, 0.0, None)
        return np.interp(depth, np.asarray(self.depths), np.asarray(self.factors))

    def factor(self, z: float) -> float:
        """:meth:`factor_at` for one float height, in plain float arithmetic (hot loops)."""
        if self.profile == "uniform":
            return 1.0
        if self.profile == "power-law":
            s = (z - self.seabed_z) / (self.surface_z - self.seabed_z)
            s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
            return float(s**self.exponent)
        depth = self.surface_z - z
        return _interp(0.0 if depth < 0.0 else depth, self.depths, self.factors)

    def velocity_xyz(self, z: float, t: float = 0.0) -> tuple[float, float, float]:
        """:meth:`velocity_at` for one point at height ``z``, in plain floats (hot loops)."""
        f = self.factor(z)
        vx, vy, vz = np.asarray(self.velocity, dtype=float).tolist()
        return (f * vx, f * vy, f * vz)

    def velocity_at(self, position: ArrayLike, t: float = 0.0) -> np.ndarray:
        """Water velocity at world position(s) ``position`` (..., 3) and time ``t`` (s)."""
        p = np.asarray(position, dtype=float)
        if p.shape[-1:] != (3,):
            raise ValueError(f"position must have shape (..., 3), got {p.shape}")
        if self.profile == "uniform":
            # factor 1 everywhere: 1.0 * v is v exactly, so the velocity itself, broadcast
            out = np.empty(p.shape)
            out[...] = self.velocity
            return out
        f = self.factor_at(p[..., 2])
        return f[..., None] * self.velocity


def _interp(x: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    """``np.interp`` on floats: linear, clamped to the end values."""
    if x <= xs[0]:
        return float(ys[0])
    if x >= xs[-1]:
        return float(ys[-1])
    j = bisect.bisect_right(xs, x)
    x0, x1, y0, y1 = xs[j - 1], xs[j], ys[j - 1], ys[j]
    return float(y0 + (y1 - y0) * (x - x0) / (x1 - x0))
