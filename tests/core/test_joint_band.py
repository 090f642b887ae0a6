"""A joint's band widened past its reference contour (Joint.widen) and proposed by posing (core.joint_band, issue 11).

On limbs where no hinge along the bend clears -10 / 120 degrees (bunny's ear, spot's hind legs, the
fertility tip 739, the lion's tip 8794) the folds lie in the band's reference half: the band between
the contours cannot take the angle where the limb meets its body. Widening the band past the
reference contour lets the root take part of the bend.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from simplex_addon.core import ContourError, ParameterError, from_triangles
from simplex_addon.core.joint_band import propose_measured_joint
from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import Joint, JointRig, joint_regions, propose_axis_vertices, rim_dent

sys.path.insert(0, str(Path(__file__).parent))
from _joint_fixtures import HAND  # noqa: E402
from test_joints_bound import _tip_layout  # noqa: E402

DATA = HAND.parent


def _mesh(name):
    from simplex_addon.core.io import load_triangle_mesh

    m = trimesh.Trimesh(*load_triangle_mesh(DATA / name), process=True)
    return from_triangles(np.asarray(m.vertices), np.asarray(m.faces))


def _folds(mesh, joint, degrees):
    rig = JointRig(mesh, [joint])
    return [
        joint_report(mesh, mesh.points, rig.pose([math.radians(a)], clamp=False), rig.joints, rig.regions)[
            "n_joint_folded"
        ]
        for a in degrees
    ]


@pytest.fixture(scope="module")
def bunny_ear():
    mesh = _mesh("bunny.off")
    moving, ref, face, limits = _tip_layout(mesh, 308)
    axis = propose_axis_vertices(mesh, moving, ref, face, limits=limits)
    return mesh, moving, ref, face, limits, axis


def test_widened_band_reaches_past_the_reference_contour_only(bunny_ear):
    """widen 0 is the paper's band; widen 0.5 adds the fixed side's nodes within half the band's length
    of the reference contour (and the contour), the moving side and its reach unchanged, weight 0
    beyond; bad widenings are refused."""
    mesh, moving, ref, face, limits, axis = bunny_ear
    plain = joint_regions(mesh, Joint(moving, ref, face, axis_vertices=axis))
    same = joint_regions(mesh, Joint(moving, ref, face, axis_vertices=axis, widen=0.0))
    assert np.array_equal(plain.band, same.band) and np.array_equal(plain.weights, same.weights)
    wide = joint_regions(mesh, Joint(moving, ref, face, axis_vertices=axis, widen=0.5))
    r = np.asarray(ref.nodes)
    assert not plain.band[r].any() and wide.band[r].all()
    assert np.array_equal(wide.moving_side, plain.moving_side)
    assert np.array_equal(wide.band & plain.moving_side, plain.band & plain.moving_side)
    assert (wide.band >= plain.band).all()
    extra = wide.band & ~plain.band
    assert extra.sum() > 0.3 * plain.band.sum() and not (extra & plain.moving_side).any()
    p, e = mesh.points, mesh.edges
    w = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    g = csr_matrix((w, (e[:, 0], e[:, 1])), shape=(mesh.n_nodes,) * 2)
    reach = dijkstra(g, directed=False, indices=np.asarray(moving.nodes), min_only=True)
    from_ref = dijkstra(g, directed=False, indices=r, min_only=True)
    length = float(reach[r].mean())
    assert from_ref[extra].max() < 0.5 * length * 1.5  # a few enclosed bays at most beyond the half length
    assert (wide.weights[~wide.band & ~wide.moving_side] == 0).all()
    assert 0 < wide.weights[r].min() and wide.weights[r].max() < 0.5
    with pytest.raises(ParameterError, match="widen"):
        Joint(moving, ref, face, axis_vertices=axis, widen=-0.1)
    with pytest.raises(ContourError, match="whole fixed side"):
        joint_regions(mesh, Joint(moving, ref, face, axis_vertices=axis, widen=1e3))


def test_bunny_ear_widened_is_fold_free_to_120(bunny_ear):
    """bunny tip 308, the geometric hinge: the paper's band folds at 120 degrees (15 nodes), the band
    widened by half its length past the reference contour folds none at 90 / 105 / 120."""
    mesh, moving, ref, face, limits, axis = bunny_ear
    assert _folds(mesh, Joint(moving, ref, face, axis_vertices=axis, limits=limits), [120])[0] > 0
    wide = Joint(moving, ref, face, axis_vertices=axis, limits=limits, widen=0.5)
    assert _folds(mesh, wide, [90, 105, 120]) == [0, 0, 0]


def test_propose_measured_joint_widens_only_where_no_hinge_clears(bunny_ear):
    """With the hinge search cut to the geometric hinge (n_candidates=1), which folds from 113 degrees,
    the proposal widens the band (0.5) and measures it fold-free over -10 / 120; progress covers both
    halves and the words say the widening."""
    mesh, moving, ref, face, limits, axis = bunny_ear
    seen = []
    bp = propose_measured_joint(
        mesh, moving, ref, face, limits=limits, n_candidates=1, progress=lambda f: seen.append(f) and False
    )
    assert bp.hinge.axis == axis and not bp.hinge.covers
    assert bp.covers and bp.widen == 0.5 and bp.axis == axis and len(bp.widened) == 1
    assert bp.measured.covers(limits)
    assert max(seen) > 0.5 and min(seen) < 0.5
    assert "widened past the reference contour by 0.5" in bp.describe()
    with pytest.raises(ParameterError, match="limits"):
        propose_measured_joint(mesh, moving, ref, face)


def test_a_fold_free_widening_whose_rim_dents_sends_the_search_on(bunny_ear, monkeypatch):
    """A widened joint fold-free over the limits whose rim dents past the rim's own rest bends is not the
    answer: the next widening is measured, and of the fold-free joints the least dented is kept (blub
    9514: widened by 0.5 its rim dents 32 deg at 120 over rest bends of at most 13; widened by 1.5, 11).
    Here bunny's ear (the geometric hinge, coarse steps) with its rim reported dented at widen 0.5."""
    from simplex_addon.core import joint_band

    mesh, moving, ref, face, limits, axis = bunny_ear
    small = int(joint_regions(mesh, Joint(moving, ref, face, axis_vertices=axis, widen=0.5)).band.sum())
    real = joint_band.rim_dent

    def dented_at_half(mesh_, posed, regions):
        out = real(mesh_, posed, regions)
        if int(regions[0].band.sum()) == small:
            out[0]["dent_deg"] = out[0]["rest_deg"] + 20.0
        return out

    monkeypatch.setattr(joint_band, "rim_dent", dented_at_half)
    bp = propose_measured_joint(
        mesh, moving, ref, face, limits=limits, n_candidates=1, step_degrees=30.0, n_widen_hinges=1
    )
    assert [w for w, *_ in bp.widened] == [0.5, 1.0], bp.widened
    assert bp.widened[0][3].covers(limits) and bp.covers and bp.widen == 1.0


# --- the search a pose at a time (BandSearch / HingeSearch: Joint from Selection's modal operator) ---


def _one_shot(mesh, moving, reference, face, limits, n_candidates, offset=0.5):
    """The one-shot search as it was before the step-wise one (8b91a23's propose_measured_axis and
    propose_measured_joint, written out with the measurement they call): the oracle."""
    from simplex_addon.core.joint_band import WIDEN_HINGES, WIDEN_STEPS
    from simplex_addon.core.joint_range import measured_fold_range
    from simplex_addon.core.joints import hinge_candidates

    lo, hi = limits
    ext = (min(180.0, max(0.0, -math.degrees(lo))), min(180.0, max(0.0, math.degrees(hi))))

    def reach(m):
        f = [m.low / lo if lo < 0 else 1.0, m.high / hi if hi > 0 else 1.0]
        return (min(f), max(f))

    cands = hinge_candidates(mesh, moving, reference, face, None, offset, limits, None, n_more=n_candidates - 1)
    reg = joint_regions(mesh, Joint(moving, reference, face, axis_vertices=cands[0][1]))
    done = []
    for shift, axis in cands:
        m = measured_fold_range(
            mesh, Joint(moving, reference, face, axis_vertices=axis, limits=limits), reg, max_degrees=ext
        )
        done.append((shift, axis, m))
        if m.covers(limits):
            break
    k = max(range(len(done)), key=lambda i: (done[i][2].covers(limits), reach(done[i][2]), -i))
    widened, excess = [], {}
    if not done[k][2].covers(limits):
        ranked = sorted(range(len(done)), key=lambda i: (i != k, tuple(-x for x in reach(done[i][2]))))[:WIDEN_HINGES]
        order = list(ranked)
        for w in WIDEN_STEPS:
            wreg = joint_regions(mesh, Joint(moving, reference, face, axis_vertices=done[0][1], widen=w))
            for i in order:
                j = Joint(moving, reference, face, axis_vertices=done[i][1], limits=limits, widen=w)
                widened.append((w, done[i][0], done[i][1], measured_fold_range(mesh, j, wreg, max_degrees=ext)))
                if widened[-1][3].covers(limits):
                    # fold-free over the limits: kept if its rim is as smooth as the rest surface
                    # there, else the next widening is tried
                    rig = JointRig(mesh, [j], regions=[wreg])
                    dents = [rim_dent(mesh, rig.pose([a], clamp=False), rig.regions)[0] for a in limits if a != 0]
                    excess[len(widened) - 1] = max([d["dent_deg"] - d["rest_deg"] for d in dents] + [0.0])
                    order = [i] + [x for x in ranked if x != i]  # the next widening tries this hinge first
                    break
            if widened and widened[-1][3].covers(limits) and excess[len(widened) - 1] <= 0:
                break
    options = [(0.0, done[k][1], done[k][2])] + [(w, a, m) for w, _, a, m in widened]
    over = [0.0] + [excess.get(i, math.inf) for i in range(len(widened))]
    c = max(
        range(len(options)),
        key=lambda i: (options[i][2].covers(limits), reach(options[i][2]), -max(over[i], 0.0), -i),
    )
    return done, k, widened, options[c], len(excess)


def _same_range(a, b):
    fields = ("low", "high", "low_fold", "high_fold", "low_folds", "high_folds", "samples", "between", "cancelled")
    return all(getattr(a, f) == getattr(b, f) for f in fields)


@pytest.fixture(scope="module")
def bob_tip():
    """bob's tip 4869: no hinge of the first four clears -10 / 120, the band widened once or twice does."""
    mesh = _mesh("bob_tri.obj")
    moving, ref, face, limits = _tip_layout(mesh, 4869)
    return mesh, moving, ref, face, limits


def test_the_search_a_pose_at_a_time_is_the_one_shot_search_to_the_bit(bob_tip):
    """BandSearch stepped to the end (what propose_measured_joint runs) gives what the one-shot search
    gave: the same hinges measured in the same order with the same samples, the same widened joints,
    the same choice; its fraction rises from 0 to 1, and no step poses more than once."""
    from simplex_addon.core.joint_band import BandSearch

    mesh, moving, ref, face, limits = bob_tip
    done, k, widened, (widen, axis, m), n_checked = _one_shot(mesh, moving, ref, face, limits, 4)
    assert widened  # the layout takes the search into its second half
    search = BandSearch(mesh, moving, ref, face, offset=0.5, limits=limits, n_candidates=4)
    fractions, poses = [search.fraction], 0
    while not search.step():
        fractions.append(search.fraction)
        poses += search.posed
    bp = search.result()
    assert fractions[0] == 0.0 and search.fraction == 1.0 and np.all(np.diff(fractions) >= -1e-12)
    assert [(s, a) for s, a, _ in bp.hinge.candidates] == [(s, a) for s, a, _ in done] and bp.hinge.chosen == k
    assert all(_same_range(x[2], y[2]) for x, y in zip(bp.hinge.candidates, done))
    assert [(w, s, a) for w, s, a, _ in bp.widened] == [(w, s, a) for w, s, a, _ in widened]
    assert all(_same_range(x[3], y[3]) for x, y in zip(bp.widened, widened))
    assert (bp.widen, bp.axis) == (widen, axis) and _same_range(bp.measured, m) and not bp.cancelled
    n_samples = sum(len(x[2].samples) for x in done) + sum(len(x[3].samples) for x in widened)
    # a pose a step (what a timer tick of the operator does at most once), with the rim's check at
    # the two limits of each widened joint fold-free over them
    assert len(search.rim_excess) == n_checked
    assert poses == n_samples + 2 * n_checked


def test_a_search_stopped_keeps_the_best_so_far(bob_tip):
    """Stopped before anything is posed: the geometric hinge, unmeasured. Stopped in the hinge search:
    the hinges measured so far, the one under way counted as far as it got. Stopped while a widened
    band is measured: the best of the hinge search's choice and the bands measured; the words say
    it stopped."""
    from simplex_addon.core.joint_band import BandSearch

    mesh, moving, ref, face, limits = bob_tip
    geo = propose_axis_vertices(mesh, moving, ref, face, offset=0.5, limits=limits)
    kw = dict(offset=0.5, limits=limits, n_candidates=4)
    first = BandSearch(mesh, moving, ref, face, **kw)
    first.cancel()
    bp = first.result()
    assert bp.cancelled and bp.axis == geo and bp.widen == 0.0 and bp.measured is None and not bp.covers
    assert "not measured" in bp.describe() and "stopped" in bp.describe()

    mid = BandSearch(mesh, moving, ref, face, **kw)
    poses = 0
    while poses < 30 and not mid.step():
        poses += mid.posed
    assert mid.phase == "hinge"
    mid.cancel()
    assert mid.step()  # nothing more is done once stopped
    bp = mid.result()
    assert bp.cancelled and bp.hinge.cancelled and not bp.widened and bp.hinge.candidates[-1][2].cancelled
    assert bp.axis in [a for _, a, _ in bp.hinge.candidates] and "stopped before the end" in bp.describe()

    late = BandSearch(mesh, moving, ref, face, **kw)
    while late.phase == "hinge" or not late.posed:
        assert not late.step()
    late.cancel()
    bp = late.result()
    assert bp.cancelled and not bp.hinge.cancelled and len(bp.widened) == 1 and bp.widened[0][3].cancelled
    assert bp.widen == 0.0 and bp.axis == bp.hinge.axis and bp.measured is bp.hinge.candidates[bp.hinge.chosen][2]
    assert "stopped before the end" in bp.describe()
