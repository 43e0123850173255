"""Path primitives regenerate by interpolation; sigma(t) follows (2.15)."""

import numpy as np
import pytest

from auvmission.planner import arc, helix, integrate_sigma, line, plan, sigma_rate, spiral_7_1, table_7_1


def test_table_7_1_matches_its_formula_and_typo_flag():
    q = table_7_1()
    k = np.arange(76)
    a = np.deg2rad(10 * k)
    assert np.abs(q - np.column_stack([50 * np.sin(a), 50 * np.cos(a), 0.4 + 0.2 * k])).max() < 0.006
    assert q[2, 0] == 17.10 and table_7_1(printed=True)[2, 0] == 18.35


@pytest.mark.parametrize("kind", ["bspline", "quintic"])
def test_line_regenerated_with_end_effect_shrinking_with_window(kind):
    """A sampled line is not reproduced exactly: each window's provisional stop
    (zero end velocity) bends the committed segment. The bend decays
    geometrically with W - the "suppress interpolation oscillations" argument
    for W = 7 in section 7.1.2."""
    q = line([0, 0, 5], [100, 50, 15], 41)
    spacing = np.linalg.norm(q[1] - q[0])
    dev = []
    for w in range(4, 11):
        path = plan(q, kind, w)
        s = np.linspace(0, 40 - w, 801)  # the part committed before the last window
        p = path.evaluate(s, 0)[0]
        dev.append(np.abs(p - (q[0] + s[:, None] * (q[1] - q[0]))).max() / spacing)
    dev = np.array(dev)
    assert np.all(dev[1:] < 0.7 * dev[:-1])
    assert dev[0] < (0.005 if kind == "bspline" else 0.05)


@pytest.mark.parametrize("kind", ["bspline", "quintic"])
def test_helix_regenerated_within_sampling_error(kind):
    """10 deg spacing on a 50 m circle: cubic interpolation error is about
    R dtheta^4 / 384 ~ 1.2e-4 m; the window's provisional stop adds the end
    effect measured above (W=7, 8.7 m spacing: ~4e-6 m B-spline, ~0.03 m quintic)."""
    tol = {"bspline": 0.005, "quintic": 0.05}[kind]
    n, dth = 37, np.deg2rad(10.0)
    q = helix([0, 0], 50.0, 0.0, 2 * np.pi, n, z0=2.0, dz_per_rad=1.5)
    s = np.linspace(0, n - 7, 2000)
    # with the true tangent and curvature at the start (per unit sigma)
    v0 = np.array([0.0, 50 * dth, 1.5 * dth])
    a0 = np.array([-50 * dth**2, 0.0, 0.0])
    p = plan(q, kind, 7, v0=v0, a0=a0).evaluate(s, 0)[0]
    assert np.abs(np.hypot(p[:, 0], p[:, 1]) - 50).max() < tol
    # the default chord start bends the first segments; the transient decays by
    # the state-recursion factor (~0.45 per segment), so after 6 segments it is gone
    r = np.hypot(*plan(q, kind, 7).evaluate(s, 0)[0][:, :2].T)
    assert np.abs(r - 50).max() < 0.25
    assert np.abs(r[s > 6] - 50).max() < tol
    assert np.abs(arc([1, 2], 3.0, 0, 1, 5, z=4)[:, 2] - 4).max() == 0


def test_spiral_7_1():
    s = np.array([0.0, np.pi / 2])
    assert np.allclose(spiral_7_1(s), [[-50, 0, 0], [0, 50, 1.5 * np.pi]])


def test_sigma_rate_and_integration_give_arc_length_speed():
    # 10 m per sigma unit; W = 10 keeps the end effect below 1e-9 before the last window
    q = line([0, 0, 0], [290, 0, 0], 30)
    path = plan(q, "bspline", 10)
    assert np.allclose(sigma_rate(path, [0.5, 12.5], 2.0), 0.2, rtol=1e-8)
    t, s = integrate_sigma(path, 2.0, 80.0, dt=0.5)
    inner = s < 20
    assert np.allclose(s[inner], 0.2 * t[inner], atol=1e-7)
    # speed profile: distance travelled equals the integral of u0
    t2, s2 = integrate_sigma(path, lambda t, s: 1.0 + 0.1 * t, 10.0, dt=0.1)
    assert abs(10 * s2[-1] - (10 + 0.05 * 100)) < 1e-5


def test_integration_stops_at_the_path_end():
    q = line([0, 0, 0], [30, 0, 0], 4)
    path = plan(q, "bspline", 4)
    t, s = integrate_sigma(path, 1.0, 1000.0)
    assert s[-1] == pytest.approx(3.0, abs=1e-6) and t[-1] < 1000
