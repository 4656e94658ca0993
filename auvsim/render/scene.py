"""The offscreen scene: one GL context per renderer, scene lines, segmentation, camera model.

:class:`SceneRenderer` draws a model's camera into an ``(h, w, 3)`` uint8 image with extra
polylines (:class:`LineStrip`) and per-frame geom colours, or as a :class:`Segmentation`;
:func:`project` is the pinhole camera model of a MuJoCo camera; :func:`lighten` gives a
render-only model cheaper settings. Shadows and reflections are off (about 4x faster on
a CPU rasterizer, DESIGN.md §7); fog and haze are on, so the world's blue-water look shows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from auvsim.render.backend import INSTALL_HINT, NoBackendError, gl_context_class, require_backend

__all__ = ["CULL_MARGIN_PX", "LineStrip", "SceneRenderer", "Segmentation", "lighten",
           "project"]


@dataclass(frozen=True)
class LineStrip:
    """A polyline drawn into the scene as ``mjGEOM_LINE`` segments (width in pixels)."""

    points: np.ndarray  # (n, 3)
    rgba: tuple[float, float, float, float]
    width: float = 2.0


@dataclass(frozen=True)
class Segmentation:
    """Per-pixel MuJoCo object type and id (``-1`` where no model object is seen)."""

    objtype: np.ndarray  # (h, w) int
    objid: np.ndarray  # (h, w) int

    def geom_mask(self, geom_ids: Sequence[int] | set[int]) -> np.ndarray:
        """Boolean mask of the pixels that show any of ``geom_ids``."""
        is_geom = self.objtype == int(mujoco.mjtObj.mjOBJ_GEOM)
        return is_geom & np.isin(self.objid, np.fromiter(geom_ids, dtype=int))


_ZERO = np.zeros(3)
_EYE = np.eye(3).ravel()
CULL_MARGIN_PX = 16  # a line segment is left out only this far outside the picture


_NONE = int(mujoco.mjtGeom.mjGEOM_NONE)
_GEOM_OBJ = int(mujoco.mjtObj.mjOBJ_GEOM)
_UNBOUNDED = (int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_HFIELD))
_NO_CULL_FLAGS = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION)


@dataclass(eq=False)
class _View:
    """One camera's scene and the line segments now in its slots after the model's geoms.

    ``segments`` rows are ``(ax, ay, az, bx, by, bz, style)`` in slot order;
    ``bounded`` lists ``(slot, geom id)`` of the model geoms with a bounding sphere
    (``geom_rbound``), the ones that may be culled; None until first needed.
    """

    scene: mujoco.MjvScene
    base: int = -1  # slots of the model's geoms when the segments were written
    segments: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    slots: dict[int, int] = field(default_factory=dict)  # model geom id -> scene slot
    bounded: tuple[np.ndarray, np.ndarray] | None = None


@dataclass(frozen=True)
class _Frustum:
    """A pinhole camera's pose and the outward normals of its view, widened by
    :data:`CULL_MARGIN_PX`: four side planes through the camera and its back plane, in
    the camera frame (rows; ``unit`` the same rows normalized)."""

    rot: np.ndarray  # camera-to-world rotation (columns: camera axes)
    origin: np.ndarray
    faces: np.ndarray  # (5, 3)
    unit: np.ndarray  # (5, 3)


class SceneRenderer:
    """One offscreen GL context and MuJoCo render context for ``model`` at one size.

    ``render(data, camera, lines=..., recolor=...)`` returns an ``(h, w, 3)`` uint8
    image (top row first): ``lines`` are extra polylines drawn into the scene,
    ``recolor`` maps model geom ids to the RGBA they are drawn with in this frame.
    ``segment(...)`` renders the same view as a :class:`Segmentation`.
    Shadows and reflections are off (about 4x faster on a CPU rasterizer, DESIGN.md §7);
    fog and haze are on, so the world's blue-water look shows.

    Each camera has its own ``MjvScene``. ``mjv_updateScene`` rewrites only the slots of
    the model's geoms, so the line geoms written for the camera's previous frame are still
    in the slots after them; a slot whose segment and style are unchanged is kept as it
    is, one with the same style only moved (``mjv_connector``), and only the rest is
    initialized: the geoms are the same bytes as if all were made afresh. Segments lying
    wholly outside one face of the camera's view (by :data:`CULL_MARGIN_PX` pixels, or
    behind it) are left out, for perspective cameras: they draw no pixel, and the order of
    those drawn is kept. Likewise a model geom whose bounding sphere (``geom_rbound``)
    lies wholly outside one face is drawn as ``mjGEOM_NONE`` in that frame, while shadows
    and reflections are off (with either on, a geom out of view can still darken or
    mirror into it): it keeps its slot, so the draw order of the rest and the segmentation
    ids are unchanged and the frame is the same bytes, while GL transforms and clips about
    a third fewer geoms (``cull=False`` draws them all; tests/test_render.py compares).
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int,
                 *, backend: str | None = None, extra_geoms: int = 2000,
                 cull: bool = True) -> None:
        self.backend = backend or require_backend()
        self.cull = cull  # model geoms out of view drawn as mjGEOM_NONE (class docstring)
        self.model = model
        self.width, self.height = int(width), int(height)
        glob = model.vis.global_
        glob.offwidth = max(int(glob.offwidth), self.width)
        glob.offheight = max(int(glob.offheight), self.height)
        self._ctx: Any = None  # the backend's GLContext; None once freed
        try:
            ctx = gl_context_class(self.backend)(glob.offwidth, glob.offheight)
            ctx.make_current()
        except NoBackendError:
            raise
        except Exception as exc:  # EGL and OSMesa report failures in many ways
            raise NoBackendError(
                f"cannot render video: the {self.backend} backend could not create a "
                f"{glob.offwidth}x{glob.offheight} context ({exc}); {INSTALL_HINT}"
            ) from None
        self._ctx = ctx
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._maxgeom = model.ngeom + extra_geoms
        self.scene = mujoco.MjvScene(model, maxgeom=self._maxgeom)  # also the flags' home
        flags = self.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        flags[mujoco.mjtRndFlag.mjRND_FOG] = 1
        flags[mujoco.mjtRndFlag.mjRND_HAZE] = 1
        self.option = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._buf = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._views: dict[int, _View] = {}
        self._styles: list[tuple[tuple[float, ...], float]] = []  # (rgba, width) per id
        self._style_rgba: list[np.ndarray] = []  # float32 rgba per style id
        self._faces: dict[float, tuple[np.ndarray, np.ndarray]] = {}  # fovy -> view planes

    def close(self) -> None:
        """Free the GL resources (also done when the object is collected)."""
        if getattr(self, "_ctx", None) is not None:
            self._ctx.make_current()
            self._con.free()
            self._ctx.free()
            self._ctx = None

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown may have freed GL already
            pass

    def _view(self, camera: int) -> _View:
        view = self._views.get(camera)
        if view is None:
            if self._views:
                scene = mujoco.MjvScene(self.model, maxgeom=self._maxgeom)
                scene.flags[:] = self.scene.flags
            else:
                scene = self.scene
            view = self._views[camera] = _View(scene)
        return view

    def _update(self, data: mujoco.MjData, camera: int, lines: Sequence[LineStrip],
                recolor: Mapping[int, Sequence[float]]) -> _View:
        view = self._view(int(camera))
        cam = self._cam
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        cam.fixedcamid = int(camera)
        mujoco.mjv_updateScene(self.model, data, self.option, None, cam,
                               mujoco.mjtCatBit.mjCAT_ALL, view.scene)
        frustum = self._frustum(data, int(camera))
        if (self.cull and frustum is not None
                and not any(view.scene.flags[f] for f in _NO_CULL_FLAGS)):
            self._cull(view, data, frustum)
        self._add_lines(view, frustum, lines)
        if recolor:
            self._recolor(view, recolor)
        return view

    def _style(self, strip: LineStrip) -> int:
        key = (tuple(float(c) for c in strip.rgba), float(strip.width))
        if key not in self._styles:
            self._styles.append(key)
            self._style_rgba.append(np.asarray(key[0], dtype=np.float32))
        return self._styles.index(key)

    def _frustum(self, data: mujoco.MjData, camera: int) -> _Frustum | None:
        """Camera ``camera``'s view (class :class:`_Frustum`); None unless it is a plain
        perspective camera (no sensor size or distortion), whose view is known here."""
        m = self.model
        if (m.cam_projection[camera] != mujoco.mjtProjection.mjPROJ_PERSPECTIVE
                or np.any(m.cam_sensorsize[camera]) or np.any(m.cam_distortion[camera])):
            return None
        fovy = float(m.cam_fovy[camera])
        planes = self._faces.get(fovy)
        if planes is None:
            f = (self.height / 2.0) / math.tan(math.radians(fovy) / 2.0)
            half_w = self.width / 2.0 + CULL_MARGIN_PX
            half_h = self.height / 2.0 + CULL_MARGIN_PX
            faces = np.array([[f, 0.0, half_w], [-f, 0.0, half_w], [0.0, f, half_h],
                              [0.0, -f, half_h], [0.0, 0.0, 1.0]])
            planes = self._faces[fovy] = (faces, faces / np.linalg.norm(faces, axis=1,
                                                                        keepdims=True))
        return _Frustum(data.cam_xmat[camera].reshape(3, 3), data.cam_xpos[camera], *planes)

    @staticmethod
    def _visible(a: np.ndarray, b: np.ndarray, frustum: _Frustum | None) -> np.ndarray:
        """Which segments ``a[i]``-``b[i]`` may show in the camera's picture."""
        if frustum is None:
            return np.ones(len(a), dtype=bool)
        rot, origin = frustum.rot, frustum.origin
        pa, pb = (a - origin) @ rot, (b - origin) @ rot  # camera frame, looking along -z
        faces = frustum.faces.T
        outside = ((pa @ faces) > 0) & ((pb @ faces) > 0)
        return ~outside.any(axis=1)

    def _bounded(self, view: _View) -> tuple[np.ndarray, np.ndarray]:
        """``(slots, geom ids)`` of the scene's model geoms that have a bounding sphere."""
        scn, m = view.scene, self.model
        pairs = [(i, int(g.objid)) for i in range(view.base)
                 if (g := scn.geoms[i]).objtype == _GEOM_OBJ
                 and int(m.geom_type[g.objid]) not in _UNBOUNDED and m.geom_rbound[g.objid] > 0]
        arr = np.array(pairs, dtype=int).reshape(-1, 2)
        view.bounded = (arr[:, 0], arr[:, 1])
        return view.bounded

    def _cull(self, view: _View, data: mujoco.MjData, frustum: _Frustum) -> None:
        """Draw as ``mjGEOM_NONE`` the model geoms wholly outside the view (class docstring)."""
        scn = view.scene
        if scn.ngeom != view.base:  # other model geoms: nothing after them is valid
            view.base, view.segments, view.slots = scn.ngeom, np.zeros((0, 7)), {}
            view.bounded = None
        for _ in range(2):
            slots, gids = view.bounded or self._bounded(view)
            centre = (data.geom_xpos[gids] - frustum.origin) @ frustum.rot
            # wholly outside a face, with 1 mm and 0.1 % to spare (float32 vertices in GL)
            radius = self.model.geom_rbound[gids] * 1.001 + 1e-3
            out = ((centre @ frustum.unit.T) > radius[:, None]).any(axis=1)
            geoms = [scn.geoms[i] for i in slots[out]]
            if all(g.objtype == _GEOM_OBJ and g.objid == k
                   for g, k in zip(geoms, gids[out], strict=True)):
                for g in geoms:
                    g.type = _NONE
                return
            view.bounded = None  # the slots moved (model geoms shown or hidden): map again

    def _add_lines(self, view: _View, frustum: _Frustum | None,
                   lines: Sequence[LineStrip]) -> None:
        """Append ``lines`` as ``mjGEOM_LINE`` geoms after the model's (class docstring)."""
        scn = view.scene
        base = scn.ngeom
        if base != view.base:  # other model geoms: nothing after them is valid
            view.base, view.segments, view.slots = base, np.zeros((0, 7)), {}
            view.bounded = None
        parts = []
        for strip in lines:
            pts = np.asarray(strip.points, dtype=float)
            if len(pts) < 2:
                continue
            a, b = pts[:-1], pts[1:]
            keep = self._visible(a, b, frustum)
            style = np.full((int(keep.sum()), 1), float(self._style(strip)))
            parts.append(np.hstack([a[keep], b[keep], style]))
        new = np.vstack(parts) if parts else np.zeros((0, 7))
        new = new[: max(0, scn.maxgeom - base)]
        old = view.segments
        n, m = len(new), min(len(old), len(new))
        same = np.zeros(n, dtype=bool)
        same[:m] = np.all(old[:m] == new[:m], axis=1)
        moved = np.zeros(n, dtype=bool)
        moved[:m] = old[:m, 6] == new[:m, 6]
        line = mujoco.mjtGeom.mjGEOM_LINE
        for j in np.flatnonzero(~same):
            g = scn.geoms[base + j]
            sid = int(new[j, 6])
            width = self._styles[sid][1]
            if not moved[j]:
                mujoco.mjv_initGeom(g, line, _ZERO, _ZERO, _EYE, self._style_rgba[sid])
            mujoco.mjv_connector(g, line, width, new[j, :3], new[j, 3:6])
        view.segments = new
        scn.ngeom = base + n

    def _recolor(self, view: _View, recolor: Mapping[int, Sequence[float]]) -> None:
        """Draw the model geoms ``recolor`` names in its colours (this frame only)."""
        scn = view.scene
        geom_type = mujoco.mjtObj.mjOBJ_GEOM
        for gid, rgba in recolor.items():
            slot = view.slots.get(gid)
            if slot is None or not (slot < view.base and scn.geoms[slot].objid == gid
                                    and scn.geoms[slot].objtype == geom_type):
                view.slots = {int(scn.geoms[i].objid): i for i in range(view.base)
                              if scn.geoms[i].objtype == geom_type}
                slot = view.slots.get(gid)
            if slot is not None:
                scn.geoms[slot].rgba[:] = rgba

    def _draw(self, view: _View) -> np.ndarray:
        self._ctx.make_current()
        mujoco.mjr_render(self._rect, view.scene, self._con)
        mujoco.mjr_readPixels(self._buf, None, self._rect, self._con)
        return self._buf[::-1]

    def render(self, data: mujoco.MjData, camera: int, *, lines: Sequence[LineStrip] = (),
               recolor: Mapping[int, Sequence[float]] | None = None) -> np.ndarray:
        """Render camera ``camera`` (a model camera id) of ``data``; a new uint8 image."""
        return self._draw(self._update(data, camera, lines, recolor or {})).copy()

    def render_into(self, out: np.ndarray, data: mujoco.MjData, camera: int, *,
                    lines: Sequence[LineStrip] = (),
                    recolor: Mapping[int, Sequence[float]] | None = None) -> None:
        """:meth:`render` into ``out``, an ``(h, w, 3)`` uint8 array or a view of one."""
        np.copyto(out, self._draw(self._update(data, camera, lines, recolor or {})))

    def segment(self, data: mujoco.MjData, camera: int, *,
                lines: Sequence[LineStrip] = ()) -> Segmentation:
        """Which model object each pixel of camera ``camera`` shows (segmentation render)."""
        view = self._update(data, camera, lines, {})
        scn = view.scene
        flags = scn.flags
        seg, idc = mujoco.mjtRndFlag.mjRND_SEGMENT, mujoco.mjtRndFlag.mjRND_IDCOLOR
        flags[seg], flags[idc] = 1, 1
        try:
            img = self._draw(view).astype(np.int64)
        finally:
            flags[seg], flags[idc] = 0, 0
        idx = img[..., 0] + (img[..., 1] << 8) + (img[..., 2] << 16) - 1
        objtype = np.array([scn.geoms[i].objtype for i in range(scn.ngeom)] + [-1])
        objid = np.array([scn.geoms[i].objid for i in range(scn.ngeom)] + [-1])
        idx = np.where((idx >= 0) & (idx < scn.ngeom), idx, scn.ngeom)
        return Segmentation(objtype[idx], objid[idx])


def project(model: mujoco.MjModel, data: mujoco.MjData, camera: int, point: np.ndarray,
            size: tuple[int, int]) -> tuple[float, float] | None:
    """Pixel (u right, v down) of a world point seen by a model camera; None if behind it.

    Pinhole model of a MuJoCo camera: it looks along its frame's -z with +y up and a
    vertical field of view ``cam_fovy``.
    """
    w, h = size
    rel = np.asarray(point, dtype=float) - data.cam_xpos[camera]
    pc = data.cam_xmat[camera].reshape(3, 3).T @ rel
    if pc[2] >= -1e-6:
        return None
    f = (h / 2.0) / math.tan(math.radians(float(model.cam_fovy[camera])) / 2.0)
    u, v = w / 2.0 + f * pc[0] / -pc[2], h / 2.0 - f * pc[1] / -pc[2]
    return (float(u), float(v)) if (0 <= u < w and 0 <= v < h) else None


def lighten(model: mujoco.MjModel) -> None:
    """Cheaper rendering settings on a render-only model (measured on llvmpipe, CPU time).

    Spheres, capsules and cylinders tessellated with 32 x 24 instead of the world's
    64 x 48 (a 32-gon silhouette is within 0.5 % of the radius; the same frames cost
    2.5-2.9x less). Multisampling off: 2.2x less work, and at video sizes the nets'
    texture filtering hides the difference. Plane geoms drawn with a 10 m grid instead
    of 0.5 m (the grid only tessellates them for lighting; a 220 m seabed at 0.5 m is
    190k quads): another 1.3x. None of this touches physics, and this model is never
    stepped.
    """
    quality = model.vis.quality
    quality.numslices = min(int(quality.numslices), 32)
    quality.numstacks = min(int(quality.numstacks), 24)
    quality.offsamples = 0
    planes = model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE
    model.geom_size[planes, 2] = np.maximum(model.geom_size[planes, 2], 10.0)
