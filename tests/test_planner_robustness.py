"""Numerical robustness over very long missions (section 2.1's "numerical problem")."""

import numpy as np
import pytest

from auvmission.planner import PlannerError, StreamingPlanner
from auvmission.planner.schemes import scheme_for

EPS = np.finfo(float).eps


def long_spiral(n: int) -> np.ndarray:
    """Table 7.1's spiral continued (10 deg and 0.2 m per way-point) for n way-points."""
    k = np.arange(n)
    a = np.deg2rad(10.0 * k)
    return np.column_stack([50 * np.sin(a), 50 * np.cos(a), 0.4 + 0.2 * k])


def relative_errors(path, q):
    n = len(q)
    s = np.arange(n, dtype=float)
    d = path.evaluate(s, 2)
    pos = np.abs(d[0] - q).max(axis=1) / np.abs(q).max(axis=1)
    # C2 at the integer joints: left limit on the previous segment's last piece
    from auvmission.planner.path import evaluate_taylor

    b, c = path.breaks, path.coeffs
    at_joint = np.isin(b[1:-1], s[1:-1])
    left = evaluate_taylor(c[:-1][at_joint], np.diff(b)[:-1][at_joint], 2)
    right = evaluate_taylor(c[1:][at_joint], np.zeros(at_joint.sum()), 2)
    cont = np.abs(left - right).max(axis=(0, 2)) / np.abs(q[1:-1]).max(axis=1)
    return pos, cont


@pytest.mark.parametrize("kind", ["bspline", "quintic"])
def test_100k_waypoints_plan_without_error_growth(kind):
    q = long_spiral(100_000)
    sp = StreamingPlanner(kind, 7)
    sp.extend(q)
    sp.finish()
    pos, cont = relative_errors(sp.path, q)
    # local coordinates: each window has the same matrix (cond <= 2.1e3), so the
    # relative error is a few eps everywhere, and no larger at the end than at the start
    cond = scheme_for(kind).condition_number(7)
    bound = 10 * cond * EPS
    assert pos.max() < bound and cont.max() < bound
    assert pos[-1000:].max() <= max(4 * pos[:1000].max(), 64 * EPS)
    assert cont[-1000:].max() <= max(4 * cont[:1000].max(), 64 * EPS)


def test_global_sigma_quintic_loses_accuracy_then_fails():
    """The printed absolute-sigma form: cond grows from 3e5 (sigma_j=0) through
    4e11 (10) to ~1e20 (100); interpolation error grows with it and the matrix
    eventually becomes exactly singular in float64."""
    g = scheme_for("quintic", global_sigma=True)
    assert 2e5 < g.condition_number(4, 0) < 5e5
    assert 1e11 < g.condition_number(4, 10) < 1e12
    assert g.condition_number(4, 100) > 1e19
    q = long_spiral(2000)
    sp = StreamingPlanner("quintic", 4, global_sigma=True)
    with pytest.raises(PlannerError, match="numerically singular"):
        sp.extend(q)
    n = sp.path.n_segments
    assert n > 300
    pos, _ = relative_errors(sp.path, q[: n + 1])
    local = StreamingPlanner("quintic", 4)
    local.extend(q[: n + 1])
    local.finish()
    lpos, _ = relative_errors(local.path, q[: n + 1])
    assert pos[:10].max() < 1e-10  # fine near sigma = 0
    assert pos[290:300].max() > 1e-6  # digits lost by sigma = 300
    assert pos[290:300].max() > 1e4 * lpos.max()  # the local form does not lose them
