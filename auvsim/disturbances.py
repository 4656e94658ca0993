"""What the safety envelope draws for one run, and the disturbance models it flies with.

DESIGN.md §10. Run ``k`` of an envelope with seed ``s`` draws everything from
:func:`run_rng` ``(s, k)``, the ``k``-th child of ``numpy.random.SeedSequence(s)``, through
one function, :func:`draw`, into a JSON-able :class:`RunDisturbance`; no run depends on
another, so the envelope is the same on one worker or many, in any completion order.
The models, each drawing from its own Generator seeded from that record:

- :class:`TurbulentCurrent`: the run's mean current plus first-order Gauss–Markov
  turbulence on each world component (the process of UUV Simulator's current model),
  ``dv = -v / tau dt + sigma sqrt(2 / tau) dW``, stationary std ``sigma``, sampled up
  front on a fixed time grid with its exact discretization
  ``v[k+1] = e^(-h/tau) v[k] + sigma sqrt(1 - e^(-2h/tau)) n[k]`` (``v[0]`` from the
  stationary law) and linearly interpolated in time, so the field is the same whatever
  order it is queried in. Same interface as :class:`auvcommon.current.CurrentField`.
- :class:`NavigationEstimate`: what the guidance and the controller see. A position fix
  at every ``1 / nav_rate_hz`` s with Gaussian noise ``nav_sigma`` on x and y (the depth
  comes from the pressure sensor, taken as exact); between fixes the estimate dead-reckons
  from the true velocity (a perfect DVL) with a random-walk bias, so its error grows by
  ``nav_drift * sqrt(dt)`` per horizontal axis; the heading has white noise
  ``heading_sigma_deg`` at each update.
- :class:`ThrusterFault`: one thruster keeps ``scale`` of its command from ``t_start`` on.
- the start jitter: ``start_offset`` (m) added to the initial position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.signal import lfilter

from auvcommon.current import CurrentField
from auvsim.frames import quat_to_yaw
from auvsim.vehicle import N_THRUSTERS
from planner.uncertainty import Uncertainty

__all__ = [
    "TURBULENCE_STEP_S",
    "NavigationEstimate",
    "RunDisturbance",
    "ThrusterFault",
    "TurbulentCurrent",
    "draw",
    "gauss_markov",
    "run_rng",
    "run_rngs",
]

TURBULENCE_STEP_S = 0.1  # s, the turbulence grid (<< the default tau of 30 s)
_SEED_BOUND = 2**63


# ---------------------------------------------------------------------------------------
# seeding


def run_rngs(seed: int, n: int) -> list[np.random.Generator]:
    """The Generators of runs ``0 .. n-1``: ``SeedSequence(seed).spawn(n)``."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


def run_seed_sequence(seed: int, k: int) -> np.random.SeedSequence:
    """Run ``k``'s SeedSequence, equal to ``SeedSequence(seed).spawn(n)[k]`` for any n > k."""
    return np.random.SeedSequence(seed, spawn_key=(int(k),))


def run_rng(seed: int, k: int) -> np.random.Generator:
    """Run ``k``'s Generator without spawning the others (the same as ``run_rngs(...)[k]``)."""
    return np.random.default_rng(run_seed_sequence(seed, k))


# ---------------------------------------------------------------------------------------
# turbulent current


def gauss_markov(rng: np.random.Generator, n: int, sigma: float, tau: float, step: float,
                 dims: int = 3) -> np.ndarray:
    """``n`` samples (n, dims) of a stationary first-order Gauss–Markov process.

    Exact discretization of ``dv = -v / tau dt + sigma sqrt(2 / tau) dW`` on a grid of
    ``step`` s: ``v[k+1] = a v[k] + sigma sqrt(1 - a^2) n[k]``, ``a = exp(-step / tau)``,
    with ``v[0] ~ N(0, sigma^2)``; autocorrelation ``exp(-lag / tau)``.
    """
    z = rng.standard_normal((n, dims))
    if n == 0 or sigma == 0.0:
        return np.zeros((n, dims))
    a = math.exp(-step / tau)
    out = np.empty((n, dims))
    out[0] = sigma * z[0]
    if n > 1:
        x = sigma * math.sqrt(1.0 - a * a) * z[1:]
        out[1:], _ = lfilter([1.0], [1.0, -a], x, axis=0, zi=(a * out[0])[None, :])
    return out


@dataclass(frozen=True, eq=False)
class TurbulentCurrent(CurrentField):
    """The run's mean current (a :class:`CurrentField`) plus Gauss–Markov turbulence.

    The fields of :class:`CurrentField` are the mean current's; ``samples`` (n, 3) is the
    turbulence (m/s, world), the same at every position, on ``t = t0 + k * step``, held
    at its last value after the grid. ``velocity_at(position, t)`` is the mean field's
    velocity plus the turbulence linearly interpolated at ``t``. Build it with
    :meth:`around` (given samples) or :meth:`sampled` (drawn up front).
    """

    samples: np.ndarray = field(default_factory=lambda: np.zeros((1, 3)))
    step: float = TURBULENCE_STEP_S
    t0: float = 0.0

    def __post_init__(self) -> None:
        s = np.array(self.samples, dtype=float)
        if s.ndim != 2 or s.shape[1] != 3 or len(s) < 1:
            raise ValueError("turbulence samples must have shape (n >= 1, 3)")
        if not (math.isfinite(self.step) and self.step > 0):
            raise ValueError("the turbulence step must be a positive number of seconds")
        s.setflags(write=False)
        object.__setattr__(self, "samples", s)
        object.__setattr__(self, "_rows", [(float(r[0]), float(r[1]), float(r[2])) for r in s])
        v = self.velocity
        object.__setattr__(self, "_mean_xyz", (float(v[0]), float(v[1]), float(v[2])))

    @classmethod
    def around(cls, mean: CurrentField, samples: ArrayLike, *, step: float = TURBULENCE_STEP_S,
               t0: float = 0.0) -> TurbulentCurrent:
        """``mean`` plus the turbulence ``samples`` (n, 3) on a grid of ``step`` s."""
        return cls(mean.velocity, mean.profile, mean.exponent, mean.depths, mean.factors,
                   mean.seabed_z, mean.surface_z, np.asarray(samples, dtype=float),
                   float(step), float(t0))

    @classmethod
    def sampled(cls, mean: CurrentField, rng: np.random.Generator, *, sigma: float,
                tau: float, duration_s: float, step: float = TURBULENCE_STEP_S
                ) -> TurbulentCurrent:
        """Draw the turbulence for ``duration_s`` seconds from ``rng`` up front."""
        n = int(math.ceil(duration_s / step)) + 2
        return cls.around(mean, gauss_markov(rng, n, sigma, tau, step), step=step)

    @property
    def mean(self) -> CurrentField:
        """The steady mean current."""
        return CurrentField(self.velocity, self.profile, self.exponent, self.depths,
                            self.factors, self.seabed_z, self.surface_z)

    @property
    def is_steady(self) -> bool:
        return False

    @property
    def is_still(self) -> bool:
        return False

    @property
    def is_uniform(self) -> bool:
        """False: the velocity changes in time."""
        return False

    def turbulence(self, t: float) -> tuple[float, float, float]:
        """The turbulence (m/s, world) at time ``t``, in plain floats (hot loops)."""
        x = (t - self.t0) / self.step
        rows: list[tuple[float, float, float]] = self._rows  # type: ignore[attr-defined]
        if x <= 0.0:
            return rows[0]
        i = int(x)
        if i >= len(rows) - 1:
            return rows[-1]
        f = x - i
        a, b = rows[i], rows[i + 1]
        return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]))

    def velocity_xyz(self, z: float, t: float = 0.0) -> tuple[float, float, float]:
        """:meth:`velocity_at` for one point at height ``z``, in plain floats (hot loops)."""
        f = self.factor(z)
        vx, vy, vz = self._mean_xyz  # type: ignore[attr-defined]
        tx, ty, tz = self.turbulence(t)
        return (f * vx + tx, f * vy + ty, f * vz + tz)

    def velocity_at(self, position: ArrayLike, t: float = 0.0) -> np.ndarray:
        """Water velocity at world position(s) ``position`` (..., 3) and time ``t`` (s)."""
        return super().velocity_at(position, t) + np.array(self.turbulence(float(t)))


# ---------------------------------------------------------------------------------------
# navigation


class NavigationEstimate:
    """Position, velocity and heading as the vehicle's navigation reports them.

    Fixes at ``t0 + j / rate_hz``; at a fix the horizontal error is redrawn as
    ``N(0, sigma^2)`` per axis; between fixes it walks by ``N(0, drift^2 dt)`` per axis
    (dead reckoning from the true velocity with a random-walk bias). The depth and the
    velocity are the truth; the heading gets ``N(0, heading_sigma^2)`` at each call.
    Every call takes three normals from ``rng`` whatever happens, so the draws depend
    only on the sequence of call times. Call :meth:`estimate` at each control update.

    The normals are drawn :data:`BLOCK` calls at a time (a Generator's normals in one
    draw are the same numbers, in order, as in many draws of three), and the state lives
    in two small arrays, ``params`` and ``state`` (layout: the ``P_*`` and ``S_*``
    offsets), so that the compiled flight loop (:mod:`auvsim.loop_kernel`) takes the
    same estimate, from the same normals, as this class and hands it back in between.
    """

    BLOCK = 2048  # calls per draw of normals
    P_SIGMA, P_RATE, P_DRIFT, P_HEADING, P_T0 = range(5)
    S_NEXT, S_FIX, S_HAS_T, S_T_LAST, S_EX, S_EY = range(6)

    def __init__(self, rng: np.random.Generator, *, sigma: float, rate_hz: float,
                 drift: float, heading_sigma_rad: float, t0: float = 0.0) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError("the fix rate must be a positive number of Hz")
        self.rng = rng
        self.params = np.array([float(sigma), float(rate_hz), float(drift),
                                float(heading_sigma_rad), float(t0)])
        # the next normal to use, the last fix taken (-1: none), whether a call was made
        # and its time, the horizontal error
        self.state = np.array([0.0, -1.0, 0.0, 0.0, 0.0, 0.0])
        self.normals = rng.standard_normal(3 * self.BLOCK)

    sigma = property(lambda self: float(self.params[self.P_SIGMA]))
    rate_hz = property(lambda self: float(self.params[self.P_RATE]))
    drift = property(lambda self: float(self.params[self.P_DRIFT]))
    heading_sigma = property(lambda self: float(self.params[self.P_HEADING]))
    t0 = property(lambda self: float(self.params[self.P_T0]))

    @property
    def error(self) -> tuple[float, float]:
        """The current horizontal position error (m): estimate minus truth."""
        return (float(self.state[self.S_EX]), float(self.state[self.S_EY]))

    def refill(self) -> None:
        """The next :data:`BLOCK` calls' normals, once the last block is used up."""
        if int(self.state[self.S_NEXT]) + 3 > len(self.normals):
            self.normals = self.rng.standard_normal(3 * self.BLOCK)
            self.state[self.S_NEXT] = 0.0

    def estimate(self, t: float, true_position: ArrayLike, true_velocity: ArrayLike,
                 true_yaw: float) -> tuple[np.ndarray, np.ndarray, float]:
        """``(position, velocity, yaw)`` seen at time ``t`` (s) for the true state."""
        self.refill()
        st = self.state
        sigma, rate, drift, heading, t0 = self.params.tolist()
        i, fix, has_t, t_last, ex, ey = st.tolist()
        k = int(i)
        nx, ny, nh = self.normals[k : k + 3].tolist()
        j = math.floor((t - t0) * rate + 1e-9)
        if j > fix:
            fix = float(j)
            ex, ey = sigma * nx, sigma * ny
        elif has_t and t > t_last:
            w = drift * math.sqrt(t - t_last)
            ex += w * nx
            ey += w * ny
        st[:] = (k + 3, fix, 1.0, t, ex, ey)
        px, py, pz = np.asarray(true_position, dtype=float).reshape(3).tolist()
        p = np.array([px + ex, py + ey, pz])  # the truth plus the error
        yaw = float(true_yaw) + heading * nh
        return p, np.array(true_velocity, dtype=float), yaw

    def seen(self, t: float, state: Any) -> Any:
        """The estimate of a vehicle state (a ``VehicleState``: position, quaternion,
        velocity, angular velocity): :meth:`estimate`, with the attitude turned about the
        world z axis by the heading error (roll, pitch and body rates are the truth).

        The true heading is :func:`auvsim.frames.quat_to_yaw` of the quaternion, the
        state's ``yaw`` to the bit without building the rotation matrix it caches (the
        true state is not used after this)."""
        yaw0 = quat_to_yaw(state.quaternion)
        pos, vel, yaw = self.estimate(t, state.position, state.velocity, yaw0)
        quat = yawed(state.quaternion, yaw - yaw0)
        cls = type(state)
        fast = _FOUR_FIELDS.get(cls)
        if fast is None:  # a dataclass of exactly these four fields: build it directly
            fast = _FOUR_FIELDS[cls] = set(getattr(cls, "__dataclass_fields__", ())) == {
                "position", "quaternion", "velocity", "angular_velocity"}
        if fast:
            return cls(position=pos, quaternion=quat, velocity=vel,
                       angular_velocity=state.angular_velocity)
        return replace(state, position=pos, velocity=vel, quaternion=quat)


_FOUR_FIELDS: dict[type, bool] = {}  # per state class: replace() by a direct constructor call


def yawed(quaternion: ArrayLike, delta: float) -> np.ndarray:
    """``quaternion`` (w, x, y, z) turned by ``delta`` rad about the world z axis."""
    w, x, y, z = np.asarray(quaternion, dtype=float).reshape(4).tolist()
    c, s = math.cos(0.5 * delta), math.sin(0.5 * delta)
    return np.array([c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w])


# ---------------------------------------------------------------------------------------
# thruster fault


@dataclass(frozen=True)
class ThrusterFault:
    """Thruster ``thruster`` (0-based, thruster order) keeps ``scale`` of its command from
    ``t_start`` (s) on."""

    thruster: int
    scale: float
    t_start: float

    def active(self, t: float) -> bool:
        return t >= self.t_start

    def apply(self, t: float, thrust: np.ndarray) -> np.ndarray:
        """The applied commands for the commanded ``thrust`` (a new array)."""
        out = np.array(thrust, dtype=float)
        if t >= self.t_start:
            out[self.thruster] *= self.scale
        return out


# ---------------------------------------------------------------------------------------
# the record of one run


@dataclass(frozen=True)
class RunDisturbance:
    """What was drawn for one run (JSON-able through :meth:`to_json`).

    ``current_speed`` (m/s) and ``current_heading_deg`` give the mean current (horizontal,
    world frame, from +x toward +y); ``turbulence_seed`` and ``nav_seed`` seed the
    Generators of the turbulence and the navigation error; ``fault`` is None without a
    thruster fault; ``start_offset`` (m) shifts the start position. ``uncertainty`` gives
    the spreads the models use (it is not part of the record).
    """

    uncertainty: Uncertainty
    current_speed: float
    current_heading_deg: float
    turbulence_seed: int
    nav_seed: int
    fault: ThrusterFault | None
    start_offset: tuple[float, float, float]

    @classmethod
    def uniform_current(cls, speed: float, heading_deg: float) -> RunDisturbance:
        """A nominal flight in a uniform current: no turbulence, navigation error, fault
        or jitter (``current_tolerance``)."""
        still = Uncertainty(turbulence_sigma=0.0, nav_sigma=0.0, nav_drift=0.0,
                            heading_sigma_deg=0.0, thruster_fault_probability=0.0,
                            start_sigma=0.0)
        return cls(still, float(speed), float(heading_deg), 0, 0, None, (0.0, 0.0, 0.0))

    @property
    def mean_current(self) -> np.ndarray:
        """(3,) the mean current's velocity (m/s, world)."""
        h = math.radians(self.current_heading_deg)
        return np.array([self.current_speed * math.cos(h), self.current_speed * math.sin(h),
                         0.0])

    def current(self, base: CurrentField, duration_s: float) -> CurrentField | TurbulentCurrent:
        """The run's current field over ``duration_s`` s: ``base``'s depth profile with the
        drawn mean velocity, plus the turbulence (a steady field when its sigma is 0)."""
        v = self.mean_current
        v.setflags(write=False)
        mean = replace(base, velocity=v)
        u = self.uncertainty
        if u.turbulence_sigma == 0.0:
            return mean
        return TurbulentCurrent.sampled(mean, np.random.default_rng(self.turbulence_seed),
                                        sigma=u.turbulence_sigma, tau=u.turbulence_tau,
                                        duration_s=duration_s)

    def navigation(self) -> NavigationEstimate | None:
        """The run's navigation estimate; None when it is exact (all its spreads 0)."""
        u = self.uncertainty
        if u.nav_sigma == 0.0 and u.nav_drift == 0.0 and u.heading_sigma_deg == 0.0:
            return None
        return NavigationEstimate(np.random.default_rng(self.nav_seed), sigma=u.nav_sigma,
                                  rate_hz=u.nav_rate_hz, drift=u.nav_drift,
                                  heading_sigma_rad=math.radians(u.heading_sigma_deg))

    @property
    def is_nominal(self) -> bool:
        """Nothing but a steady current: the nominal flight's fast path applies."""
        u = self.uncertainty
        return (u.turbulence_sigma == 0.0 and self.navigation() is None and self.fault is None
                and not any(self.start_offset))

    def to_json(self) -> dict[str, Any]:
        f = self.fault
        return {
            "current_speed_m_s": self.current_speed,
            "current_heading_deg": self.current_heading_deg,
            "current_velocity_m_s": [float(x) for x in self.mean_current],
            "turbulence_seed": self.turbulence_seed,
            "nav_seed": self.nav_seed,
            "thruster_fault": None if f is None else {
                "thruster": f.thruster, "scale": f.scale, "t_start_s": f.t_start},
            "start_offset_m": list(self.start_offset),
        }

    @classmethod
    def from_json(cls, doc: dict[str, Any], uncertainty: Uncertainty) -> RunDisturbance:
        """The inverse of :meth:`to_json` (floats round-trip exactly through JSON)."""
        f = doc["thruster_fault"]
        fault = None if f is None else ThrusterFault(int(f["thruster"]), float(f["scale"]),
                                                     float(f["t_start_s"]))
        off = tuple(float(x) for x in doc["start_offset_m"])
        if len(off) != 3:
            raise ValueError("start_offset_m must have 3 numbers")
        return cls(uncertainty, float(doc["current_speed_m_s"]),
                   float(doc["current_heading_deg"]), int(doc["turbulence_seed"]),
                   int(doc["nav_seed"]), fault, (off[0], off[1], off[2]))


def draw(uncertainty: Uncertainty, rng: np.random.Generator,
         nominal_duration_s: float) -> RunDisturbance:
    """Draw one run's disturbances from ``rng`` (DESIGN.md §10).

    The draws come in a fixed order and all of them are made whatever the probabilities
    and spreads, so changing one setting never shifts another's draws: mean current speed
    and heading (uniform), start offset (normal, 3), fault (uniform < probability),
    faulty thruster (uniform over the thrusters), remaining fraction (uniform), fault time
    (uniform over ``[0, nominal_duration_s]``), then the seeds of the turbulence and the
    navigation error.
    """
    u = uncertainty
    speed = float(rng.uniform(*u.current_speed))
    heading = float(rng.uniform(*u.current_heading_deg))
    offset = rng.normal(0.0, 1.0, 3) * u.start_sigma
    faulty = float(rng.random()) < u.thruster_fault_probability
    thruster = int(rng.integers(N_THRUSTERS))
    scale = float(rng.uniform(*u.thruster_fault_scale))
    t_fault = float(rng.uniform(0.0, max(float(nominal_duration_s), 0.0)))
    seeds = rng.integers(0, _SEED_BOUND, size=2)
    return RunDisturbance(
        u, speed, heading, int(seeds[0]), int(seeds[1]),
        ThrusterFault(thruster, scale, t_fault) if faulty else None,
        (float(offset[0]), float(offset[1]), float(offset[2])),
    )
