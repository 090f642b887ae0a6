"""Headless rendering: stills, turntables (PNG frames, MP4) and contact sheets.

Blender-side helpers used by the command line and the README pictures. A
turntable is a camera parented to an empty whose Z rotation is keyed from 0 to
2 pi over ``n_frames + 1`` frames with LINEAR interpolation, so frame
``n_frames + 1`` would repeat frame 1 and is not rendered. The camera frames
the object's bounding sphere by itself.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from pathlib import Path as _P

import bpy
import numpy as np
from mathutils import Vector

from ... import core
from ...core.io import load_triangle_mesh, read_polygons, up_axis
from .. import bridge
from ..bake import action_fcurves, final_bake_frame
from ..store import (
    CONTACT_SHEET_IMAGE,
    FACE_COLOR_ATTRIBUTE,
    PROP_TURNTABLE_FRAMES,
    TURNTABLE_CAMERA,
    TURNTABLE_PIVOT,
    WORLD_NAME,
)
from . import look
from .look import ensure_face_colors

__all__ = [
    "FACE_COLOR_ATTRIBUTE",
    "ensure_face_colors",
    "setup_render",
    "setup_turntable",
    "render_frames",
    "render_still",
    "contact_sheet",
    "ENGINES",
]

ENGINES = ("WORKBENCH", "CYCLES", "EEVEE")
#: above this many faces, ``color="auto"`` renders a plain colour: face colours would be noise
FACE_COLOR_LIMIT = 6000  # (the look's, :data:`look.FACE_COLOR_LIMIT`)


def _engine_id(scene, engine: str) -> str:
    """Blender's name of an engine: EEVEE is BLENDER_EEVEE_NEXT in 4.2-4.5 and BLENDER_EEVEE from 5.0."""
    if engine == "WORKBENCH":
        return "BLENDER_WORKBENCH"
    if engine == "CYCLES":
        return "CYCLES"
    names = {item.identifier for item in scene.render.bl_rna.properties["engine"].enum_items}
    return "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in names else "BLENDER_EEVEE"


def _world_bounds(objects):
    pts = []
    for ob in objects:
        corners = np.array([ob.matrix_world @ _vec(c) for c in ob.bound_box], dtype=np.float64)
        pts.append(corners)
    pts = np.concatenate(pts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return lo, hi


def _world_points(objects) -> np.ndarray:
    """World positions of the objects' evaluated vertices (shape keys and modifiers applied), (n, 3) float64.

    Objects without vertices (empties, lights) give their bounding-box corners.
    """

    dg = bpy.context.evaluated_depsgraph_get()
    parts = []
    for ob in objects:
        if ob.type == "MESH":
            with bridge.evaluated_mesh(ob, dg) as me:
                p = bridge.read_positions32(me).astype(np.float64)
            if len(p):
                m = bridge.world_matrix(ob)
                parts.append(p @ m[:3, :3].T + m[:3, 3])
                continue
        parts.append(np.array([ob.matrix_world @ _vec(c) for c in ob.bound_box], dtype=np.float64))
    return np.concatenate(parts)


def _vec(c):

    return Vector(c)


def setup_render(scene, engine="WORKBENCH", resolution=(640, 480), samples=16, color="FACES", objects=None):
    """Engine and resolution; with ``objects``, the presentation look around them (:mod:`.look`).

    Workbench by default (fast, software EGL works). Without ``objects`` only
    the world colour and the Workbench shading are set (the older, bare look).
    """
    if engine not in ENGINES:
        raise ValueError(f"unknown render engine {engine!r}; choose one of {', '.join(ENGINES)}")
    scene.render.engine = _engine_id(scene, engine)
    scene.render.resolution_x, scene.render.resolution_y = int(resolution[0]), int(resolution[1])
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    if scene.world is None:
        scene.world = bpy.data.worlds.new(WORLD_NAME)
    scene.world.color = (0.86, 0.87, 0.9)  # light grey: Workbench and Cycles both use it
    if engine == "WORKBENCH":
        sh = scene.display.shading
        sh.light = "STUDIO"
        sh.color_type = "VERTEX" if color == "FACES" else "MATERIAL"
        sh.show_cavity = True
        sh.cavity_type = "WORLD"
        sh.show_object_outline = True
        scene.display.render_aa = "8"
    elif engine == "CYCLES":
        scene.cycles.device = "CPU"
        scene.cycles.samples = int(samples)
    elif hasattr(scene, "eevee"):
        scene.eevee.taa_render_samples = int(samples)
    scene.view_settings.view_transform = "Standard"
    if objects is not None:
        return look.apply_look(scene, objects, engine, "auto" if color not in ("FACES", "PLAIN") else color)
    return color


#: a still's frame is this much larger than the objects it shows (each side)
STILL_BORDER = 1.06


def setup_turntable(scene, objects, n_frames=36, elevation_deg=20.0, lens=50.0, margin=1.0, frame_start=1, points=None):
    """Camera on an empty that turns once around the objects over ``n_frames`` frames.

    A turntable fits the cylinder the objects turn in; a still (``n_frames``
    1) fits the objects as its camera sees them, tightly (:data:`STILL_BORDER`).
    ``points`` ((n, 3) world positions) are framed instead of the objects'
    vertices at the current frame (e.g. every shape of an evolution).

    The turn takes frames ``frame_start .. frame_start + n_frames - 1`` (stored
    on the pivot as ``simplex_frames``); the scene's frame range (the shot's) is
    left alone: :func:`render_frames` renders the turntable's own frames.

    Returns
    -------
    (camera_object, pivot_empty)
    """
    pts = _world_points(objects) if points is None else np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center = 0.5 * (lo + hi)
    # the objects turn about Z: what must fit is a cylinder of radius r_xy (of the points themselves, not of
    # the bounding box's corners: tight) and half-height h_z
    r_xy = float(np.sqrt(((pts[:, :2] - center[:2]) ** 2).sum(axis=1).max())) or 1.0
    h_z = 0.5 * float(hi[2] - lo[2])
    radius = float(np.hypot(r_xy, h_z))
    cam_data = bpy.data.cameras.new(TURNTABLE_CAMERA)
    cam_data.lens = lens
    cam_data.sensor_fit = "HORIZONTAL"
    cam = bpy.data.objects.new(TURNTABLE_CAMERA, cam_data)
    pivot = bpy.data.objects.new(TURNTABLE_PIVOT, None)
    scene.collection.objects.link(cam)
    scene.collection.objects.link(pivot)
    pivot.location = center.tolist()
    cam.parent = pivot
    el = math.radians(elevation_deg)
    hfov = 2 * math.atan(cam_data.sensor_width / (2 * lens))
    aspect = scene.render.resolution_y / max(scene.render.resolution_x, 1)
    vfov = 2 * math.atan(math.tan(hfov / 2) * aspect)
    # distance to the cylinder's axis so its silhouette fits both ways, seen from its near side
    half_w = r_xy
    half_h = h_z * math.cos(el) + r_xy * math.sin(el)
    dist = r_xy + margin * max(half_w / math.tan(hfov / 2), half_h / math.tan(vfov / 2))
    if n_frames == 1:
        # a still: the points themselves as this camera sees them fit the frame, with a border of
        # STILL_BORDER (margins below 1, which made up for the turning fit's slack, count as 1)
        m = max(float(margin), 1.0) * STILL_BORDER
        rel = pts - center
        forward = np.array([0.0, math.cos(el), -math.sin(el)])
        up = np.array([0.0, math.sin(el), math.cos(el)])
        depth = rel @ forward  # beyond the centre, seen from the camera
        dist = float(
            max(
                (m * np.abs(rel[:, 0]) / math.tan(hfov / 2) - depth).max(),
                (m * np.abs(rel @ up) / math.tan(vfov / 2) - depth).max(),
                (-depth).max() + 1e-3 * radius,
            )
        )
    cam.location = (0.0, -dist * math.cos(el), dist * math.sin(el))
    cam.rotation_euler = (math.pi / 2 - el, 0.0, 0.0)
    cam_data.clip_start = max(dist - 3 * radius, 1e-4 * dist)
    cam_data.clip_end = dist + 3 * radius
    scene.camera = cam
    # one full turn over n_frames + 1 keys, the last equal to the first
    first = int(frame_start)
    pivot[PROP_TURNTABLE_FRAMES] = [first, first + int(n_frames) - 1]
    pivot.rotation_euler = (0.0, 0.0, 0.0)
    pivot.keyframe_insert("rotation_euler", index=2, frame=first)
    pivot.rotation_euler = (0.0, 0.0, 2 * math.pi)
    pivot.keyframe_insert("rotation_euler", index=2, frame=first + n_frames)
    _set_linear(pivot)
    return cam, pivot


def turntable_frames(scene) -> list:
    """The frames of the scene's turntable rig (its pivot's ``simplex_frames``), else the scene's range."""
    pivot = bpy.data.objects.get(TURNTABLE_PIVOT)
    if pivot is not None and PROP_TURNTABLE_FRAMES in pivot:
        first, last = (int(x) for x in pivot[PROP_TURNTABLE_FRAMES])
        return list(range(first, last + 1))
    return list(range(scene.frame_start, scene.frame_end + 1))


def _fcurves(action):
    """F-curves of an action on Blender 4.4+ (slotted actions) and older."""
    if hasattr(action, "fcurves") and bpy.app.version < (4, 4, 0):
        return list(action.fcurves)
    curves = []
    for layer in getattr(action, "layers", []):
        for strip in layer.strips:
            for bag in getattr(strip, "channelbags", []):
                curves.extend(bag.fcurves)
    if not curves and hasattr(action, "fcurves"):
        curves = list(action.fcurves)
    return curves


def _set_linear(ob):
    ad = ob.animation_data
    if ad is None or ad.action is None:
        return
    for fc in _fcurves(ad.action):
        for kp in fc.keyframe_points:
            kp.interpolation = "LINEAR"


def render_frames(scene, out_dir, mp4=False, png=True, progress=None, frames=None):
    """Render ``frames`` (default: the turntable's, see :func:`turntable_frames`) to
    ``out_dir/frame_####.png`` (numbered from 1) and/or ``turntable_*.mp4``.

    The scene's frame range and current frame are the same afterwards (the
    MP4 is rendered with the range set to the frames and then put back).

    Returns
    -------
    dict with ``frames`` (list of PNG paths) and ``video`` (path or None)
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    todo = list(turntable_frames(scene) if frames is None else frames)
    paths = []
    r = scene.render
    shot = (scene.frame_start, scene.frame_end, scene.frame_current)
    try:
        if png:
            _set_png(r)
            for i, f in enumerate(todo, 1):
                scene.frame_set(f)
                path = out / f"frame_{i:04d}.png"
                r.filepath = str(path)
                bpy.ops.render.render(write_still=True, scene=scene.name)
                paths.append(path)
                if progress:
                    progress(i, len(todo))
        video = None
        if mp4:
            scene.frame_start, scene.frame_end = todo[0], todo[-1]
            video = _render_video(scene, out)
    finally:
        scene.frame_start, scene.frame_end = shot[0], shot[1]
        scene.frame_set(shot[2])
    return {"frames": paths, "video": video}


def _render_video(scene, out):
    """The scene's frame range as an H.264 MP4 in ``out``; its path (None if ffmpeg wrote nothing)."""
    r = scene.render
    if hasattr(r.image_settings, "media_type"):  # Blender 5.0: pick video first
        r.image_settings.media_type = "VIDEO"
    r.image_settings.file_format = "FFMPEG"
    r.ffmpeg.format = "MPEG4"
    r.ffmpeg.codec = "H264"
    r.ffmpeg.constant_rate_factor = "MEDIUM"
    r.filepath = str(out / "turntable_")
    try:
        bpy.ops.render.render(animation=True, scene=scene.name)
    finally:
        _set_png(r)
    found = sorted(out.glob("turntable_*.mp4"))
    return found[-1] if found else None


def _set_png(r):
    if hasattr(r.image_settings, "media_type"):
        r.image_settings.media_type = "IMAGE"
    r.image_settings.file_format = "PNG"
    r.image_settings.color_mode = "RGB"


def render_still(scene, path):
    """Render the current frame to a PNG file."""
    _set_png(scene.render)
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True, scene=scene.name)
    return Path(path)


def read_png(path) -> np.ndarray:
    """(h, w, 4) float32 pixels of an image file, top row first."""
    img = bpy.data.images.load(str(path), check_existing=False)
    try:
        w, h = img.size
        buf = np.empty(w * h * 4, dtype=np.float32)
        img.pixels.foreach_get(buf)
    finally:
        bpy.data.images.remove(img)
    return buf.reshape(h, w, 4)[::-1]


def contact_sheet(paths, out_path, columns=6):
    """Tile PNG frames into one PNG, ``columns`` wide."""
    tiles = [read_png(p) for p in paths]
    if not tiles:
        raise ValueError("contact sheet needs at least one frame")
    h, w, _ = tiles[0].shape
    rows = math.ceil(len(tiles) / columns)
    sheet = np.empty((rows * h, columns * w, 4), dtype=np.float32)
    sheet[:] = tiles[0][0, 0]  # empty tiles take the background colour
    for k, t in enumerate(tiles):  # a few dozen tiles, not a hot path
        r, c = divmod(k, columns)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = t
    img = bpy.data.images.new(CONTACT_SHEET_IMAGE, columns * w, rows * h, alpha=True)
    try:
        img.pixels.foreach_set(sheet[::-1].ravel())
        img.filepath_raw = str(out_path)
        img.file_format = "PNG"
        img.save()
    finally:
        bpy.data.images.remove(img)
    return Path(out_path)


def load_scene_objects(path, object_names=None, up="auto"):
    """Open a .blend (its mesh objects) or load a mesh file into an empty scene.

    ``up`` is the mesh file's up axis: ``"Y"`` (turned to Blender's Z up, as
    Blender's OBJ importer does), ``"Z"``, or ``"auto"``: the one rule of every
    command, :func:`core.io.up_axis` (Z for STL and 3MF, Y for other files).

    Returns the list of objects to frame.
    """

    p = _P(path)
    if not p.exists():
        raise core.MeshInputError(f"input not found: {p}")
    if p.suffix.lower() == ".blend":
        bpy.ops.wm.open_mainfile(filepath=str(p))
        scene = bpy.context.scene
        obs = [ob for ob in scene.objects if ob.type == "MESH" and ob.visible_get()]
        if object_names:
            missing = [n for n in object_names if n not in bpy.data.objects]
            if missing:
                raise core.MeshInputError(f"objects not in {p.name}: {', '.join(missing)}")
            obs = [bpy.data.objects[n] for n in object_names]
        if not obs:
            raise core.MeshInputError(f"{p.name} has no visible mesh object to render")
        # a turntable rig of an earlier run is replaced, not stacked
        for name in (TURNTABLE_CAMERA, TURNTABLE_PIVOT):
            ob = bpy.data.objects.get(name)
            if ob is not None:
                bpy.data.objects.remove(ob)
        return obs
    bpy.ops.wm.read_factory_settings(use_empty=True)
    try:
        pts, off, fv = read_polygons(p)
        if len(off) < 2:  # nothing to render: say so instead of rendering blank frames
            raise core.MeshInputError(f"{p} holds no faces ({len(pts)} vertices, 0 faces): nothing to render")
        mesh = bridge.write_polygons(p.stem, pts, off, fv)
    except core.MeshInputError as exc:
        if "holds no faces" in str(exc) or p.suffix.lower() in (".obj", ".ply"):
            raise
        v, t = load_triangle_mesh(p)
        mesh = bridge.write_triangles(p.stem, v, t)
    except (core.SimplexError, ValueError, KeyError, StopIteration):
        v, t = load_triangle_mesh(p)
        mesh = bridge.write_triangles(p.stem, v, t)
    ob = bpy.data.objects.new(p.stem, mesh)
    bpy.context.scene.collection.objects.link(ob)

    if up_axis(p, up) == "Y":
        ob.rotation_euler = (math.pi / 2, 0.0, 0.0)
    bpy.context.view_layer.update()
    return [ob]


def shape_animation_end(objects):
    """The last frame of the objects' shape animation: the end of their simplex bakes, else
    their shape keys' last keyframe (None if nothing animates their shape)."""

    ends = []
    for ob in objects:
        if ob.type != "MESH" or ob.data.shape_keys is None:
            continue
        f = final_bake_frame(ob)
        if f is None:
            frames = [kp.co[0] for fc in action_fcurves(ob.data.shape_keys) for kp in fc.keyframe_points]
            f = max(frames) if frames else None
        if f is not None:
            ends.append(int(math.ceil(f)))
    return max(ends) if ends else None


def pin_shapes(scene, objects, frame) -> int:
    """Hold every object's shape at ``frame`` while other frames render (the camera's turn).

    The shape-key values are set to their values at ``frame`` and the
    F-curves that animate them are muted (nothing is deleted). Returns the frame.
    """

    scene.frame_set(int(frame))
    for ob in objects:
        keys = ob.data.shape_keys if ob.type == "MESH" else None
        if keys is None:
            continue
        values = [kb.value for kb in keys.key_blocks]
        for fc in action_fcurves(keys):
            fc.mute = True
        for kb, v in zip(keys.key_blocks, values):
            kb.value = v
    return int(frame)


def turntable_job(
    path,
    out_dir,
    n_frames=36,
    resolution=(640, 480),
    engine="WORKBENCH",
    samples=16,
    png=True,
    mp4=False,
    sheet=None,
    object_names=None,
    elevation=20.0,
    progress=None,
    up="auto",
    color="auto",
    frame="final",
):
    """Load, rig, render: the ``turntable`` command (see :mod:`simplex_addon.cli`).

    ``frame`` is the shape shown while the camera turns: ``"final"`` (the end
    of the shape animation, a bake's final shape; the current frame of a file
    without one), a frame number, or ``"play"`` (the animation plays during
    the turn, from the scene's first frame). The turn renders its own frames
    (``1 .. n_frames``, or from the scene's start with ``"play"``).
    """

    if n_frames < 1:
        raise core.ParameterError(f"a turntable needs at least 1 frame; got {n_frames}")
    if not png and not mp4:
        raise core.ParameterError("nothing to write: PNG frames are off and --mp4 is not set")
    if frame not in ("final", "play") and not isinstance(frame, int):
        raise core.ParameterError(f"--frame must be a frame number, final or play; got {frame!r}")
    obs = load_scene_objects(path, object_names, up)
    scene = bpy.context.scene
    start = 1
    shown = None
    if frame == "play":
        start = scene.frame_start
    else:
        shown = frame if isinstance(frame, int) else (shape_animation_end(obs) or scene.frame_current)
        pin_shapes(scene, obs, shown)
    bpy.context.view_layer.update()
    setup_render(scene, engine, resolution, samples, color=color)
    used = look.apply_look(scene, obs, engine, color)
    setup_turntable(scene, obs, n_frames=n_frames, elevation_deg=elevation, frame_start=start)
    res = render_frames(scene, out_dir, mp4=mp4, png=png or sheet is not None, progress=progress)
    res["contact_sheet"] = None
    res["shape_frame"] = shown
    res["color"] = used
    if sheet is not None:
        cols = max(1, min(6, int(np.ceil(np.sqrt(len(res["frames"]))))))
        res["contact_sheet"] = contact_sheet(res["frames"], sheet, columns=cols)
    return res


def evolution_sheet(
    blend_path, out_png, n_tiles=6, resolution=(320, 240), columns=None, object_names=None, elevation=15.0
):
    """Render a baked .blend at ``n_tiles`` evenly spaced frames from one camera, tiled in a row.

    Returns the PNG path.
    """

    obs = load_scene_objects(blend_path, object_names)
    scene = bpy.context.scene
    first, last = scene.frame_start, shape_animation_end(obs) or scene.frame_end
    frames = np.unique(np.round(np.linspace(first, last, n_tiles)).astype(int))
    setup_render(scene, "WORKBENCH", resolution, color="PLAIN")
    shapes = []
    for f in frames:  # every tile's shape must fit the one camera
        scene.frame_set(int(f))
        shapes.append(_world_points(obs))
    scene.frame_set(last)
    bpy.context.view_layer.update()

    look.apply_look(scene, obs, "WORKBENCH", "PLAIN")
    cam, pivot = setup_turntable(scene, obs, n_frames=1, elevation_deg=elevation, points=np.concatenate(shapes))
    # one fixed camera: drop the turn
    pivot.animation_data_clear()
    pivot.rotation_euler = (0.0, 0.0, 0.0)
    tmp = _P(tempfile.mkdtemp(prefix="simplex-evolution-"))
    paths = []
    for f in frames:  # a handful of stills
        scene.frame_set(int(f))
        paths.append(render_still(scene, tmp / f"f{int(f):04d}.png"))
    return contact_sheet(paths, out_png, columns=columns or len(paths))
