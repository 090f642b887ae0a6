"""tangent_constraint(signed=True): the sign says which way one surface crosses the contour."""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import from_triangles
from simplex_addon.core.contours import Contour, _newell, contour_from_plane, tangent_constraint
from simplex_addon.core.errors import ParameterError


def _tube():
    m = 48
    th = np.linspace(0, 2 * np.pi, m, endpoint=False)
    rows = [
        np.stack([np.cos(th + (j % 2) * np.pi / m), np.sin(th + (j % 2) * np.pi / m), np.full(m, 0.1 * j)], 1)
        for j in range(21)
    ]
    tris = []
    for j in range(20):
        for i in range(m):
            a, b, c, d = j * m + i, j * m + (i + 1) % m, (j + 1) * m + i, (j + 1) * m + (i + 1) % m
            tris += [[a, b, c], [b, d, c]] if j % 2 == 0 else [[a, b, d], [a, d, c]]
    return from_triangles(np.concatenate(rows), np.array(tris))


def _up(mesh, c):
    return c if _newell(mesh.points[c.nodes])[2] > 0 else c.reversed()


@pytest.mark.parametrize("angle", [np.pi / 4, -np.pi / 4, 0.0])
def test_signed_targets_lie_on_one_cone_through_the_contour(angle):
    mesh = _tube()
    c = _up(mesh, contour_from_plane(mesh, [0, 0, 1.0], [0, 0, 1]))
    tc = tangent_constraint(mesh, c, angle, signed=True)
    p = mesh.points
    d = tc.targets - p[tc.nodes]
    radial = p[tc.nodes, :2] / np.linalg.norm(p[tc.nodes, :2], axis=1)[:, None]
    out = np.einsum("ij,ij->i", d[:, :2], radial)
    up = d[:, 2]
    assert (np.abs(up) > 1e-6).all()
    # above the contour (up > 0) the surface opens by +angle, below it by -angle: one cone
    slope = np.arctan2(out * np.sign(up), np.abs(up))
    np.testing.assert_allclose(slope, angle, atol=np.radians(6))
    assert (up > 0).any() and (up < 0).any()  # a zig-zag contour has neighbours on both sides


def test_signed_range_and_unsigned_default_unchanged():
    mesh = _tube()
    c = _up(mesh, contour_from_plane(mesh, [0, 0, 1.0], [0, 0, 1]))
    with pytest.raises(ParameterError, match=r"\[-pi/2, pi/2\]"):
        tangent_constraint(mesh, c, -2.0, signed=True)
    with pytest.raises(ParameterError, match=r"\[0, pi/2\]"):
        tangent_constraint(mesh, c, -0.5)
    a = tangent_constraint(mesh, c, 0.3)
    b = tangent_constraint(mesh, Contour(c.nodes), 0.3, signed=False)
    np.testing.assert_array_equal(a.targets, b.targets)
