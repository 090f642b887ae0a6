"""The presentation look, in one place: what every render of the add-on looks like.

Used by ``turntable`` (the command line), the README pictures
(``scripts/make_pictures.py``) and the examples (``examples/_common.py``).

The look is a light grey studio:

- **World**: a light grey background through the world's node tree (a
  Background node; ``World.color`` alone is what Workbench shows and Cycles
  ignores since worlds use nodes). The camera sees it at full strength; the
  objects are lit by it at a quarter (a Light Path "Is Camera Ray" mix), so it
  is an ambient fill, not a white-out.
- **Lights**: three area lights (key, fill, rim) placed and sized from the
  objects' bounding sphere, with powers scaled by the square of their
  distance, so any size of object gets the same exposure (Cycles and EEVEE;
  Workbench uses its studio lighting).
- **Ground**: a plane just under the objects, a shadow catcher: only the soft
  shadow of the objects shows, composited over the background (Cycles; EEVEE
  shows the plane itself in the background's colour). Workbench gets no
  ground: its shadows are hard, and their light turns with the view, so a
  turntable's ground would flicker from light to shadowed frame to frame
  (seen on 5.0.1); its look is the studio light and cavity shading.
- **Colour**: small meshes show a soft random colour per face (the simplex
  structure reads), dense ones (more than :data:`FACE_COLOR_LIMIT` faces) a
  plain clay colour: random colours on a 5k-face hand read as camouflage.
- **Framing**: :func:`render.setup_turntable` frames the cylinder the objects'
  evaluated vertices turn in (not their bounding box's corners), margin 1.

Every object it adds is named ``simplex_look_*`` and replaced (not stacked)
when the look is applied again. Works in Blender 4.2 to 5.2 (area lights,
world nodes and ``Object.is_shadow_catcher`` exist in all of them).
"""

from __future__ import annotations

import math

import bpy
import numpy as np
from mathutils import Vector

from .. import bridge
from ..store import CLAY_ATTRIBUTE, FACE_COLOR_ATTRIBUTE, LOOK_PREFIX, WORLD_NAME

__all__ = ["apply_look", "choose_color", "BACKGROUND", "CLAY", "FACE_COLOR_LIMIT", "LOOK_PREFIX"]

#: linear RGB of the background (a light grey with a little blue)
BACKGROUND = (0.80, 0.81, 0.84)
#: the plain colour of dense meshes (a warm clay)
CLAY = (0.80, 0.56, 0.42)
#: above this many faces, ``color="auto"`` is the plain colour
FACE_COLOR_LIMIT = 6000
#: (name, azimuth from the camera's side in degrees, elevation in degrees, power factor, size factor)
RIG = (
    ("key", -40.0, 45.0, 1.0, 1.2),
    ("fill", 55.0, 20.0, 0.35, 2.0),
    ("rim", 170.0, 50.0, 0.6, 1.0),
)
#: watts per (distance / bounding radius)^2 and unit radius^2 of a key light for a mid exposure
KEY_POWER = 4.0


def choose_color(objects, color: str = "auto") -> str:
    """``"FACES"`` or ``"PLAIN"``: ``auto`` is faces up to :data:`FACE_COLOR_LIMIT` faces in all."""
    if color not in ("auto", "FACES", "PLAIN"):
        raise ValueError(f"unknown colour {color!r}; choose auto, FACES or PLAIN")
    if color != "auto":
        return color
    n = sum(len(ob.data.polygons) for ob in objects if ob.type == "MESH")
    return "FACES" if n <= FACE_COLOR_LIMIT else "PLAIN"


def _bounds(objects):

    pts = np.array([ob.matrix_world @ Vector(c) for ob in objects for c in ob.bound_box], dtype=np.float64)
    return pts.min(axis=0), pts.max(axis=0)


def _remove_look_objects():
    for ob in [o for o in bpy.data.objects if o.name.startswith(LOOK_PREFIX)]:
        data = ob.data
        bpy.data.objects.remove(ob)
        if data is not None and data.users == 0:
            if isinstance(data, bpy.types.Light):
                bpy.data.lights.remove(data)
            elif isinstance(data, bpy.types.Mesh):
                bpy.data.meshes.remove(data)


def _world(scene):
    """The world's node tree: camera rays see the background, the rest a quarter of it."""
    if scene.world is None:
        scene.world = bpy.data.worlds.new(WORLD_NAME)
    world = scene.world
    world.color = BACKGROUND  # what Workbench shows
    if bpy.app.version < (5, 0, 0) or world.node_tree is None:  # 5.0+ worlds always use their nodes
        world.use_nodes = True
    nt = world.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputWorld")
    seen = nt.nodes.new("ShaderNodeBackground")
    seen.inputs["Color"].default_value = (*BACKGROUND, 1.0)
    seen.inputs["Strength"].default_value = 1.0
    ambient = nt.nodes.new("ShaderNodeBackground")
    ambient.inputs["Color"].default_value = (*BACKGROUND, 1.0)
    ambient.inputs["Strength"].default_value = 0.2
    path = nt.nodes.new("ShaderNodeLightPath")
    mix = nt.nodes.new("ShaderNodeMixShader")
    nt.links.new(path.outputs["Is Camera Ray"], mix.inputs[0])
    nt.links.new(ambient.outputs[0], mix.inputs[1])
    nt.links.new(seen.outputs[0], mix.inputs[2])
    nt.links.new(mix.outputs[0], out.inputs["Surface"])
    return world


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
        [
            np.stack([v, t, np.full(n_poly, p)], 1),
            np.stack([q, v, np.full(n_poly, p)], 1),
            np.stack([np.full(n_poly, p), v, t], 1),
            np.stack([np.full(n_poly, p), q, v], 1),
            np.stack([t, np.full(n_poly, p), v], 1),
            np.stack([v, np.full(n_poly, p), q], 1),
        ],
        0,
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


def _material(name, color, face_colors: bool):
    """A Principled material of ``color``, or of the face-colour attribute."""
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    mat.diffuse_color = (*color, 1.0)  # Workbench's MATERIAL colour
    if bpy.app.version < (5, 0, 0) or mat.node_tree is None:  # 5.0+ materials always use their nodes
        mat.use_nodes = True
    nt = mat.node_tree
    bsdf = next((n for n in nt.nodes if n.type == "BSDF_PRINCIPLED"), None)
    if bsdf is None:
        nt.nodes.clear()
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.55
    for link in list(bsdf.inputs["Base Color"].links):
        nt.links.remove(link)
    if face_colors:
        attr = next((n for n in nt.nodes if n.type == "VERTEX_COLOR"), None) or nt.nodes.new("ShaderNodeVertexColor")
        attr.layer_name = FACE_COLOR_ATTRIBUTE
        nt.links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
    return mat


def _assign(objects, color: str):
    """Objects without a material of their own get the look's (the user's materials stay)."""
    mat = _material(LOOK_PREFIX + ("faces" if color == "FACES" else "clay"), CLAY, color == "FACES")
    for ob in objects:
        if ob.type != "MESH":
            continue
        if len(ob.data.materials) == 0 or all(m is None or m.name.startswith(LOOK_PREFIX) for m in ob.data.materials):
            ob.data.materials.clear()
            ob.data.materials.append(mat)


def _lights(scene, center, radius):
    for name, az, el, power, size in RIG:
        data = bpy.data.lights.new(LOOK_PREFIX + name, "AREA")
        dist = 4.0 * radius
        data.size = size * radius
        data.energy = KEY_POWER * power * (dist / radius) ** 2 * radius**2
        data.color = (1.0, 0.97, 0.92) if name == "key" else (0.92, 0.95, 1.0)
        ob = bpy.data.objects.new(LOOK_PREFIX + name, data)
        scene.collection.objects.link(ob)
        # the camera looks along +Y from -Y: azimuth 0 is the camera's side
        a, e = math.radians(az - 90.0), math.radians(el)
        d = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        ob.location = (center + dist * d).tolist()
        # an area light shines along its local -Z: point it at the centre

        ob.rotation_euler = Vector((-d).tolist()).to_track_quat("-Z", "Y").to_euler()


def _ground(scene, center, lo, radius, color: str):

    size = 30.0 * radius
    z = float(lo[2]) - 1e-3 * radius
    c = np.array([center[0], center[1]])
    pts = np.array(
        [
            [c[0] - size, c[1] - size, z],
            [c[0] + size, c[1] - size, z],
            [c[0] + size, c[1] + size, z],
            [c[0] - size, c[1] + size, z],
        ]
    )
    mesh = bridge.write_polygons(
        LOOK_PREFIX + "ground", pts, np.array([0, 4], dtype=np.int32), np.arange(4, dtype=np.int32)
    )
    attr = mesh.color_attributes.new(FACE_COLOR_ATTRIBUTE, "FLOAT_COLOR", "CORNER")
    attr.data.foreach_set("color", np.tile([*BACKGROUND, 1.0], 4).astype(np.float32))
    mesh.color_attributes.active_color = attr
    mesh.materials.append(_material(LOOK_PREFIX + "ground", BACKGROUND, False))
    ob = bpy.data.objects.new(LOOK_PREFIX + "ground", mesh)
    scene.collection.objects.link(ob)
    ob.is_shadow_catcher = True  # Cycles: only its shadow shows, over the background
    return ob


def apply_look(scene, objects, engine: str = "WORKBENCH", color: str = "auto", ground: bool = True) -> str:
    """Give ``scene`` the presentation look around ``objects`` (call after :func:`render.setup_render`).

    Parameters
    ----------
    scene : bpy.types.Scene
    objects : list of bpy.types.Object
        What is shown (their world bounding box places the lights and the ground).
    engine : {"WORKBENCH", "CYCLES", "EEVEE"}
    color : {"auto", "FACES", "PLAIN"}
        See :func:`choose_color`.
    ground : bool
        Add the ground plane (its shadow).

    Returns
    -------
    str
        The colour mode used, ``"FACES"`` or ``"PLAIN"``.
    """
    color = choose_color(objects, color)
    meshes = [ob for ob in objects if ob.type == "MESH"]
    for ob in meshes:
        attrs = ob.data.color_attributes
        if color == "FACES":
            if attrs.get(FACE_COLOR_ATTRIBUTE) is None:
                ensure_face_colors(ob.data)
            attrs.active_color = attrs[FACE_COLOR_ATTRIBUTE]
        else:  # Workbench shows colour attributes: the clay as one (the ground's colour is one too)
            attr = attrs.get(CLAY_ATTRIBUTE) or attrs.new(CLAY_ATTRIBUTE, "FLOAT_COLOR", "POINT")
            attr.data.foreach_set("color", np.tile([*CLAY, 1.0], len(ob.data.vertices)).astype(np.float32))
            attrs.active_color = attr
    _remove_look_objects()
    _world(scene)
    _assign(meshes, color)
    lo, hi = _bounds(objects)
    center = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-6)
    _lights(scene, center, radius)
    if ground and engine != "WORKBENCH":
        _ground(scene, center, lo, radius, color)
    sh = scene.display.shading
    if engine == "WORKBENCH":
        sh.light = "STUDIO"
        sh.color_type = "VERTEX"  # face colours or the clay, and the ground (brightened, see _ground)
        sh.show_cavity = True
        sh.cavity_type = "WORLD"
        sh.show_object_outline = False  # it would draw the ground's far edge as a line at the horizon
        sh.show_shadows = False  # no ground in Workbench (see the module docstring)
        scene.display.render_aa = "8"
    scene.view_settings.view_transform = "Standard"  # the background shows as the colour given
    return color
