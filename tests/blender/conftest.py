"""Fixtures for the tests that run under the real PyPI ``bpy`` module (no mocks).

The add-on is registered once for the session (classes registered by hand
survive ``read_factory_settings``); every test starts from an empty factory
scene.
"""

from __future__ import annotations

import os
import tempfile

import pytest

# Blender's user folders must go somewhere disposable *before* bpy is imported
# (scripts/test.sh sets this; a bare `pytest` run still must not touch ~/.config).
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="simplex-blender-"))

bpy = pytest.importorskip("bpy", reason="tests/blender need the PyPI bpy module (pip install bpy==5.0.1)")

from blender_helpers import icosphere  # noqa: E402

import simplex_addon  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def addon():
    """The add-on, registered for real for the whole session."""
    simplex_addon.register()
    yield simplex_addon
    if hasattr(bpy.types, "OBJECT_OT_simplex_convert"):
        simplex_addon.unregister()


@pytest.fixture(autouse=True)
def empty_scene(addon):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield bpy.context.scene


@pytest.fixture
def ico():
    """The icosahedron (12 vertices, 20 triangles), counter-clockwise from outside."""
    return icosphere(0)
