"""The mission monitor on a small hand-made MJCF: exact geometry, events, energy, health."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from auvcommon.current import CurrentField
from auvcommon.path import Path
from auvsim.monitor import Monitor

HALF = np.array([0.2285, 0.2875, 0.127])  # BlueROV2 Heavy hull half-extents (DESIGN.md §9)
CAGE_C = np.array([20.0, 25.0, -20.0])
CAGE_R = 8.0
SEABED_Z = -50.0

XML = f"""
<mujoco>
  <option timestep="0.005" gravity="0 0 0"/>
  <worldbody>
    <geom name="seabed" type="plane" size="0 0 1" pos="0 0 {SEABED_Z}" contype="2"
          conaffinity="1"/>
    <geom name="cage_1" type="sphere" size="{CAGE_R}" pos="{CAGE_C[0]} {CAGE_C[1]} {CAGE_C[2]}"
          contype="{{cage_contype}}" conaffinity="{{cage_conaff}}"/>
    <body name="vehicle" pos="5 5 -10">
      <freejoint/>
      <geom name="hull" type="box" size="{HALF[0]} {HALF[1]} {HALF[2]}" mass="13.5"
            contype="1" conaffinity="2"/>
      <site name="t1" pos="0.1 0.1 0" zaxis="1 0 0"/>
      <site name="t2" pos="0 0 0.1" zaxis="0 0 1"/>
    </body>
  </worldbody>
  <actuator>
    <general name="thr1" site="t1" gear="0 0 1 0 0 0" ctrlrange="-40 50" ctrllimited="true"/>
    <general name="thr2" site="t2" gear="0 0 1 0 0 0" ctrlrange="-40 50" ctrllimited="true"/>
  </actuator>
</mujoco>
"""


def _model(contacts: bool = True) -> mujoco.MjModel:
    xml = XML.replace("{cage_contype}", "2" if contacts else "0")
    xml = xml.replace("{cage_conaff}", "1" if contacts else "0")
    return mujoco.MjModel.from_xml_string(xml)


def _monitor(m: mujoco.MjModel, **kw) -> Monitor:
    kw.setdefault("waypoints", np.array([[5.0, 5.0, -10.0], [20.0, 5.0, -10.0]]))
    return Monitor(
        m,
        vehicle_body=m.body("vehicle").id,
        hull_geoms=[m.geom("hull").id],
        obstacles={"cage_1": m.geom("cage_1").id, "seabed": m.geom("seabed").id},
        thruster_actuators=[m.actuator("thr1").id, m.actuator("thr2").id],
        **kw,
    )


def _place(m, d, pos, quat=(1.0, 0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0)):
    d.qpos[:3] = pos
    d.qpos[3:7] = quat
    d.qvel[:] = 0.0
    d.qvel[:3] = vel
    mujoco.mj_forward(m, d)


def _exact_box_sphere(p, R, c, r):
    q = R.T @ (c - p)
    return float(np.linalg.norm(q - np.clip(q, -HALF, HALF)) - r)


def _exact_box_seabed(p, R):
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return float(np.min((p + (corners * HALF) @ R.T)[:, 2]) - SEABED_Z)


def test_clearance_matches_exact_box_geometry_at_random_poses():
    m = _model()
    d = mujoco.MjData(m)
    mon = _monitor(m)
    rng = np.random.default_rng(7)
    for _ in range(20):
        # positions around the cage, from near its surface to far away, random attitude
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        p = CAGE_C + direction * (CAGE_R + rng.uniform(0.5, 15.0))
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        _place(m, d, p, quat)
        R = d.xmat[m.body("vehicle").id].reshape(3, 3)
        got = mon.clearance(d)
        assert got[0] == pytest.approx(_exact_box_sphere(p, R, CAGE_C, CAGE_R), abs=1e-9)
        assert got[1] == pytest.approx(_exact_box_seabed(p, R), abs=1e-9)


def test_contact_through_cage_is_one_event_naming_the_cage():
    m = _model()
    d = mujoco.MjData(m)
    mon = _monitor(m)
    # start 1 m outside the cage's -x surface, drive into it at 1 m/s for 2 s
    start = CAGE_C - np.array([CAGE_R + HALF[0] + 1.0, 0.0, 0.0])
    _place(m, d, start, vel=(1.0, 0.0, 0.0))
    mon.start(d)
    dt = 0.02
    for _ in range(100):
        d.qvel[:3] = [1.0, 0.0, 0.0]  # keep pushing: the contact decelerates it
        for _ in range(4):
            mujoco.mj_step(m, d)
        mon.observe(d, dt)
    res = mon.result(d)
    assert res.contacts == 1
    ev = res.contact_events[0]
    assert ev.obstacle == "cage_1"
    # the hull face reaches the surface after 1 m at 1 m/s
    assert ev.time == pytest.approx(1.0, abs=2 * dt)
    assert ev.penetration_m > 0.0
    assert ev.observations > 10
    assert res.min_clearance_m < 0.0
    assert res.min_clearance_obstacle == "cage_1"
    assert np.linalg.norm(np.array(ev.position) - CAGE_C) == pytest.approx(CAGE_R, abs=0.5)


def test_penetration_is_caught_even_when_collisions_are_filtered_out():
    m = _model(contacts=False)  # the cage cannot collide: MuJoCo reports nothing
    d = mujoco.MjData(m)
    mon = _monitor(m)
    inside = CAGE_C - np.array([CAGE_R - 0.3, 0.0, 0.0])
    _place(m, d, inside)
    mon.start(d)
    assert d.ncon == 0
    s = mon.observe(d, 0.02)
    res = mon.result(d)
    assert s.in_contact
    assert res.contacts == 1 and res.contact_events[0].obstacle == "cage_1"
    assert res.contact_events[0].penetration_m == pytest.approx(0.3 + HALF[0], abs=1e-9)


def test_separate_touches_are_separate_events_and_a_clear_run_has_none():
    m = _model(contacts=False)
    d = mujoco.MjData(m)
    mon = _monitor(m, merge_gap_s=0.25)
    inside = CAGE_C - np.array([CAGE_R, 0.0, 0.0])
    outside = CAGE_C - np.array([CAGE_R + 3.0, 0.0, 0.0])
    mon.start(d)
    for k, where in enumerate([outside, inside, inside, outside, outside, outside, inside]):
        d.time = 0.1 * k
        _place(m, d, where)
        mon.observe(d, 0.1)
    res = mon.result(d)
    assert [e.time for e in res.contact_events] == pytest.approx([0.1, 0.6])
    assert res.contact_events[0].t_end == pytest.approx(0.2)
    # a run that stays outside has no event and a positive clearance
    mon.start(d)
    _place(m, d, outside)
    mon.observe(d, 0.1)
    assert mon.result(d).contacts == 0
    assert mon.result(d).min_clearance_m == pytest.approx(3.0 - HALF[0], abs=1e-9)


def test_cross_track_rms_and_max_and_inspection_reached():
    m = _model()
    d = mujoco.MjData(m)
    wp = np.array([[0.0, 0.0, -10.0], [10.0, 0.0, -10.0], [10.0, 10.0, -10.0]])
    mon = _monitor(m, waypoints=wp, inspection_waypoints=[1], inspection_labels=["cage_1/1"],
                   arrival_tolerance=0.5)
    mon.start(d)
    offsets = [0.0, 1.0, 2.0, 0.3]
    for k, off in enumerate(offsets[:3]):
        d.time = float(k)
        _place(m, d, [2.0 + k, off, -10.0])
        mon.observe(d, 1.0)
    d.time = 3.0
    _place(m, d, [9.8, -0.3, -10.0])  # 0.3 m off the path, 0.36 m from the waypoint
    mon.observe(d, 1.0)
    res = mon.result(d)
    assert res.cross_track_max_m == pytest.approx(2.0)
    assert res.cross_track_rms_m == pytest.approx(math.sqrt(np.mean(np.square(offsets))))
    (insp,) = res.inspections
    assert insp.reached and insp.t_reached == 3.0 and insp.label == "cage_1/1"
    assert insp.min_distance_m == pytest.approx(math.hypot(0.2, 0.3))
    assert res.inspection_points_reached == 1


def test_inspection_not_reached_outside_tolerance():
    m = _model()
    d = mujoco.MjData(m)
    wp = np.array([[0.0, 0.0, -10.0], [10.0, 0.0, -10.0]])
    mon = _monitor(m, waypoints=wp, inspection_waypoints=[1], arrival_tolerance=0.5)
    mon.start(d)
    _place(m, d, [10.0, 0.6, -10.0])
    mon.observe(d, 0.02)
    res = mon.result(d)
    assert not res.inspections[0].reached and res.inspection_points_reached == 0
    assert res.inspections[0].min_distance_m == pytest.approx(0.6)


def test_energy_is_thrust_times_speed_through_water_along_axis():
    m = _model()
    d = mujoco.MjData(m)
    mon = _monitor(m)
    # thruster 1 pushes along body x with 30 N; vehicle moves at (0.5, 0.2, 0.1) m/s
    d.ctrl[:] = [30.0, -10.0]
    _place(m, d, [5.0, 5.0, -10.0], vel=(0.5, 0.2, 0.1))
    mon.start(d)
    mon.observe(d, 0.1)
    res = mon.result(d)
    assert res.energy_j == pytest.approx((30.0 * 0.5 + 10.0 * 0.1) * 0.1, rel=1e-12)
    assert res.thrust_impulse_ns == pytest.approx(40.0 * 0.1)
    # in a current equal to the vehicle's velocity the thrusters do no work on the water
    cur = CurrentField(np.array([0.5, 0.2, 0.1]))
    mon_c = _monitor(m, current=cur)
    mon_c.start(d)
    mon_c.observe(d, 0.1)
    assert mon_c.result(d).energy_j == pytest.approx(0.0, abs=1e-12)
    # holding still against a 0.3 m/s head current costs |F| * 0.3 on thruster 1
    _place(m, d, [5.0, 5.0, -10.0])
    mon_h = _monitor(m, current=CurrentField(np.array([-0.3, 0.0, 0.0])))
    mon_h.start(d)
    mon_h.observe(d, 0.1)
    assert mon_h.result(d).energy_j == pytest.approx(30.0 * 0.3 * 0.1, rel=1e-12)


def test_electrical_energy_is_published_current_at_supply_voltage_plus_hotel():
    from auvsim.thrusters import t200_curve

    m = _model()
    d = mujoco.MjData(m)
    curve = t200_curve(16.0)
    lo, hi = curve.limits
    m.actuator_ctrlrange[:] = (lo, hi)
    mon = _monitor(m, thrusters=curve, hotel_load_w=30.0)
    d.ctrl[:] = [hi, lo]  # full forward (1900 us) and full reverse (1100 us)
    _place(m, d, [5.0, 5.0, -10.0])
    mon.start(d)
    mon.observe(d, 0.1)
    mon.observe(d, 0.1)
    res = mon.result(d)
    # Blue Robotics' 16 V sheet: 23.83 A at 1900 us, 24.30 A at 1100 us
    assert res.thruster_electrical_j == pytest.approx(16.0 * (23.83 + 24.30) * 0.2, rel=1e-12)
    assert res.hotel_electrical_j == pytest.approx(30.0 * 0.2, rel=1e-12)
    assert res.electrical_energy_j == pytest.approx(res.thruster_electrical_j + 6.0)
    # the mechanical figure stays beside it: zero for a vehicle at rest
    assert res.energy_j == 0.0


def test_saturation_time_counts_commands_at_their_limits():
    m = _model()
    d = mujoco.MjData(m)
    mon = _monitor(m)
    mon.start(d)
    for ctrl in ([50.0, 0.0], [49.0, 0.0], [10.0, -40.0], [50.0, -40.0]):
        d.ctrl[:] = ctrl
        mujoco.mj_forward(m, d)
        mon.observe(d, 0.02)
    res = mon.result(d)
    assert res.saturation_time_s == pytest.approx(0.06)
    assert res.saturation_by_thruster_s == pytest.approx([0.04, 0.04])


def test_check_stops_on_nan_warning_and_time_limit(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    m = _model()
    d = mujoco.MjData(m)
    mon = _monitor(m, time_limit=1.0)
    _place(m, d, [5.0, 5.0, -10.0])
    mon.start(d)
    assert mon.check(d) is None
    d.ctrl[0] = math.nan  # MuJoCo zeroes a bad control and raises mjWARN_BADCTRL
    mujoco.mj_step(m, d)
    status, msg = mon.check(d)
    assert status == "mujoco_warning" and "mjWARN_BADCTRL" in msg
    assert mon.warnings(d) == {"mjWARN_BADCTRL": 1}
    mon.start(d)  # a new baseline: the old warning no longer counts
    assert mon.check(d) is None
    d.qvel[0] = math.inf
    assert mon.check(d)[0] == "diverged"
    d.qvel[0] = 0.0
    d.time = 1.0
    status, msg = mon.check(d)
    assert status == "time_limit" and "1.0 s" in msg


def test_monitor_rejects_a_model_without_hull_or_site_thrusters():
    m = _model()
    with pytest.raises(ValueError, match="at least one hull geom"):
        Monitor(m, vehicle_body=1, hull_geoms=[], obstacles={"c": 1}, thruster_actuators=[0],
                waypoints=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="inspection_labels must match"):
        _monitor(m, inspection_waypoints=[1], inspection_labels=["a", "b"])


def test_cross_track_shortcut_is_exact_along_a_random_walk():
    rng = np.random.default_rng(3)
    w = np.cumsum(rng.normal(size=(30, 3)) * 5.0, axis=0)
    w[5] = w[4]  # a zero-length segment
    mon = _monitor(_model(), waypoints=w)
    path = Path(w)
    p = w[0].copy()
    worst = 0.0
    for i in range(3000):
        p = p + rng.normal(size=3) * 0.05 if i % 500 else w[rng.integers(len(w))] + 1.0
        got, seg = mon.cross_track(p)
        want, _ = path.nearest(p)
        worst = max(worst, abs(got - want))
        # the returned segment really is at that distance
        assert path.distances(p)[seg] == pytest.approx(got, abs=1e-12)
    assert worst < 1e-12


def test_flown_path_length_sums_the_observed_displacements():
    m = _model()
    d = mujoco.MjData(m)
    mon = _monitor(m)
    _place(m, d, [5.0, 5.0, -10.0])
    mon.start(d)
    for p in ([8.0, 9.0, -10.0], [8.0, 9.0, -22.0], [8.0, 9.0, -22.0]):
        _place(m, d, p)
        mon.observe(d, 0.02)
    assert mon.result(d).path_length_m == pytest.approx(5.0 + 12.0)


def test_contacts_between_observations_are_kept_and_merged():
    m = _model()
    d = mujoco.MjData(m)
    mon = _monitor(m, merge_gap_s=0.25)
    touch = CAGE_C - np.array([CAGE_R + HALF[0] - 0.01, 0.0, 0.0])  # 1 cm into the net
    clear = CAGE_C - np.array([CAGE_R + 3.0, 0.0, 0.0])
    _place(m, d, clear)
    mon.start(d)
    _place(m, d, touch)
    assert d.ncon == 1
    assert mon.observe_contacts(d, 0.05)  # a graze seen only at a physics step
    d.time = 0.1
    _place(m, d, clear)
    assert not mon.observe(d, 0.1).in_contact
    (ev,) = mon.result(d).contact_events
    assert (ev.obstacle, ev.time, ev.t_end) == ("cage_1", 0.05, 0.05)
    assert ev.penetration_m == pytest.approx(0.01, abs=1e-6)
    _place(m, d, touch)
    mon.observe_contacts(d, 0.2)  # within merge_gap_s of the last: the same event
    assert mon.result(d).contacts == 1 and mon.result(d).contact_events[0].t_end == 0.2
    _place(m, d, clear)
    assert not mon.observe_contacts(d, 0.3)


# ---------------------------------------------------------------------------------------
# the monitor's shortcuts are exact: NumPy's sums, and the pruned clearance


def test_pairwise_sum_is_numpys_sum_bit_for_bit():
    from auvsim.monitor import pairwise_sum

    rng = np.random.default_rng(11)
    for n in [*range(0, 40), 127, 128, 129, 300]:
        for _ in range(20):
            x = rng.normal(size=n) * 10.0 ** rng.integers(-8, 9, size=n)
            assert repr(pairwise_sum(x.tolist())) == repr(float(x.sum())), n
        zeros = np.full(n, -0.0)
        assert repr(pairwise_sum(zeros.tolist())) == repr(float(zeros.sum())), n


def _farm(n: int, contacts: bool = True) -> tuple[mujoco.MjModel, np.ndarray, np.ndarray]:
    """A hull box among ``n`` spherical cages on a 14 m grid above a seabed plane."""
    rng = np.random.default_rng(5)
    side = math.ceil(math.sqrt(n))
    centers = np.array([[14.0 * (i % side), 14.0 * (i // side), -20.0] for i in range(n)])
    centers += rng.uniform(-2.0, 2.0, size=centers.shape)
    radii = rng.uniform(3.0, 5.5, size=n)
    bits = 'contype="2" conaffinity="1"' if contacts else 'contype="0" conaffinity="0"'
    cages = "\n".join(
        f'<geom name="cage_{i}" type="sphere" size="{r}" pos="{c[0]} {c[1]} {c[2]}" {bits}/>'
        for i, (c, r) in enumerate(zip(centers, radii, strict=True)))
    xml = XML.replace(
        XML[XML.index('    <geom name="cage_1"'):XML.index("    <body")], cages + "\n")
    return mujoco.MjModel.from_xml_string(xml), centers, radii


def _farm_monitor(m: mujoco.MjModel, n: int) -> Monitor:
    obstacles = {f"cage_{i}": m.geom(f"cage_{i}").id for i in range(n)}
    obstacles["seabed"] = m.geom("seabed").id
    return Monitor(m, vehicle_body=m.body("vehicle").id, hull_geoms=[m.geom("hull").id],
                   obstacles=obstacles, waypoints=np.array([[0.0, 0.0, -20.0],
                                                            [50.0, 50.0, -20.0]]),
                   thruster_actuators=[m.actuator("thr1").id, m.actuator("thr2").id])


def test_clearance_bounds_are_below_every_distance():
    m, centers, radii = _farm(9)
    d = mujoco.MjData(m)
    mon = _farm_monitor(m, 9)
    rng = np.random.default_rng(2)
    for _ in range(300):
        quat = rng.normal(size=4)
        p = rng.uniform([-8.0, -8.0, -49.9], [40.0, 40.0, -5.0])
        _place(m, d, p, quat / np.linalg.norm(quat))
        mon._bounds_at(d, d.xpos[m.body("vehicle").id].tolist())
        exact = mon._clearance(d)
        for j, b in mon._lb.items():
            assert b <= exact[j]


def test_pruned_clearance_is_the_full_minimum_exactly_along_random_walks():
    n = 16
    m, centers, radii = _farm(n)
    d = mujoco.MjData(m)
    mon = _farm_monitor(m, n)
    names = mon.obstacle_names
    rng = np.random.default_rng(8)
    calls = 0
    real = mujoco.mj_geomDistance

    def counted(*args):
        nonlocal calls
        calls += 1
        return real(*args)

    p = np.array([-4.0, -4.0, -20.0])
    _place(m, d, p)
    mon.start(d)
    by = dict.fromkeys(names, math.inf)
    best, best_obs = math.inf, ""
    full_calls = 0
    for step in range(1500):
        # a wander through the farm at 0.05 m a step, with a jump now and then
        p = p + rng.normal(size=3) * 0.05 if step % 300 else rng.uniform([-6, -6, -49.8],
                                                                         [50, 50, -5])
        p = p + np.array([0.03, 0.03, 0.0])
        quat = np.array([1.0, *(rng.normal(size=3) * 0.1)])
        _place(m, d, p, quat / np.linalg.norm(quat))
        full = mon._clearance(d)
        full_calls += len(full)
        want = min(full)
        for name, c in zip(names, full, strict=True):
            by[name] = min(by[name], c)
        if want < best:
            best, best_obs = want, names[full.index(want)]
        mujoco.mj_geomDistance = counted
        try:
            s = mon.observe(d, 0.04)
            row_clear, row_ct = mon.clearance_and_cross_track(d)
        finally:
            mujoco.mj_geomDistance = real
        assert s.clearance == want and s.nearest_obstacle == names[full.index(want)]
        assert row_clear == float(np.min(full)) and row_ct == s.cross_track
        # moved without an observation: the row measures again, pruned, exactly
        _place(m, d, p + [0.02, -0.01, 0.0])
        assert mon.clearance_and_cross_track(d)[0] == float(mon.clearance(d).min())
        assert mon._min_clearance(d) == float(mon.clearance(d).min())
    res = mon.result(d)
    assert res.clearance_by_obstacle == by
    assert (res.min_clearance_m, res.min_clearance_obstacle) == (best, best_obs)
    assert calls < 0.5 * full_calls  # the bounds did skip most far cages


def test_a_cage_skipped_by_its_bound_is_measured_again_when_the_vehicle_returns():
    # no MuJoCo contacts at all: only the negative clearance can show the cut
    n = 9
    m, centers, radii = _farm(n, contacts=False)
    d = mujoco.MjData(m)
    mon = _farm_monitor(m, n)
    c0, r0 = centers[0], radii[0]
    away = c0 - np.array([r0 + 1.0, 0.0, 0.0])
    _place(m, d, away)
    mon.start(d)
    t = 0.0

    def fly(xs):
        nonlocal t
        for x in xs:
            t += 0.04
            d.time = t
            _place(m, d, away + [x, 0.0, 0.0])
            mon.observe(d, 0.04)

    fly(np.linspace(0.0, -25.0, 200))  # leave cage_0 for 25 m: its bound skips it
    assert 0 not in mon._active and mon.result(d).contacts == 0
    fly(np.linspace(-25.0, 2.0 * r0 + 2.0, 400))  # and come back straight through it
    res = mon.result(d)
    assert [e.obstacle for e in res.contact_events] == ["cage_0"]
    assert res.min_clearance_obstacle == "cage_0"
    # the deepest point is the cage's centre, where the box's nearest face is 0.127 m off
    assert res.max_penetration_m == pytest.approx(r0 + HALF[2], abs=0.01)
