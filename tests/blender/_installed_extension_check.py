"""Run in a fresh process by test_extension.py: install the built zip, run its operators.

Usage: python _installed_extension_check.py <zip>; prints one JSON line starting with RESULT.
BLENDER_USER_RESOURCES must point at a throwaway folder.

It installs the zip as an artist would (headless), then converts, solves, bakes and morphs
through the installed add-on's operators, then installs the same zip a second time (an
upgrade in place) and converts again.
"""

import json
import os
import sys
from pathlib import Path

# Put the extension's private site-packages first so the add-on's `import scipy` proves the
# bundled wheels work (the test venv has scipy too, later on sys.path).
site = Path(
    os.environ["BLENDER_USER_RESOURCES"],
    "extensions",
    ".local",
    "lib",
    f"python{sys.version_info[0]}.{sys.version_info[1]}",
    "site-packages",
)
site.mkdir(parents=True, exist_ok=True)
sys.path.insert(0, str(site))
# The zip carries no networkx: make sure nothing the add-on runs needs it (the test venv has it).
sys.modules["networkx"] = None

import bpy  # noqa: E402
import numpy as np  # noqa: E402
from mathutils import Matrix  # noqa: E402

PKG = "bl_ext.user_default.simplex_mesh"
result = {"python": list(sys.version_info[:2]), "blender": list(bpy.app.version), "numpy": np.__version__}


def install():
    return sorted(
        bpy.ops.extensions.package_install_files(filepath=sys.argv[1], repo="user_default", enable_on_install=True)
    )


def ico(name, subdivisions=2, scale=(1.0, 1.0, 1.0)):
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=subdivisions)  # Blender counts the icosahedron as 1
    ob = bpy.context.active_object
    ob.name = name
    ob.data.transform(Matrix.Diagonal((*scale, 1.0)))
    return ob


def convert(ob):
    bpy.context.view_layer.objects.active = ob
    r = sorted(bpy.ops.object.simplex_convert(repair=True))
    return r, bpy.context.active_object


result["install"] = install()
result["addons"] = [a.module for a in bpy.context.preferences.addons]
result["operator_module"] = bpy.types.OBJECT_OT_simplex_convert.__module__
import scipy  # noqa: E402
import trimesh  # noqa: E402

result["scipy"] = scipy.__file__
result["scipy_version"] = scipy.__version__
result["trimesh"] = trimesh.__file__
bridge = sys.modules[PKG + ".simplex_addon.operators.bridge"]
bake = sys.modules[PKG + ".simplex_addon.operators.bake"]

bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=False)
result["convert"], obj = convert(ico("Icosphere"))
result["name"] = obj.name
result["counts"] = bridge.cached_counts(obj)[0]
result["degrees"] = np.unique(np.bincount(bridge.read_mesh_arrays(obj).edges.ravel())).tolist()
before = bridge.read_mesh_arrays(obj).points.copy()

# solve: a few explicit steps move the nodes (the icosphere's dual is not at rest)
result["solve"] = sorted(bpy.ops.object.simplex_solve(steps=20))
result["solve_moved"] = float(np.abs(bridge.read_mesh_arrays(obj).points - before).max())

# bake: states recorded as shape keys with keyframed values
result["bake"] = sorted(bpy.ops.object.simplex_bake(steps=20, every=5))
result["bake_keys"] = bake.baked_key_names(obj)
result["bake_fcurves"] = len(bake.action_fcurves(obj.data.shape_keys))

# morph: a sphere takes on the shape of an egg of the same structure
_, ball = convert(ico("Ball", 3))
_, egg = convert(ico("Egg", 3, scale=(1.0, 0.8, 1.4)))
bpy.context.view_layer.objects.active = ball
ball.simplex_solver.morph_target = egg
ball.simplex_solver.morph_steps, ball.simplex_solver.morph_every = 300, 100
result["morph"] = sorted(bpy.ops.object.simplex_morph())
morph_ops = sys.modules[PKG + ".simplex_addon.operators.ops.morph"]
result["morph_keys"] = len(bake.baked_key_names(ball, morph_ops.MORPH_PREFIX))
dims = np.ptp(bridge.read_mesh_arrays(ball).points, axis=0)
key = ball.data.shape_keys.key_blocks[bake.baked_key_names(ball, morph_ops.MORPH_PREFIX)[-1]]
last = np.array([kp.co for kp in key.data])
result["morph_aspect"] = [float(x) for x in np.ptp(last, axis=0) / dims]

result["to_triangles"] = sorted(bpy.ops.object.simplex_to_triangles(method="DUAL"))
result["tris"] = len(bpy.context.active_object.data.polygons)

# a second install of the zip replaces the first in place
result["reinstall"] = install()
result["addons_after"] = [a.module for a in bpy.context.preferences.addons]
repo_dir = Path(next(r.directory for r in bpy.context.preferences.extensions.repos if r.module == "user_default"))
result["installed_packages"] = sorted(p.name for p in repo_dir.iterdir() if not p.name.startswith("."))
bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=False)
result["convert_after"], obj = convert(ico("Again"))
result["name_after"] = obj.name
print("RESULT " + json.dumps(result))
