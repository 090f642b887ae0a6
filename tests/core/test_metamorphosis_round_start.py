"""Which starts plan_morph tries: a start laid round B also after a copy that misses B (issue 12).

eight -> kitten's first copy (A's two handles cut, the sphere evened by its axes' RMS) covered kitten 0.72 times
and missed it (1.07 / 6.66 % of the diagonal to B, 0.92 / 5.81 % from B; 23 % of kitten's vertices more than 2 %
from it) with no wrap, so its twin laid round B was never tried; that twin's copy is clean (cover 0.99, 0 folds,
0 crossings, 0.021 / 0.075 % and 0.036 / 0.104 %). ``_plan_morph`` is replaced by a stand-in that records the
starts asked for and hands back copies with those figures (a whole plan takes minutes); A and B are real meshes
of those genera (plan_morph reads the genera off them).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from simplex_addon.core import from_triangles
from simplex_addon.core import metamorphosis as mm
from simplex_addon.core.io import load_triangle_mesh


@dataclass
class _Copy:
    accuracy: dict
    cover: tuple
    folds: int
    intersections: dict = field(default_factory=lambda: {"copy": 0, "target": 0})
    start: object = None
    warnings: tuple = ()
    seconds: float = 0.0
    start_inside: float | None = None


MISSES = dict(mean_to_target=0.0107, p95_to_target=0.0666, mean_from_target=0.0092, p95_from_target=0.0581)
OFF_B = dict(mean_to_target=0.0044, p95_to_target=0.0295, mean_from_target=0.0009, p95_from_target=0.0028)
WITHIN = dict(mean_to_target=0.0002, p95_to_target=0.0008, mean_from_target=0.0004, p95_from_target=0.001)


def _run(monkeypatch, shared, first):
    a = from_triangles(*load_triangle_mesh(str(shared("closed/eight.off"))))  # genus 2
    vb, tb = load_triangle_mesh(str(shared("closed/torus.off")))  # genus 1: every handle of A cut first
    asked = []

    def fake(mesh, v, t, *, nodes, callback, where, start, cut_all, radial=False):
        asked.append((start, cut_all, radial))
        if radial:
            return _Copy(WITHIN, (0.99, 0.99), 0, start=a)
        return _Copy(first[0], first[1], first[2], start=a, intersections={"copy": first[3], "target": 0})

    monkeypatch.setattr(mm, "_plan_morph", fake)
    return mm.plan_morph(a, vb, tb), asked


def test_a_copy_that_misses_b_tries_its_start_laid_round_b(monkeypatch, shared):
    plan, asked = _run(monkeypatch, shared, (MISSES, (0.72, 0.86), 402, 295))
    assert asked[:2] == [("blob", True, False), ("blob", True, True)]  # the cut start, then its twin round B
    assert plan.cover == (0.99, 0.99) and plan.folds == 0  # the clean copy kept, no further start
    assert len(asked) == 2


def test_a_copy_within_the_accuracy_that_covers_b_once_adds_no_start(monkeypatch, shared):
    plan, asked = _run(monkeypatch, shared, (WITHIN, (0.98, 0.99), 3, 0))
    assert ("blob", True, True) not in asked  # no twin: the copy neither wraps, turns over nor misses B
    assert plan.folds == 3


def test_a_copy_that_only_lies_off_b_adds_no_start(monkeypatch, shared):
    """sphere -> fertility's tangled blob copy: 2.95 % p95 to B but B covered (0.28 % p95 from B)."""
    plan, asked = _run(monkeypatch, shared, (OFF_B, (1.08, 1.31), 431, 10032))
    assert ("blob", True, True) not in asked
