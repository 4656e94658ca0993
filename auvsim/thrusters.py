"""Blue Robotics T200 thrusters: thrust and current against the ESC's PWM command.

The curves are Blue Robotics' published bollard data (``models/t200/t200_performance.csv``,
"T200 Public Performance Data 10-20V", September 2019: thrust and current at 201 PWM
steps of 4 µs from 1100 to 1900 µs, at 10, 12, 14, 16, 18 and 20 V). Between the
published voltages both are interpolated linearly at each PWM step.
:meth:`T200Table.at` gives the :class:`ThrusterCurve` of one supply voltage:

- **Thrust vs PWM**: piecewise linear through the published samples, outward from the
  neutral 1500 µs. A sample whose thrust is not beyond every sample nearer neutral
  (measurement noise, e.g. 0.97 kgf at 1700 µs after 0.98 kgf at 1696 µs at 10 V) is
  left out, so the curve is strictly monotone and has an exact inverse.
- **Dead-band**: the published samples with zero thrust (1468-1532 µs at 14 V, 1472-
  1528 µs at 16 V; the test program reports below 300 RPM as zero). Between the last
  zero sample and the first non-zero one (4 µs apart) the data say nothing; the model
  steps there at the midpoint. So a thruster makes no thrust below ``min_thrust / 2`` of
  the first non-zero sample and jumps to that sample above it: a command in the
  dead-band is lost, the honest behaviour of the ESC.
- **Asymmetric limits**: the thrust at 1100 µs (reverse) and 1900 µs (forward),
  e.g. -36.7 N and 47.2 N at the BlueROV2's nominal 14.8 V.
- **Current vs PWM**: the published current, linear between samples (0 in the
  dead-band). :meth:`ThrusterCurve.current_for_thrust` is the current of the PWM that
  makes a given thrust: the electrical power of a thruster is ``V * I``.

Rotor dynamics are MuJoCo's first-order actuator filter on the thrust (the MJCF's
``dyntype="filterexact" dynprm="0.1"``, see models/bluerov2_heavy/README.md): the
delivered thrust follows the commanded one with that time constant, and the current is
taken at the thrust the rotor actually makes.
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from auvsim.models import model_path

__all__ = [
    "KGF",
    "NEUTRAL_PWM",
    "T200Table",
    "ThrusterCurve",
    "t200",
    "t200_curve",
]

KGF = 9.80665  # N per kilogram-force
NEUTRAL_PWM = 1500.0  # µs
TABLE_FILE = "t200_performance.csv"
SMALL = 32  # inputs up to this many thrusts take the per-element float path (8 per update)


def _frozen(a: Any) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class _Half:
    """One direction of a curve: |thrust| strictly increasing with |PWM - 1500|."""

    pwm: np.ndarray  # µs, moving away from neutral (1532, 1536, ... or 1468, 1464, ...)
    thrust: np.ndarray  # N, magnitudes, strictly increasing, starts at the first sample
    edge_pwm: float  # the last zero-thrust sample on this side (the dead-band's edge)

    @property
    def min_thrust(self) -> float:
        return float(self.thrust[0])

    @property
    def max_thrust(self) -> float:
        return float(self.thrust[-1])


def _half(pwm: np.ndarray, thrust: np.ndarray, sign: float) -> _Half:
    order = np.argsort(sign * (pwm - NEUTRAL_PWM))
    p, f = pwm[order], sign * thrust[order]
    outward = sign * (p - NEUTRAL_PWM) > 0
    p, f = p[outward], f[outward]
    nz = np.flatnonzero(f > 0)
    if len(nz) == 0:
        raise ValueError("the thruster table has no thrust on one side")
    first = int(nz[0])
    edge = float(p[first - 1]) if first > 0 else NEUTRAL_PWM
    keep_p, keep_f = [float(p[first])], [float(f[first])]
    for pi, fi in zip(p[first + 1 :].tolist(), f[first + 1 :].tolist(), strict=True):
        if fi > keep_f[-1]:
            keep_p.append(pi)
            keep_f.append(fi)
    return _Half(_frozen(keep_p), _frozen(keep_f), edge)


_Table = tuple[list[float], list[float], list[float], int]  # xp, fp, slopes, last index


def _table(xp: np.ndarray, fp: np.ndarray) -> _Table:
    """One piecewise-linear table as float lists, for :func:`_interp1`."""
    x: list[float] = np.asarray(xp, dtype=float).tolist()
    f: list[float] = np.asarray(fp, dtype=float).tolist()
    slopes = [(f[j + 1] - f[j]) / (x[j + 1] - x[j]) for j in range(len(x) - 1)]
    return x, f, slopes, len(x) - 1


def _interp1(x: float, table: _Table) -> float:
    """``np.interp(x, xp, fp)`` for one float, with numpy's own arithmetic.

    numpy's ``arr_interp`` (``numpy/_core/src/multiarray/compiled_base.c``): ends held,
    a grid point gives its own value, else ``slope * (x - xp[j]) + fp[j]`` with
    ``slope = (fp[j+1] - fp[j]) / (xp[j+1] - xp[j])``, retried from the right end of the
    interval if that is NaN. The same operations in the same order, so the same bits.
    """
    xp, fp, slopes, last = table
    if x != x:
        return x
    if x < xp[0]:
        return fp[0]
    if x > xp[last]:
        return fp[last]
    j = bisect.bisect_right(xp, x) - 1
    if j == last or xp[j] == x:
        return fp[j]
    slope = slopes[j]
    r = slope * (x - xp[j]) + fp[j]
    if r != r:
        r = slope * (x - xp[j + 1]) + fp[j + 1]
        if r != r and fp[j] == fp[j + 1]:
            r = fp[j]
    return r


class _Lookup:
    """A curve's tables as floats: :meth:`ThrusterCurve.thrust`, :meth:`~ThrusterCurve.pwm_for`
    and :meth:`~ThrusterCurve.current_at` for one float each, with the arithmetic of
    their array forms (the same operations in the same order, so the same bits)."""

    def __init__(self, curve: ThrusterCurve) -> None:
        tables = []
        for half, sign in ((curve.forward, 1.0), (curve.reverse, -1.0)):
            offset = sign * (half.pwm - NEUTRAL_PWM)
            edge = sign * (half.edge_pwm - NEUTRAL_PWM)
            start = sign * (float(half.pwm[0]) - NEUTRAL_PWM)
            tables.append((0.5 * (edge + start), 0.5 * half.min_thrust,
                           _table(offset, half.thrust), _table(half.thrust, offset)))
        (self.f_on, self.f_cmd, self.f_by_pwm, self.f_by_thrust), \
            (self.r_on, self.r_cmd, self.r_by_pwm, self.r_by_thrust) = tables
        self.current = _table(curve.pwm, curve.current)

    def _on(self, p: float) -> float:
        """+1 (forward) or -1 (reverse) where the ESC makes thrust at ``p``, else 0."""
        d = p - NEUTRAL_PWM  # sign * (p - NEUTRAL_PWM), sign +1
        if d >= self.f_on and d > 0:
            return 1.0
        d = -1.0 * (p - NEUTRAL_PWM)
        if d >= self.r_on and d > 0:
            return -1.0
        return 0.0

    def thrust(self, p: float) -> float:
        # the halves exclude each other (d > 0 on one side only), so the first one on wins
        d = p - NEUTRAL_PWM
        if d >= self.f_on and d > 0:
            return _interp1(d, self.f_by_pwm)  # 1.0 * f
        d = -1.0 * (p - NEUTRAL_PWM)
        if d >= self.r_on and d > 0:
            return -1.0 * _interp1(d, self.r_by_pwm)
        return 0.0

    def pwm_for(self, f: float) -> float:
        if f >= self.f_cmd:  # mag = 1.0 * f
            return NEUTRAL_PWM + _interp1(f, self.f_by_thrust)
        mag = -1.0 * f
        if mag >= self.r_cmd:
            return NEUTRAL_PWM + -1.0 * _interp1(mag, self.r_by_thrust)
        return NEUTRAL_PWM

    def current_at(self, p: float) -> float:
        # thrust(p) == 0 exactly where no half is on: each half's thrusts are > 0 and
        # increasing (:func:`_half`), so its interpolation is >= its first sample
        cur = _interp1(p, self.current)
        return cur if self._on(p) else 0.0


def _small(a: Any) -> list[float] | None:
    """The floats of ``a`` when it is a short 1-d float64 array (the per-update case)."""
    if type(a) is np.ndarray and a.ndim == 1 and a.dtype == np.float64 and a.size <= SMALL:
        return a.tolist()
    return None


@dataclass(frozen=True, eq=False)
class ThrusterCurve:
    """One T200 at one supply voltage (module docstring): thrust, current, inverse."""

    voltage: float  # V
    pwm: np.ndarray  # (n,) µs, the published grid
    published_thrust: np.ndarray  # (n,) N at the published grid (negative: reverse)
    current: np.ndarray  # (n,) A at the published grid
    forward: _Half
    reverse: _Half

    @property
    def limits(self) -> tuple[float, float]:
        """(reverse < 0, forward > 0) thrust in N at 1100 and 1900 µs."""
        return (-self.reverse.max_thrust, self.forward.max_thrust)

    @property
    def dead_band(self) -> tuple[float, float]:
        """The PWM interval (µs) of the published zero-thrust samples."""
        return (self.reverse.edge_pwm, self.forward.edge_pwm)

    def thrust(self, pwm: np.ndarray | float) -> np.ndarray:
        """Thrust (N) the ESC makes at ``pwm`` (µs), with the dead-band's steps."""
        few = _small(pwm)
        if few is not None:
            thrust = self._lookup.thrust
            return np.array([thrust(x) for x in few])
        p = np.asarray(pwm, dtype=float)
        out = np.zeros_like(p)
        for half, sign in ((self.forward, 1.0), (self.reverse, -1.0)):
            d = sign * (p - NEUTRAL_PWM)
            edge = sign * (half.edge_pwm - NEUTRAL_PWM)
            start = sign * (float(half.pwm[0]) - NEUTRAL_PWM)
            on = d >= 0.5 * (edge + start)
            f = np.interp(d, sign * (half.pwm - NEUTRAL_PWM), half.thrust)
            out = np.where(on & (d > 0), sign * f, out)
        return out

    def pwm_for(self, thrust: np.ndarray | float) -> np.ndarray:
        """The PWM (µs) whose thrust is nearest ``thrust`` (N), clipped to 1100-1900 µs.

        Exact (``thrust(pwm_for(F)) == F`` to rounding) for ``min_thrust <= |F| <= max``;
        below half the first sample's thrust it is neutral (1500 µs, no thrust), between
        half and the first sample it is that sample's PWM.
        """
        few = _small(thrust)
        if few is not None:
            pwm_for = self._lookup.pwm_for
            return np.array([pwm_for(x) for x in few])
        f = np.asarray(thrust, dtype=float)
        out = np.full_like(f, NEUTRAL_PWM)
        for half, sign in ((self.forward, 1.0), (self.reverse, -1.0)):
            mag = sign * f
            d = np.interp(mag, half.thrust, sign * (half.pwm - NEUTRAL_PWM))
            out = np.where(mag >= 0.5 * half.min_thrust, NEUTRAL_PWM + sign * d, out)
        return out

    def delivered(self, thrust: np.ndarray | float) -> np.ndarray:
        """The thrust (N) a command of ``thrust`` gets through the PWM: ``thrust(pwm_for)``."""
        return self.thrust(self.pwm_for(thrust))

    def command(self, thrust: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``(pwm_for(thrust), delivered(thrust))``: the ESC commands (µs) for ``thrust``
        (N) and the thrust they make, in one pass (the allocator's, every update)."""
        few = _small(thrust)
        if few is None:
            pwm = self.pwm_for(thrust)
            return pwm, self.thrust(pwm)
        lk = self._lookup
        pwm_list = [lk.pwm_for(x) for x in few]
        return np.array(pwm_list), np.array([lk.thrust(p) for p in pwm_list])

    @functools.cached_property
    def _lookup(self) -> _Lookup:
        return _Lookup(self)

    def current_at(self, pwm: np.ndarray | float) -> np.ndarray:
        """Current (A) drawn at ``pwm`` (µs): the published samples, linear between."""
        few = _small(pwm)
        if few is not None:
            current_at = self._lookup.current_at
            return np.array([current_at(x) for x in few])
        p = np.asarray(pwm, dtype=float)
        cur = np.interp(p, self.pwm, self.current)
        return np.where(self.thrust(p) == 0.0, 0.0, cur)

    def current_for_thrust(self, thrust: np.ndarray | float) -> np.ndarray:
        """Current (A) of the PWM that makes ``thrust`` (N)."""
        few = _small(thrust)
        if few is not None:
            lk = self._lookup
            return np.array([lk.current_at(lk.pwm_for(x)) for x in few])
        return self.current_at(self.pwm_for(thrust))

    def power(self, thrust: np.ndarray | float) -> np.ndarray:
        """Electrical power (W) of one thruster making ``thrust``: ``V * I``."""
        return self.voltage * self.current_for_thrust(thrust)


class T200Table:
    """The published table: thrust (N) and current (A) at each voltage and PWM step."""

    def __init__(self, voltages: np.ndarray, pwm: np.ndarray, thrust: np.ndarray,
                 current: np.ndarray) -> None:
        self.voltages = _frozen(voltages)  # (k,)
        self.pwm = _frozen(pwm)  # (n,)
        self.thrust = _frozen(thrust)  # (k, n) N
        self.current = _frozen(current)  # (k, n) A

    @classmethod
    def load(cls) -> T200Table:
        """Read ``models/t200/t200_performance.csv``."""
        raw = np.loadtxt(model_path("t200", TABLE_FILE), delimiter=",", comments="#",
                         skiprows=8)
        volts = np.unique(raw[:, 0])
        pwm = np.unique(raw[:, 1])
        thrust = np.empty((len(volts), len(pwm)))
        current = np.empty_like(thrust)
        for k, v in enumerate(volts):
            rows = raw[raw[:, 0] == v]
            if not np.array_equal(rows[:, 1], pwm):
                raise ValueError(f"the T200 table at {v:g} V does not cover the PWM grid")
            current[k] = rows[:, 2]
            thrust[k] = rows[:, 3] * KGF
        return cls(volts, pwm, thrust, current)

    def at(self, voltage: float) -> ThrusterCurve:
        """The curve at ``voltage`` (V), linear between the published voltages."""
        v = float(voltage)
        lo_v, hi_v = float(self.voltages[0]), float(self.voltages[-1])
        if not (math.isfinite(v) and lo_v <= v <= hi_v):
            raise ValueError(f"the T200 data cover {lo_v:g}-{hi_v:g} V, not {voltage!r} V")
        k = int(np.searchsorted(self.voltages, v, side="right")) - 1
        k = min(k, len(self.voltages) - 2)
        w = (v - self.voltages[k]) / (self.voltages[k + 1] - self.voltages[k])
        thrust = (1.0 - w) * self.thrust[k] + w * self.thrust[k + 1]
        current = (1.0 - w) * self.current[k] + w * self.current[k + 1]
        return ThrusterCurve(v, self.pwm, _frozen(thrust), _frozen(current),
                             _half(self.pwm, thrust, 1.0), _half(self.pwm, thrust, -1.0))


@lru_cache(maxsize=1)
def t200() -> T200Table:
    """The published T200 table (read once per process)."""
    return T200Table.load()


@lru_cache(maxsize=32)
def t200_curve(voltage: float) -> ThrusterCurve:
    """The T200's :class:`ThrusterCurve` at ``voltage`` (V), cached."""
    return t200().at(float(voltage))
