"""Controller: projection properties, derivative identities, hard checks of spec section 8."""

import math
import zlib

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from auvmission.control import BacksteppingController, PlannedPath, SpiralPath, UnderactuatedGains
from auvmission.control.projection import clip_to_ball, f_convex, proj_scalar, proj_vector
from auvmission.planner import plan, table_7_1
from auvmission.vehicle_sim import load_preset
from auvmission.vehicle_sim import model

PARAMS = load_preset()
LUMPED = PARAMS.lumped()

vec = st.lists(st.floats(-10, 10), min_size=5, max_size=5).map(np.array)


# -- projection (5.116)-(5.131) ---------------------------------------------------
@given(vec, vec, st.floats(0.5, 5), st.floats(0.01, 1))
def test_projection_does_not_increase_the_lyapunov_term(theta, s, vm, eps_rel):
    """Property 5.4.1: (theta - theta*)^T (Proj(theta, s) - s) <= 0 for theta* in E_0."""
    eps = eps_rel * vm
    theta = clip_to_ball(theta, vm, eps)
    rng = np.random.default_rng(zlib.crc32(theta.tobytes()))  # fixed per theta (hash() is salted per process)
    for _ in range(5):
        star = rng.normal(size=5)
        star *= vm * rng.uniform() / np.linalg.norm(star)
        assert (theta - star) @ (proj_vector(theta, s, vm, eps) - s) <= 1e-9 * (1 + np.abs(s).sum())
    ths, ss = theta, s
    vms = np.full(5, vm)
    stars = vms * rng.uniform(-1, 1, 5)
    assert np.all((ths - stars) * (proj_scalar(ths, ss, vms, eps * np.ones(5)) - ss) <= 1e-9)


@given(vec, st.floats(0.5, 5), st.floats(0.05, 1), st.integers(0, 2**32 - 1))
def test_flow_stays_in_E1_and_projection_is_lipschitz(s, vm, eps_rel, seed):
    eps = eps_rel * vm
    rng = np.random.default_rng(seed)
    theta = rng.normal(size=5)
    theta *= vm * rng.uniform() / np.linalg.norm(theta)  # start in E_0
    h = 1e-3 / (1 + np.linalg.norm(s))
    for _ in range(2000):  # explicit flow without the discrete clip: Lemma 5.4.3 up to O(h)
        theta = theta + h * proj_vector(theta, s + rng.normal(size=5), vm, eps)
    assert f_convex(np.linalg.norm(theta), vm, eps) <= 1 + 1e-2
    # Lipschitz on E_1 for bounded s: L <= |s| (2/vm + 2(vm+eps)/(eps^2 + 2 eps vm))
    L = np.linalg.norm(s) * (2 / vm + 2 * (vm + eps) / (eps * eps + 2 * eps * vm)) + 1e-12
    for _ in range(20):
        a = clip_to_ball(rng.normal(size=5) * vm, vm, eps)
        b = clip_to_ball(a + rng.normal(size=5) * 1e-4 * vm, vm, eps)
        d = np.linalg.norm(a - b)
        if d > 0:
            assert np.linalg.norm(proj_vector(a, s, vm, eps) - proj_vector(b, s, vm, eps)) <= L * d * (1 + 1e-6)


def test_scalar_projection_uses_the_direction_test():
    """FIX-6: with f > 0 an inward update passes unchanged; the printed test would scale it."""
    th, vm, eps = np.array([2.1]), np.array([2.0]), np.array([0.2])
    assert proj_scalar(th, np.array([-1.0]), vm, eps)[0] == -1.0
    assert 0 < proj_scalar(th, np.array([1.0]), vm, eps)[0] < 1.0
    assert proj_scalar(np.array([2.2]), np.array([1.0]), vm, eps)[0] == pytest.approx(0.0, abs=1e-12)


# -- derivative identities ------------------------------------------------------------
def _controller(gains=None):
    c = BacksteppingController(gains or UnderactuatedGains.u_off(), LUMPED)
    c.debug = True
    return c


def _states(rng, n):
    """Random states near the spiral, target ahead (a1 > 0), non-trivial velocities."""
    ref = SpiralPath()
    made = 0
    while made < n:
        sigma = rng.uniform(0, 6)
        pd, td, _ = ref.at(sigma)
        tdir = np.array(td) / np.linalg.norm(td)
        pos = np.array(pd) - tdir * rng.uniform(0.5, 3) + rng.normal(size=3) * 0.3
        psi = math.atan2(tdir[1], tdir[0]) + rng.normal() * 0.3
        eta = np.array([*pos, rng.normal() * 0.2, rng.normal() * 0.2, psi])
        nu = np.array([rng.uniform(0.2, 1.5), *(rng.normal(size=5) * [0.1, 0.1, 0.1, 0.1, 0.1])])
        e = np.array(pd) - pos
        a = model.J1(eta[3:]).T @ e
        if a[0] < 0.5 * np.linalg.norm(e) or np.hypot(e[0], e[1]) < 0.3 * np.linalg.norm(e):
            continue  # keep away from the singular sets (tested separately)
        made += 1
        yield sigma, eta, nu, rng.uniform(0, 20)


def _at(ctrl, t, eta, nu, sigma):
    st = ctrl.initial_state(sigma)
    tau, _, d = ctrl.step(t, eta, nu, st, SpiralPath(), 0.0)
    assert d.fault is None
    return tau, d


def _capped():
    """A look-ahead of metres: at these states (d_e < 3.5 m) the target speed is at its cap."""
    from dataclasses import replace

    from auvmission.control.gains import holding

    return holding(replace(UnderactuatedGains.u_off(), delta=5.0), 0.6)


@pytest.mark.parametrize("capped", [False, True], ids=["profile", "capped"])
def test_T5_and_X_are_the_exact_time_derivatives_of_u_d_and_v2d(capped):
    """d/dt u_d = -T5 + du_d/dv vdot + du_d/dw wdot and d/dt v2d = X + B v1dot (spec 6.3),
    checked by central differences along (eta_dot = J nu, nu_dot = a, sigma_dot, t_dot = 1)
    for arbitrary accelerations a, with the speed profile (5.170) and at its cap (u_max).
    Central differences have error O(dt^2) ~ 1e-8."""
    gains = _capped() if capped else None
    ctrl = _controller(gains)
    rng = np.random.default_rng(11)
    for sigma, eta, nu, t in _states(rng, 25):
        _, d = _at(ctrl, t, eta, nu, sigma)
        if capped:
            assert d.u0 == gains.speed.u_max
        a = rng.normal(size=6) * 0.2
        etad = model.J(eta) @ nu
        dt = 1e-5
        plus = _at(ctrl, t + dt, eta + dt * etad, nu + dt * a, sigma + dt * d.sigma_dot)[1]
        minus = _at(ctrl, t - dt, eta - dt * etad, nu - dt * a, sigma - dt * d.sigma_dot)[1]
        dud = (plus.u_d - minus.u_d) / (2 * dt)
        x = d.extras
        expect = -x["T5"] + x["du_dv"] * a[1] + x["du_dw"] * a[2]
        assert dud == pytest.approx(expect, rel=1e-6, abs=1e-7)
        dv2d = (plus.extras["v2d"] - minus.extras["v2d"]) / (2 * dt)
        assert np.allclose(dv2d, x["X"] + x["B"] @ a[:3], rtol=1e-6, atol=1e-7)


def error_dynamics(ctrl, sigma, eta, nu, t):
    """The plant's (3.49) step from (eta, nu) under the controller's tau, by central differences:
    (tau, d, du~/dt, M2 v2~dot, the right-hand side of (5.199) with the true theta3)."""
    L = LUMPED
    tau, d = _at(ctrl, t, eta, nu, sigma)
    nud = model.nu_dot(PARAMS, eta, nu, tau)
    etad = model.J(eta) @ nu
    dt = 1e-5
    plus = _at(ctrl, t + dt, eta + dt * etad, nu + dt * nud, sigma + dt * d.sigma_dot)[1]
    minus = _at(ctrl, t - dt, eta - dt * etad, nu - dt * nud, sigma - dt * d.sigma_dot)[1]
    dut = (plus.u_tilde - minus.u_tilde) / (2 * dt)
    v2t = np.array(d.v2_tilde)
    dv2t = (np.array(plus.v2_tilde) - np.array(minus.v2_tilde)) / (2 * dt)
    m = np.array([L["m4"], L["m5"], L["m6"]])
    p, q, r = nu[3:]
    C2 = np.array([[0, m[2] * r, -m[1] * q], [-m[2] * r, 0, m[0] * p], [m[1] * q, -m[0] * p, 0]])
    D2 = np.diag([L["d4"] + L["d_p"] * abs(p), L["d5"] + L["d_q"] * abs(q), L["d6"] + L["d_r"] * abs(r)])
    rhs2 = -C2 @ v2t - D2 @ v2t + d.extras["F"] @ ctrl.theta3_true + tau[3:]
    return tau, d, dut, m * dv2t, rhs2


def test_regressors_reproduce_the_error_dynamics():
    """With the true parameters and no disturbance, the plant (3.49) satisfies
    m1 u~dot = -(d1 + du|u|) u~ + theta1^T f1 + tau_u (5.187) and
    M2 v2~dot = -C2 v2~ - D2 v2~ + F theta3 + tau_2 (5.199): the basis vectors
    f1 (5.184) and F (5.208)-(5.214) are right, entry by entry in effect."""
    ctrl = _controller()
    th1, L = ctrl.theta1_true, LUMPED
    rng = np.random.default_rng(12)
    for sigma, eta, nu, t in _states(rng, 25):
        tau, d, dut, lhs2, rhs2 = error_dynamics(ctrl, sigma, eta, nu, t)
        rhs = (-(L["d1"] + L["d_u"] * abs(nu[0])) * d.u_tilde + th1 @ d.extras["f1"] + tau[0]) / L["m1"]
        assert dut == pytest.approx(rhs, rel=1e-5, abs=1e-6)
        assert np.allclose(lhs2, rhs2, rtol=1e-5, atol=1e-5)


def test_orientation_rate_form_equals_the_dissertations_N_matrix():
    """f_gamma = (0, thetadot_a, -psidot_a) equals (5.167)/(spec 5.3 N) with its 1/cos(gamma) factors."""
    ctrl = _controller()
    rng = np.random.default_rng(13)
    for sigma, eta, nu, t in _states(rng, 20):
        _, d = _at(ctrl, t, eta, nu, sigma)
        pd, td, _ = SpiralPath().at(sigma)
        e = np.array(pd) - eta[:3]
        xe, ye, ze = e
        ae, de = math.hypot(xe, ye), np.linalg.norm(e)
        th, psi = eta[4], eta[5]
        R = model.J1(eta[3:])
        edot = np.array(td) * d.sigma_dot - R @ nu[:3]
        c1, c2 = d.cos_gamma
        s1 = (ze * math.cos(th) + ae * math.sin(th)) / de
        s2 = (-ye * math.cos(psi) + xe * math.sin(psi)) / ae
        N = np.array([[0, 0, 0],
                      [xe * math.sin(th) / (ae * de * c1) - xe * s1 / (de**2 * c1),
                       ye * math.sin(th) / (ae * de * c1) - ye * s1 / (de**2 * c1),
                       math.cos(th) / (de * c1) - ze * s1 / (de**2 * c1)],
                      [math.sin(psi) / (ae * c2) - xe * s2 / (ae**2 * c2),
                       -math.cos(psi) / (ae * c2) - ye * s2 / (ae**2 * c2), 0]])
        fg = N @ edot
        J2 = model.J2(eta[3:])
        v2d_ref = np.linalg.solve(J2, -fg - np.array(UnderactuatedGains.u_off().K2) * np.array(d.eta_gamma))
        assert np.allclose(d.extras["v2d"], v2d_ref, rtol=1e-10, atol=1e-12)
        assert np.allclose(d.extras["B"], np.linalg.solve(J2, N @ R), rtol=1e-9, atol=1e-12)


def test_gamma_closed_loop_kinematics():
    """With v2 = v2d the orientation errors decay as eta_gamma_dot = -K2 eta_gamma (5.195)."""
    ctrl = _controller()
    rng = np.random.default_rng(14)
    for sigma, eta, nu, t in _states(rng, 10):
        _, d = _at(ctrl, t, eta, nu, sigma)
        nu2 = nu.copy()
        nu2[3:] = d.extras["v2d"]
        _, d2 = _at(ctrl, t, eta, nu2, sigma)
        etad = model.J(eta) @ nu2
        dt = 1e-6
        p = _at(ctrl, t + dt, eta + dt * etad, nu2, sigma + dt * d2.sigma_dot)[1]
        m = _at(ctrl, t - dt, eta - dt * etad, nu2, sigma - dt * d2.sigma_dot)[1]
        rate = (np.array(p.eta_gamma) - np.array(m.eta_gamma)) / (2 * dt)
        assert np.allclose(rate, -np.array(UnderactuatedGains.u_off().K2) * np.array(d2.eta_gamma), atol=1e-7)


# -- hard checks (spec 8.1 / 8.2) ------------------------------------------------------
def test_initial_pose_of_u_off_is_on_the_tangent():
    ctrl = _controller()
    _, d = _at(ctrl, 0.0, np.array([-50, -2, 0, 0, 0, math.pi / 2]), np.zeros(6), 0.0)
    assert d.d_e == pytest.approx(2.0) and d.a1_over_de == pytest.approx(1.0)
    assert np.allclose(d.eta_gamma, 0, atol=1e-12)


def test_initial_estimates_inside_E0_and_bounds_as_specified():
    ctrl = _controller()
    s = ctrl.initial_state()
    assert np.linalg.norm(s.theta1) <= ctrl.b1
    assert ctrl.b1 == pytest.approx(2 * np.linalg.norm(ctrl.theta1_true))
    assert np.all(np.abs(s.scalars) <= ctrl.bs)
    assert not ctrl.check_state(s)
    # theta_2 / theta_4 bounds end at varpi_M + eps = 2.2 for a unit disturbance bound (VALIDATED-FIX 2)
    assert ctrl.bs[0] + ctrl.es[0] == pytest.approx(2.2)


def test_singular_sets_fall_back_safely():
    ctrl = _controller()
    st0 = ctrl.initial_state()
    ref = SpiralPath()
    pd = np.array(ref.at(0.0)[0])
    cases = [(np.array([*pd, 0, 0, 0]), "d_e = 0"),  # on the target
             (np.array([*(pd - [0, 0, 3.0]), 0, 0, 0]), "a_e/d_e"),  # target straight below
             (np.array([-50, 2, 0, 0, 0, math.pi / 2]), "a_1/d_e"),  # target behind
             (np.array([-50, -2, 0, 0, 1.45, math.pi / 2]), "theta")]
    for eta, why in cases:
        tau, st, d = ctrl.step(0.0, eta, np.array([0.5, 0, 0, 0.1, 0, 0]), st0, ref, 1e-3)
        assert d.fault is not None and why in d.fault
        assert np.all(np.isfinite(tau)) and tau[0] == 0.0 and st is st0 and d.sigma_dot == 0.0


def test_end_of_a_final_path_keeps_sigma_dot_and_tau_bounded():
    """The planner's zero end velocity makes (5.139) diverge at the last way-point; the
    taper brings u0 to zero with |p_d'| so sigma_dot stays bounded and sigma reaches the end."""
    path = plan(table_7_1()[:12], "bspline", 7)
    ref = PlannedPath(path, final=True)
    ctrl = _controller(UnderactuatedGains.u_on())
    st0 = ctrl.initial_state(sigma0=10.0)
    lo, hi = ref.sigma_range
    rates, taus = [], []
    for sigma in np.linspace(10.0, hi, 400):
        pd, td, _ = ref.at(sigma)
        base = np.array(pd) - 0.22 * np.array(ref.at(sigma - 0.05)[1]) / np.linalg.norm(ref.at(sigma - 0.05)[1])
        psi = math.atan2(*(np.array(pd) - base)[1::-1])
        st = replace_sigma(st0, sigma)
        tau, _, d = ctrl.step(50.0, np.array([*base, 0, 0, psi]), np.array([0.5, 0, 0, 0, 0, 0]), st, ref, 1e-3)
        assert d.fault is None
        rates.append(d.sigma_dot)
        taus.append(tau)
    rates, taus = np.array(rates), np.array(taus)
    assert np.all(np.isfinite(rates)) and np.all(np.isfinite(taus))
    assert rates.max() < 0.2  # ~0.06 away from the end; (5.139) alone diverges there
    assert rates[-1] == 0.0


def replace_sigma(state, sigma):
    from dataclasses import replace

    return replace(state, sigma=float(sigma))


def test_checkpoint_and_replay_are_bit_for_bit():
    """The controller is a pure step function of explicit state: a run resumed from a
    checkpoint reproduces the original exactly."""
    from auvmission.vehicle_sim import Simulator
    from auvmission.vehicle_sim.environment import u_off_disturbance

    def run(n, state=None, sim_state=None, t0=0.0):
        ctrl = BacksteppingController(UnderactuatedGains.u_off(), LUMPED)
        st = state or ctrl.initial_state()
        sim = Simulator(PARAMS, "bs3", u_off_disturbance(), eta0=[-50, -2, 0, 0, 0, math.pi / 2])
        if sim_state is not None:
            sim.reset(sim_state[:6], sim_state[6:], t0)
        taus, t = [], t0
        for _ in range(n):
            tau, st, _ = ctrl.step(t, sim.eta, sim.nu, st, SpiralPath(), 1e-3)
            sim.step(tau, 1e-3)
            t += 1e-3
            taus.append(tau)
        return np.array(taus), st, sim.state, t

    full, st_full, x_full, _ = run(400)
    first, st_mid, x_mid, t_mid = run(200)
    second, st_end, x_end, _ = run(200, st_mid, x_mid, t_mid)
    assert np.array_equal(np.vstack([first, second]), full)
    assert np.array_equal(st_end.scalars, st_full.scalars) and np.array_equal(x_end, x_full)
