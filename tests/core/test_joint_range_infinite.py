"""The check between samples with fold values that are not finite: +inf at a node folded at rest
(the 20k and 80k hands of bench_joints table 3 have 7 and 17), -inf where a pose blew up. It took
their differences too (inf - inf) and numpy warned "invalid value encountered in subtract" at every
coarse sample of such a joint; the slopes and the test are the same where both values are finite."""

from __future__ import annotations

import warnings

import numpy as np
from test_joint_range import _issue_capsule

from simplex_addon.core.joint_range import FoldRangeMeasurement


def _measurement():
    mesh, joint = _issue_capsule()
    return FoldRangeMeasurement(mesh, joint)  # nothing posed until step()


def test_the_check_between_samples_skips_values_that_are_not_finite():
    m = _measurement()
    m._slope = np.zeros(4)
    da = np.array([np.inf, 1.0, np.inf, 0.5])
    db = np.array([np.inf, 1.5, -np.inf, 0.25])
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        gen = m._window(1.0, 0.0, da, 5.0, db)
        try:
            next(gen)
            raise AssertionError("posed a midpoint: the finite values are far from 0")
        except StopIteration as stop:
            assert stop.value is None
    assert np.array_equal(m._slope, [0.0, 0.1, 0.0, 0.05])  # |db - da| / h where both are finite, else 0
