"""Planner behaviour: interpolation, continuity, boundary conditions, streaming."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from auvmission.planner import PlannerError, StreamingPlanner, plan, table_7_1
from auvmission.planner.schemes import scheme_for

EPS = np.finfo(float).eps
KINDS = ["bspline", "quintic"]
RHO = 0.46  # bound on the spectral radius of the window-to-window state map


def tolerance(kind: str, window: int, scale: float) -> float:
    """Float64 error bound: cond(A) * eps per window solve, times the Taylor
    evaluation (degree+1 terms), times 1/(1-rho) for the window-to-window state
    recursion (rho <= RHO, test_state_recursion_contracts), times 10 margin."""
    sch = scheme_for(kind)
    cond = max(sch.condition_number(n) for n in range(2, window + 1))
    return 10 * cond * EPS * (sch.degree + 1) / (1 - RHO) * scale


def random_walk(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    steps = rng.normal(size=(n, 3))
    steps *= (10 ** rng.uniform(-2, 2, size=(n, 1))) / np.linalg.norm(steps, axis=1, keepdims=True)
    return np.cumsum(steps, axis=0) + rng.uniform(-500, 500, size=3)


def joints(path):
    """(sigma, left limits, right limits) at every interior piece boundary.

    Limits are (5, n, 3) arrays of derivatives 0..4 taken on the piece that
    ends / starts there, so both sides are evaluated independently."""
    from auvmission.planner.path import evaluate_taylor

    b, c = path.breaks, path.coeffs
    if len(c) < 2:
        return np.empty(0), np.zeros((5, 0, 3)), np.zeros((5, 0, 3))
    left = evaluate_taylor(c[:-1], np.diff(b)[:-1], 4)
    right = evaluate_taylor(c[1:], np.zeros(len(c) - 1), 4)
    return b[1:-1], left, right


mission = st.tuples(st.integers(0, 2**32 - 1), st.integers(1, 200), st.integers(4, 10), st.sampled_from(KINDS))


@given(mission)
def test_interpolates_every_waypoint(m):
    seed, n, w, kind = m
    q = random_walk(seed, n)
    path = plan(q, kind, w)
    scale = np.abs(q).max() + np.abs(np.diff(q, axis=0)).max(initial=0)
    got = path.evaluate(np.arange(n, dtype=float), 0)[0]
    assert np.abs(got - q).max() <= tolerance(kind, w, scale)
    assert path.sigma_range == (0.0, float(n - 1))


@given(mission)
def test_c2_at_every_joint(m):
    seed, n, w, kind = m
    q = random_walk(seed, n)
    path = plan(q, kind, w)
    sigma, left, right = joints(path)
    for d in range(3):
        scale = max(np.abs(left[d]).max(initial=0), np.abs(q).max(), 1.0)
        assert np.abs(left[d] - right[d]).max(initial=0) <= tolerance(kind, w, scale), d


@given(st.integers(0, 2**32 - 1), st.integers(2, 60), st.integers(4, 10))
def test_quintic_c4_inside_the_last_window(seed, n, w):
    """Inside a window the quintic is C4; the last window is committed whole."""
    q = random_walk(seed, n)
    path = plan(q, "quintic", w)
    first_tail_joint = max(n - w, 0) + 1
    sigma, left, right = joints(path)
    tail = sigma >= first_tail_joint
    scale = max(np.abs(left[:, tail]).max(initial=0), 1.0)
    assert np.abs(left[3:, tail] - right[3:, tail]).max(initial=0) <= tolerance("quintic", w, scale)
    assert tail.sum() == min(n, w) - 2


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n", [2, 3, 5, 12])
def test_boundary_conditions(kind, n):
    q = random_walk(7, n)
    v0, a0 = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.1, -0.2])
    path = plan(q, kind, 4, v0=v0, a0=a0)
    lo, hi = path.sigma_range
    start = path.evaluate(lo, 2)[:, 0]
    end = path.evaluate(hi, 2)[:, 0]
    tol = tolerance(kind, 4, np.abs(q).max() + 10)
    assert np.allclose(start, [q[0], v0, a0], rtol=0, atol=tol)
    assert np.allclose(end[0], q[-1], rtol=0, atol=tol)
    assert np.allclose(end[1], 0, atol=tol)
    if kind == "quintic":
        assert np.allclose(end[2], 0, atol=tol)


@pytest.mark.parametrize("kind", KINDS)
def test_default_start_velocity_is_the_chord(kind):
    q = table_7_1()
    path = plan(q, kind, 7)
    assert np.allclose(path.evaluate(0.0, 1)[1, 0], q[1] - q[0], atol=1e-12)


@given(mission)
def test_streaming_equals_batch_and_commits_are_final(m):
    seed, n, w, kind = m
    q = random_walk(seed, n)
    batch = plan(q, kind, w)
    sp = StreamingPlanner(kind, w)
    committed = []
    for k, qk in enumerate(q):
        new = sp.push(qk)
        assert [s.index for s in new] == ([k - w + 1] if k >= w - 1 else [])
        committed += new
        for s in committed:  # earlier commits never change
            again = sp.path.segment(s.index)
            assert np.array_equal(again.coeffs, s.coeffs) and np.array_equal(again.breaks, s.breaks)
    committed += sp.finish()
    assert [s.index for s in committed] == list(range(n - 1))
    sig = np.linspace(*batch.sigma_range, 7 * n)
    assert np.array_equal(sp.path.evaluate(sig), batch.evaluate(sig))


@pytest.mark.parametrize("kind", KINDS)
def test_state_recursion_contracts(kind):
    """The window-to-window map of (v, a) has spectral radius < RHO (0.450 B-spline, 0.431 quintic): start-state
    errors decay instead of growing along a long mission."""
    sch = scheme_for(kind)
    for w in (4, 7, 10):
        first = sch.operator(w)[: sch.ncoef]
        end_rows = np.array([sch.row(1.0, 1), sch.row(1.0, 2)])
        gain = end_rows @ first[:, w : w + 2]
        assert np.abs(np.linalg.eigvals(gain)).max() < RHO


@pytest.mark.parametrize("kind,w,size", [("bspline", 4, 15), ("bspline", 7, 30), ("quintic", 4, 18)])
def test_window_matrix_is_constant_and_factored_once(kind, w, size, monkeypatch):
    """The window system in segment-local coordinates depends on W only: a mission of 300 way-points
    (windows at sigma 0 .. 300, i.e. where the printed absolute-sigma form changes with sigma_j) runs on
    exactly one LU factorisation, and its result equals solving the constant system per window."""
    import scipy.linalg

    from auvmission.planner import StreamingPlanner

    sch = scheme_for(kind)
    A, S = sch.system(w)
    assert A.shape == (size, size) and np.linalg.matrix_rank(A) == size
    assert np.allclose(sch.operator(w), np.linalg.solve(A, S), rtol=1e-10, atol=1e-12)
    type(sch).operator.cache_clear()
    type(sch).first_segment_op.cache_clear()
    calls = []
    real = scipy.linalg.lu_factor
    monkeypatch.setattr(scipy.linalg, "lu_factor", lambda M, *a, **k: calls.append(M.shape) or real(M, *a, **k))
    rng = np.random.default_rng(7)
    p = StreamingPlanner(kind, w)
    for q in np.cumsum(rng.uniform(1.0, 10.0, (300, 3)), axis=0):
        p.push(q)
    p.finish()
    assert calls.count((size, size)) == 1, calls


def test_reproduces_psi_f_of_appendix_9():
    """Quintic window over way-points 2-5 of Table 9.1 with v0=a0=0: the heading
    at the start tends to 0.94046 rad; the dissertation prints 0.9409."""
    q = np.array([[0, 0, 20], [40, 60, 20], [80, 80, 20], [120, 60, 20]], float)
    path = plan(q, "quintic", 4, v0=np.zeros(3))
    d1 = path.evaluate(0.01, 1)[1, 0]
    assert abs(np.arctan2(d1[1], d1[0]) - 0.9409) < 5e-4
    d1b = plan(q, "bspline", 4, v0=np.zeros(3)).evaluate(0.01, 1)[1, 0]
    assert abs(np.arctan2(d1b[1], d1b[0]) - 0.9409) > 0.03  # B-spline differs: App. 9 used the quintic


def test_single_waypoint_and_short_missions():
    p = plan([[1.0, 2.0, 3.0]], "bspline", 4)
    assert p.sigma_range == (0.0, 0.0)
    assert np.array_equal(p.evaluate(0.0)[:, 0], [[1, 2, 3], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
    p3 = plan(random_walk(1, 3), "quintic", 7)
    assert p3.n_segments == 2


@pytest.mark.parametrize("bad,idx", [([0, 0, np.nan], 2), ([np.inf, 0, 0], 2), ([1, 1, 1], 2)])
def test_bad_waypoints_name_the_index(bad, idx):
    sp = StreamingPlanner()
    sp.push([0, 0, 0])
    sp.push([1, 1, 1])
    with pytest.raises(PlannerError, match=f"way-point {idx}") as e:
        sp.push(bad)
    assert e.value.index == idx
    assert sp.n_waypoints == 2  # the bad way-point was not taken


@pytest.mark.parametrize("w", [3, 0, -1, 4.5])
def test_window_below_4_is_refused(w):
    with pytest.raises(PlannerError, match="window length"):
        StreamingPlanner(window=w)


def test_evaluating_outside_the_committed_range_raises():
    sp = StreamingPlanner()
    sp.extend(random_walk(3, 6))
    hi = sp.path.sigma_range[1]
    with pytest.raises(ValueError, match="outside"):
        sp.path.evaluate(hi + 0.5)


def test_scalar_fast_path_matches_vectorised():
    path = plan(table_7_1(), "bspline", 7)
    for s in np.linspace(0, 75, 301):
        assert np.allclose(path.at(s), path.evaluate(s)[:, 0], rtol=1e-13, atol=1e-11)
