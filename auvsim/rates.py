"""The flight's step grid and its default rates (no MuJoCo import: the CLI reads them
before it chooses the GL backend).

Physics steps every ``timestep``; control and recording happen every whole number of
physics steps (see :mod:`auvsim.flight` for why 25 Hz and 10 ms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from auvcommon.errors import UserError

__all__ = ["DEFAULT_CONTROL_HZ", "DEFAULT_RECORD_HZ", "DEFAULT_TIMESTEP", "Rates",
           "whole_steps"]

DEFAULT_CONTROL_HZ = 25.0  # Hz
DEFAULT_TIMESTEP = 0.01  # s
DEFAULT_RECORD_HZ = 20.0  # Hz


def whole_steps(rate_hz: float, dt: float) -> int | None:
    """The number of ``dt`` steps per period of ``rate_hz``; None unless it is whole (to 1e-6)."""
    n = round(1.0 / (rate_hz * dt))
    if n < 1 or abs(n * dt * rate_hz - 1.0) > 1e-6:
        return None
    return n


def _steps_per(rate_hz: float, dt: float, what: str) -> int:
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise UserError(f"{what} must be a positive number of Hz, got {rate_hz}")
    n = whole_steps(rate_hz, dt)
    if n is None:
        raise UserError(
            f"{what} = {rate_hz:g} Hz is not a whole number of physics steps of {dt:g} s"
        )
    return n


@dataclass(frozen=True)
class Rates:
    """The flight's step grid: physics ``timestep`` (s); control and recording every
    ``control_steps`` / ``record_steps`` physics steps (``control_hz`` / ``record_hz``)."""

    timestep: float
    control_hz: float
    record_hz: float
    control_steps: int
    record_steps: int

    @classmethod
    def of(cls, timestep: float, control_hz: float, record_hz: float) -> Rates:
        """The grid for these rates; a rate that is not a whole number of steps is refused."""
        return cls(float(timestep), float(control_hz), float(record_hz),
                   _steps_per(control_hz, timestep, "control_hz"),
                   _steps_per(record_hz, timestep, "record_hz"))

    @property
    def control_dt(self) -> float:
        return self.control_steps * self.timestep
