"""State estimator and the closed loop under navigation (issue 10 acceptance).

U-ON runs at the service's 50 Hz with admissible gains (``scenarios.at_rate``, as the
service's build_gains), RK4 plant at 5 ms as the SITL, tau saturated at the preset's limits.
Runs are shortened to 160 s: that contains the start transient, the disturbance onset at
100 s and 60 s under all four disturbances (5 periods of the 0.5 rad/s terms, one of the
0.1 rad/s yaw term). It is the window test_scenarios uses for the exact-state regression,
and in the full-length runs (tests/bench/navigation.py) d_e stays in the band reached by
then. Tolerances come from the acceptance criteria: d_e inside the exact run's band widened
by 10 %, torque rms at most twice the exact run's, attitude within 20 deg.
"""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from auvmission.control.estimator import EstimatorConfig, OffsetReference, StateEstimator
from auvmission.service.tools.scenarios import at_rate, run, scenario
from auvmission.vehicle_sim import SimulationError, Simulator, load_preset
from auvmission.vehicle_sim.environment import u_on_disturbance
from auvmission.vehicle_sim.kernel import make_rhs
from auvmission.vehicle_sim.navigation import PROFILES, NavModel, profile

T = 160.0
BASE = replace(at_rate(scenario("U-ON"), 50.0, h_plant=0.005), saturate=True)


@pytest.fixture(scope="module")
def exact():
    return run(BASE, t_end=T)


def band(r):
    s = r.series
    return s["d_e"][s["t"] >= 100.0]


def assert_same_band(r, exact):
    lo, hi = band(exact).min(), band(exact).max()
    d = band(r)
    assert r.metrics["n_faults"] == 0, r.metrics["faults"]
    assert d.min() >= 0.9 * lo and d.max() <= 1.1 * hi, (d.min(), d.max(), lo, hi)


def test_ideal_profile_reproduces_the_exact_run_bit_for_bit():
    for sc, t_end in ((BASE, 30.0), (scenario("U-ON"), 3.0), (scenario("U-OFF"), 3.0)):
        a = run(sc, t_end=t_end)
        b = run(replace(sc, nav="ideal"), t_end=t_end)
        for k, v in a.series.items():
            assert np.array_equal(v, b.series[k]), k
        assert np.array_equal(b.series["eta_est"], a.series["eta"])
        assert a.metrics["d_e_after_transient"] == b.metrics["d_e_after_transient"]


def test_saturation_option_leaves_the_dissertation_runs_unchanged():
    """With the preset's limits the U-ON loop never saturates: the option changes nothing."""
    a = run(scenario("U-ON"), t_end=5.0)
    b = run(replace(scenario("U-ON"), saturate=True), t_end=5.0)
    assert b.metrics["saturation_steps"] == 0
    assert all(np.array_equal(v, b.series[k]) for k, v in a.series.items())


def test_dvl_ins_at_the_service_rate(exact):
    r = run(replace(BASE, nav="dvl-ins"), t_end=T)
    assert_same_band(r, exact)
    for ax in ("tau_q", "tau_r"):
        assert r.metrics["tau_rms"][ax] <= 2.0 * exact.metrics["tau_rms"][ax]
    assert r.metrics["navigation"]["fixes"] >= 2  # two position fixes (60 s, 120 s) inside the run


@pytest.mark.parametrize("rate", [10.0, 5.0])
def test_slow_late_navigation(exact, rate):
    r = run(replace(BASE, nav=profile("dvl-ins", rate_hz=rate, latency_s=0.05)), t_end=T)
    assert_same_band(r, exact)


def jump_run(d, t1=30.0, t2=60.0, t_end=150.0):
    """The position estimate is wrong by d from t1 (a jump), corrected by a fix at t2 (a jump back):
    two jumps of |d| in the middle of the run; the exact path must be regained afterwards."""
    jumps = ((t1, d), (t2, tuple(-v for v in d)))
    return run(replace(BASE, nav=profile("ideal", rate_hz=50.0), nav_jumps=jumps), t_end=t_end)


def assert_jump_survived(r, exact):
    s = r.series
    assert r.metrics["n_faults"] == 0, r.metrics["faults"]
    assert np.degrees(np.abs(s["eta"][:, 3:5])).max() <= 20.0
    late = s["t"] >= s["t"][-1] - 20.0
    ex = exact.series
    ex_late = (ex["t"] >= s["t"][-1] - 20.0) & (ex["t"] <= s["t"][-1])
    # the path regained: within 0.1 m of the exact run's distance to the path (< delta / 2)
    assert s["path_error"][late].max() <= ex["path_error"][ex_late].max() + 0.1
    assert 0.9 * ex["d_e"][ex_late].min() <= s["d_e"][late].min() and s["d_e"][late].max() <= 1.1 * ex["d_e"][
        ex_late].max()


def test_one_metre_fix_jump_north(exact):
    assert_jump_survived(jump_run((1.0, 0.0, 0.0)), exact)


def test_three_metre_fix_jump_diagonal(exact):
    assert_jump_survived(jump_run((1.7, -1.7, 1.7)), exact)


def test_offset_reference_is_continuous_and_c2():
    from auvmission.control import SpiralPath

    base = SpiralPath()
    o = OffsetReference(base)
    s0 = 1.0
    p0 = np.array(o.at(s0)[0])
    s1 = o.absorb(s0, (0.3, -2.0, 0.5))
    assert np.allclose(o.at(s1)[0], p0 + [0.3, -2.0, 0.5], atol=1e-9)  # p_d moved with the estimate
    ls = o.blends[0][1]
    for s in np.linspace(s1 - 0.1, s1 + ls + 0.1, 57):  # derivatives consistent (central differences)
        h = 1e-5
        p_m, p_p = np.array(o.at(s - h)[0]), np.array(o.at(s + h)[0])
        t_m, t_p = np.array(o.at(s - h)[1]), np.array(o.at(s + h)[1])
        assert np.allclose((p_p - p_m) / (2 * h), o.at(s)[1], atol=1e-5)
        assert np.allclose((t_p - t_m) / (2 * h), o.at(s)[2], atol=1e-4)
    assert np.allclose(o.at(s1 + ls + 0.01)[0], base.at(s1 + ls + 0.01)[0])  # back on the path


# -- estimator error under each profile (open loop, generated manoeuvres) ----------------
PARAMS = load_preset()


DIST = u_on_disturbance(start=5.0)
RHS = make_rhs(PARAMS)


def gap_allowance(x, tau, gap, h=0.02):
    """What an unknown disturbance can do to the prediction over a gap of ``gap`` s without
    samples (dropout, or the interval between samples): the disturbance forces (the U-ON
    terms' amplitudes, each of either sign, switched on at any time inside the gap) through
    the model linearised at the current state, x_dot = A x + B d. Per state: the sum over the
    disturbed DOFs of max over tau <= gap of |int_0^tau e^(A s) ds B_k F_k|."""
    x = np.asarray(x, float)
    f0 = np.array(RHS(*x, *tau))
    A = np.empty((12, 12))
    for i in range(12):
        dx = 1e-6 * max(1.0, abs(x[i]))
        xp, xm = x.copy(), x.copy()
        xp[i] += dx
        xm[i] -= dx
        A[:, i] = (np.array(RHS(*xp, *tau)) - np.array(RHS(*xm, *tau))) / (2 * dx)
    terms = DIST.terms
    B = np.empty((12, len(terms)))
    for k, term in enumerate(terms):
        tk = list(tau)
        tk[term.dof] += term.amplitude
        B[:, k] = np.array(RHS(*x, *tk)) - f0
    n = len(terms)
    aug = np.zeros((12 + n, 12 + n))
    aug[:12, :12], aug[:12, 12:] = A, B
    step = expm(aug * h)
    Z = np.eye(12 + n)
    worst = np.zeros((12, n))
    for _ in range(int(math.ceil(gap / h - 1e-9))):
        Z = Z @ step
        worst = np.maximum(worst, np.abs(Z[:12, 12:]))
    return worst.sum(axis=1)


def estimator_run(name, seed, surge, yaw, pitch, omega, t_end=30.0, h=0.02, bound=None):
    """Worst |estimate - exact| per state over the run; with a bound (12,) also the worst of
    |e| less the gap allowance for the time since the last sample (computed where |e| exceeds
    the bound; elsewhere |e| itself)."""
    sim = Simulator(PARAMS, "rk4", DIST, eta0=(0.0, 0.0, 5.0, 0.0, 0.0, 0.3), nu0=(0.5, 0, 0, 0, 0, 0))
    nav = NavModel(name, seed)
    est = StateEstimator.for_vehicle(PARAMS, EstimatorConfig("exact" if nav.profile.is_ideal else "predictor"), h)
    worst = np.zeros(12)
    excess = np.full(12, -np.inf)  # max of |e| - gap allowance
    for k in range(int(t_end / h)):
        t = k * h
        x = sim._x
        xs = est.update(t, nav.sample(t, x[:6], x[6:]))
        tau = (surge, 0.0, 0.0, 0.0, pitch * math.sin(omega * t), yaw * math.cos(omega * t))
        est.command(t, tau)
        if xs is not None:
            e = np.concatenate([xs[0], xs[1]]) - np.array(x)
            e[[3, 5]] = np.remainder(e[[3, 5]] + math.pi, 2 * math.pi) - math.pi
            worst = np.maximum(worst, np.abs(e))
            if bound is not None:
                a = np.abs(e)
                if np.any(a > bound):
                    a = a - gap_allowance(x, tau, t - est._ta, h)
                excess = np.maximum(excess, a)
        try:
            for _ in range(4):
                sim.step(tau, h / 4)
        except SimulationError:
            return nav, None
    return (nav, worst) if bound is None else (nav, worst, excess)


# model-error allowance of the predictor: the disturbance observer's lag for the U-ON
# disturbances. Largest disturbance acceleration a_d: 2 N heave / (m + Z_wdot) = 6.7e-3 m/s^2;
# 1 N m yaw / (I_z + N_rdot) = 7.6e-3 rad/s^2. A critically damped observer with bandwidth w
# (capped at 0.5 / dt) lags a step of a_d by at most a_d / (e w) < a_d / w in rate and a_d / w^2
# in its integral; 2 x that is allowed. Latency adds nothing (the model propagates it).
W_V, W_R = 1.0, min(20.0, 0.5 / 0.2)  # the slowest profile samples at 5 Hz
ALLOW = np.array([2 * 6.7e-3 / W_V ** 2] * 3 + [2 * 7.6e-3 / W_R ** 2] * 3 + [2 * 6.7e-3 / W_V] * 3
                 + [2 * 7.6e-3 / W_R] * 3)


def stated_bound(nav):
    """The navigation's 5-sigma bound plus the model allowance; an attitude error makes the
    model's restoring moment wrong: the predicted rates oscillate with it at the natural
    frequency sqrt(alpha_g / m_j) (roll: 3.6 rad/s, pitch: 0.38 rad/s)."""
    bound = nav.error_bound(5.0) + ALLOW
    L = PARAMS.lumped()
    bound[9] += math.sqrt(L["alpha_g"] / L["m4"]) * bound[3]
    bound[10] += math.sqrt(L["alpha_g"] / L["m5"]) * bound[4]
    return bound


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          phases=[Phase.explicit, Phase.reuse, Phase.generate], derandomize=True)
@given(st.sampled_from(sorted(PROFILES)), st.integers(0, 2 ** 16), st.floats(10.0, 40.0), st.floats(0.0, 3.0),
       st.floats(0.0, 2.0), st.floats(0.05, 1.0))
def test_estimate_error_within_the_stated_bounds(name, seed, surge, yaw, pitch, omega):
    """|estimate - exact| <= the navigation's stated 5-sigma error bound plus the model allowance
    plus the gap allowance (what the disturbance can do while no sample comes), for open-loop
    manoeuvres (surge force, sinusoidal pitch and yaw torques) under the U-ON disturbances.
    Manoeuvres the open-loop plant cannot fly (the torpedo is unstable in pitch at speed: Munk
    moment) are discarded."""
    nav = NavModel(name, seed)
    bound = None if nav.profile.is_ideal else stated_bound(nav)
    out = estimator_run(name, seed, surge, yaw, pitch, omega, bound=bound)
    assume(out[1] is not None)
    if bound is None:
        assert np.all(out[1] == 0.0)
        return
    excess = out[2]
    assert np.all(excess <= bound), dict(zip("x y z phi theta psi u v w p q r".split(), (excess / bound).round(2)))


def test_degraded_dropout_rate_error_within_the_stated_bound():
    """Found by hypothesis: under 'degraded' (5 Hz, 100 ms, 2 s dropouts) a dropout from 3.9 s
    to 6.1 s hides the U-ON disturbance's onset at 5 s while a strong manoeuvre runs; the
    predicted pitch and yaw rates end 1.6x past the steady bound. The gap allowance (the
    disturbance forces through the linearised model over the time since the last sample)
    covers it; without it the rates exceed the bound."""
    nav = NavModel("degraded", 46084)
    bound = stated_bound(nav)
    _, worst, excess = estimator_run("degraded", 46084, 35.769218866227355, 1 / 3, 0.5231522510491234, 0.99999,
                                     bound=bound)
    assert np.any(worst[9:] > bound[9:])  # the case still needs the allowance
    assert np.all(excess <= bound), dict(zip("x y z phi theta psi u v w p q r".split(), (excess / bound).round(2)))
