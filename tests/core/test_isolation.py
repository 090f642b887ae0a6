"""simplex_addon.core never imports Blender."""

import subprocess
import sys

from tests.conftest import REPO


def test_core_imports_without_bpy():
    code = (
        "import sys\n"
        "sys.modules['bpy'] = None; sys.modules['bmesh'] = None; sys.modules['mathutils'] = None\n"
        "import simplex_addon.core, simplex_addon.cli, importlib, pkgutil\n"
        "for m in pkgutil.iter_modules(simplex_addon.core.__path__):\n"
        "    importlib.import_module('simplex_addon.core.' + m.name)\n"
        "bad = [m for m in ('bpy', 'bmesh', 'mathutils', 'bpy_extras') if sys.modules.get(m) is not None]\n"
        "assert not bad, bad\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
