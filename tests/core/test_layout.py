"""The package's layout: no import cycles, every folder says what lives there, the public face holds.

Imports are read from the source (top-level and inside functions alike), so a lazy import
that closes a cycle is caught too.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

import simplex_addon.core as core
from tests.conftest import REPO

PKG = REPO / "simplex_addon"


def _module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules(root: Path) -> dict[str, Path]:
    return {_module_name(p): p for p in root.rglob("*.py") if "__pycache__" not in p.parts}


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules ``name`` imports (relative imports resolved), without its own package's __init__."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[: len(base) - (node.level - 1)]
                mod = ".".join(anchor + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            cands = [mod] + [f"{mod}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            cands = [a.name for a in node.names]
        else:
            continue
        for c in cands:
            # the deepest project module the name refers to
            while c and c not in known:
                c = c.rpartition(".")[0]
            if c and c != name:
                out.add(c)
    return out


def _cycles(root: Path) -> list[list[str]]:
    mods = _modules(root)
    known = set(mods)
    graph = {m: _imports(m, p, known) for m, p in mods.items()}
    # a package's __init__ re-exporting its submodules is not a cycle with them: drop edges
    # from a submodule to its own ancestors' __init__
    for m, deps in graph.items():
        graph[m] = {d for d in deps if not m.startswith(d + ".")}
    seen, stack, on, cycles = set(), [], set(), []

    def visit(v):
        seen.add(v)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w in on:
                cycles.append(stack[stack.index(w) :] + [w])
            elif w not in seen:
                visit(w)
        stack.pop()
        on.discard(v)

    for v in sorted(graph):
        if v not in seen:
            visit(v)
    return cycles


def test_core_has_no_import_cycle():
    cycles = _cycles(PKG / "core")
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_addon_has_no_import_cycle():
    # the whole package: the Blender half too (its lazy imports counted like the core's)
    cycles = _cycles(PKG)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_the_cycle_finder_finds_a_cycle(tmp_path, monkeypatch):
    # the check above must be able to fail: two modules importing each other lazily
    pkg = tmp_path / "simplex_addon" / "core"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from .b import g\n")
    (pkg / "b.py").write_text("from . import a\n")
    monkeypatch.setattr(sys.modules[__name__], "REPO", tmp_path)
    assert _cycles(pkg) == [["simplex_addon.core.a", "simplex_addon.core.b", "simplex_addon.core.a"]]


@pytest.mark.parametrize(
    "folder",
    [
        "core",
        "core/solver",
        "core/topology",
        "operators",
        "operators/ops",
        "operators/ui",
        "operators/props",
        "operators/render",
    ],
)
def test_every_folder_says_what_lives_there(folder):
    init = PKG / folder / "__init__.py"
    doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8")))
    assert doc and len(doc.split()) >= 5, f"{init} has no docstring saying what lives there"


def test_core_public_names_are_grouped_and_importable():
    names = core.__all__
    assert len(names) == len(set(names)), "a public name is listed twice"
    missing = [n for n in names if not hasattr(core, n)]
    assert not missing, missing
    # the names that existed before the packages were split are all still importable by their old paths
    from simplex_addon.core.solver import MIN_GAMMA, PHI_MARGIN, Solver, _check_range  # noqa: F401
    from simplex_addon.core.topology import INVERSE_KIND, IdMap, MeshEditor, Operation  # noqa: F401
    from simplex_addon.core.transform import Transformation, adapt, apply_transformation  # noqa: F401

    assert (
        Transformation
        is core.Transformation
        is MeshEditor(
            core.from_triangles(
                [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
            )
        )
        .transformation()
        .__class__
    )


def test_no_test_imports_a_bare_conftest():
    """``from conftest import ...`` finds whichever conftest module pytest loaded first under that name:
    in the whole suite on two workers that is tests/blender's, and a core test importing
    ``shared_file`` so failed to collect in CI only (test_joints_widen_pieces, fixed). Tests import
    ``tests.conftest``."""
    bare = []
    for path in sorted((REPO / "tests").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 else []  # .conftest is fine
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            if "conftest" in names:
                bare.append(f"{path.relative_to(REPO)}:{node.lineno}")
    assert not bare, f"{len(bare)} bare conftest import(s): {', '.join(bare)}"
