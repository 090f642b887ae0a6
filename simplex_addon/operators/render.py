"""Headless rendering: stills, turntables (PNG frames, MP4) and contact sheets.

Blender-side helpers used by the command line and the README pictures. A
turntable is a camera parented to an empty whose Z rotation is keyed from 0 to
2 pi over ``n_frames + 1`` frames with LINEAR interpolation, so frame
``n_frames + 1`` would repeat frame 1 and is not rendered. The camera frames
the object's bounding sphere by itself.
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy
import numpy as np

__all__ = [
    "ensure_face_colors",
    "setup_render",
    "setup_turntable",
    "render_frames",
    "render_still",
    "contact_sheet",
    "ENGINES",
]

ENGINES = ("WORKBENCH", "CYCLES")
FACE_COLOR_ATTRIBUTE = "simplex_face_color"
#: above this many faces, ``color="auto"`` renders a plain colour: face colours would be noise
FACE_COLOR_LIMIT = 6000


def _world_bounds(objects):
    pts = []
    for ob in objects:
        corners = np.array([ob.matrix_world @ _vec(c) for c in ob.bound_box], dtype=np.float64)
        pts.append(corners)
    pts = np.concatenate(pts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return lo, hi


def _vec(c):
    from mathutils import Vector

    return Vector(c)


def ensure_face_colors(mesh, seed: int = 0, saturation: float = 0.55, value: float = 0.95) -> str:
    """Give every polygon a soft random colour (a face-corner colour attribute).

    Workbench shows it with ``color_type = 'VERTEX'``; it makes the faces of
    a simplex mesh readable in a render. Returns the attribute name.
    """
    n_poly = len(mesh.polygons)
    rng = np.random.default_rng(seed)
    h = rng.random(n_poly)
    # vectorised HSV -> RGB
    i = np.floor(h * 6).astype(int) % 6
    f = h * 6 - np.floor(h * 6)
    p = value * (1 - saturation)
    q = value * (1 - f * saturation)
    t = value * (1 - (1 - f) * saturation)
    v = np.full(n_poly, value)
    table = np.stack(
        [np.stack([v, t, np.full(n_poly, p)], 1), np.stack([q, v, np.full(n_poly, p)], 1),
         np.stack([np.full(n_poly, p), v, t], 1), np.stack([np.full(n_poly, p), q, v], 1),
         np.stack([t, np.full(n_poly, p), v], 1), np.stack([v, np.full(n_poly, p), q], 1)], 0
    )
    rgb = table[i, np.arange(n_poly)]
    sizes = np.empty(n_poly, dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", sizes)
    corner_rgb = np.repeat(rgb, sizes, axis=0)
    rgba = np.concatenate([corner_rgb, np.ones((len(corner_rgb), 1))], axis=1).astype(np.float32)
    attr = mesh.color_attributes.get(FACE_COLOR_ATTRIBUTE)
    if attr is None:
        attr = mesh.color_attributes.new(FACE_COLOR_ATTRIBUTE, "FLOAT_COLOR", "CORNER")
    attr.data.foreach_set("color", rgba.ravel())
    mesh.color_attributes.active_color = attr
    return FACE_COLOR_ATTRIBUTE


def setup_render(scene, engine="WORKBENCH", resolution=(640, 480), samples=16, color="FACES"):
    """Engine, resolution and look; Workbench by default (fast, software EGL works)."""
    if engine not in ENGINES:
        raise ValueError(f"unknown render engine {engine!r}; choose one of {', '.join(ENGINES)}")
    scene.render.engine = "BLENDER_WORKBENCH" if engine == "WORKBENCH" else "CYCLES"
    scene.render.resolution_x, scene.render.resolution_y = int(resolution[0]), int(resolution[1])
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    if scene.world is None:
        scene.world = bpy.data.worlds.new("simplex_world")
    scene.world.color = (0.86, 0.87, 0.9)  # light grey: Workbench and Cycles both use it
    if engine == "WORKBENCH":
        sh = scene.display.shading
        sh.light = "STUDIO"
        sh.color_type = "VERTEX" if color == "FACES" else "MATERIAL"
        sh.show_cavity = True
        sh.cavity_type = "WORLD"
        sh.show_object_outline = True
        scene.display.render_aa = "8"
    else:
        scene.cycles.device = "CPU"
        scene.cycles.samples = int(samples)
    scene.view_settings.view_transform = "Standard"


def setup_turntable(scene, objects, n_frames=36, elevation_deg=20.0, lens=50.0, margin=1.0):
    """Camera on an empty that turns once around the objects over ``n_frames`` frames.

    Returns
    -------
    (camera_object, pivot_empty)
    """
    lo, hi = _world_bounds(objects)
    center = 0.5 * (lo + hi)
    # the objects turn about Z: what must fit is a cylinder of radius r_xy and half-height h_z
    r_xy = 0.5 * float(np.hypot(hi[0] - lo[0], hi[1] - lo[1])) or 1.0
    h_z = 0.5 * float(hi[2] - lo[2])
    radius = float(np.hypot(r_xy, h_z))
    cam_data = bpy.data.cameras.new("simplex_turntable_camera")
    cam_data.lens = lens
    cam_data.sensor_fit = "HORIZONTAL"
    cam = bpy.data.objects.new("simplex_turntable_camera", cam_data)
    pivot = bpy.data.objects.new("simplex_turntable_pivot", None)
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
    cam.location = (0.0, -dist * math.cos(el), dist * math.sin(el))
    cam.rotation_euler = (math.pi / 2 - el, 0.0, 0.0)
    cam_data.clip_start = max(dist - 3 * radius, 1e-4 * dist)
    cam_data.clip_end = dist + 3 * radius
    scene.camera = cam
    # one full turn over n_frames + 1 keys, the last equal to the first
    scene.frame_start = 1
    scene.frame_end = n_frames
    pivot.rotation_euler = (0.0, 0.0, 0.0)
    pivot.keyframe_insert("rotation_euler", index=2, frame=1)
    pivot.rotation_euler = (0.0, 0.0, 2 * math.pi)
    pivot.keyframe_insert("rotation_euler", index=2, frame=n_frames + 1)
    _set_linear(pivot)
    return cam, pivot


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


def render_frames(scene, out_dir, mp4=False, png=True, progress=None):
    """Render the scene's frame range to ``out_dir/frame_####.png`` and/or ``turntable.mp4``.

    Returns
    -------
    dict with ``frames`` (list of PNG paths) and ``video`` (path or None)
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frames = []
    r = scene.render
    if png:
        _set_png(r)
        for f in range(scene.frame_start, scene.frame_end + 1):
            scene.frame_set(f)
            path = out / f"frame_{f:04d}.png"
            r.filepath = str(path)
            bpy.ops.render.render(write_still=True, scene=scene.name)
            frames.append(path)
            if progress:
                progress(f - scene.frame_start + 1, scene.frame_end - scene.frame_start + 1)
    video = None
    if mp4:
        if hasattr(r.image_settings, "media_type"):  # Blender 5.0: pick video first
            r.image_settings.media_type = "VIDEO"
        r.image_settings.file_format = "FFMPEG"
        r.ffmpeg.format = "MPEG4"
        r.ffmpeg.codec = "H264"
        r.ffmpeg.constant_rate_factor = "MEDIUM"
        r.filepath = str(out / "turntable_")
        bpy.ops.render.render(animation=True, scene=scene.name)
        found = sorted(out.glob("turntable_*.mp4"))
        video = found[-1] if found else None
        _set_png(r)
    return {"frames": frames, "video": video}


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
        sheet[r * h:(r + 1) * h, c * w:(c + 1) * w] = t
    img = bpy.data.images.new("simplex_contact_sheet", columns * w, rows * h, alpha=True)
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

    ``up`` is the mesh file's up axis: ``"Y"`` (OBJ's convention, turned to
    Blender's Z up as Blender's OBJ importer does), ``"Z"``, or ``"auto"`` (Y for
    ``.obj``, Z otherwise).

    Returns the list of objects to frame.
    """
    from pathlib import Path as _P

    from .. import core
    from ..core.io import load_triangle_mesh, read_polygons
    from . import bridge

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
        for name in ("simplex_turntable_camera", "simplex_turntable_pivot"):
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
    if (up == "auto" and p.suffix.lower() == ".obj") or up == "Y":
        ob.rotation_euler = (math.pi / 2, 0.0, 0.0)
    bpy.context.view_layer.update()
    return [ob]


def turntable_job(path, out_dir, n_frames=36, resolution=(640, 480), engine="WORKBENCH", samples=16,
                  png=True, mp4=False, sheet=None, object_names=None, elevation=20.0, progress=None, up="auto",
                  color="auto"):
    """Load, rig, render: the ``turntable`` command (see :mod:`simplex_addon.cli`)."""
    from .. import core

    if n_frames < 1:
        raise core.ParameterError(f"a turntable needs at least 1 frame; got {n_frames}")
    if not png and not mp4:
        raise core.ParameterError("nothing to write: PNG frames are off and --mp4 is not set")
    obs = load_scene_objects(path, object_names, up)
    scene = bpy.context.scene
    if color == "auto":  # face colours show the structure of small meshes; on big ones they are noise
        color = "FACES" if sum(len(ob.data.polygons) for ob in obs if ob.type == "MESH") <= FACE_COLOR_LIMIT else "PLAIN"
    for ob in obs:
        if color == "FACES" and ob.type == "MESH" and ob.data.color_attributes.get(FACE_COLOR_ATTRIBUTE) is None:
            ensure_face_colors(ob.data)
    setup_render(scene, engine, resolution, samples, color=color)
    setup_turntable(scene, obs, n_frames=n_frames, elevation_deg=elevation)
    res = render_frames(scene, out_dir, mp4=mp4, png=png or sheet is not None, progress=progress)
    res["contact_sheet"] = None
    if sheet is not None:
        cols = max(1, min(6, int(np.ceil(np.sqrt(len(res["frames"]))))))
        res["contact_sheet"] = contact_sheet(res["frames"], sheet, columns=cols)
    return res


def evolution_sheet(blend_path, out_png, n_tiles=6, resolution=(320, 240), columns=None, object_names=None,
                    elevation=15.0):
    """Render a baked .blend at ``n_tiles`` evenly spaced frames from one camera, tiled in a row.

    Returns the PNG path.
    """
    import tempfile
    from pathlib import Path as _P

    obs = load_scene_objects(blend_path, object_names)
    scene = bpy.context.scene
    first, last = scene.frame_start, scene.frame_end
    frames = np.unique(np.round(np.linspace(first, last, n_tiles)).astype(int))
    setup_render(scene, "WORKBENCH", resolution, color="PLAIN")
    scene.frame_set(last)  # frame the final shape
    bpy.context.view_layer.update()
    cam, pivot = setup_turntable(scene, obs, n_frames=1, elevation_deg=elevation)
    # one fixed camera: drop the turn
    pivot.animation_data_clear()
    pivot.rotation_euler = (0.0, 0.0, 0.0)
    tmp = _P(tempfile.mkdtemp(prefix="simplex-evolution-"))
    paths = []
    for f in frames:  # a handful of stills
        scene.frame_set(int(f))
        paths.append(render_still(scene, tmp / f"f{int(f):04d}.png"))
    return contact_sheet(paths, out_png, columns=columns or len(paths))
