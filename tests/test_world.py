"""The generated farm worlds: geometry from the scenario, filtering, contacts, cameras."""

from __future__ import annotations

import itertools
import math
from typing import Any

import mujoco
import numpy as np
import pytest

from auvcommon.errors import PlanFileError
from auvsim.hydro import Hydrodynamics
from auvsim.world import (
    OBSTACLE_BITS,
    PLAN_GROUP,
    VEHICLE_BITS,
    World,
    build_world,
)
from planner.scenario import inspection_points, load_scenario


@pytest.fixture(scope="module")
def group_a() -> World:
    s = load_scenario("group-a")
    wps = [s.start, [12.0, 5.0, -12.0], [12.0, 5.0, -12.0], [10.0, 25.0, -20.0], s.start]
    return build_world(s, waypoints=wps)


def _can_collide(m: mujoco.MjModel, g1: int, g2: int) -> bool:
    return bool(m.geom_contype[g1] & m.geom_conaffinity[g2]
                or m.geom_contype[g2] & m.geom_conaffinity[g1])


def test_group_a_has_its_five_cages_at_the_scenario_geometry(group_a: World) -> None:
    m, s = group_a.model, group_a.scenario
    assert list(group_a.cage_geoms) == [f"cage_{i}" for i in range(1, 6)]
    for cage in s.cages:
        g = group_a.cage_geoms[cage.name]
        assert m.geom(g).name == cage.name
        assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        np.testing.assert_array_equal(m.geom_pos[g], cage.center)
        assert m.geom_size[g, 0] == cage.radius
    seabed = group_a.seabed_geom
    assert m.geom_type[seabed] == mujoco.mjtGeom.mjGEOM_PLANE
    assert m.geom_pos[seabed, 2] == s.workspace.seabed_z == -50.0


def test_vehicle_starts_at_the_first_waypoint_facing_the_next(group_a: World) -> None:
    data = group_a.make_data()
    s = group_a.scenario
    np.testing.assert_allclose(data.xpos[group_a.vehicle_body], s.start, atol=1e-12)
    np.testing.assert_allclose(data.qpos[group_a.qpos_adr : group_a.qpos_adr + 3], s.start)
    heading = data.xmat[group_a.vehicle_body].reshape(3, 3)[:, 0]
    to_first = np.array([12.0, 5.0, -12.0]) - s.start
    to_first[2] = 0.0
    np.testing.assert_allclose(heading, to_first / np.linalg.norm(to_first), atol=1e-12)
    # the depth sensor reads the pressure port's depth
    port = data.site_xpos[group_a.sites["pressure"]]
    assert group_a.depth(data) == pytest.approx(-port[2], abs=1e-6)
    assert group_a.start_yaw == pytest.approx(math.atan2(to_first[1], to_first[0]))
    # without a start pose the vehicle starts at the plan's first waypoint, G or not
    w = build_world(s, waypoints=[[30.0, 40.0, -5.0], [30.0, 40.0, -9.0], [20.0, 40.0, -9.0]])
    np.testing.assert_allclose(w.make_data().xpos[w.vehicle_body], [30, 40, -5], atol=1e-12)
    assert w.start_yaw == pytest.approx(math.pi)  # facing the first waypoint not below it
    w = build_world(s, vehicle_start=[30.0, 40.0, -5.0, math.pi / 2])
    d = w.make_data()
    np.testing.assert_allclose(d.xpos[w.vehicle_body], [30, 40, -5], atol=1e-12)
    np.testing.assert_allclose(d.xmat[w.vehicle_body].reshape(3, 3)[:, 0], [0, 1, 0],
                               atol=1e-12)


def test_only_vehicle_obstacle_pairs_can_collide(group_a: World) -> None:
    m = group_a.model
    obstacles = set(group_a.obstacle_geoms.values())
    hull = set(group_a.hull_geoms)
    for g in obstacles:
        assert (m.geom_contype[g], m.geom_conaffinity[g]) == OBSTACLE_BITS
    for g in hull:
        assert (m.geom_contype[g], m.geom_conaffinity[g]) == VEHICLE_BITS
    collidable = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    assert set(collidable) == obstacles | hull
    for g1, g2 in itertools.combinations(range(m.ngeom), 2):
        if _can_collide(m, g1, g2):
            assert {g1, g2} & hull and {g1, g2} & obstacles, (m.geom(g1).name, m.geom(g2).name)


def test_cages_and_seabed_cannot_touch_even_when_they_overlap(group_a: World) -> None:
    """By construction: overlap two cages and sink one into the seabed -> no contact."""
    m = mujoco.MjModel.from_xml_string(group_a.xml, group_a.assets)
    c1, c2 = group_a.cage_geoms["cage_1"], group_a.cage_geoms["cage_2"]
    m.geom_pos[c2] = m.geom_pos[c1] + [3.0, 0.0, 0.0]
    m.geom_pos[c1, 2] = group_a.scenario.workspace.seabed_z + 2.0
    data = mujoco.MjData(m)
    mujoco.mj_forward(m, data)
    assert data.ncon == 0
    # twice impossible: the bits forbid it, and all obstacles are static world-body geoms
    assert all(m.geom_bodyid[g] == 0 for g in group_a.obstacle_geoms.values())


def test_vehicle_pushed_into_a_cage_makes_contact(group_a: World) -> None:
    cage = group_a.scenario.cage("cage_1")
    g = group_a.cage_geoms["cage_1"]
    start = cage.center + np.array([-(cage.radius + 1.0), 0.0, 0.0])
    w = build_world(group_a.scenario, vehicle_start=list(start) + [0.0])
    m, data = w.model, w.make_data()
    hydro = Hydrodynamics(m, w.vehicle_body)
    data.xfrc_applied[w.vehicle_body, 0] = 80.0  # towards the cage center
    touched, deepest = 0.0, 0.0
    for _ in range(800):
        hydro.step(data, 1)
        for c in data.contact[: data.ncon]:
            pair = {int(c.geom1), int(c.geom2)}
            assert pair & set(w.hull_geoms)
            if g in pair:
                touched = touched or data.time
                deepest = max(deepest, -float(c.dist))
    assert touched > 0.0, "no vehicle-cage contact"
    assert 0.0 < deepest < 0.05
    assert w.obstacle_name(g) == "cage_1"
    centre_dist = np.linalg.norm(data.xpos[w.vehicle_body] - cage.center)
    assert centre_dist > cage.radius  # pushed against the net, not through it


def test_vehicle_resting_on_the_seabed_makes_contact(group_a: World) -> None:
    s = group_a.scenario
    w = build_world(s, vehicle_start=[60.0, 50.0, s.workspace.seabed_z + 0.5])
    m, data = w.model, w.make_data()
    hydro = Hydrodynamics(m, w.vehicle_body)
    data.ctrl[4:8] = 40.0  # vertical thrusters push down
    hydro.step(data, 600)
    names = {w.obstacle_name(int(c.geom1)) or w.obstacle_name(int(c.geom2))
             for c in data.contact[: data.ncon]}
    assert names == {"seabed"}
    assert data.xpos[w.vehicle_body][2] > s.workspace.seabed_z  # standing on it


@pytest.mark.parametrize("name", ["group-a", "group-b"])
def test_world_steps_ten_seconds_of_random_thrust_cleanly(name: str) -> None:
    s = load_scenario(name)
    w = build_world(s, waypoints=[s.start, s.start + [5.0, 5.0, -2.0], s.start])
    m, data = w.model, w.make_data()
    hydro = Hydrodynamics(m, w.vehicle_body, current=s.current)
    rng = np.random.default_rng(3)
    lo, hi = m.actuator_ctrlrange[list(w.thruster_actuators)].T
    for _ in range(20):
        data.ctrl[list(w.thruster_actuators)] = rng.uniform(lo, hi)
        hydro.step(data, round(0.5 / m.opt.timestep))
    assert data.time == pytest.approx(10.0)
    assert not np.any(data.warning.number), data.warning.number
    for field in (data.qpos, data.qvel, data.act, data.sensordata):
        assert np.all(np.isfinite(field))
    assert np.linalg.norm(data.qpos[:3] - s.start) < 10.0


def test_plan_visuals_are_visual_only_and_where_the_plan_is(group_a: World) -> None:
    m = group_a.model
    data = group_a.make_data()
    wps = group_a.waypoints
    # the path (3 non-zero segments) and the 5 waypoint markers are one mesh each,
    # so a long plan costs the physics nothing; their vertices lie where the plan is
    assert len(group_a.path_geoms) == len(group_a.waypoint_geoms) == 1
    for g, nvert, off in ((group_a.path_geoms[0], 3 * (2 * 6 + 2), 0.0),
                          (group_a.waypoint_geoms[0], 5 * 6, 0.1)):
        mesh = m.geom_dataid[g]
        adr, n = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
        assert n == nvert
        R = data.geom_xmat[g].reshape(3, 3)
        verts = m.mesh_vert[adr : adr + n] @ R.T + data.geom_xpos[g]
        nearest = np.linalg.norm(verts[:, None] - wps[None], axis=-1).min(axis=0)
        np.testing.assert_allclose(nearest, off, atol=1e-5)
    pts = inspection_points(group_a.scenario)
    assert len(group_a.inspection_geoms) == len(pts) == 10
    for g, p in zip(group_a.inspection_geoms, pts, strict=True):
        np.testing.assert_allclose(m.geom_pos[g], p.position, atol=1e-12)
    for s, p in zip(group_a.inspection_sites, pts, strict=True):
        np.testing.assert_allclose(m.site_pos[s], p.position, atol=1e-12)
    # the world labels its inspection points and knows the cage each one faces
    assert group_a.inspection_labels == tuple(p.label for p in pts)
    for look, p in zip(group_a.inspection_look_at, pts, strict=True):
        np.testing.assert_array_equal(look, group_a.scenario.cage(p.cage_name).center)
    plan = list(group_a.path_geoms) + list(group_a.waypoint_geoms) + list(
        group_a.inspection_geoms)
    for g in plan:
        assert m.geom_group[g] == PLAN_GROUP
        assert m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0
    for decor in group_a.cage_decor_geoms.values():
        assert len(decor) == 5  # collar, top ring, ropes, anchors, buoy
        assert all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 for g in decor)
    net = m.geom_matid[group_a.cage_geoms["cage_1"]]
    assert m.mat_rgba[net, 3] < 1.0 and m.mat_texid[net].max() >= 0  # see-through, textured


def test_cameras_and_sensor_names(group_a: World) -> None:
    m = group_a.model
    data = group_a.make_data()
    assert set(group_a.cameras) == {"overview", "chase", "inspection"}
    assert m.cam_bodyid[group_a.cameras["chase"]] == group_a.vehicle_body
    assert m.cam_bodyid[group_a.cameras["overview"]] == 0
    # the inspection camera looks along the vehicle's x axis (a camera looks along -z)
    cam = data.cam_xmat[group_a.cameras["inspection"]].reshape(3, 3)
    body = data.xmat[group_a.vehicle_body].reshape(3, 3)
    np.testing.assert_allclose(-cam[:, 2], body[:, 0], atol=1e-12)
    np.testing.assert_allclose(cam[:, 1], body[:, 2], atol=1e-12)
    for short in ("position", "orientation", "velocity", "gyro", "accelerometer", "depth"):
        assert group_a.sensor(data, short).size in (1, 3, 4)
    np.testing.assert_allclose(group_a.sensor(data, "position"),
                               data.site_xpos[group_a.sites["imu"]], atol=1e-12)
    assert len(group_a.thruster_actuators) == len(group_a.thruster_sites) == 8
    assert [m.actuator(a).name for a in group_a.thruster_actuators] == [
        f"bluerov2_heavy/thruster_{i}" for i in range(1, 9)]


def test_bad_plan_geometry_is_a_user_error() -> None:
    s = load_scenario("group-b")
    with pytest.raises(PlanFileError, match="non-finite"):
        build_world(s, waypoints=[[0, 0, -1], [np.nan, 0, -1]])
    with pytest.raises(PlanFileError, match=r"shape \(n, 3\)"):
        build_world(s, waypoints=[[0, 0], [1, 1]])
    with pytest.raises(PlanFileError, match="inspection points"):
        build_world(s, inspection_points=[[1, 2]])
    with pytest.raises(ValueError, match="timestep"):
        build_world(s, timestep=0.0)
    with pytest.raises(ValueError, match="vehicle_start"):
        build_world(s, vehicle_start=[1.0, 2.0])


def _mjb(model: mujoco.MjModel) -> bytes:
    buf = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return buf.tobytes()


def test_a_world_moved_to_another_start_is_the_fresh_build_byte_for_byte(monkeypatch) -> None:
    """The second world of the same inputs but the start comes from the first's MJCF
    text with the start rewritten: the same text as a fresh build, the same compiled
    model (mj_saveModel bytes), ids and start."""
    from auvsim import world as wm

    s = load_scenario("group-a")
    wps = np.array([s.start, [12.0, 5.0, -12.0], [10.0, 25.0, -20.0], s.start])
    starts = [[10.123456789012345, 3.3, -19.7, 0.7], [12.5, -0.25, -4.9, -2.9],
              [-0.0, 1e-300, -5.0], None]
    built: list[World] = []  # the worlds built with dm_control
    build = wm._build

    def counted(*args: Any) -> World:
        built.append(build(*args))
        return built[-1]

    monkeypatch.setattr(wm, "_build", counted)
    for start in starts:
        monkeypatch.setattr(wm, "_TEMPLATES", wm.OrderedDict())
        template = build_world(s, waypoints=wps, timestep=0.01, vehicle_start=[0.0, 0.0, -5.0])
        moved = build_world(s, waypoints=wps, timestep=0.01, vehicle_start=start)
        monkeypatch.setattr(wm, "_TEMPLATES", wm.OrderedDict())  # the next: built afresh
        fresh = build_world(s, waypoints=wps, timestep=0.01, vehicle_start=start)
        assert [w is template for w in built[-2:]] == [True, False] and built[-1] is fresh
        assert moved.model is not template.model
        assert moved.xml == fresh.xml and moved.xml != template.xml
        assert _mjb(moved.model) == _mjb(fresh.model)
        assert moved.start_qpos.tobytes() == fresh.start_qpos.tobytes()
        assert moved.start_yaw == fresh.start_yaw
        assert (moved.hull_geoms, moved.cage_geoms, moved.thruster_actuators, moved.sites) == (
            fresh.hull_geoms, fresh.cage_geoms, fresh.thruster_actuators, fresh.sites)
    # another timestep (or plan, or scenario) is another template
    n = len(built)
    other = build_world(s, waypoints=wps, timestep=0.005, vehicle_start=[0.0, 0.0, -5.0])
    assert len(built) == n + 1 and other.model.opt.timestep == 0.005
