"""The controller on a vehicle without a roll actuator: the passive-roll law and REMUS 100.

Identities of the passive-roll variant (control/backstepping.py) are checked on the
dissertation's torpedo, whose lumped model (3.49) is exact, by the same central
differences as tests/test_control.py; the REMUS 100 runs are closed-loop: the U-ON
scenario through the actuator models (missions over UDP: tests/test_zenoh_service.py).
"""

import math

import numpy as np
import pytest
from test_control import LUMPED, PARAMS, _states

from auvmission.control import BacksteppingController, SpiralPath, UnderactuatedGains
from auvmission.control.gains import gains_for_rate
from auvmission.control.sampled import check
from auvmission.service.tools.scenarios import SCENARIOS, run
from auvmission.service.vehicle import cruise, roll_mode, tau_limits, turn_radius
from auvmission.vehicle_sim import load_preset
from auvmission.vehicle_sim import model

REMUS = load_preset("remus100")


def _passive():
    c = BacksteppingController(UnderactuatedGains.u_off(), LUMPED, roll="passive")
    c.debug = True
    return c


def _at(ctrl, t, eta, nu, sigma):
    tau, _, d = ctrl.step(t, eta, nu, ctrl.initial_state(sigma), SpiralPath(), 0.0)
    assert d.fault is None
    return tau, d


def test_roll_mode_follows_the_actuators():
    assert roll_mode(REMUS) == "passive"  # fins and a propeller: no independent roll moment
    assert roll_mode(load_preset()) == "actuated"
    with pytest.raises(ValueError, match="roll"):
        BacksteppingController(UnderactuatedGains.u_on(), LUMPED, roll="sideways")


def test_passive_roll_commands_no_roll_moment_and_pitch_yaw_track_at_any_roll():
    """tau_p = 0, v2~_1 = 0, and with q = q_d, r = r_d the path angles decay as
    gamma_dot = -K2 gamma whatever the roll angle and rate (q_d, r_d of (5.194) solve
    theta_dot, psi_dot for the current phi)."""
    ctrl = _passive()
    k2 = np.array(UnderactuatedGains.u_off().K2)
    rng = np.random.default_rng(21)
    for sigma, eta, nu, t in _states(rng, 15):
        eta = eta.copy()
        eta[3] = rng.uniform(-0.6, 0.6)  # heeled up to 34 deg
        nu = nu.copy()
        nu[3] = rng.normal() * 0.3
        tau, d = _at(ctrl, t, eta, nu, sigma)
        assert tau[3] == 0.0 and d.v2_tilde[0] == 0.0
        nu2 = nu.copy()
        nu2[4:] = d.extras["v2d"][1:]
        _, d2 = _at(ctrl, t, eta, nu2, sigma)
        etad = model.J(eta) @ nu2
        dt = 1e-6
        p = _at(ctrl, t + dt, eta + dt * etad, nu2, sigma + dt * d2.sigma_dot)[1]
        m = _at(ctrl, t - dt, eta - dt * etad, nu2, sigma - dt * d2.sigma_dot)[1]
        rate = (np.array(p.eta_gamma[1:]) - np.array(m.eta_gamma[1:])) / (2 * dt)
        assert np.allclose(rate, -k2[1:] * np.array(d2.eta_gamma[1:]), atol=1e-7)


def test_passive_roll_regressors_reproduce_the_pitch_and_yaw_error_dynamics():
    """With p_d = p the pitch and yaw rows of M2 v2~dot = -C2 v2~ - D2 v2~ + F theta3 + tau_2
    (5.199) still hold with the true parameters (the split p = p_d + v2~_1 is an identity)."""
    ctrl = _passive()
    th3, L = ctrl.theta3_true, LUMPED
    rng = np.random.default_rng(22)
    for sigma, eta, nu, t in _states(rng, 20):
        tau, d = _at(ctrl, t, eta, nu, sigma)
        nud = model.nu_dot(PARAMS, eta, nu, tau)
        etad = model.J(eta) @ nu
        dt = 1e-5
        plus = _at(ctrl, t + dt, eta + dt * etad, nu + dt * nud, sigma + dt * d.sigma_dot)[1]
        minus = _at(ctrl, t - dt, eta - dt * etad, nu - dt * nud, sigma - dt * d.sigma_dot)[1]
        v2t = np.array(d.v2_tilde)
        dv2t = (np.array(plus.v2_tilde) - np.array(minus.v2_tilde)) / (2 * dt)
        m = np.array([L["m4"], L["m5"], L["m6"]])
        p, q, r = nu[3:]
        C2 = np.array([[0, m[2] * r, -m[1] * q], [-m[2] * r, 0, m[0] * p], [m[1] * q, -m[0] * p, 0]])
        D2 = np.diag([L["d4"] + L["d_p"] * abs(p), L["d5"] + L["d_q"] * abs(q), L["d6"] + L["d_r"] * abs(r)])
        rhs = -C2 @ v2t - D2 @ v2t + d.extras["F"] @ th3 + tau[3:]
        assert np.allclose((m * dv2t)[1:], rhs[1:], rtol=1e-5, atol=1e-5)


def test_remus_gains_are_admissible_at_the_service_rate_without_a_roll_loop():
    """The roll loop that made REMUS inadmissible (m4 = 0.16 kg m^2) does not exist with passive
    roll; pitch and yaw gains are lowered to h k_eff / m <= 1 as for any preset."""
    L = REMUS.lumped()
    speed, delta = cruise(REMUS, {"speed": "auto", "delta": "auto"})
    assert speed == 1.5 and delta == pytest.approx(0.22 * 1.5 / 0.6344)
    g, rep = gains_for_rate(L, 50.0, speed=speed, delta=delta, k1=0.1, c_u=1.0, k2=(0.1, 0.1, 0.1), k3="auto",
                            disturbance_bound=(1.0,) * 6, roll="passive")
    loops = check(g, L, 50.0, (1.0,) * 6, "passive").loops
    assert [lp.name.split()[0] for lp in loops] == ["surge", "pitch", "yaw"] and all(lp.admissible for lp in loops)
    assert "roll" not in rep
    # the torpedo's defaults are the dissertation's exactly
    assert cruise(load_preset(), {"speed": "auto", "delta": "auto"}) == (0.6344, 0.22)


def test_remus_tau_limits_and_turn_radius_come_from_its_actuator_models():
    """Fin moments at the cruise speed, 1/2 rho U^2 A CL_delta delta_max x_fin; the turn radius no
    tighter than the 2/3-rudder turning circle the vehicle itself flies."""
    lo, hi = tau_limits(REMUS, speed=1.5)
    fin = 0.5 * REMUS.rho * 1.5 ** 2 * 0.0133 * 0.26179939 * 0.8
    assert hi[5] == pytest.approx(0.5 * fin, rel=1e-6)  # rudder CL_delta 0.5
    assert hi[4] == pytest.approx(0.7 * fin, rel=1e-6)  # stern planes CL_delta 0.7
    assert lo[3] == hi[3] == 0.0 and lo[0] < 0 < hi[0]
    from auvmission.vehicle_sim.replay import manoeuvre

    circle = manoeuvre("turning-circle", REMUS)["steady_turning_diameter_m"] / 2
    assert turn_radius(REMUS, 1.5) == pytest.approx(circle, rel=1e-9)


def test_u_on_remus_follows_the_path_without_a_fault():
    """U-ON on REMUS 100 through its fins and propeller (models and lags), passive roll, 50 Hz,
    disturbances from 100 s scaled to the same accelerations: the dissertation's U-ON band
    (0.1, 0.27) m for delta = 0.22 m, scaled to this delta, holds after the transient, and the
    distance to the path is at most d_e (the target is on the path)."""
    sc = SCENARIOS["U-ON-REMUS"]
    res = run(sc, t_end=200.0)
    m, s = res.metrics, res.series
    assert m["n_faults"] == 0, m["faults"][:3]
    k = sc.gains.delta / 0.22
    after = s["t"] >= sc.transient
    assert 0.1 * k <= s["d_e"][after].min() and s["d_e"][after].max() <= 0.27 * k
    assert np.all(s["path_error"][after] <= s["d_e"][after] + 1e-6)
    assert np.abs(s["eta"][:, 3]).max() < math.radians(20)  # roll left to itself stays small


# The service flying remus100 over UDP (in-process SITL and the simulator process over Zenoh, the
# same reached times): tests/test_zenoh_service.py::test_lockstep_over_zenoh_flies_like_the_in_process_sitl.
