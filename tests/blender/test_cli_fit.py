"""The fit command for real: bundled scans in, a simplex mesh and a baked .blend out."""

from __future__ import annotations

import json

import bpy
import numpy as np
import pytest

from simplex_addon.cli import _fit_stages, main
from simplex_addon.core import ParameterError, from_polygons
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.io import read_polygons
from simplex_addon.operators import bridge
from simplex_addon.operators.bake import baked_key_names
from tests.conftest import REPO

CONF = REPO / "examples" / "data" / "bunny_scans" / "bun.conf"


def test_fit_scans_writes_mesh_and_a_blend_that_replays_the_fit(tmp_path, capsys):
    out = tmp_path / "bunny.ply"
    blend = tmp_path / "bunny.blend"
    argv = [
        "--json",
        "fit",
        str(out),
        "--scans",
        str(CONF),
        "--names",
        "bun000.ply",
        "bun045.ply",
        "--resolution",
        "3",
        "--steps",
        "30",
        "--blend",
        str(blend),
        "--bake-every",
        "10",
        "--up",
        "Y",
    ]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["nodes"] == 1280 and len(result["stages"]) == 1
    p, off, fv = read_polygons(out)
    fitted = from_polygons(p, off, fv).validate(check_orientation=False)
    assert fitted.n_nodes == 1280
    assert not (tmp_path / "bunny.blend1").exists()
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    ob = bpy.data.objects["bunny"]
    assert bridge.is_simplex(ob)
    assert len(baked_key_names(ob)) == 4  # steps 0, 10, 20, 30
    scene = bpy.context.scene
    scene.frame_set(scene.frame_end)
    dg = bpy.context.evaluated_depsgraph_get()
    with bridge.evaluated_mesh(ob, dg) as me:
        final = bridge.read_mesh_arrays(me).points
    np.testing.assert_allclose(final, p, atol=1e-5)  # the last baked frame is the written fit
    # the fit moved the nodes toward the data: the last state differs from the first
    scene.frame_set(scene.frame_start)
    with bridge.evaluated_mesh(ob, bpy.context.evaluated_depsgraph_get()) as me:
        first = bridge.read_mesh_arrays(me).points
    assert np.abs(final - first).max() > 1e-3


def test_fit_stage_schedules():
    assert [s.subdivisions for s in _fit_stages(5)] == [3, 4, 5]
    assert [s.subdivisions for s in _fit_stages(6, schedule="accurate")] == [3, 4, 5, 6]
    assert [s.subdivisions for s in _fit_stages(2)] == [2]
    assert all(s.steps == 7 for s in _fit_stages(4, steps=7))
    with pytest.raises(ParameterError, match="resolution must be an icosphere subdivision in 1..7; got 9"):
        _fit_stages(9)
    adaptive = _fit_stages(5, schedule="adaptive")
    assert [s.subdivisions for s in adaptive] == [3, 4, 5, 5, 5]
    assert [s.adapt_nodes for s in adaptive] == [0, 0, 0, 35000, 49800]
    assert [s.relax_folds for s in _fit_stages(5)] == [False, False, True]  # every schedule ends unfolded
    assert all(s.adapt_nodes == 0 for s in _fit_stages(4, schedule="adaptive"))  # refinement starts at 5


def test_fit_adaptive_schedule_bakes_through_the_refinement(tmp_path, capsys):
    out = tmp_path / "bunny.ply"
    blend = tmp_path / "bunny.blend"
    argv = [
        "--json",
        "fit",
        str(out),
        "--scans",
        str(CONF),
        "--names",
        "bun000.ply",
        "--schedule",
        "adaptive",
        "--steps",
        "4",
        "--blend",
        str(blend),
        "--bake-every",
        "4",
    ]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert len(result["stages"]) == 5
    assert [s["refined"] > 0 for s in result["stages"]] == [False] * 3 + [True] * 2
    assert 44000 <= result["nodes"] <= 49800
    p, off, fv = read_polygons(out)
    assert from_polygons(p, off, fv).validate(check_orientation=False).n_nodes == result["nodes"]
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    ob = bpy.data.objects["bunny"]
    assert len(baked_key_names(ob)) == 10  # start and end of five stages
    scene = bpy.context.scene
    scene.frame_set(scene.frame_end)
    with bridge.evaluated_mesh(ob, bpy.context.evaluated_depsgraph_get()) as me:
        final = bridge.read_mesh_arrays(me).points
    np.testing.assert_allclose(final, p, atol=1e-5)  # the refined states replay onto the final structure
    # every baked state is a surface without folded nodes (issue 15, item 3)
    simplex = from_polygons(p, off, fv)
    keys = ob.data.shape_keys.key_blocks
    co = np.empty(3 * len(ob.data.vertices), dtype=np.float32)
    folds = []
    for name in baked_key_names(ob):
        keys[name].data.foreach_get("co", co)
        folds.append(fold_count(simplex, co.reshape(-1, 3).astype(np.float64)))
    assert folds == [0] * len(folds)


def test_fit_points_per_node_caps_the_refinement_and_says_so(tmp_path, capsys):
    out = tmp_path / "bunny.ply"
    argv = ["--json", "fit", str(out), "--scans", str(CONF), "--names", "bun000.ply", "--schedule", "adaptive"]
    assert main([*argv, "--steps", "2", "--points-per-node", "4"]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    # one scan (40,256 points) supports 10,064 nodes at 4 a node: no refinement past the 20,480-node icosphere
    assert [s["node_budget"] for s in result["stages"]] == [0, 0, 0, 10064, 10064]
    assert [s["refined"] for s in result["stages"]] == [0] * 5 and result["nodes"] == 20480
    assert "warning: the data (40,256 points) support about 10,064 nodes" in captured.err
    assert "not the schedule's 49,800" in captured.err
    assert main([*argv, "--points-per-node", "-1"]) == 2
    assert "--points-per-node must be >= 0; got -1" in capsys.readouterr().err


def test_fit_errors_are_one_line(tmp_path, capsys):
    assert main(["fit", str(tmp_path / "x.obj")]) == 2
    assert "exactly one data source" in capsys.readouterr().err
    assert main(["fit", str(tmp_path / "x.obj"), "--scans", str(tmp_path / "none.conf")]) == 2
    assert "--scans: file not found" in capsys.readouterr().err


def test_morph_blend_replays_the_morph(tmp_path, capsys):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=2)
    ball, egg = tmp_path / "ball.ply", tmp_path / "egg.ply"
    trimesh.Trimesh(m.vertices, m.faces, process=False).export(ball)
    trimesh.Trimesh(m.vertices * [1.0, 0.7, 0.5], m.faces, process=False).export(egg)
    out, blend = tmp_path / "morphed.obj", tmp_path / "morph.blend"
    assert (
        main(
            [
                "--json",
                "morph",
                str(ball),
                str(egg),
                str(out),
                "--steps",
                "400",
                "--every",
                "100",
                "--blend",
                str(blend),
                "--frame-step",
                "1",
            ]
        )
        == 0
    )
    result = json.loads(capsys.readouterr().out)
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    ob = bpy.data.objects["morphed"]
    # the start, at least every 100 steps (closer where a blend would miss the volume), the end
    assert len(baked_key_names(ob)) == result["states"] >= 1 + 400 // 100
    assert result["steps"] == 400 and result["converged"] and result["blend_error"] < 5e-4
    scene = bpy.context.scene
    scene.frame_set(scene.frame_end)
    with bridge.evaluated_mesh(ob, bpy.context.evaluated_depsgraph_get()) as me:
        final = bridge.read_mesh_arrays(me).points
    np.testing.assert_allclose(final, read_polygons(out)[0], atol=1e-5)
