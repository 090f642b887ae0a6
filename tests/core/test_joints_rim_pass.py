"""A widened band's rim is made tangent to the still body (issue 11: "the band stays smooth").

The candidates the smooth relaxation falls back to (the plane solve, the blends towards the blend) and the
repair's membrane patches meet the still body in position only, so a widened band's rim kinked where it
meets the body: bunny's ear (tip 308, widen 0.5) dented 29 / 37 / 50 deg at 90 / 105 / 120, though the
smooth candidate alone dents 3 there (it is refused for rows it turns against near the crease). The rim
pass (``JointRig._rim_inplace``) refits the rim's rings to the smooth solve's targets and keeps that only
where it turns no more rows against. The paper's band (widen 0) is posed as before, to the bit.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from simplex_addon.core import joints as joints_mod
from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import Joint, JointRig, joint_regions, rim_dent

sys.path.insert(0, str(Path(__file__).parent))
import test_joints_widen_rim  # noqa: E402

BUNNY_AXIS = test_joints_widen_rim.BUNNY_AXIS  # the hinge propose_measured_joint chooses for bunny's ear
bunny_ear = test_joints_widen_rim.bunny_ear  # the fixture: bunny's ear (tip 308), as that file lays it out


def test_bunny_ear_widened_rim_is_tangent_to_the_body(bunny_ear):
    """bunny 308, widen 0.5: no fold at 90 / 105 / 120 deg, and the rim dents under 20 / 20 / 35 deg
    (before the rim pass 29 / 37 / 50; with it 14 / 16 / 27), the crease bisecting as before."""
    mesh, moving, ref, face, limits = bunny_ear
    joint = Joint(moving, ref, face, axis_vertices=BUNNY_AXIS, limits=limits, widen=0.5)
    rig = JointRig(mesh, [joint])
    for deg, most in ((90, 20), (105, 20), (120, 35)):
        posed = rig.pose([math.radians(deg)])
        report = joint_report(mesh, mesh.points, posed, [joint], rig.regions)
        assert report["n_joint_folded"] == 0, deg
        assert report["bisection_deg"][0] < 1.5, (deg, report["bisection_deg"])
        dent = rim_dent(mesh, posed, rig.regions)[0]
        assert dent["dent_deg"] < most, (deg, dent)
        assert dent["n_dented"] == 0, (deg, dent)  # no rim node dented past 30 deg (before: 1 at 105, 3 at 120)


def test_paper_band_is_posed_as_before(bunny_ear, monkeypatch):
    """The rim pass touches widened bands only: the paper's band poses to the bit with and without it."""
    mesh, moving, ref, face, limits = bunny_ear
    joint = Joint(moving, ref, face, axis_vertices=BUNNY_AXIS, limits=limits)
    rig = JointRig(mesh, [joint])
    with_pass = rig.pose([math.radians(105)])
    monkeypatch.setattr(joints_mod, "RIM_PASS", False)
    rig._smooth["picks"] = {}
    assert np.array_equal(with_pass, rig.pose([math.radians(105)]))


def test_rim_dent_counts_nodes_rougher_than_the_rest_surface(bunny_ear):
    """``n_rough``: the rim nodes dented past the largest rest bend within two rings of them (a dent no
    larger than the surface's own variation there is smooth): 0 at rest, and a rim node pushed along its
    normal by an edge length counts."""
    mesh, moving, ref, face, limits = bunny_ear
    reg = joint_regions(mesh, Joint(moving, ref, face, axis_vertices=BUNNY_AXIS, limits=limits, widen=0.5))
    at_rest = rim_dent(mesh, mesh.points, [reg])[0]
    assert at_rest["n_rough"] == 0 and at_rest["rest_deg"] > 0
    nb = np.asarray(mesh.neighbors)
    still = ~reg.band & ~reg.moving_side
    rim = np.flatnonzero(reg.band & ~reg.moving_side & still[nb].any(axis=1))
    p = mesh.points.copy()
    flat = rim[np.argmin(joints_mod._bend_at(p, nb, rim))]  # the flattest rim node
    q = p[nb[flat]]
    n = np.cross(q[1] - q[0], q[2] - q[0])
    p[flat] += n / np.linalg.norm(n) * np.linalg.norm(q - p[flat], axis=1).mean()
    assert rim_dent(mesh, p, [reg])[0]["n_rough"] >= 1
