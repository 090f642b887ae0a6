"""Renders that look finished: the shared look, the turntable's shape frame and its own range, one up axis."""

from __future__ import annotations

import json
import math

import bpy
import numpy as np
import pytest
from blender_helpers import icosphere

from simplex_addon.cli import main
from simplex_addon.core import from_triangles, to_polygons
from simplex_addon.core.io import write_polygons
from simplex_addon.operators import bridge, render
from simplex_addon.operators.bake import bake_shape_keys
from simplex_addon.operators.render import look


def simplex_file(path, subdivisions=2, scale=(1.0, 1.0, 1.0)):
    v, t = icosphere(subdivisions)
    p, off, fv, _ = to_polygons(from_triangles(v * np.asarray(scale), t))
    return write_polygons(path, p, off, fv)


def baked_blend(tmp_path):
    """A .blend whose bake grows a ball from radius 1 (frame 1) to 2 (frame 9), in a 1-120 shot."""
    v, t = icosphere(2)
    p, off, fv, _ = to_polygons(from_triangles(v, t))
    me = bridge.write_polygons("ball", p, off, fv)
    ob = bpy.data.objects.new("ball", me)
    bpy.context.scene.collection.objects.link(ob)
    bake_shape_keys(ob, np.stack([p * (1 + k / 4) for k in range(5)]), frame_start=1, frame_step=2)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 120
    scene.frame_set(1)
    path = tmp_path / "ball.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path, p


def evaluated_points(obj):
    with bridge.evaluated_mesh(obj, bpy.context.evaluated_depsgraph_get()) as me:
        return bridge.read_mesh_arrays(me).points


def object_mask(path):
    px = render.read_png(path)[..., :3]
    return px, np.abs(px - px[0, 0]).max(axis=2) > 0.08


# ------------------------------------------------------------------ the shape frame and the range
def test_a_turntable_of_a_bake_shows_the_final_shape_and_leaves_the_shot(tmp_path):
    path, p = baked_blend(tmp_path)
    res = render.turntable_job(path, tmp_path / "final", n_frames=3, resolution=(64, 48))
    assert res["shape_frame"] == 9  # the bake's last state
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (1, 120)  # the shot's range
    ob = bpy.data.objects["ball"]
    for f in (1, 2, 3):  # the turntable's own frames: the final shape at each
        scene.frame_set(f)
        np.testing.assert_allclose(evaluated_points(ob), p * 2.0, atol=1e-5)
    assert all(object_mask(f)[1].any() for f in res["frames"])
    res = render.turntable_job(path, tmp_path / "first", n_frames=3, resolution=(64, 48), frame=1)
    assert res["shape_frame"] == 1
    scene = bpy.context.scene
    scene.frame_set(2)  # a turntable frame where the bake itself would show state 1 (radius 1.25)
    np.testing.assert_allclose(evaluated_points(bpy.data.objects["ball"]), p, atol=1e-5)
    res = render.turntable_job(path, tmp_path / "play", n_frames=3, resolution=(64, 48), frame="play")
    assert res["shape_frame"] is None


def test_turntable_frame_flag_and_its_default(tmp_path, capfd):
    path, _ = baked_blend(tmp_path)
    capfd.readouterr()
    assert (
        main(["turntable", str(path), str(tmp_path / "tt"), "--frames", "1", "--resolution", "48x36", "--json", "-q"])
        == 0
    )
    out = json.loads(capfd.readouterr().out)
    assert out["shape_frame"] == 9 and out["color"] == "FACES"
    assert main(["turntable", str(path), str(tmp_path / "t2"), "--frame", "soon", "-q"]) == 2
    assert "--frame: must be a frame number, final or play" in capfd.readouterr().err


# ------------------------------------------------------------------ the look
def test_cycles_renders_a_lit_object_on_a_light_ground_with_a_shadow(tmp_path):
    path = simplex_file(tmp_path / "ball.ply")
    res = render.turntable_job(path, tmp_path / "c", n_frames=1, resolution=(80, 60), engine="CYCLES", samples=8)
    scene = bpy.context.scene
    world = scene.world
    bg = [n for n in world.node_tree.nodes if n.type == "BACKGROUND"]
    assert bg and all(tuple(n.inputs["Color"].default_value)[:3] == pytest.approx(look.BACKGROUND) for n in bg)
    lights = [o for o in scene.objects if o.type == "LIGHT"]
    assert sorted(o.name for o in lights) == ["simplex_look_fill", "simplex_look_key", "simplex_look_rim"]
    ground = bpy.data.objects["simplex_look_ground"]
    ball = bpy.data.objects["ball"]
    zmin = min((ball.matrix_world @ __import__("mathutils").Vector(c)).z for c in ball.bound_box)
    assert ground.is_shadow_catcher and ground.location.z + ground.data.vertices[0].co.z <= zmin + 1e-6
    px, mask = object_mask(res["frames"][0])
    assert px.mean() > 0.6  # not a dark silhouette (the issue measured 0.24)
    assert px[mask].mean() > 0.35  # the object itself is lit
    rows = np.flatnonzero(mask.any(axis=1))
    below = px[min(rows[-1] + 2, px.shape[0] - 1), mask.any(axis=0)]
    assert below.mean() < px[-1, 0].mean() - 0.02  # the ground darkens under the ball: its shadow


def test_eevee_renders_the_look_too(tmp_path):
    # the other engine of the look: lit, on the light ground (one small frame: 3 s quiet, 27 s loaded)
    path = simplex_file(tmp_path / "ball.ply")
    res = render.turntable_job(path, tmp_path / "e", n_frames=1, resolution=(48, 36), engine="EEVEE")
    assert bpy.context.scene.render.engine.startswith("BLENDER_EEVEE")
    lights = sorted(o.name for o in bpy.context.scene.objects if o.type == "LIGHT")
    assert lights == ["simplex_look_fill", "simplex_look_key", "simplex_look_rim"]
    px, mask = object_mask(res["frames"][0])
    assert mask.sum() > 20  # the ball is in the frame
    assert px.mean() > 0.5 and px[mask].mean() > 0.3  # not a dark silhouette


def test_the_look_chooses_face_colours_or_clay_and_frames_tightly(tmp_path):
    small = simplex_file(tmp_path / "small.ply", subdivisions=1)
    res = render.turntable_job(small, tmp_path / "s", n_frames=1, resolution=(96, 72))
    assert res["color"] == "FACES" and bpy.context.scene.display.shading.color_type == "VERTEX"
    dense = simplex_file(tmp_path / "dense.ply", subdivisions=5)  # 10,242 faces
    res = render.turntable_job(dense, tmp_path / "d", n_frames=1, resolution=(96, 72))
    assert res["color"] == "PLAIN"
    assert bpy.data.objects["dense"].data.color_attributes.active_color_name == look.CLAY_ATTRIBUTE
    mat = bpy.data.objects["dense"].data.materials[0]
    assert tuple(mat.diffuse_color)[:3] == pytest.approx(look.CLAY)
    _, mask = object_mask(res["frames"][0])
    cols, rows = np.flatnonzero(mask.any(axis=0)), np.flatnonzero(mask.any(axis=1))
    fill = max((cols[-1] - cols[0] + 1) / mask.shape[1], (rows[-1] - rows[0] + 1) / mask.shape[0])
    assert 0.85 < fill < 1.0  # tight, and still inside the frame (a still: 1 / STILL_BORDER)


def test_a_still_of_a_row_of_objects_is_framed_tightly(tmp_path):
    obs = []
    for k in range(3):
        v, t = icosphere(1)
        me = bridge.write_triangles(f"b{k}", v, t)
        ob = bpy.data.objects.new(f"b{k}", me)
        bpy.context.scene.collection.objects.link(ob)
        ob.location = (2.5 * k, 0.0, 0.0)
        obs.append(ob)
    bpy.context.view_layer.update()
    scene = bpy.context.scene
    render.setup_render(scene, "WORKBENCH", (120, 40), objects=obs)
    render.setup_turntable(scene, obs, n_frames=1, elevation_deg=20, margin=0.9)  # below 1 counts as 1
    _, mask = object_mask(render.render_frames(scene, tmp_path / "row")["frames"][0])
    cols, rows = np.flatnonzero(mask.any(axis=0)), np.flatnonzero(mask.any(axis=1))
    width, height = (cols[-1] - cols[0] + 1) / mask.shape[1], (rows[-1] - rows[0] + 1) / mask.shape[0]
    assert 0.85 < max(width, height) < 1.0 and cols[0] > 0 and rows[0] > 0


def test_a_users_material_is_kept():
    v, t = icosphere(1)
    me = bridge.write_triangles("m", v, t)
    mine = bpy.data.materials.new("mine")
    me.materials.append(mine)
    ob = bpy.data.objects.new("m", me)
    bpy.context.scene.collection.objects.link(ob)
    look.apply_look(bpy.context.scene, [ob], "CYCLES", "PLAIN")
    assert [m.name for m in ob.data.materials] == ["mine"]
    look.apply_look(bpy.context.scene, [ob], "CYCLES", "PLAIN")  # again: replaced, not stacked
    assert len([o for o in bpy.data.objects if o.name.startswith(look.LOOK_PREFIX)]) == 4


# ------------------------------------------------------------------ one up axis
def test_y_up_files_stand_up_in_turntable_and_in_a_morph_blend(tmp_path, capsys):
    tall_y = simplex_file(tmp_path / "tall.off.ply", scale=(0.5, 2.0, 0.5))  # tall along Y, as the scans are
    render.load_scene_objects(tall_y)
    ob = bpy.data.objects["tall.off"]
    lo, hi = look._bounds([ob])
    assert np.argmax(hi - lo) == 2  # standing: tallest along Blender's Z
    a = simplex_file(tmp_path / "a.ply", subdivisions=1, scale=(0.5, 2.0, 0.5))
    b = simplex_file(tmp_path / "b.ply", subdivisions=1, scale=(0.6, 1.8, 0.6))
    blend = tmp_path / "m.blend"
    assert (
        main(
            [
                "-q",
                "morph",
                str(a),
                str(b),
                str(tmp_path / "out.ply"),
                "--steps",
                "4",
                "--every",
                "2",
                "--blend",
                str(blend),
            ]
        )
        == 0
    )
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    ob = bpy.data.objects["out"]
    assert tuple(ob.rotation_euler) == pytest.approx((math.pi / 2, 0.0, 0.0))
    assert (
        main(
            [
                "-q",
                "morph",
                str(a),
                str(b),
                str(tmp_path / "z.ply"),
                "--steps",
                "4",
                "--every",
                "2",
                "--blend",
                str(tmp_path / "z.blend"),
                "--up",
                "Z",
            ]
        )
        == 0
    )
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "z.blend"))
    assert tuple(bpy.data.objects["z"].rotation_euler) == pytest.approx((0.0, 0.0, 0.0))


def test_an_evolution_sheet_frames_every_shape_not_only_the_last(tmp_path):
    v, t = icosphere(2)
    p, off, fv, _ = to_polygons(from_triangles(v, t))
    ob = bpy.data.objects.new("ball", bridge.write_polygons("ball", p, off, fv))
    bpy.context.scene.collection.objects.link(ob)
    bake_shape_keys(ob, np.stack([p * (2.0 - k / 4) for k in range(5)]), frame_start=1, frame_step=2)  # shrinks
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 9
    path = tmp_path / "shrink.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    sheet = render.evolution_sheet(path, tmp_path / "evo.png", n_tiles=3, resolution=(64, 64))
    px = render.read_png(sheet)[..., :3]
    first = px[:, :64]
    mask = np.abs(first - first[0, 0]).max(axis=2) > 0.08
    assert mask.any() and not (mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())
