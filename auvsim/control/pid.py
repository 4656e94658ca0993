"""Discrete PID over n axes with a filtered derivative and anti-windup (runtime)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["ANTI_WINDUP", "PID", "PIDGains"]


@dataclass(frozen=True, eq=False)
class PIDGains:
    """Per-axis gains: arrays of equal length (one entry per axis)."""

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    tf: np.ndarray

    def __post_init__(self) -> None:
        n = np.shape(self.kp)
        if not np.shape(self.ki) == np.shape(self.kd) == np.shape(self.tf) == n:
            raise ValueError("PIDGains.kp, ki, kd and tf must have one shape")
        if not (np.asarray(self.tf) > 0).all():
            raise ValueError("PIDGains.tf must be > 0 (the derivative filter time constant)")


ANTI_WINDUP = ("back-calculation", "clamping", "none")


def _floats(a: np.ndarray) -> list[float]:
    """The entries of a float array as a list of Python floats (the same values)."""
    out: list[float] = a.ravel().tolist()
    return out


def _tracking_gain(g: PIDGains, dt: float) -> np.ndarray:
    """dt / Tt of back-calculation, Tt = sqrt(Ti Td) = sqrt(Kd / Ki), or Ti = Kp / Ki
    without D; 0 without I; at most 1 (a one-sample reset)."""
    kp, ki, kd = g.kp, g.ki, g.kd
    r_d = np.divide(ki, kd, out=np.zeros(np.shape(ki)), where=kd > 0)
    r_p = np.divide(ki, kp, out=np.full(np.shape(ki), np.inf), where=kp > 0)
    k = np.where(kd > 0, dt * np.sqrt(r_d), dt * r_p)
    return np.where(ki > 0, np.minimum(k, 1.0), 0.0)


def _tracking_gain1(kp: float, ki: float, kd: float, dt: float) -> float:
    """:func:`_tracking_gain` of one axis, in floats (the same operations)."""
    if not ki > 0:
        return 0.0
    if kd > 0:
        r_d = ki / kd
        k = dt * (math.sqrt(r_d) if r_d >= 0 else math.nan)
    else:
        k = dt * (ki / kp if kp > 0 else math.inf)
    return 1.0 if k > 1.0 else k  # np.minimum(k, 1.0), NaN kept


class PID:
    """Discrete PID over n axes: P and I on the error, D on the measurement, filtered.

    At each sample of period ``dt``::

        u = clip(ff + Kp e + I + Kd x, lo, hi)        x = a x + (1 - a) (r' - y'),  a = exp(-dt/Tf)
        I <- I + dt Ki e  (+ anti-windup)

    ``x`` is the derivative filter's state, fed by the reference rate minus the measured
    rate (no derivative kick on a reference step); ``I`` is held in output units, so
    scheduled gains change without a bump. Anti-windup: ``"back-calculation"`` (adds
    ``dt/Tt (u_applied - u_unsat)`` with Tt = sqrt(Ti Td), or Ti without D; Astrom and
    Hagglund 2006, sec. 3.5), ``"clamping"`` (conditional integration: no integration
    while saturated with the error pushing further), or ``"none"``.

    :meth:`update` is one sample; a controller that learns the applied output only after
    thrust allocation calls :meth:`compute` then :meth:`commit` with it.
    :meth:`schedule`, :meth:`compute_floats` and :meth:`commit_floats` are the same
    sample on lists of Python floats, with the same operations in the same order (so
    the same bits), for the controller's inner loop.
    """

    def __init__(self, gains: PIDGains, dt: float, *, lower: np.ndarray | float = -np.inf,
                 upper: np.ndarray | float = np.inf, anti_windup: str = "back-calculation"
                 ) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError("PID sample time dt must be > 0")
        if anti_windup not in ANTI_WINDUP:
            raise ValueError(f"anti_windup must be one of {ANTI_WINDUP}, got {anti_windup!r}")
        self._gains: PIDGains | None = None
        self._tf: np.ndarray = gains.tf
        self._scheduled: tuple[Sequence[float], Sequence[float], Sequence[float]] = ([], [], [])
        self.gains = gains
        self.dt = float(dt)
        n = np.shape(gains.kp)
        self.lower = np.broadcast_to(np.asarray(lower, dtype=float), n).copy()
        self.upper = np.broadcast_to(np.asarray(upper, dtype=float), n).copy()
        if np.any(self.lower >= self.upper):
            raise ValueError("PID output limits need lower < upper on every axis")
        self._lower, self._upper = _floats(self.lower), _floats(self.upper)  # fixed limits
        self.anti_windup = anti_windup
        self._tf_seen: np.ndarray | None = None
        self._alpha = np.ones(n)
        self._alpha_floats = _floats(self._alpha)
        self.reset()

    @property
    def gains(self) -> PIDGains:
        """The gains in use (set directly, or by :meth:`schedule`)."""
        g = self._gains
        if g is None:
            kp, ki, kd = self._scheduled
            g = self._gains = PIDGains(np.array(kp), np.array(ki), np.array(kd), self._tf)
        return g

    @gains.setter
    def gains(self, gains: PIDGains) -> None:
        self._gains = gains
        self._tf = gains.tf
        self._scheduled = (_floats(gains.kp), _floats(gains.ki), _floats(gains.kd))

    def schedule(self, kp: Sequence[float], ki: Sequence[float], kd: Sequence[float]) -> None:
        """Set Kp, Ki and Kd (one float per axis), keeping the filter time constants."""
        self._gains = None
        self._scheduled = (kp, ki, kd)

    def _alpha_of(self, tf: np.ndarray) -> list[float]:
        """The derivative filter's ``a = exp(-dt/Tf)``, recomputed when ``Tf`` changes."""
        if tf is not self._tf_seen:
            self._alpha = np.exp(-self.dt / np.asarray(tf, dtype=float))
            self._alpha_floats = _floats(self._alpha)
            self._tf_seen = tf
        return self._alpha_floats

    def reset(self) -> None:
        n = np.shape(self.gains.kp)
        self.integral = np.zeros(n)
        self.filtered_rate = np.zeros(n)
        self._prev_measurement: np.ndarray | None = None
        self._e: np.ndarray | list[float] = np.zeros(n)
        self._v: np.ndarray | list[float] = np.zeros(n)
        self._u: np.ndarray | list[float] = np.zeros(n)

    def compute(self, error: np.ndarray, rate_error: np.ndarray,
                feedforward: np.ndarray | float = 0.0) -> np.ndarray:
        """Output for this sample (clipped to the limits); updates the derivative filter."""
        g = self.gains
        self._alpha_of(g.tf)
        a = self._alpha
        self.filtered_rate = a * self.filtered_rate + (1.0 - a) * np.asarray(rate_error, float)
        e = np.asarray(error, dtype=float)
        v = feedforward + g.kp * e + self.integral + g.kd * self.filtered_rate
        u = np.clip(v, self.lower, self.upper)
        self._e, self._v, self._u = e, v, u
        return u

    def commit(self, applied: np.ndarray | None = None) -> None:
        """Integrate this sample's error given the output actually applied."""
        g = self.gains
        u = np.asarray(self._u if applied is None else applied, dtype=float)
        e, v = np.asarray(self._e, dtype=float), np.asarray(self._v, dtype=float)
        inc = self.dt * g.ki * e
        if self.anti_windup == "back-calculation":
            self.integral = self.integral + inc + _tracking_gain(g, self.dt) * (u - v)
        elif self.anti_windup == "clamping":
            pushing = (v - u) * e > 0
            self.integral = self.integral + np.where(pushing, 0.0, inc)
        else:
            self.integral = self.integral + inc

    def compute_floats(self, error: list[float], rate_error: list[float],
                       feedforward: list[float]) -> list[float]:
        """:meth:`compute` on lists of floats (one per axis), returning a list."""
        kp, _, kd = self._scheduled
        a = self._alpha_of(self._tf)
        fr = [ai * xi + (1.0 - ai) * ri
              for ai, xi, ri in zip(a, _floats(self.filtered_rate), rate_error, strict=True)]
        self.filtered_rate = np.array(fr)
        v = [f + p * e + i + d * x for f, p, e, i, d, x in
             zip(feedforward, kp, error, _floats(self.integral), kd, fr, strict=True)]
        u: list[float] = []
        for vi, lo, hi in zip(v, self._lower, self._upper, strict=True):
            m = vi if (vi != vi or vi > lo) else lo  # np.clip: max then min, NaN kept
            u.append(m if (m != m or m < hi) else hi)
        self._e, self._v, self._u = error, v, u
        return u

    def commit_floats(self, applied: list[float]) -> None:
        """:meth:`commit` with the applied output as a list of floats."""
        kp, ki, kd = self._scheduled
        dt, e, v = self.dt, self._e, self._v
        integral = _floats(self.integral)
        out: list[float] = []
        if self.anti_windup == "back-calculation":
            for n in range(len(integral)):
                tt = _tracking_gain1(kp[n], ki[n], kd[n], dt)
                out.append(integral[n] + dt * ki[n] * e[n] + tt * (applied[n] - v[n]))
        elif self.anti_windup == "clamping":
            for n in range(len(integral)):
                pushing = (v[n] - applied[n]) * e[n] > 0
                out.append(integral[n] + (0.0 if pushing else dt * ki[n] * e[n]))
        else:
            out = [i + dt * k * x for i, k, x in zip(integral, ki, e, strict=True)]
        self.integral = np.array(out)

    def step(self, error: np.ndarray, rate_error: np.ndarray,
             feedforward: np.ndarray | float = 0.0) -> np.ndarray:
        """One sample with explicit error and rate error (reference rate - measured rate)."""
        u = self.compute(error, rate_error, feedforward)
        self.commit()
        return u

    def update(self, setpoint: np.ndarray, measurement: np.ndarray, *,
               setpoint_rate: np.ndarray | float = 0.0,
               feedforward: np.ndarray | float = 0.0) -> np.ndarray:
        """One sample, derivative on the measurement by backward difference."""
        y = np.asarray(measurement, dtype=float)
        prev = y if self._prev_measurement is None else self._prev_measurement
        self._prev_measurement = y.copy()
        rate = (y - prev) / self.dt
        return self.step(np.asarray(setpoint, dtype=float) - y, setpoint_rate - rate,
                         feedforward)

    def rotate_xy(self, angle: float, axes: tuple[int, int] = (0, 1)) -> None:
        """Express the states of two axes in a frame turned by ``angle`` (rad).

        Keeps an integral that balances a world-fixed force (a current) pointing the
        same way in the world when the vehicle turns: the body-frame components are
        rotated by ``-angle``.
        """
        c, s = math.cos(angle), math.sin(angle)
        i, j = axes
        for arr in (self.integral, self.filtered_rate):
            x, y = float(arr[i]), float(arr[j])  # the same products as numpy scalars
            arr[i], arr[j] = c * x + s * y, -s * x + c * y

