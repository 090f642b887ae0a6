"""The crease polygon smoothed within its bisecting plane where it turns against (issue 11)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import Joint, JointRig, _newell, propose_axis_vertices

sys.path.insert(0, str(Path(__file__).parent))
from _joint_fixtures import HAND  # noqa: E402


def test_a_crease_node_turned_over_within_its_plane_is_smoothed_back():
    """hand_surface.off's little.end, its hinge proposed for 120 degrees, at 100 degrees (0 folded).
    A crease that zigzags within its plane can leave a crease node's triangle (its two crease
    neighbours and one node off the crease) turned over: 2 crease nodes of the 80k hand's little.end
    at 120 degrees, inside a bound of 133, whatever the untangling did (``bench_joints.py --only
    sizes`` without --quick). Here one crease node is folded over the chord of its two neighbours,
    within the plane; the smoothing of the crease polygon turns nothing against afterwards, and
    the crease stays in its plane (it still bisects)."""
    if not HAND.exists():
        pytest.skip(f"{HAND} is missing")
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
    import hand

    mesh = hand.hand_mesh()
    joints, _ = hand.hand_joints(mesh)
    j = joints[[x.name for x in joints].index("little.end")]
    lim = (-math.radians(10), math.radians(120))
    axis = propose_axis_vertices(
        mesh, j.moving, j.reference, j.face, bend=hand.PALM, offset=hand.HINGE_SHIFT, limits=lim
    )
    j = Joint(j.moving, j.reference, j.face, axis_vertices=axis, limits=lim, name=j.name)
    rig = JointRig(mesh, [j])
    angles = np.array([math.radians(100)])
    p = rig.pose(angles)
    assert joint_report(mesh, mesh.points, p, [j], rig.regions)["n_joint_folded"] == 0
    sm = rig._smooth
    rows = np.flatnonzero(sm["row_comp"] >= 0)
    cr = np.asarray(rig.regions[0].crease)
    n = _newell(p, cr)
    turned = 0
    for i in range(0, len(cr), 3):  # fold one crease node over its neighbours' chord, in the plane
        q = p.copy()
        shift = q[cr[i - 1]] + q[cr[(i + 1) % len(cr)]] - 2.0 * q[cr[i]]
        q[cr[i]] += shift - (shift @ n) * n
        if rig._rows_against(q, rig.last_expected, rows).any():
            turned += 1
            m = _newell(q, cr)
            z = q[cr] @ m
            assert rig._smooth_creases_inplace(q, rig.last_expected, angles)
            assert not rig._rows_against(q, rig.last_expected, rows).any()
            assert np.allclose(q[cr] @ m, z, rtol=0, atol=1e-12)  # the crease's offsets along its normal kept
    assert turned >= 3
