"""A joint's fold-free range measured by posing it (core.joint_range, issue 11).

The estimate (``fold_free_range``) is wrong both ways on real meshes; the measurement poses the
joint with the posing code itself and counts folds with ``joint_report``'s test, so posing at
the measured limit folds nothing and just past it folds.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from simplex_addon.core import ParameterError, from_triangles
from simplex_addon.core.contours import contour_from_plane
from simplex_addon.core.joint_checks import FoldCheck, joint_report
from simplex_addon.core.joint_range import measured_fold_range
from simplex_addon.core.joints import Joint, JointRig, fold_free_range, propose_axis_vertices

sys.path.insert(0, str(Path(__file__).parent))
from _joint_fixtures import HAND, capsule_mesh  # noqa: E402
from test_joints_bound import _tip_layout  # noqa: E402

DATA = HAND.parent


def _folds(mesh, joint, theta):
    """Nodes folded with ``joint`` alone at ``theta`` (a rig of its own: nothing kept from the measurement)."""
    rig = JointRig(mesh, [joint])
    return joint_report(mesh, mesh.points, rig.pose([theta], clamp=False), rig.joints, rig.regions)["n_joint_folded"]


def _issue_capsule():
    """The issue's layout (``bench_joints.py --only capsule``'s first): a band of 0.6 radius each side of
    the crease, the hinge through the limb's centre."""
    mesh = capsule_mesh()
    face = int(mesh.corner_faces[int(np.argmax(mesh.points[:, 2])), 0])
    moving = contour_from_plane(mesh, [0, 0, 0.5], [0, 0, 1])
    ref = contour_from_plane(mesh, [0, 0, 0.5 - 0.6 * 0.5], [0, 0, 1])
    axis = propose_axis_vertices(mesh, moving, ref, face, bend=[1, 0, 0], offset=0.0)
    return mesh, Joint(moving, ref, face, axis_vertices=axis)


def _tip(name, tip, subdivisions=0):
    m = trimesh.load(DATA / name, process=True, force="mesh")
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    for _ in range(subdivisions):
        v, f = trimesh.remesh.subdivide(v, f)
    mesh = from_triangles(v, f)
    moving, ref, face, limits = _tip_layout(mesh, tip)
    axis = propose_axis_vertices(mesh, moving, ref, face, limits=limits)
    return mesh, Joint(moving, ref, face, axis_vertices=axis, limits=limits, name=f"tip {tip}")


def test_the_issue_capsule_measures_where_its_rims_meet():
    """Its estimate (the halves' 56 degrees, the rims meeting at 58) and j11's scan (0 folds at 60,
    31 at 64) put the bend's end at about 58-62 degrees: the measurement finds it there, folding
    none at its limit and some within a degree past it."""
    mesh, j = _issue_capsule()
    m = measured_fold_range(mesh, j, max_degrees=(0, 90))
    assert not m.high_reached and m.high_fold is not None and m.high_folds > 0
    assert math.radians(56) <= m.high <= math.radians(64)
    assert 0 < m.high_fold - m.high <= math.radians(1.0) + 1e-9
    _, hi = fold_free_range(mesh, j)
    assert abs(m.high - hi) < math.radians(8)  # the estimate is about right on a round limb
    assert _folds(mesh, j, m.high) == 0
    assert _folds(mesh, j, m.high_fold) > 0
    assert m.low == 0.0 and m.low_reached  # the low side was not asked for
    assert "folds from" in m.describe() and f"{math.degrees(m.high_fold):.0f}°" in m.describe()


def _assert_honest(mesh, j, m):
    """What a measured range promises: every turn posed up to its limit folded none, posing at
    the limit (a rig of its own) folds none, and either the extent was reached or posing at the
    first fold found, within a degree past the limit, folds."""
    assert all(n == 0 for a, n in m.samples if 0 < a <= m.high + 1e-12)
    assert _folds(mesh, j, m.high) == 0
    if m.high_reached:
        assert m.high == pytest.approx(m.extent[1]) and m.high_fold is None
    else:
        assert m.high_fold - m.high <= math.radians(1.0) + 1e-9
        assert _folds(mesh, j, m.high_fold) > 0


def _tip_obj(name, tip):
    from simplex_addon.core.io import load_triangle_mesh

    v, f = load_triangle_mesh(DATA / name)
    m = trimesh.Trimesh(v, f, process=True)
    mesh = from_triangles(np.asarray(m.vertices), np.asarray(m.faces))
    moving, ref, face, limits = _tip_layout(mesh, tip)
    axis = propose_axis_vertices(mesh, moving, ref, face, limits=limits)
    return mesh, Joint(moving, ref, face, axis_vertices=axis, limits=limits, name=f"tip {tip}")


BOB = DATA / "bob_tri.obj"


def test_a_tip_estimated_too_high_measures_its_first_fold():
    """bob tip 4869 as ``bench_joints.py --only limbs`` lays it out (the hinge proposed for -10 /
    120 degrees): the estimate says 140 degrees, but the joint folds a node from about 97 (table
    7 at f441bc8). The measured range stops there: posing at its limit folds nothing, at the first
    fold found (within a degree past it) it folds. (Should the posing code come to pose this tip
    fold-free, pick another row of table 7 whose estimate is too high.)"""
    if not BOB.exists():
        pytest.skip(f"{BOB} is missing")
    mesh, j = _tip_obj("bob_tri.obj", 4869)
    _, hi = fold_free_range(mesh, j)
    assert hi > math.radians(130)  # the estimate
    m = measured_fold_range(mesh, j, max_degrees=(0, 120))
    assert not m.high_reached and m.high < hi - math.radians(20)  # the estimate is too high here
    _assert_honest(mesh, j, m)


KITTEN = DATA / "kitten.nf20k.off"


def test_a_kitten_tip_whose_folds_the_posing_code_changed_is_measured_either_way():
    """kitten tip 14: the estimate says 129 degrees; with 86094fa's posing code it folded from 103
    (5-18 nodes at 104-120), with f441bc8's it folds none up to 120. Whatever the posing code
    does, the measurement says it honestly."""
    if not KITTEN.exists():
        pytest.skip(f"{KITTEN} is missing")
    mesh, j = _tip("kitten.nf20k.off", 14)
    _, hi = fold_free_range(mesh, j)
    assert hi > math.radians(125)
    m = measured_fold_range(mesh, j, max_degrees=(0, 120))
    _assert_honest(mesh, j, m)


FERTILITY = DATA / "fertility.off"


def test_a_fertility_tip_estimated_too_low_measures_fold_free_to_120():
    """fertility tip 2372: the estimate says 64 degrees (Add Joint warned for nothing), the joint
    folds none up to 120."""
    if not FERTILITY.exists():
        pytest.skip(f"{FERTILITY} is missing")
    mesh, j = _tip("fertility.off", 2372)
    _, hi = fold_free_range(mesh, j)
    assert hi < math.radians(70)
    m = measured_fold_range(mesh, j, max_degrees=(0, 120))
    assert m.high_reached and m.high == pytest.approx(math.radians(120)) and m.high_fold is None
    assert m.covers((0.0, math.radians(120))) and not m.covers((0.0, math.radians(121)))
    assert _folds(mesh, j, math.radians(120)) == 0
    assert m.describe().startswith("no fold from 0° to 120°")


def test_progress_stops_the_measurement_and_bad_settings_refuse():
    mesh, j = _issue_capsule()
    seen = []
    m = measured_fold_range(
        mesh, j, max_degrees=(0, 90), between=False, progress=lambda f: seen.append(f) or len(seen) >= 3
    )
    assert m.cancelled and len(m.samples) == 3 and not m.high_reached and len(seen) == 3
    assert m.high == pytest.approx(math.radians(15)) and 0 < seen[0] < seen[-1] <= 1
    with pytest.raises(ParameterError, match="step_degrees"):
        measured_fold_range(mesh, j, step_degrees=0)
    with pytest.raises(ParameterError, match="max_degrees"):
        measured_fold_range(mesh, j, max_degrees=(10, 200))


def test_scan_all_records_every_step_and_keeps_the_first_fold():
    """Past the first fold the samples go on (folds may come and go); the range is the first fold's."""
    mesh, j = _issue_capsule()
    first = measured_fold_range(mesh, j, step_degrees=10, max_degrees=(0, 90))
    every = measured_fold_range(mesh, j, step_degrees=10, max_degrees=(0, 90), scan_all=True)
    assert (every.high, every.high_fold) == (first.high, first.high_fold)
    coarse = [round(math.degrees(a), 6) for a, _ in every.samples]
    assert set(range(10, 91, 10)) <= set(coarse)  # every coarse step posed
    assert len(first.samples) < len(every.samples)


def test_the_fold_check_counts_what_joint_report_counts():
    """FoldCheck (the rest side done once, what the measurement calls) is joint_report's test."""
    mesh, j = _issue_capsule()
    rig = JointRig(mesh, [j])
    check = FoldCheck(mesh, mesh.points, rig.joints, rig.regions)
    for a in (60, 90, 120):
        p = rig.pose([math.radians(a)], clamp=False)
        r = joint_report(mesh, mesh.points, p, rig.joints, rig.regions)
        np.testing.assert_array_equal(check.joint_folded(p), r["joint_folded"])


def test_fold_values_are_the_fold_check():
    """The per-node values the check between samples reads: negative exactly where FoldCheck folds."""
    from simplex_addon.core.joint_range import _fold_values

    mesh, j = _issue_capsule()
    rig = JointRig(mesh, [j])
    check = FoldCheck(mesh, rig.bind, rig.joints, rig.regions)
    for a in (30, 62, 90, 120):
        p = rig.pose([math.radians(a)], clamp=False)
        np.testing.assert_array_equal(_fold_values(check, p) < 0, check.joint_folded(p))
    assert (_fold_values(check, rig.bind) > 0).all()


def test_the_stepwise_measurement_is_the_one_shot_and_stops_where_told():
    """FoldRangeMeasurement (what the modal operator runs, a pose a step) gives measured_fold_range's
    result; cancelled after a few steps it says so and claims only the clean turns posed."""
    from simplex_addon.core.joint_range import FoldRangeMeasurement

    mesh, j = _issue_capsule()
    whole = measured_fold_range(mesh, j, max_degrees=(10, 90))
    run = FoldRangeMeasurement(mesh, j, max_degrees=(10, 90))
    steps = 0
    while not run.step():
        steps += 1
        assert 0 <= run.fraction < 1
    r = run.result()
    assert (r.low, r.high, r.low_fold, r.high_fold, r.samples) == (
        whole.low,
        whole.high,
        whole.low_fold,
        whole.high_fold,
        whole.samples,
    )
    assert not r.cancelled and steps == len(r.samples) + 1 and run.fraction == 1.0  # the rig, then a pose a step
    part = FoldRangeMeasurement(mesh, j, max_degrees=(10, 90))
    for _ in range(6):
        part.step()
    part.cancel()
    c = part.result()
    assert c.cancelled and not c.high_reached and c.high < whole.high
    assert all(n == 0 for a, n in c.samples if 0 < a <= c.high + 1e-12)


def test_a_fold_window_narrower_than_the_step_is_found_between_samples(monkeypatch):
    """A fold that comes and goes between two coarse samples (here made so: a node's fold value
    dips below 0 from 31 to 34 degrees and is above 0 at 30 and 35): the samples every 5 degrees
    alone step over it; the check between samples, where the node's value comes within reach of 0
    at the rate it changed, poses there and finds it (kitten tip 12512 on 86094fa's posing code: 3
    nodes from 97 degrees, the 5-degree steps found 106)."""
    from simplex_addon.core import joint_range as jr

    mesh, j = _issue_capsule()
    real_values, real_pose = jr._fold_values, jr.JointRig.pose
    last = [0.0]

    def pose(self, angles, clamp=True):
        last[0] = math.degrees(float(angles[0]))
        return real_pose(self, angles, clamp=clamp)

    def values(check, p):
        d = real_values(check, p)
        node = int(np.flatnonzero(check.regions[0].band)[0])
        d[node] = (abs(last[0] - 32.5) - 1.5) / 10.0  # 0.1 at 30 and 35, 0.6 at 25, below 0 within 31-34
        return d

    monkeypatch.setattr(jr.JointRig, "pose", pose)
    monkeypatch.setattr(jr, "_fold_values", values)
    coarse = measured_fold_range(mesh, j, max_degrees=(0, 50), between=False)
    assert coarse.high_fold is None or coarse.high_fold > math.radians(50)  # stepped over (the capsule: to 61)
    found = measured_fold_range(mesh, j, max_degrees=(0, 50))
    assert found.high_fold is not None and math.radians(31) <= found.high_fold <= math.radians(34)
    assert found.high < found.high_fold <= found.high + math.radians(1) + 1e-9 and found.between > 0
