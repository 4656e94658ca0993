"""Offline gain design of the four PID loops, with python-control.

Each axis is linearised about a steady motion at through-water speed u0:
``(m + m_A) s^2 + d s`` with ``d = d_l + 2 d_q |u0|`` (Fossen's linear plus linearised
quadratic damping). A PID with first-order derivative filter,
``C(s) = Kp + Ki/s + Kd s / (Tf s + 1)``, is placed so that the loop ``L = C G`` crosses
0 dB exactly at the target crossover ``wc`` with the target phase margin, with
``Ti = Kp/Ki = integral_ratio / wc`` and ``Tf = 1 / (filter_ratio * wc)``; that is two
linear equations in (Kp, Kd). Where the damping already gives more phase than needed
(Kd would be negative), the derivative is dropped and (Kp, Ki) solve the same two
equations instead. The quadratic damping makes d grow sevenfold between hover and
cruise, and no single PID holds a phase margin of 45 deg over that range, so the design
is a gain schedule over u0; the controller looks up each axis at the smaller of its
reference and measured through-water speed (the conservative side: gains for less
damping than the vehicle has only raise the margin). Every point's margins
(``control.stability_margins``), closed-loop bandwidth (``control.bandwidth``) and step
response (``control.step_info``) are computed, with and without the thrusters'
first-order lag and the half-sample delay of the zero-order hold.

The result, :class:`GainDesign`, is plain numbers: its :meth:`GainDesign.gains` is the
schedule lookup the runtime controller calls every sample.
"""

from __future__ import annotations

import bisect
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np
import scipy.linalg

from auvsim.control.axes import AXES, AxisModel, ControlParams, axis_models
from auvsim.control.pid import PIDGains

__all__ = [
    "AxisDesign",
    "DesignPoint",
    "DesignTarget",
    "GainDesign",
    "closed_loop",
    "design_gains",
    "plant",
]


def plant(model: AxisModel, speed: float = 0.0) -> ct.TransferFunction:
    """G(s) = 1 / ((m + m_A) s^2 + d s), force to position, linearised at ``speed``."""
    return ct.tf([1.0], [model.inertia, model.damping_at(speed), 0.0])


@dataclass(frozen=True)
class DesignTarget:
    """The documented design target.

    ``crossover`` (rad/s) per axis (surge, sway, heave, yaw): the loop's 0 dB frequency,
    which sets the closed-loop bandwidth (about 1.3 wc here). ``phase_margin_deg`` is
    placed exactly at every schedule point; ``required_phase_margin_deg`` is the
    acceptance bound checked over the whole envelope. ``speeds`` (m/s) and ``yaw_rates``
    (rad/s) are the schedule points.
    """

    crossover: tuple[float, float, float, float] = (1.5, 1.5, 1.5, 1.5)
    phase_margin_deg: float = 60.0
    required_phase_margin_deg: float = 45.0
    integral_ratio: float = 8.0
    filter_ratio: float = 10.0
    speeds: tuple[float, ...] = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0)
    yaw_rates: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.5, 1.0, 1.5)
    sample_rate_hz: float = 50.0

    def __post_init__(self) -> None:
        if len(self.crossover) != 4 or min(self.crossover) <= 0:
            raise ValueError("DesignTarget.crossover needs 4 positive frequencies (rad/s)")
        if not 0.0 < self.phase_margin_deg < 90.0:
            raise ValueError("DesignTarget.phase_margin_deg must be in (0, 90)")
        for name in ("speeds", "yaw_rates"):
            v = np.asarray(getattr(self, name))
            if v.size < 1 or v[0] != 0.0 or np.any(np.diff(v) <= 0):
                raise ValueError(f"DesignTarget.{name} must start at 0 and increase")
        if self.integral_ratio <= 1 or self.filter_ratio <= 1 or self.sample_rate_hz <= 0:
            raise ValueError("DesignTarget ratios must be > 1 and the sample rate > 0")


@dataclass(frozen=True)
class DesignPoint:
    """Gains and achieved figures of one axis at one schedule point.

    ``crossover`` (rad/s), ``phase_margin_deg`` and ``gain_margin_db`` are of the loop
    C G; the ``_lag`` figures include the thrusters' first-order lag and the half-sample
    delay of the zero-order hold (3rd-order Pade). ``bandwidth`` (rad/s, -3 dB),
    ``overshoot_pct``, ``rise_time_s`` (10-90 %) and ``settling_time_s`` (2 %) are of
    the closed loop from position reference to position, derivative on measurement.
    A gain margin is reported as ``inf`` when the phase never crosses -180 deg above
    the crossover. ``structure`` is "PID" or "PI".
    """

    axis: str
    speed: float
    damping: float
    kp: float
    ki: float
    kd: float
    tf: float
    structure: str
    crossover: float
    phase_margin_deg: float
    gain_margin_db: float
    crossover_lag: float
    phase_margin_lag_deg: float
    bandwidth: float
    overshoot_pct: float
    rise_time_s: float
    settling_time_s: float

    def as_dict(self) -> dict[str, float | str | None]:
        d = dict(self.__dict__)
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in d.items()}


def _solve_point(model: AxisModel, speed: float, wc: float, target: DesignTarget
                 ) -> tuple[float, float, float, float, str]:
    """Place |L(j wc)| = 1 and arg L(j wc) = -180 + PM (two linear equations)."""
    s = 1j * wc
    G = 1.0 / (model.inertia * s * s + model.damping_at(speed) * s)
    C_req = np.exp(1j * math.radians(-180.0 + target.phase_margin_deg)) / G
    tf = 1.0 / (target.filter_ratio * wc)
    ti = target.integral_ratio / wc
    a = 1.0 + 1.0 / (ti * s)  # multiplies Kp
    b = s / (tf * s + 1.0)  # multiplies Kd
    A = np.array([[a.real, b.real], [a.imag, b.imag]])
    kp, kd = np.linalg.solve(A, [C_req.real, C_req.imag])
    if kd >= -1e-9 * abs(kp) and kp > 0.0:  # (the breakpoint itself, up to rounding)
        return float(kp), float(kp / ti), max(float(kd), 0.0), tf, "PID"
    # enough phase from the damping: a PI, C(jw) = Kp - j Ki / w
    kp = float(C_req.real)
    ki = float(max(0.0, -wc * C_req.imag))
    return kp, ki, 0.0, tf, "PI"


def _switch_speed(model: AxisModel, wc: float, target: DesignTarget, u_max: float
                  ) -> float | None:
    """The speed where the PID branch's Kd reaches 0 and the design turns into a PI.

    Within each branch the gains are affine in the damping d (the required controller
    is ``e^{j phi} (j wc d - m wc^2)``), so the schedule is piecewise linear in u0 with
    this one breakpoint, and linear interpolation between points is exact.
    """
    if model.quadratic_damping <= 0:
        return None
    s = 1j * wc
    tf, ti = 1.0 / (target.filter_ratio * wc), target.integral_ratio / wc
    a, b = 1.0 + 1.0 / (ti * s), s / (tf * s + 1.0)
    A = np.array([[a.real, b.real], [a.imag, b.imag]])
    rot = np.exp(1j * math.radians(-180.0 + target.phase_margin_deg))
    kd = [np.linalg.solve(A, [c.real, c.imag])[1]
          for c in (rot * (s * d - model.inertia * wc * wc) for d in (0.0, 1.0))]
    if kd[1] - kd[0] >= 0 or kd[0] <= 0:
        return None
    d_star = -kd[0] / (kd[1] - kd[0])
    u = (d_star - model.linear_damping) / (2.0 * model.quadratic_damping)
    return float(u) if 0.0 < u < u_max else None


def _controller_tf(kp: float, ki: float, kd: float, tf: float) -> ct.TransferFunction:
    """C(s) = Kp + Ki/s + Kd s/(Tf s + 1), as one rational function."""
    return ct.tf([kp * tf + kd, kp + ki * tf, ki], [tf, 1.0, 0.0])


def closed_loop(model: AxisModel, speed: float, kp: float, ki: float, kd: float, tf: float,
                *, lag: float = 0.0, delay: float = 0.0) -> ct.StateSpace:
    """Position reference to position, PI on the error and D on the measurement.

    ``Y/R = G (Kp + Ki/s) / (1 + G C)``, assembled as one minimal state-space system
    (the controller's integrator and derivative filter shared by both inputs, so no
    pole-zero pair at s = 0 is left to cancel numerically). ``lag`` (s) adds the
    thrusters' first-order lag and ``delay`` (s) a 3rd-order Pade delay, both in the
    actuator path.
    """
    P = ct.ss(plant(model, speed))
    if lag > 0:
        P = ct.series(ct.ss(ct.tf([1.0], [lag, 1.0])), P)
    if delay > 0:
        P = ct.series(ct.ss(ct.tf(*ct.pade(delay, 3))), P)
    Ap, Bp, Cp = np.asarray(P.A), np.asarray(P.B), np.asarray(P.C)
    # controller states (integral of the error, low-passed measurement w):
    #   xi' = r - y,  w' = (y - w)/Tf,  u = Kp (r - y) + Ki xi - Kd (y - w)/Tf
    Ac = np.array([[0.0, 0.0], [0.0, -1.0 / tf]])
    Bcr = np.array([[1.0], [0.0]])
    Bcy = np.array([[-1.0], [1.0 / tf]])
    Cc = np.array([[ki, kd / tf]])
    Dcr, Dcy = kp, -(kp + kd / tf)
    A = np.block([[Ap + Dcy * Bp @ Cp, Bp @ Cc], [Bcy @ Cp, Ac]])
    B = np.vstack([Dcr * Bp, Bcr])
    C = np.hstack([Cp, np.zeros((1, 2))])
    return ct.ss(A, B, C, np.zeros((1, 1)))


def _closed_loop_tf(model: AxisModel, speed: float, kp: float, ki: float, kd: float,
                    tf: float) -> ct.TransferFunction:
    """:func:`closed_loop` as exact polynomials: (Kp s + Ki)(Tf s + 1) / (a_G a_C + b_C).

    ``a_G = m s^2 + d s`` and ``b_C / a_C`` is C(s); the common factor s of the
    reference path has been cancelled by hand.
    """
    num = np.polymul([kp, ki], [tf, 1.0])
    den = np.polyadd(np.polymul([model.inertia, model.damping_at(speed), 0.0], [tf, 1.0, 0.0]),
                     [kp * tf + kd, kp + ki * tf, ki])
    return ct.tf(num, den)


def _margins(L: ct.TransferFunction) -> tuple[float, float, float]:
    """(crossover rad/s, phase margin deg, gain margin dB) of a loop transfer function."""
    gm, pm, _sm, _wpc, wgc, _wms = ct.stability_margins(L)
    gm_db = 20.0 * math.log10(gm) if gm is not None and np.isfinite(gm) and gm > 0 else math.inf
    return float(wgc), float(pm), float(gm_db)


def _step_samples(T: ct.StateSpace, t: np.ndarray) -> np.ndarray:
    """Exact unit-step response of a stable system on a uniform grid (matrix exponential).

    The same numbers as ``control.step_response``, an order of magnitude faster for
    the few thousand samples the design's ``control.step_info`` reads.
    """
    A, Bv, C = np.asarray(T.A), np.asarray(T.B)[:, 0], np.asarray(T.C)[0]
    h = float(t[1] - t[0])
    Phi = scipy.linalg.expm(A * h)
    Gam = np.linalg.solve(A, (Phi - np.eye(A.shape[0])) @ Bv)
    x = np.zeros(A.shape[0])
    y = np.empty(t.size)
    for k in range(t.size):
        y[k] = C @ x
        x = Phi @ x + Gam
    return y


def _evaluate(model: AxisModel, speed: float, kp: float, ki: float, kd: float, tf: float,
              structure: str, lag: float, delay: float, *, step: bool = True) -> DesignPoint:
    C = _controller_tf(kp, ki, kd, tf)
    G = plant(model, speed)
    wc, pm, gm = _margins(C * G)
    G_act = G * ct.tf([1.0], [lag, 1.0]) if lag > 0 else G
    if delay > 0:
        G_act = G_act * ct.tf(*ct.pade(delay, 3))
    wc_lag, pm_lag, _ = _margins(C * G_act)
    bw = os_ = tr = ts = math.nan
    if step:
        T = closed_loop(model, speed, kp, ki, kd, tf)
        if np.all(np.linalg.eigvals(np.asarray(T.A)).real < 0):
            bw = float(ct.bandwidth(_closed_loop_tf(model, speed, kp, ki, kd, tf)))
            horizon = np.linspace(0.0, 40.0 / max(wc, 1e-3), 2001)
            info = ct.step_info(_step_samples(T, horizon), timepts=horizon)
            os_, tr, ts = float(info["Overshoot"]), float(info["RiseTime"]), float(
                info["SettlingTime"])
    return DesignPoint(model.name, float(speed), model.damping_at(speed), kp, ki, kd, tf,
                       structure, wc, pm, gm, wc_lag, pm_lag, bw, os_, tr, ts)


@dataclass(frozen=True, eq=False)
class AxisDesign:
    """An axis's gain schedule over the through-water speed (or yaw rate)."""

    model: AxisModel
    crossover_target: float
    points: tuple[DesignPoint, ...]
    envelope: tuple[DesignPoint, ...]  # interpolated gains checked between the points

    @property
    def name(self) -> str:
        return self.model.name

    @functools.cached_property
    def _table(self) -> np.ndarray:
        return np.array([[p.speed, p.kp, p.ki, p.kd] for p in self.points])

    @property
    def tf(self) -> float:
        return self.points[0].tf

    def gains_at(self, speed: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Kp, Ki, Kd) interpolated linearly at ``|speed|`` (held beyond the last point)."""
        tab = self._table
        u = np.abs(np.asarray(speed, dtype=float))
        return (np.interp(u, tab[:, 0], tab[:, 1]), np.interp(u, tab[:, 0], tab[:, 2]),
                np.interp(u, tab[:, 0], tab[:, 3]))

    @property
    def min_phase_margin_deg(self) -> float:
        """Smallest phase margin over the schedule points and the interpolated envelope."""
        return min(p.phase_margin_deg for p in self.points + self.envelope)

    @property
    def min_phase_margin_lag_deg(self) -> float:
        """As :attr:`min_phase_margin_deg`, with thruster lag and sample delay."""
        return min(p.phase_margin_lag_deg for p in self.points + self.envelope)


@dataclass(frozen=True, eq=False)
class GainDesign:
    """The gain design of all four axes (see the module docstring for the method)."""

    target: DesignTarget
    axes: tuple[AxisDesign, ...]
    thruster_time_constant: float

    @property
    def sample_time(self) -> float:
        return 1.0 / self.target.sample_rate_hz

    def axis(self, name: str) -> AxisDesign:
        for a in self.axes:
            if a.name == name:
                return a
        raise KeyError(name)

    @property
    def tf(self) -> np.ndarray:
        """Derivative filter time constants (4,) in axis order."""
        return np.array([a.tf for a in self.axes])

    @functools.cached_property
    def _schedule(self) -> tuple[tuple[list[float], list[list[float]]], ...]:
        return tuple(([float(p.speed) for p in a.points],
                      [[float(p.kp), float(p.ki), float(p.kd)] for p in a.points])
                     for a in self.axes)

    def gains(self, speeds: np.ndarray) -> PIDGains:
        """Scheduled gains (4 axes) at through-water speeds (m/s) and yaw rate (rad/s).

        Linear interpolation in ``|speed|``, held beyond the last point; the same
        numbers as :meth:`AxisDesign.gains_at`, through :meth:`scheduled`.
        """
        kp, ki, kd = self.scheduled([float(speeds[i]) for i in range(len(self.axes))])
        return PIDGains(np.array(kp), np.array(ki), np.array(kd), self._tf)

    def scheduled(self, speeds: Sequence[float]
                  ) -> tuple[list[float], list[float], list[float]]:
        """:meth:`gains` in floats (Kp, Ki, Kd; one per axis), the controller's inner loop:
        ``lo + w (hi - lo)`` with ``w = (|u| - u_j) / (u_j+1 - u_j)`` between the points."""
        kp, ki, kd = [], [], []
        for (grid, table, spans, rises), speed in zip(self._segments, speeds, strict=True):
            u = abs(speed)
            j = bisect.bisect_right(grid, u) - 1
            if j >= len(spans):
                p, i, d = table[-1]
            else:
                w = (u - grid[j]) / spans[j]
                lo, r = table[j], rises[j]
                p, i, d = lo[0] + w * r[0], lo[1] + w * r[1], lo[2] + w * r[2]
            kp.append(p)
            ki.append(i)
            kd.append(d)
        return kp, ki, kd

    @functools.cached_property
    def _segments(self) -> tuple[tuple[list[float], list[tuple[float, float, float]],
                                       list[float], list[tuple[float, float, float]]], ...]:
        """Per axis: the schedule's speeds, (Kp, Ki, Kd) rows, and each segment's width and
        rise (``u_j+1 - u_j``, ``hi - lo``), computed once (the same differences)."""
        out = []
        for grid, rows in self._schedule:
            table = [(r[0], r[1], r[2]) for r in rows]
            spans = [grid[j + 1] - grid[j] for j in range(len(grid) - 1)]
            rises = [(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2])
                     for lo, hi in zip(table[:-1], table[1:], strict=True)]
            out.append((grid, table, spans, rises))
        return tuple(out)

    @functools.cached_property
    def _tf(self) -> np.ndarray:
        return self.tf

    @property
    def min_phase_margin_deg(self) -> float:
        return min(a.min_phase_margin_deg for a in self.axes)

    def rows(self, points: str = "all") -> list[DesignPoint]:
        """Design points of every axis (``"all"``, or ``"nominal"`` for u0 = 0 only)."""
        if points == "nominal":
            return [a.points[0] for a in self.axes]
        return [p for a in self.axes for p in a.points]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary: target, and every point of every axis."""
        t = self.target
        return {
            "target": {
                "crossover_rad_s": dict(zip(AXES, t.crossover, strict=True)),
                "phase_margin_deg": t.phase_margin_deg,
                "required_phase_margin_deg": t.required_phase_margin_deg,
                "integral_ratio": t.integral_ratio,
                "filter_ratio": t.filter_ratio,
                "sample_rate_hz": t.sample_rate_hz,
            },
            "thruster_time_constant_s": self.thruster_time_constant,
            "axes": {
                a.name: {
                    "inertia": a.model.inertia,
                    "linear_damping": a.model.linear_damping,
                    "quadratic_damping": a.model.quadratic_damping,
                    "min_phase_margin_deg": a.min_phase_margin_deg,
                    "min_phase_margin_lag_deg": a.min_phase_margin_lag_deg,
                    "points": [p.as_dict() for p in a.points],
                    "envelope": [p.as_dict() for p in a.envelope],
                }
                for a in self.axes
            },
        }


@functools.lru_cache(maxsize=16)
def _design_cached(models: tuple[AxisModel, ...], target: DesignTarget, lag: float
                   ) -> GainDesign:
    delay = 0.5 / target.sample_rate_hz
    axes = []
    for model, wc in zip(models, target.crossover, strict=True):
        grid = list(target.yaw_rates if model.name == "yaw" else target.speeds)
        u_switch = _switch_speed(model, wc, target, grid[-1])
        if u_switch is not None:
            grid = sorted(set(grid) | {u_switch})
        pts = []
        for u in grid:
            kp, ki, kd, tf, kind = _solve_point(model, u, wc, target)
            pts.append(_evaluate(model, u, kp, ki, kd, tf, kind, lag, delay))
        env = []
        for lo, hi in zip(grid[:-1], grid[1:], strict=True):
            u = 0.5 * (lo + hi)
            tab = np.array([[p.speed, p.kp, p.ki, p.kd] for p in pts])
            kp, ki, kd = (float(np.interp(u, tab[:, 0], tab[:, j])) for j in (1, 2, 3))
            env.append(_evaluate(model, u, kp, ki, kd, pts[0].tf, "interp", lag, delay,
                                 step=False))
        axes.append(AxisDesign(model, wc, tuple(pts), tuple(env)))
    return GainDesign(target, tuple(axes), lag)


def design_gains(params: ControlParams, target: DesignTarget | None = None) -> GainDesign:
    """Design the scheduled PID gains of surge, sway, heave and yaw (cached per input)."""
    target = target or DesignTarget()
    lag = float(getattr(params, "thruster_time_constant", 0.0))
    return _design_cached(axis_models(params), target, lag)

