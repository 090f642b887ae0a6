"""The smooth relaxation's repair keeps its best positions (issue 11): real limbs that folded inside
their fold bounds because the membrane repair turned more over than it flattened."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from simplex_addon.core import from_triangles
from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import Joint, JointRig, propose_axis_vertices

sys.path.insert(0, str(Path(__file__).parent))
from _joint_fixtures import HAND  # noqa: E402
from test_joints_bound import _tip_layout  # noqa: E402

KITTEN = HAND.parent / "kitten.nf20k.off"
BLUB = HAND.parent / "blub_triangulated.obj"


def _tip_rig(mesh, tip):
    """The tip's joint as ``bench_joints.py --only limbs`` builds it, with the hinge Joint from
    Selection proposes for its limits (-10 / 120 degrees)."""
    moving, ref, face, limits = _tip_layout(mesh, tip)
    axis = propose_axis_vertices(mesh, moving, ref, face, limits=limits)
    return JointRig(mesh, [Joint(moving, ref, face, axis_vertices=axis, limits=limits, name=f"tip {tip}")])


def _folded(mesh, rig, degrees):
    p = rig.pose([math.radians(degrees)])
    return joint_report(mesh, mesh.points, p, rig.joints, rig.regions)["n_joint_folded"]


@pytest.fixture(scope="module")
def kitten():
    if not KITTEN.exists():
        pytest.skip(f"{KITTEN} is missing")
    m = trimesh.load(KITTEN, process=True, force="mesh")
    return from_triangles(np.asarray(m.vertices), np.asarray(m.faces))


def test_the_repair_does_not_keep_a_patch_that_turns_more_over(kitten):
    """kitten tip 14 (20k nodes) at 105 degrees, inside its bound of 129: the candidate the band took
    turned 3 rows against its halfway motion, the membrane repair 8, and the untangling from there
    left 5 folded nodes on the stretched outer side. The repair now keeps, per band, the positions
    with the fewest rows turned against (its start included): 0 folded at 105. At 120 (7 folded)
    that left 2, on the outer side just past the crease; repaired and untangled from the next
    candidates too (``CANDIDATE_STARTS``), 0."""
    rig = _tip_rig(kitten, 14)
    assert rig.fold_free[0][1] > math.radians(120) and rig.warnings == []
    assert _folded(kitten, rig, 105) == 0
    assert _folded(kitten, rig, 120) == 0


def test_a_band_past_the_hinges_reach_is_not_left_crumpled(kitten):
    """kitten tip 15666 at 120 degrees (bound 131): the repair's last pass left the untangling 12
    folded nodes near the reference contour, 1.2-1.5 limb radii along the hinge past the crease's
    end; from the repair's best positions (and its last, the better kept per band) it leaves 1, a
    sliver triangle on the reference side's ring, and from the next candidates 0."""
    rig = _tip_rig(kitten, 15666)
    assert rig.fold_free[0][1] > math.radians(120) and rig.warnings == []
    assert _folded(kitten, rig, 105) == 0
    assert _folded(kitten, rig, 120) == 0


def test_blubs_fin_turns_to_120_without_a_fold():
    """blub (14.2k nodes), tip 9514 (bound 126): 22 folded nodes at 120 degrees, 0 now."""
    if not BLUB.exists():
        pytest.skip(f"{BLUB} is missing")
    from simplex_addon.core.io import load_triangle_mesh

    v, f = load_triangle_mesh(BLUB)
    m = trimesh.Trimesh(v, f, process=True)
    mesh = from_triangles(np.asarray(m.vertices), np.asarray(m.faces))
    rig = _tip_rig(mesh, 9514)
    assert rig.fold_free[0][1] > math.radians(120)
    assert [_folded(mesh, rig, a) for a in (90, 105, 120)] == [0, 0, 0]


def test_a_tip_the_band_nearly_covers_keeps_its_rigid_nodes():
    """bunny's ear, tip 308 (bound 91 degrees): the band reaches beyond the crease as far as the
    reference contour lies from it and leaves the moving part 5 rigid nodes, all on the ring round
    the band. The repair and the untangling moved them, so the ear's tip no longer turned rigidly
    (its fitted turn was 121 degrees at 85) and 92 / 110 nodes folded at 85 / 90 against it. A
    rigid part with fewer than ``RIGID_KEEP`` nodes off the ring now keeps its ring still."""
    path = HAND.parent / "bunny.off"
    if not path.exists():
        pytest.skip(f"{path} is missing")
    m = trimesh.load(path, process=True, force="mesh")
    mesh = from_triangles(np.asarray(m.vertices), np.asarray(m.faces))
    rig = _tip_rig(mesh, 308)
    reg = rig.regions[0]
    assert (reg.moving_side & ~reg.band).sum() < 10  # the band covers nearly all the ear
    for a in (85, 90):
        r = joint_report(mesh, mesh.points, rig.pose([math.radians(a)]), rig.joints, rig.regions)
        assert r["n_joint_folded"] == 0
        assert abs(r["turn_deg"][0] - a) < 0.5


def test_the_untangling_starts_again_round_what_it_left(kitten):
    """kitten tip 12584 at 120 degrees (bound 127): the untangling's descent stalled with 1 node
    folded; started again round it (fresh rings, a fresh step) it clears it."""
    rig = _tip_rig(kitten, 12584)
    assert rig.fold_free[0][1] > math.radians(120) and rig.warnings == []
    assert _folded(kitten, rig, 120) == 0
