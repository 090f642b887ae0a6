"""Re-export of tests/conftest.py's shared-data helper for modules under tests/blender.

pytest imports both conftest files under the name ``conftest``; a plain module
avoids depending on which one ``import conftest`` finds.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

_spec = importlib.util.spec_from_file_location("_tests_conftest", Path(__file__).resolve().parents[1] / "conftest.py")
_mod = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_mod)

shared_file = _mod.shared_file
SHARED_DATA = _mod.SHARED_DATA
BUNDLED_DATA = _mod.BUNDLED_DATA
REPO = _mod.REPO
