"""Run in a fresh process by test_extension.py: install the built zip, run its operators.

Usage: python _installed_extension_check.py <zip>; prints one JSON line starting with RESULT.
BLENDER_USER_RESOURCES must point at a throwaway folder.
"""

import json
import os
import sys
from pathlib import Path

# Put the extension's private site-packages first so the add-on's `import scipy` proves the
# bundled wheels work (the test venv has scipy too, later on sys.path).
site = Path(os.environ["BLENDER_USER_RESOURCES"], "extensions", ".local", "lib",
            f"python{sys.version_info[0]}.{sys.version_info[1]}", "site-packages")
site.mkdir(parents=True, exist_ok=True)
sys.path.insert(0, str(site))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

result = {}
bpy.ops.extensions.package_install_files(filepath=sys.argv[1], repo="user_default", enable_on_install=True)
result["addons"] = [a.module for a in bpy.context.preferences.addons]
result["operator_module"] = bpy.types.OBJECT_OT_simplex_convert.__module__
import scipy  # noqa: E402
import trimesh  # noqa: E402

result["scipy"] = scipy.__file__
result["trimesh"] = trimesh.__file__
ext = sys.modules["bl_ext.user_default.simplex_mesh"]
bridge = sys.modules["bl_ext.user_default.simplex_mesh.simplex_addon.operators.bridge"]

bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=False)
bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=2)  # Blender counts the icosahedron as 1
result["convert"] = sorted(bpy.ops.object.simplex_convert(repair=True))
obj = bpy.context.active_object
result["name"] = obj.name
result["counts"] = bridge.cached_counts(obj)[0]
result["degrees"] = np.unique(np.bincount(bridge.read_mesh_arrays(obj).edges.ravel())).tolist()
result["to_triangles"] = sorted(bpy.ops.object.simplex_to_triangles(method="DUAL"))
result["tris"] = len(bpy.context.active_object.data.polygons)
print("RESULT " + json.dumps(result))
