"""The compiled monitor and recorder (:mod:`auvsim.monitor_kernel`) against the Python
reference, to the last bit: the float twins, random walks through a farm, a short flight."""

from __future__ import annotations

import math
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from auvcommon.current import CurrentField
from auvsim import monitor_kernel as mk
from auvsim.flight import Recorder
from auvsim.monitor import Monitor

pytestmark = pytest.mark.skipif(not mk.AVAILABLE, reason="numba is not installed")

HALF = (0.2285, 0.2875, 0.127)
SEABED_Z = -50.0


def _bits(x: float) -> bytes:
    return np.float64(x).tobytes()


def _wide(rng: np.random.Generator, n: int) -> np.ndarray:
    """Values over many magnitudes, with zeros, both signs."""
    x = rng.normal(size=n) * np.exp(rng.uniform(-30.0, 30.0, size=n))
    x[rng.random(n) < 0.05] = 0.0
    return x


def test_dist3_is_math_dist_bit_for_bit():
    rng = np.random.default_rng(1)
    a, b = _wide(rng, (6 * 40000)).reshape(2, -1, 3)
    b[::7] = a[::7] + rng.normal(size=b[::7].shape) * 1e-3  # near points
    cases = [(p, q) for p, q in zip(a.tolist(), b.tolist(), strict=True)]
    tiny, big = 5e-324, 1.7e308
    cases += [((tiny, 0.0, 0.0), (0.0, 3 * tiny, 0.0)), ((big, big, 0.0), (-big, 0.0, 0.0)),
              ((math.inf, 0.0, 0.0), (0.0, math.nan, 0.0)),
              ((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0)),
              ((1.0, 2.0, 3.0), (1.0, 2.0, 3.0)), ((-0.0, 0.0, 0.0), (0.0, -0.0, 0.0))]
    for p, q in cases:
        assert _bits(mk.dist3(*p, *q)) == _bits(math.dist(p, q)), (p, q)


def test_pairwise_sum_and_thruster_current_twins():
    from auvsim.thrusters import t200_curve

    rng = np.random.default_rng(2)
    for n in [*range(0, 40), 64, 127, 128]:
        x = _wide(rng, n)
        assert _bits(mk._pairwise8(x, n)) == _bits(float(x.sum()))
    curve = t200_curve(14.8)
    m = _model()
    mon = _monitor(m, thrusters=curve, compiled=True)
    lo, hi = curve.limits
    f = np.concatenate([rng.uniform(1.2 * lo, 1.2 * hi, 4000), rng.uniform(-0.5, 0.5, 2000),
                        [0.0, -0.0, lo, hi, math.nan, math.inf, -math.inf]])
    want = curve.current_for_thrust(f[:32])  # the per-element path, 32 at a time
    for i in range(0, len(f), 32):
        want = curve.current_for_thrust(f[i : i + 32])
        got = [mk._current_for_thrust(mon._kernel.F, v) for v in f[i : i + 32].tolist()]
        assert np.array_equal(np.array(got), want, equal_nan=True)


def test_einsum_sums_as_the_twin_assumes():
    """The twin sums NumPy's three-term einsums as (a0 b0 + a2 b2) + a1 b1 (its order here)."""
    from numpy._core.multiarray import c_einsum

    rng = np.random.default_rng(3)
    for _ in range(300):
        a, b = _wide(rng, 48).reshape(2, 8, 3)
        p = a * b
        assert np.array_equal(c_einsum("ij,ij->i", a, b), (p[:, 0] + p[:, 2]) + p[:, 1])
        x = _wide(rng, 72).reshape(8, 3, 3)
        q = x * b[:, None, :]
        assert np.array_equal(c_einsum("nij,nj->ni", x, b), (q[..., 0] + q[..., 2]) + q[..., 1])


# ---------------------------------------------------------------------------------------
# random walks: the Python and the compiled monitor (and recorder) on the same data


def _xml(n: int) -> tuple[str, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(5)
    side = math.ceil(math.sqrt(n))
    centers = np.array([[14.0 * (i % side), 14.0 * (i // side), -20.0] for i in range(n)])
    centers += rng.uniform(-2.0, 2.0, size=centers.shape)
    radii = rng.uniform(3.0, 5.5, size=n)
    cages = "\n".join(
        f'<geom name="cage_{i}" type="sphere" size="{r}" pos="{c[0]} {c[1]} {c[2]}" '
        f'contype="2" conaffinity="1"/>' for i, (c, r) in enumerate(zip(centers, radii,
                                                                          strict=True)))
    xml = f"""
<mujoco>
  <option timestep="0.005" gravity="0 0 0"/>
  <worldbody>
    <geom name="seabed" type="plane" size="0 0 1" pos="0 0 {SEABED_Z}" contype="2"
          conaffinity="1"/>
    {cages}
    <body name="vehicle" pos="5 5 -10">
      <freejoint/>
      <geom name="hull" type="box" size="{HALF[0]} {HALF[1]} {HALF[2]}" mass="13.5"
            contype="1" conaffinity="2"/>
      <geom name="mast" type="capsule" size="0.05 0.2" pos="0 0 0.2" mass="0.5"
            contype="1" conaffinity="2"/>
      <site name="t1" pos="0.1 0.1 0" zaxis="1 0 0"/>
      <site name="t2" pos="0 0 0.1" zaxis="0 0 1"/>
      <site name="t3" pos="-0.1 0.1 0" zaxis="0 1 0"/>
    </body>
  </worldbody>
  <actuator>
    <general name="thr1" site="t1" gear="0 0 1 0 0 0" ctrlrange="-36 47" ctrllimited="true"/>
    <general name="thr2" site="t2" gear="0 0 1 0 0 0" ctrlrange="-36 47" ctrllimited="true"/>
    <general name="thr3" site="t3" gear="0 0 1 0 0 0" ctrlrange="-36 47" ctrllimited="true"/>
  </actuator>
</mujoco>
"""
    return xml, centers, radii


def _model(n: int = 9) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(_xml(n)[0])


def _monitor(m: mujoco.MjModel, hulls: tuple[str, ...] = ("hull",), **kw) -> Monitor:
    n = sum(1 for g in range(m.ngeom) if m.geom(g).name.startswith("cage_"))
    obstacles = {f"cage_{i}": m.geom(f"cage_{i}").id for i in range(n)}
    obstacles["seabed"] = m.geom("seabed").id
    wp = np.array([[0.0, 0.0, -20.0], [14.0, 0.0, -20.0], [14.0, 0.0, -20.0],
                   [28.0, 14.0, -25.0], [0.0, 28.0, -20.0]])
    kw.setdefault("thruster_actuators", [m.actuator(f"thr{i}").id for i in (1, 2, 3)])
    return Monitor(m, vehicle_body=m.body("vehicle").id, hull_geoms=[m.geom(h).id for h in hulls],
                   obstacles=obstacles, waypoints=wp, inspection_waypoints=[1, 3, 4],
                   arrival_tolerance=2.0, time_limit=50.0, **kw)


def _recorder(m: mujoco.MjModel, mon: Monitor, compiled: bool) -> Recorder:
    world = SimpleNamespace(model=m, qpos_adr=0, dof_adr=0, thruster_actuators=[0, 1, 2])
    return Recorder(world, mon, capacity=8, compiled=compiled)  # type: ignore[arg-type]


def _same_sample(a, b) -> None:
    assert (_bits(a.t), a.nearest_obstacle, a.segment, a.in_contact) == \
        (_bits(b.t), b.nearest_obstacle, b.segment, b.in_contact)
    assert _bits(a.clearance) == _bits(b.clearance)
    assert _bits(a.cross_track) == _bits(b.cross_track)
    assert a.position.tobytes() == b.position.tobytes()


CURRENTS = {
    "still": None,
    "uniform": CurrentField.uniform((0.3, -0.2, 0.05), seabed_z=SEABED_Z, surface_z=0.0),
    "power-law": CurrentField((0.4, 0.1, 0.0), "power-law", 1.0 / 7.0, seabed_z=SEABED_Z,
                              surface_z=0.0),
}


@pytest.mark.parametrize("current", list(CURRENTS))
def test_compiled_monitor_and_recorder_are_the_python_ones_along_random_walks(current):
    from auvsim.thrusters import t200_curve

    m = _model(9)
    d = mujoco.MjData(m)
    curve = t200_curve(14.8)
    kw = dict(current=CURRENTS[current], thrusters=curve, hotel_load_w=20.0)
    hulls = ("hull", "mast") if current == "uniform" else ("hull",)
    py, co = _monitor(m, hulls, **kw), _monitor(m, hulls, compiled=True, **kw)
    both = _monitor(m, hulls, compiled=True, **kw)  # observe_check, the flight loop's call
    assert py._kernel is None and co._kernel is not None
    assert co._kernel.water == {"still": mk.WATER_STILL, "uniform": mk.WATER_UNIFORM,
                                "power-law": mk.WATER_GIVEN}[current]
    rp, rc = _recorder(m, py, False), _recorder(m, co, True)
    rng = np.random.default_rng(11)
    p = np.array([-2.0, -2.0, -20.0])
    d.qpos[:3] = p
    mujoco.mj_forward(m, d)
    for mon in (py, co, both):
        mon.start(d)
    ref = None
    contacts = 0
    for step in range(700):
        if step % 150 == 149:  # a jump: by an inspection point, or anywhere
            p = rng.uniform([-6, -6, -49.8], [40, 40, -5]) if step % 300 == 299 else \
                py.path.waypoints[1 + step // 300 * 2] + rng.normal(size=3) * 0.3
        else:
            p = p + rng.normal(size=3) * 0.08 + np.array([0.05, 0.05, 0.0])
        d.qpos[:3] = p
        quat = np.array([1.0, *(rng.normal(size=3) * 0.2)])
        d.qpos[3:7] = quat / np.linalg.norm(quat)
        d.qvel[:] = rng.normal(size=6) * 0.5
        # commands across the dead band and at the limits (saturation)
        d.ctrl[:] = rng.choice([-36.0, 47.0, 0.0, 0.1, -0.05, *rng.uniform(-40, 50, 3)], 3)
        d.act[:] = 0.0
        d.time = 0.04 * step
        mujoco.mj_forward(m, d)
        dt = 0.04 if step else 0.0
        if d.ncon:
            contacts += 1
            assert py.observe_contacts(d, d.time) == co.observe_contacts(d, d.time) == \
                both.observe_contacts(d, d.time)
        stop = both.observe_check(d, dt)
        _same_sample(py.observe(d, dt), co.observe(d, dt))
        assert py.check(d) == co.check(d) == stop
        for mon in (py, co):  # a trajectory row at the same state, then after a move
            assert mon.clearance_and_cross_track(d) is not None
        a, b = py.clearance_and_cross_track(d), co.clearance_and_cross_track(d)
        assert _bits(a[0]) == _bits(b[0]) and _bits(a[1]) == _bits(b[1])
        if step % 3 == 0:
            ref = SimpleNamespace(segment=step % 4, position_ref=rng.normal(size=3))
        rp.sample(d, ref, step % 3)
        rc.sample(d, ref, step % 3)
        d.qpos[:3] = p + rng.normal(size=3) * 0.03
        mujoco.mj_kinematics(m, d)
        rp.sample(d, ref, 1)
        rc.sample(d, ref, 1)
    assert contacts > 0
    # a NaN state: measured in full, and both stop
    d.qpos[0] = math.nan
    mujoco.mj_kinematics(m, d)
    stop = both.observe_check(d, 0.04)
    _same_sample(py.observe(d, 0.04), co.observe(d, 0.04))
    assert py.check(d) == co.check(d) == stop and stop[0] == "diverged"
    rp.sample(d, ref, 0)
    rc.sample(d, ref, 0)
    assert repr(py.result(d)) == repr(co.result(d)) == repr(both.result(d))
    res = co.result(d)
    assert res.contacts > 0 and res.inspection_points_reached > 0 and res.saturation_time_s > 0
    assert res.thruster_electrical_j > 0
    a, b = rp.arrays(), rc.arrays()
    assert a.keys() == b.keys() and rc.n == rp.n > 8  # grown past its capacity
    for k in a:
        assert a[k].dtype == b[k].dtype and a[k].tobytes() == b[k].tobytes(), k


def test_check_codes_and_messages_are_the_python_ones():
    m = _model(4)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    py, co = _monitor(m), _monitor(m, compiled=True)
    for mon in (py, co):
        mon.start(d)
    d.time = 12.5
    assert py.check(d) is None and co.check(d) is None
    d.warning.number[2] += 1  # a new MuJoCo warning after the healthy t = 12.5 s
    d.time = 13.0
    assert py.check(d) == co.check(d) and "after t = 12.500 s" in co.check(d)[1]
    d.warning.number[2] -= 1
    d.time = 50.0
    assert py.check(d) == co.check(d) and co.check(d)[0] == "time_limit"


def test_unsupported_monitors_run_the_python_path():
    m = _model(4)
    # thrusters out of order: not a slice of the actuators, so no compiled twin
    mon = _monitor(m, compiled=True, thruster_actuators=[m.actuator("thr2").id,
                                                         m.actuator("thr1").id])
    assert mon._kernel is None
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    mon.start(d)
    ref = _monitor(m, thruster_actuators=[m.actuator("thr2").id, m.actuator("thr1").id])
    ref.start(d)
    _same_sample(mon.observe(d, 0.04), ref.observe(d, 0.04))


def test_a_short_flight_is_the_same_compiled_or_not(group_a, group_a_plan):
    from auvsim.flight import assemble, fly

    out = {}
    for compiled in (False, True):
        fl = assemble(group_a, group_a_plan, time_limit=2.0, compiled_hydrodynamics=compiled)
        assert (fl.monitor._kernel is not None) == compiled
        assert (fl.recorder._rec is not None) == compiled
        log = fly(fl)
        out[compiled] = (fl.recorder.arrays(), repr(fl.monitor.result(fl.data)), log.status)
    (a, ra, sa), (b, rb, sb) = out[False], out[True]
    assert sa == sb == "time_limit" and ra == rb
    for k in a:
        assert a[k].tobytes() == b[k].tobytes(), k
