"""The MuJoCo world of a scenario: a fish farm of net cages, the seabed, water, the vehicle.

:func:`build_world` turns a :class:`planner.scenario.Scenario` into an MJCF model with
``dm_control.mjcf`` and compiles it. The vehicle is attached from
``models/bluerov2_heavy/bluerov2_heavy.xml`` (never rebuilt here) under the prefix
``bluerov2_heavy/``, placed at the scenario's start G.

Collision filtering (contype / conaffinity bits) makes vehicle-obstacle the only pair
that can touch: obstacles (cages, seabed) are contype 1 / conaffinity 2, the vehicle's
hull is contype 2 / conaffinity 1, everything else is 0 / 0. Two obstacles can never
collide, whatever their geometry.

Geom groups (what a renderer toggles with ``MjvOption.geomgroup``):

====== ===================================================== ===================
group  content                                               default visibility
====== ===================================================== ===================
0      farm: seabed, water surface, cage nets, collars,      shown
       mooring lines, buoys
1      plan (:data:`PLAN_GROUP`): path capsules, waypoint     shown
       markers, inspection points, start G
2      vehicle visuals (frame, ducts, tubes, lamps)          shown
3      collision-only: the vehicle's hull box                hidden
====== ===================================================== ===================

MuJoCo's fluid models are off (``density = 0``): they give no buoyancy (DESIGN.md §7)
and :mod:`auvsim.hydro` applies the water's forces, so turning them on would count drag
twice. The blue-water look is the ``<visual>`` fog and haze (turn on
``mjtRndFlag.mjRND_FOG`` in the scene to see the fog) with a gradient skybox.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import math
import pickle
import threading
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np
from dm_control import mjcf
from PIL import Image

from auvcommon.errors import PlanFileError
from auvsim.models import model_path
from auvsim.vehicle import apply_added_mass, vehicle_names
from planner.scenario import InspectionPoint, Scenario, inspection_points

__all__ = [
    "COLLISION_GROUP",
    "FARM_GROUP",
    "OBSTACLE_BITS",
    "PLAN_GROUP",
    "SEABED",
    "VEHICLE_BITS",
    "VEHICLE_GROUP",
    "VEHICLE_PREFIX",
    "World",
    "build_world",
    "inspection_targets",
    "start_pose",
]

FARM_GROUP = 0
PLAN_GROUP = 1
VEHICLE_GROUP = 2
COLLISION_GROUP = 3
OBSTACLE_BITS = (1, 2)  # (contype, conaffinity) of cages and seabed
VEHICLE_BITS = (2, 1)  # (contype, conaffinity) of the vehicle's hull
VEHICLE_MODEL = "bluerov2_heavy"
VEHICLE_PREFIX = VEHICLE_MODEL + "/"
SEABED = "seabed"  # the seabed's name among the obstacles

SENSORS = {
    "position": "imu_position",
    "orientation": "imu_orientation",
    "velocity": "imu_velocity",
    "velocity_world": "imu_velocity_world",
    "gyro": "imu_gyro",
    "accelerometer": "imu_accelerometer",
    "pressure_position": "pressure_position",
}

@dataclass(frozen=True, eq=False)
class World:
    """A compiled farm world and the named ids of everything the simulator touches.

    ``xml`` and ``assets`` are the MJCF the model is compiled from (``assets``: the files
    it names, for ``MjModel.from_xml_string(xml, assets)``)."""

    scenario: Scenario
    model: mujoco.MjModel
    xml: str
    assets: dict[str, bytes]
    vehicle_body: int  # rigid body with the vehicle's mass, geoms and sites
    vehicle_root_body: int  # the attachment frame that carries the free joint
    vehicle_joint: int
    qpos_adr: int  # 7 entries: position, quaternion (w, x, y, z)
    dof_adr: int  # 6 entries
    hull_geoms: tuple[int, ...]
    vehicle_geoms: tuple[int, ...]
    cage_geoms: dict[str, int]
    cage_decor_geoms: dict[str, tuple[int, ...]]
    seabed_geom: int
    surface_geom: int
    thruster_actuators: tuple[int, ...]
    thruster_sites: tuple[int, ...]
    cameras: dict[str, int]
    sites: dict[str, int]
    sensors: dict[str, str]  # short name -> model sensor name
    path_geoms: tuple[int, ...]
    waypoint_geoms: tuple[int, ...]
    inspection_geoms: tuple[int, ...]
    inspection_sites: tuple[int, ...]
    start_key: int
    start_qpos: np.ndarray
    start_yaw: float  # rad, about world z
    inspection_points: np.ndarray  # (k, 3) the inspection positions drawn and flown to
    inspection_labels: tuple[str, ...]  # per inspection point (:func:`inspection_targets`)
    inspection_look_at: np.ndarray  # (k, 3) per inspection point: the cage center to face
    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def obstacle_geoms(self) -> dict[str, int]:
        """Every obstacle the vehicle can touch: the cages by name, and ``"seabed"``."""
        return {**self.cage_geoms, SEABED: self.seabed_geom}

    def obstacle_name(self, geom: int) -> str | None:
        """The obstacle's name for a geom id, or ``None`` if it is not an obstacle."""
        for name, g in self.obstacle_geoms.items():
            if g == geom:
                return name
        return None

    def make_data(self) -> mujoco.MjData:
        """A fresh ``MjData`` at the start keyframe (vehicle at G, thrusters idle)."""
        data = mujoco.MjData(self.model)
        mujoco.mj_resetDataKeyframe(self.model, data, self.start_key)
        mujoco.mj_forward(self.model, data)
        return data

    def sensor(self, data: mujoco.MjData, name: str) -> np.ndarray:
        """The reading of a named sensor (short name of :attr:`sensors`, or the model's)."""
        full = self.sensors.get(name, name)
        return np.array(data.sensor(full).data)

    def depth(self, data: mujoco.MjData) -> float:
        """Depth of the pressure port below the surface (m), from the ``depth`` sensor."""
        return float(data.sensor(self.sensors["depth"]).data[0])


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)]


def _as_points(points: object, what: str) -> np.ndarray:
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise PlanFileError(f"{what} must be a list of [x, y, z] points") from None
    if arr.size == 0:
        return np.zeros((0, 3))
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise PlanFileError(f"{what} must have shape (n, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PlanFileError(f"{what} contain non-finite coordinates")
    return arr


def _inspection_positions(
    scenario: Scenario, pts: Sequence[InspectionPoint] | np.ndarray | None
) -> np.ndarray:
    if pts is None:
        return np.array([p.position for p in inspection_points(scenario)]).reshape(-1, 3)
    seq = list(pts) if not isinstance(pts, np.ndarray) else pts
    if len(seq) and isinstance(seq[0], InspectionPoint):
        return np.array([p.position for p in seq]).reshape(-1, 3)
    return _as_points(seq, "inspection points")


def start_pose(
    scenario: Scenario, waypoints: np.ndarray, vehicle_start: Sequence[float] | None = None
) -> tuple[np.ndarray, float]:
    """Where the vehicle starts: ``(position, yaw)``.

    ``vehicle_start`` (``[x, y, z]`` or ``[x, y, z, yaw]``) when given; else level at the
    plan's first waypoint (G when there are no waypoints), facing the first waypoint
    that is not above or below it (yaw 0 when there is none).
    """
    if vehicle_start is not None:
        vs = np.asarray(vehicle_start, dtype=float).ravel()
        if vs.size not in (3, 4) or not np.all(np.isfinite(vs)):
            raise ValueError("vehicle_start must be finite [x, y, z] or [x, y, z, yaw]")
        return vs[:3].copy(), float(vs[3]) if vs.size == 4 else 0.0
    pos = np.array(waypoints[0] if len(waypoints) else scenario.start, dtype=float)
    yaw = 0.0
    for w in waypoints:
        d = w[:2] - pos[:2]
        if math.hypot(float(d[0]), float(d[1])) > 1e-6:
            yaw = math.atan2(float(d[1]), float(d[0]))
            break
    return pos, yaw


def inspection_targets(
    scenario: Scenario, positions: np.ndarray
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Per inspection position: the cage center to face and its label.

    The cage is the one whose monitoring sphere the point lies nearest to; the label is
    the scenario's inspection-point label (``"<cage>/<k>"``) when the position is one of
    them (within 1 mm), else ``"<cage> (nearest)"`` for a hand-made point. This is the
    one place inspection points are matched to the scenario; run.json records the labels.
    """
    centers, radii = scenario.centers, scenario.radii + scenario.standoff
    known = inspection_points(scenario)
    look, labels = [], []
    for p in np.asarray(positions, dtype=float).reshape(-1, 3):
        k = int(np.argmin(np.abs(np.linalg.norm(centers - p, axis=1) - radii)))
        look.append(centers[k])
        label = f"{scenario.cages[k].name} (nearest)"
        for ip in known:
            if np.linalg.norm(ip.position - p) <= 1e-3:
                label = ip.label
                break
        labels.append(label)
    return np.array(look).reshape(-1, 3), tuple(labels)


def _net_png(size: int = 512, cells: int = 32, line: int = 2) -> bytes:
    """PNG bytes of a net: light rope lines on dark green water, ``cells`` per side."""
    img = np.empty((size, size, 3), dtype=np.uint8)
    img[:] = (28, 52, 48)
    pitch = size // cells
    for k in range(cells):
        lo = k * pitch
        img[lo : lo + line, :] = (200, 205, 185)
        img[:, lo : lo + line] = (200, 205, 185)
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()


def _assets(root: mjcf.RootElement) -> None:
    a = root.asset
    a.add("texture", name="water", type="skybox", builtin="gradient",
          rgb1=[0.16, 0.42, 0.55], rgb2=[0.0, 0.03, 0.07], width=512, height=3072)
    a.add("texture", name="sand", type="2d", builtin="checker", mark="random", random=0.04,
          rgb1=[0.50, 0.46, 0.36], rgb2=[0.46, 0.42, 0.33], markrgb=[0.6, 0.55, 0.44],
          width=512, height=512)
    a.add("texture", name="net", type="cube", file=mjcf.Asset(_net_png(), ".png"))
    a.add("material", name="seabed", texture="sand", texrepeat=[40, 40], specular=0.05,
          reflectance=0.0)
    a.add("material", name="surface", rgba=[0.45, 0.7, 0.8, 0.35], specular=0.9,
          shininess=0.9)
    a.add("material", name="net", texture="net", rgba=[1, 1, 1, 0.42], specular=0.1,
          shininess=0.1)
    a.add("material", name="collar", rgba=[0.08, 0.09, 0.1, 1], specular=0.3)
    a.add("material", name="rope", rgba=[0.75, 0.6, 0.3, 1], specular=0.1)
    a.add("material", name="buoy", rgba=[1.0, 0.45, 0.05, 1], specular=0.5)
    a.add("material", name="anchor", rgba=[0.3, 0.3, 0.32, 1])
    a.add("material", name="path", rgba=[1.0, 0.78, 0.1, 0.85], emission=0.4)
    a.add("material", name="waypoint", rgba=[1.0, 0.55, 0.1, 0.9], emission=0.4)
    a.add("material", name="inspection", rgba=[0.2, 1.0, 0.45, 0.85], emission=0.6)
    a.add("material", name="start", rgba=[0.95, 0.2, 0.25, 0.9], emission=0.5)


def _visual(root: mjcf.RootElement, scenario: Scenario) -> None:
    ws = scenario.workspace
    extent = float(np.linalg.norm(ws.max - ws.min)) / 2.0
    center = (ws.min + ws.max) / 2.0
    root.statistic.extent = extent
    root.statistic.center = center
    v = root.visual
    v.headlight.ambient = [0.22, 0.28, 0.32]
    v.headlight.diffuse = [0.4, 0.46, 0.5]
    v.headlight.specular = [0.05, 0.05, 0.05]
    # fog distances are fractions of the model extent (MuJoCo <visual><map>)
    v.map.fogstart = 0.1
    v.map.fogend = 2.6
    v.map.znear = 0.002
    v.map.zfar = 4.0
    v.map.haze = 0.3
    v.rgba.fog = [0.03, 0.17, 0.24, 1.0]
    v.rgba.haze = [0.08, 0.3, 0.4, 1.0]
    v.quality.shadowsize = 2048
    v.quality.offsamples = 4
    v.quality.numslices = 64
    v.quality.numstacks = 48
    getattr(v, "global").offwidth = 1920
    getattr(v, "global").offheight = 1080
    getattr(v, "global").fovy = 50


def _torus_mesh(
    root: mjcf.RootElement, name: str, major: float, minor: float, nu: int = 48, nv: int = 8
) -> mjcf.Element:
    """A torus mesh asset (visual-only ring) around the z axis, faces wound outward."""
    u = 2.0 * np.pi * np.arange(nu) / nu
    v = 2.0 * np.pi * np.arange(nv) / nv
    uu, vv = np.meshgrid(u, v, indexing="ij")
    rho = major + minor * np.cos(vv)
    verts = np.stack([rho * np.cos(uu), rho * np.sin(uu), minor * np.sin(vv)], axis=-1)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    faces = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)]).reshape(-1, 3)
    return root.asset.add("mesh", name=name, vertex=verts.ravel().tolist(),
                          face=faces.ravel().tolist())


def _cage_decor(decor: mjcf.Element, scenario: Scenario, cage) -> list[mjcf.Element]:
    c, r = np.asarray(cage.center, dtype=float), float(cage.radius)
    seabed, surface = scenario.workspace.seabed_z, float(scenario.workspace.max[2])
    root = decor.root
    geoms = []
    # ring beam at the equator, and a top ring holding the net (torus meshes)
    collar = _torus_mesh(root, f"{cage.name}_collar", r + 0.12, 0.14)
    geoms.append(decor.add("geom", name=f"{cage.name}_collar", type="mesh", mesh=collar,
                           pos=list(c), material="collar", contype=0, conaffinity=0,
                           group=FARM_GROUP))
    lat = math.radians(55.0)
    ring = _torus_mesh(root, f"{cage.name}_top_ring", r * math.cos(lat) + 0.05, 0.06)
    geoms.append(decor.add("geom", name=f"{cage.name}_top_ring", type="mesh", mesh=ring,
                           pos=[c[0], c[1], c[2] + r * math.sin(lat)], material="collar",
                           contype=0, conaffinity=0, group=FARM_GROUP))
    # four mooring lines from the collar to anchors on the seabed, a riser to a marker
    # buoy at the surface: the ropes are one mesh and the anchors another (cheap steps)
    ropes, anchors = [], []
    for k in range(4):
        az = math.radians(45.0 + 90.0 * k)
        d = np.array([math.cos(az), math.sin(az), 0.0])
        p0 = c + (r + 0.12) * d
        p1 = c + (r + 0.12 + 0.6 * (float(c[2]) - seabed)) * d
        p1[2] = seabed + 0.15
        ropes.append((p0, p1))
        anchors.append(p1)
    buoy = np.array([c[0], c[1], surface - 0.25])
    ropes.append((c + np.array([0.0, 0.0, r]), buoy))
    rope_mesh = _tube_mesh(root, f"{cage.name}_ropes", ropes, 0.04)
    geoms.append(decor.add("geom", name=f"{cage.name}_ropes", type="mesh", mesh=rope_mesh,
                           material="rope", contype=0, conaffinity=0, group=FARM_GROUP))
    block = _marker_mesh(root, f"{cage.name}_anchors", np.array(anchors), 0.5)
    geoms.append(decor.add("geom", name=f"{cage.name}_anchors", type="mesh", mesh=block,
                           material="anchor", contype=0, conaffinity=0, group=FARM_GROUP))
    geoms.append(decor.add("geom", name=f"{cage.name}_buoy", type="sphere", pos=list(buoy),
                           size=[0.45], material="buoy", contype=0, conaffinity=0,
                           group=FARM_GROUP))
    return geoms


def _tube_mesh(
    root: mjcf.RootElement, name: str, segments: object, radius: float, sides: int = 6
) -> mjcf.Element | None:
    """One mesh of closed prisms, one per segment ``(a, b)`` (zero-length ones skipped)."""
    verts: list[np.ndarray] = []
    faces: list[list[int]] = []
    theta = 2.0 * np.pi * np.arange(sides) / sides
    for a, b in segments:  # type: ignore[attr-defined]
        d = b - a
        length = float(np.linalg.norm(d))
        if length < 1e-6:
            continue
        d = d / length
        helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(d, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(d, e1)  # e1 x e2 = d: angles increase anticlockwise about d
        ring = radius * (np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2)
        base = sum(len(v) for v in verts)
        verts.append(np.vstack([a + ring, b + ring, a, b]))
        c0, c1 = base + 2 * sides, base + 2 * sides + 1
        for k in range(sides):
            k1 = (k + 1) % sides
            a0, a1, b0, b1 = base + k, base + k1, base + sides + k, base + sides + k1
            faces += [[a0, a1, b1], [a0, b1, b0], [c1, b0, b1], [c0, a1, a0]]
    if not verts:
        return None
    return root.asset.add("mesh", name=name, vertex=np.vstack(verts).ravel().tolist(),
                          face=np.asarray(faces).ravel().tolist())


def _marker_mesh(
    root: mjcf.RootElement, name: str, points: np.ndarray, radius: float
) -> mjcf.Element:
    """One mesh of octahedra, one around each point."""
    unit = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]],
                    dtype=float)
    tri = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                    [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    verts = (points[:, None, :] + radius * unit[None]).reshape(-1, 3)
    faces = (tri[None] + 6 * np.arange(len(points))[:, None, None]).reshape(-1, 3)
    return root.asset.add("mesh", name=name, vertex=verts.ravel().tolist(),
                          face=faces.ravel().tolist())


def _plan_visuals(
    root: mjcf.RootElement, start: np.ndarray, waypoints: np.ndarray, inspection: np.ndarray
) -> tuple[list, list, list, list]:
    plan = root.worldbody.add("body", name="plan")
    ring = _torus_mesh(root, "start_ring", 0.9, 0.035, nu=40, nv=6)
    plan.add("geom", name="start_G", type="mesh", mesh=ring, pos=list(start),
             material="start", contype=0, conaffinity=0, group=PLAN_GROUP)
    # one mesh each for the path and the waypoint markers: a plan of hundreds of waypoints
    # must not add hundreds of geoms to every physics step's kinematics
    path, marks = [], []
    tube = _tube_mesh(root, "path", zip(waypoints[:-1], waypoints[1:], strict=True), 0.04)
    if tube is not None:
        path.append(plan.add("geom", name="path", type="mesh", mesh=tube, material="path",
                             contype=0, conaffinity=0, group=PLAN_GROUP))
    if len(waypoints):
        dots = _marker_mesh(root, "waypoints", waypoints, 0.1)
        marks.append(plan.add("geom", name="waypoints", type="mesh", mesh=dots,
                              material="waypoint", contype=0, conaffinity=0,
                              group=PLAN_GROUP))
    insp_g, insp_s = [], []
    for k, p in enumerate(inspection):
        insp_g.append(plan.add("geom", name=f"inspection_{k}", type="sphere", pos=list(p),
                               size=[0.15], material="inspection", contype=0, conaffinity=0,
                               group=PLAN_GROUP))
        insp_s.append(plan.add("site", name=f"inspection_{k}", pos=list(p), size=[0.05],
                               group=5))
    return path, marks, insp_g, insp_s


def build_world(
    scenario: Scenario,
    *,
    waypoints: Sequence[Sequence[float]] | np.ndarray | None = None,
    inspection_points: Sequence[InspectionPoint] | np.ndarray | None = None,
    timestep: float = 0.005,
    vehicle_start: Sequence[float] | None = None,
) -> World:
    """Build and compile the farm world of ``scenario``.

    ``waypoints`` (m, 3) are drawn as the planned path; ``inspection_points`` (the
    scenario's :class:`InspectionPoint` list or an (k, 3) array; the scenario's own
    points when ``None``) as green spheres with sites. ``vehicle_start`` is
    ``[x, y, z]`` or ``[x, y, z, yaw]``; by default the vehicle starts level at the
    first waypoint (G without waypoints), facing the next one (:func:`start_pose`).
    """
    if not (isinstance(timestep, (int, float)) and 0.0 < timestep <= 0.05):
        raise ValueError(f"timestep must be in (0, 0.05] s, got {timestep!r}")
    wps = _as_points([] if waypoints is None else waypoints, "waypoints")
    insp = _inspection_positions(scenario, inspection_points)
    start, yaw = start_pose(scenario, wps, vehicle_start)
    key = hashlib.sha256(pickle.dumps((scenario, wps, insp, float(timestep)))).digest()
    with _TEMPLATES_LOCK:
        template = _TEMPLATES.get(key)
        if template is not None:
            _TEMPLATES.move_to_end(key)
    if template is not None:
        return _moved(template, start, yaw)
    world = _build(scenario, wps, insp, float(timestep), start, yaw)
    with _TEMPLATES_LOCK:
        _TEMPLATES[key] = world
        while len(_TEMPLATES) > TEMPLATES_KEPT:
            _TEMPLATES.popitem(last=False)
    return world


# the last worlds built (by their inputs but the start) in this process: the template of
# the next world that differs from one of them only in where the vehicle starts
TEMPLATES_KEPT = 4
_TEMPLATES: OrderedDict[bytes, World] = OrderedDict()
_TEMPLATES_LOCK = threading.Lock()


def _moved(template: World, start: np.ndarray, yaw: float) -> World:
    """``template`` with the vehicle starting at ``start``, heading ``yaw``: its MJCF text
    with the vehicle frame's ``pos``/``quat`` and the start keyframe's ``qpos`` written
    as dm_control writes them (:func:`_mjcf_numbers`), compiled. The text is the one
    :func:`_build` writes for that start, character for character (tested), without
    building the element tree again, so the model is the same."""
    quat = _yaw_quat(yaw)
    qpos0 = [float(c) for c in start] + quat
    xml = template.xml
    for old, new in zip(_start_attributes(template.start_qpos),
                        _start_attributes(np.array(qpos0)), strict=True):
        if xml.count(old) != 1:
            raise RuntimeError(f"the world template does not hold {old!r} once")
        xml = xml.replace(old, new)
    model = mujoco.MjModel.from_xml_string(xml, template.assets)
    apply_added_mass(model)
    return dataclasses.replace(template, model=model, start_qpos=np.array(qpos0),
                               start_yaw=yaw, xml=xml)


def _mjcf_numbers(values: Sequence[float] | np.ndarray) -> str:
    """Numbers as dm_control.mjcf writes an array attribute (``%.17g``, space-separated:
    enough digits to parse back to the same doubles)."""
    return " ".join("%.17g" % float(v) for v in values)  # noqa: UP031 - mjcf's own format


def _start_attributes(qpos0: np.ndarray) -> tuple[str, str]:
    """The two places the start is written in a world's MJCF: the vehicle frame and the
    start keyframe."""
    pos, quat = qpos0[:3], qpos0[3:7]
    return (f'<body pos="{_mjcf_numbers(pos)}" quat="{_mjcf_numbers(quat)}" '
            f'name="{VEHICLE_PREFIX}">',
            f'<key name="start" qpos="{_mjcf_numbers(qpos0)}"')


def _build(scenario: Scenario, wps: np.ndarray, insp: np.ndarray, timestep: float,
           start: np.ndarray, yaw: float) -> World:
    """:func:`build_world` from its checked inputs, with dm_control."""
    look_at, labels = inspection_targets(scenario, insp)
    ws = scenario.workspace

    root = mjcf.RootElement(model=f"farm_{scenario.name}")
    root.compiler.angle = "radian"
    root.compiler.autolimits = True
    root.option.timestep = float(timestep)
    root.option.density = 0.0
    root.option.viscosity = 0.0
    root.option.integrator = "Euler"
    _visual(root, scenario)
    _assets(root)

    wb = root.worldbody
    center = (ws.min + ws.max) / 2.0
    half = (ws.max - ws.min) / 2.0
    wb.add("light", name="downwelling", pos=[center[0], center[1], float(ws.max[2]) + 5],
           dir=[0.15, 0.1, -1], directional=True, castshadow=False,
           diffuse=[0.45, 0.55, 0.6], specular=[0.1, 0.1, 0.1])
    ctype, caff = OBSTACLE_BITS
    seabed = wb.add("geom", name=SEABED, type="plane",
                    pos=[center[0], center[1], ws.seabed_z],
                    size=[half[0] + 60.0, half[1] + 60.0, 0.5], material="seabed",
                    contype=ctype, conaffinity=caff, condim=3, group=FARM_GROUP)
    surface = wb.add("geom", name="surface", type="plane",
                     pos=[center[0], center[1], float(ws.max[2])], quat=[0, 1, 0, 0],
                     size=[half[0] + 60.0, half[1] + 60.0, 0.5], material="surface",
                     contype=0, conaffinity=0, group=FARM_GROUP)
    cage_el = {}
    for cage in scenario.cages:
        cage_el[cage.name] = wb.add("geom", name=cage.name, type="sphere",
                                    pos=list(cage.center), size=[cage.radius],
                                    material="net", contype=ctype, conaffinity=caff,
                                    condim=3, group=FARM_GROUP)
    decor = wb.add("body", name="farm_decor")
    decor_el = {c.name: _cage_decor(decor, scenario, c) for c in scenario.cages}
    path_el, mark_el, insp_g_el, insp_s_el = _plan_visuals(
        root, np.asarray(scenario.start, dtype=float), wps, insp)

    # the farm overview: from a raised corner of the workspace, looking at its center
    eye = center + np.array([-0.6 * half[0], -1.05 * half[1], 0.0])
    eye[2] = float(ws.max[2]) + 0.15 * half[2]
    look = center - eye
    fwd = look / np.linalg.norm(look)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    wb.add("camera", name="overview", pos=list(eye), xyaxes=list(right) + list(up), fovy=60)

    vehicle = mjcf.from_path(str(model_path(VEHICLE_MODEL)))
    vehicle.find("joint", "root").remove()
    for key in list(vehicle.keyframe.key):
        key.remove()
    frame = wb.attach(vehicle)
    frame.pos = list(start)
    frame.quat = _yaw_quat(yaw)
    frame.add("freejoint", name="root")
    port = vehicle.find("geom", "pressure_port")
    root.sensor.add("distance", name="depth", geom1=port, geom2=surface, cutoff=1.0e4)
    qpos0 = list(start) + _yaw_quat(yaw)
    root.keyframe.add("key", name="start", qpos=qpos0, act=[0.0] * 8, ctrl=[0.0] * 8)

    xml = root.to_xml_string()
    model = mujoco.MjModel.from_xml_string(xml, root.get_assets())
    apply_added_mass(model)
    names = vehicle_names(model)

    def gid(el: mjcf.Element) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, el.full_identifier)

    def oid(obj: mujoco.mjtObj, name: str) -> int:
        i = mujoco.mj_name2id(model, obj, name)
        if i < 0:
            raise RuntimeError(f"compiled world lacks {name!r}")
        return i

    vehicle_geoms = tuple(int(g) for g in np.flatnonzero(model.geom_bodyid == names.body))
    hull = tuple(g for g in vehicle_geoms if model.geom_contype[g] or model.geom_conaffinity[g])
    p = VEHICLE_PREFIX
    sensors = {short: p + full for short, full in SENSORS.items()}
    sensors["depth"] = "depth"
    return World(
        scenario=scenario,
        model=model,
        xml=xml,
        assets=root.get_assets(),
        vehicle_body=names.body,
        vehicle_root_body=int(model.jnt_bodyid[names.joint]),
        vehicle_joint=names.joint,
        qpos_adr=names.qpos_adr,
        dof_adr=names.dof_adr,
        hull_geoms=hull,
        vehicle_geoms=vehicle_geoms,
        cage_geoms={name: gid(el) for name, el in cage_el.items()},
        cage_decor_geoms={name: tuple(gid(e) for e in els) for name, els in decor_el.items()},
        seabed_geom=gid(seabed),
        surface_geom=gid(surface),
        thruster_actuators=names.thruster_actuators,
        thruster_sites=names.thruster_sites,
        cameras={
            "overview": oid(mujoco.mjtObj.mjOBJ_CAMERA, "overview"),
            "chase": oid(mujoco.mjtObj.mjOBJ_CAMERA, p + "chase"),
            "inspection": oid(mujoco.mjtObj.mjOBJ_CAMERA, p + "inspection"),
        },
        sites={
            name: oid(mujoco.mjtObj.mjOBJ_SITE, p + name)
            for name in ("imu", "camera", "pressure", "center_of_buoyancy")
        },
        sensors=sensors,
        path_geoms=tuple(gid(e) for e in path_el),
        waypoint_geoms=tuple(gid(e) for e in mark_el),
        inspection_geoms=tuple(gid(e) for e in insp_g_el),
        inspection_sites=tuple(
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, e.full_identifier)
            for e in insp_s_el
        ),
        start_key=oid(mujoco.mjtObj.mjOBJ_KEY, "start"),
        start_qpos=np.array(qpos0),
        start_yaw=yaw,
        inspection_points=insp,
        inspection_labels=labels,
        inspection_look_at=look_at,
        waypoints=wps,
    )
