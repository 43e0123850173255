"""The controller on a vehicle without a roll actuator: the passive-roll law and REMUS 100.

Identities of the passive-roll variant (control/backstepping.py) are checked on the
dissertation's torpedo, whose lumped model (3.49) is exact, by the same central
differences as tests/test_control.py; the REMUS 100 runs are closed-loop: the U-ON
scenario through the actuator models (missions over UDP: tests/test_zenoh_service.py).
"""

import math
from dataclasses import replace

import numpy as np
import pytest
from test_control import LUMPED, _at, _states, error_dynamics

from auvmission.control import BacksteppingController, UnderactuatedGains
from auvmission.control.gains import gains_for_rate
from auvmission.control.sampled import check
from auvmission.service.tools.scenarios import SCENARIOS, run
from auvmission.service.vehicle import cruise, roll_mode, rudder_radius, tau_limits, turn_radius
from auvmission.vehicle_sim import load_preset
from auvmission.vehicle_sim import model

REMUS = load_preset("remus100")


def _passive():
    c = BacksteppingController(UnderactuatedGains.u_off(), LUMPED, roll="passive")
    c.debug = True
    return c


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
    rng = np.random.default_rng(22)
    for sigma, eta, nu, t in _states(rng, 20):
        _, _, _, lhs2, rhs2 = error_dynamics(ctrl, sigma, eta, nu, t)
        assert np.allclose(lhs2[1:], rhs2[1:], rtol=1e-5, atol=1e-5)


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
    tighter than the 2/3-rudder turning circle the vehicle itself flies at that speed."""
    lo, hi = tau_limits(REMUS, speed=1.5)
    fin = 0.5 * REMUS.rho * 1.5 ** 2 * 0.0133 * 0.26179939 * 0.8
    assert hi[5] == pytest.approx(0.5 * fin, rel=1e-6)  # rudder CL_delta 0.5
    assert hi[4] == pytest.approx(0.7 * fin, rel=1e-6)  # stern planes CL_delta 0.7
    assert lo[3] == hi[3] == 0.0 and lo[0] < 0 < hi[0]
    # the turn radius is the circle REMUS flies at 1.5 m/s with 2/3 rudder; measured here with the
    # propeller rpm found by bisection on the straight-line speed (the service takes the rpm that
    # matches the lumped drag): R changes by 15 % between 1.5 and 2.55 m/s, so 3 % is ~0.25 m/s of
    # speed, far more than the two ways of holding 1.5 m/s differ
    from auvmission.service.vehicle import rudder_radius
    from auvmission.vehicle_sim import Simulator

    lo_n, hi_n = 200.0, 1525.0
    for _ in range(12):
        n = (lo_n + hi_n) / 2
        sim = Simulator(REMUS, "rk4", actuators="underactuated", nu0=[1.5, 0, 0, 0, 0, 0], actuator0=[0, 0, n])
        sim.run_commands([0.0, 0.0, n], 0.05, 1200)
        lo_n, hi_n = (n, hi_n) if sim.nu[0] < 1.5 else (lo_n, n)
    rud = 2 / 3 * 0.2617993877991494
    sim = Simulator(REMUS, "rk4", actuators="underactuated", nu0=[1.5, 0, 0, 0, 0, 0], actuator0=[rud, 0, n])
    xy = sim.run_commands([rud, 0.0, n], 0.05, 6000)[-2400:, :2]  # the last 120 s: more than one circle
    centre = xy.mean(axis=0)  # over whole circles the centroid is near the centre
    radius = float(np.linalg.norm(xy - centre, axis=1).mean())
    assert turn_radius(REMUS, 1.5) == rudder_radius(REMUS, 1.5) == pytest.approx(radius, rel=0.03)


def test_u_on_remus_follows_the_path_without_a_fault():
    """U-ON on REMUS 100 through its fins and propeller (models and lags), passive roll, 50 Hz,
    disturbances from 100 s scaled to the same accelerations: the dissertation's U-ON band
    (0.1, 0.27) m around delta = 0.22 m, as offsets from this delta, holds after the transient, and the
    distance to the path is at most d_e (the target is on the path)."""
    sc = SCENARIOS["U-ON-REMUS"]
    res = run(sc, t_end=200.0)
    m, s = res.metrics, res.series
    assert m["n_faults"] == 0, m["faults"][:3]
    delta = sc.gains.delta
    after = s["t"] >= sc.transient
    assert delta - 0.12 <= s["d_e"][after].min() and s["d_e"][after].max() <= delta + 0.05
    assert np.all(s["path_error"][after] <= s["d_e"][after] + 1e-6)
    assert np.abs(s["eta"][:, 3]).max() < math.radians(20)  # roll left to itself stays small


def test_look_ahead_is_sized_from_the_yaw_authority():
    """delta = "auto" on a fin-steered preset: no shorter than c R_rudder / U, so a lateral velocity
    of the design current c turns the line of sight (c / delta) no faster than the rudder turns the
    vehicle (U / R_rudder); without a design current the look-ahead time of the dissertation; the
    torpedo (unit-column actuators, no rudder circle) keeps the dissertation's 0.22 m."""
    from auvmission.service.vehicle import rudder_radius

    auto = {"speed": "auto", "delta": "auto"}
    speed, delta = cruise(REMUS, auto, 0.3)
    assert speed == 1.5 and delta == pytest.approx(0.3 * rudder_radius(REMUS, 1.5) / 1.5)
    assert 0.3 / delta == pytest.approx(1.5 / rudder_radius(REMUS, 1.5))
    assert cruise(REMUS, auto, 0.0)[1] == pytest.approx(0.22 * 1.5 / 0.6344)
    assert cruise(load_preset(), auto, 0.3) == (0.6344, 0.22)
    assert cruise(REMUS, {"speed": "auto", "delta": 1.0}, 0.3)[1] == 1.0  # a configured delta is kept


def test_target_speed_is_capped_and_the_torpedo_never_reaches_the_cap():
    """(5.170) with u_max: at d_e far inside delta = 5.64 m the uncapped profile would send the target
    off at e^(u3* (delta - d_e)) times the held speed; capped it is 1.25 times, with zero derivatives.
    For the dissertation's delta the profile's peak u0* (at d_e = 0) stays below the cap."""
    from auvmission.control.gains import TARGET_SPEED_MAX, holding

    g = holding(replace(UnderactuatedGains.u_on(), delta=5.64), 1.5)
    assert g.speed(10.0, 0.5) == (TARGET_SPEED_MAX * 1.5, 0.0, 0.0)
    u0, u0t, u0e = g.speed(0.3, 6.0)
    h = 1e-6
    assert u0 < TARGET_SPEED_MAX * 1.5
    assert u0t == pytest.approx((g.speed(0.3 + h, 6.0)[0] - g.speed(0.3 - h, 6.0)[0]) / (2 * h), rel=1e-6)
    assert u0e == pytest.approx((g.speed(0.3, 6.0 + h)[0] - g.speed(0.3, 6.0 - h)[0]) / (2 * h), rel=1e-6)
    assert g.speed(1e3, 5.64)[0] == pytest.approx(1.5)  # d_e = delta holds the speed
    t = holding(UnderactuatedGains.u_on(), 0.6344).speed
    assert t.u0 < t.u_max and t(1e3, 0.0)[0] < t.u_max


# The service flying remus100 over UDP (in-process SITL and the simulator process over Zenoh, the
# same reached times): tests/test_zenoh_service.py::test_lockstep_over_zenoh_flies_like_the_in_process_sitl.


def test_lag_feed_forward_brings_each_actuator_to_its_setpoint_in_one_period():
    """First-order lag held over h: x(h) = c + (x0 - c) exp(-h/T); with c = x0 + (x_set - x0) /
    (1 - exp(-h/T)) that is x_set exactly, checked against the simulator's own RK4 integration of
    the lags (fins 0.1 s, propeller 1 s) where the limits allow; beyond them the command is the
    limit and the state moves toward it; the propeller is never reversed to reach zero sooner."""
    from auvmission.vehicle_sim import Allocation, Simulator
    from auvmission.vehicle_sim.actuators import LagInverse

    alloc = Allocation.from_params(REMUS)
    lag = LagInverse(alloc.set)
    lag.x = np.array([0.0, 0.0, 1200.0])  # fins centred, propeller turning
    sim = Simulator(REMUS, "rk4", actuators="underactuated", nu0=[1.5, 0, 0, 0, 0, 0], actuator0=lag.x)
    rng = np.random.default_rng(5)
    h = 0.02
    for k in range(40):
        x0 = sim.actuator_state
        target = x0 + rng.normal(size=3) * [0.004, 0.004, 5.0]
        if k % 10 == 9:
            target = alloc.set.hi * 2  # beyond the limits
        c = lag(target, h)
        for _ in range(4):
            sim.step_commands(c, h / 4)
        x = sim.actuator_state
        assert np.allclose(lag.x, x, rtol=0, atol=1e-6 * np.maximum(1, np.abs(x)))  # prediction = plant
        if k % 10 != 9:
            free = (c > alloc.set.lo) & (c < alloc.set.hi)  # the limits allow it
            assert free[:2].all()  # small fin steps always are
            assert np.allclose(x[free], target[free], rtol=0, atol=1e-6 * np.maximum(1, np.abs(target[free])))
        else:
            assert np.all(c == alloc.set.hi) and np.all(np.abs(x - alloc.set.hi) < np.abs(x0 - alloc.set.hi))
    # zero thrust is reached without reversing the propeller; the safe state sends the setpoint itself
    c = lag(np.zeros(3), h)
    assert c[2] == 0.0 and lag.x[2] > 0.0
    assert np.all(lag(np.array([0.1, -0.1, 500.0]), h, feed_forward=False) == [0.1, -0.1, 500.0])


def test_u_on_disturbances_are_carried_by_the_inertia_ratio():
    from auvmission.service.sitl import inertia_ratio, u_on_for
    from auvmission.vehicle_sim.environment import u_on_disturbance

    assert u_on_for(load_preset()) == u_on_disturbance()  # the dissertation's vehicle: unchanged
    r = inertia_ratio(REMUS)
    L, T = REMUS.lumped(), load_preset().lumped()
    for t in (120.0, 333.3):
        assert np.allclose(np.array(u_on_for(REMUS)(t)) / np.array([L[f"m{i}"] for i in range(1, 7)]),
                           np.array(u_on_disturbance()(t)) / np.array([T[f"m{i}"] for i in range(1, 7)]))
    assert 0 < r.min() and r.max() < 1


def _fly_remus(items, tmax: float = 600.0, current=(0.0, 0.0, 0.0), watch=None):
    """The executor on remus100 as the service runs it (passive roll, limits from the actuator
    models at the vehicle's speed, allocation at its speed, lag feed-forward), from rest at the
    origin heading north, ``watch(t, eta, executor)`` called every step: (executor, events, t)."""
    from mission_patterns import HOME

    from auvmission.service.app import build_gains
    from auvmission.service.backend import ActuatorCommand
    from auvmission.service.config import load_config
    from auvmission.service.executor import Executor, MissionLimits
    from auvmission.service.sitl import SitlBackend
    from auvmission.vehicle_sim import Allocation
    from auvmission.vehicle_sim.actuators import LagInverse

    cfg = load_config(None)
    gains, _ = build_gains(cfg, REMUS)
    ex = Executor(REMUS.lumped(), gains, cfg["control"]["disturbance_bound"], 7, "bspline",
                  MissionLimits(turn_radius=turn_radius(REMUS, 1.5, 0.3)), 1.5, tau_limits(REMUS, speed=1.5),
                  roll="passive", limits_at=lambda u: tau_limits(REMUS, speed=u))
    be = SitlBackend(REMUS, start=(0.0, 0.0, 1.0, 0.0), current=current)
    alloc = Allocation.from_params(REMUS)
    lag = LagInverse(alloc.set)
    ex.start(items, HOME, 0.0, be.truth()[0])
    t, h, events = 0.0, 0.02, []
    while ex.running and t < tmax:
        eta, nu = be.truth()
        tau, ev = ex.step(t, eta, nu, h)
        events += ev
        a = alloc.allocate(tau, nu)
        be.apply(ActuatorCommand(a.tau, lag(a.command, h), a.normalised))
        be.advance(h)
        t += h
        if watch is not None:
            watch(t, be.truth()[0], ex)
    return ex, events, t


def test_items_left_at_a_path_end_without_run_out_are_reported_on_arrival():
    """Two way-points behind the vehicle 0.5 m apart (too short a chord for a run-out): the path
    ends on the second, the vehicle arrives delta = 5.64 m behind its target, and both items are
    reported (at the distances where it came to rest) and the mission completes, instead of the
    first waiting for a closest approach that never comes."""
    from test_flightplan import wp

    ex, events, t = _fly_remus([wp(0, -5.0, 0.0, 2.0), wp(1, -5.5, 0.2, 2.0)], tmax=900.0)
    reached = _kinds(events, "ItemReached")
    assert [e.seq for e in reached] == [0, 1] and _kinds(events, "Completed") and not ex.running, events[-3:]
    assert all(e.distance <= ex.base_gains.delta + 0.5 for e in reached)


def test_current_lead_puts_the_vehicle_on_the_path_in_a_cross_current():
    """A 200 m survey line in a 0.3 m/s cross current, measured on its second half. Crabbing with its body on the line of sight
    the vehicle would run delta c / U = 1.13 m downstream of the path (1.09 m measured without the
    lead); the executor's lead moves the target upstream by that amount (service/executor.py), so
    on the line the vehicle stays within a fifth of it."""
    from mission_patterns import mission_items

    ys, shifts = [], []

    def watch(t, eta, ex):
        if 110.0 < eta[0] < 200.0 and abs(eta[5]) < math.pi / 2:  # settled on the line, heading along it
            ys.append(eta[1])
            shifts.append(ex.lead.shift[1])

    delta = 0.3 * rudder_radius(REMUS, 1.5) / 1.5
    ex, events, t = _fly_remus(mission_items([(10.0, 0.0, 2.0), (210.0, 0.0, 2.0)]), 400.0, (0.0, 0.3, 0.0), watch)
    assert not _kinds(events, "Fault") and _kinds(events, "Completed"), events
    offset = delta * 0.3 / 1.5
    assert abs(np.mean(ys)) <= 0.2 * offset and np.max(np.abs(ys)) <= 0.4 * offset, (np.mean(ys), np.max(ys))
    assert np.mean(shifts) == pytest.approx(-offset, rel=0.2)  # upstream (west) by delta c / U


def _kinds(events, kind):
    return [e for e in events if type(e).__name__ == kind]


def test_remus_flies_a_survey_from_rest_through_its_actuators():
    """The executor on remus100 as the service runs it: a survey line with a depth step and a
    corner from rest, every way-point reached, no fault; the last one passed over (the run-out
    takes the path delta = 5.64 m beyond it), not stopped at delta short; a re-plan under way
    starts the speed ramp of (5.170) at the vehicle's own speed."""
    from mission_patterns import mission_items

    pts = [(10.0, 0.0, 3.0), (90.0, 0.0, 5.0), (90.0, 80.0, 5.0)]  # a depth step and a 90 deg corner
    ex, events, t = _fly_remus(mission_items(pts))
    assert not _kinds(events, "Fault"), events
    reached = _kinds(events, "ItemReached")
    assert [e.seq for e in reached] == list(range(len(pts))), (t, events[-3:])
    assert reached[-1].distance <= 2.0 and _kinds(events, "Completed")
    ex._u = 1.5  # under way at the held speed: the ramp is over, the target starts at full speed
    assert math.exp(-ex.base_gains.speed.u2 * ex._ramp_time()) < 1e-12
    ex._u = 0.0
    assert ex._ramp_time() == 0.0


@pytest.mark.parametrize("end", ["land", "loiter-turns"])
def test_remus_mission_ending_in_a_surfacing_or_an_orbit_completes(end):
    """No run-out after a surfacing (NAV_LAND) or an orbit (NAV_LOITER_TURNS): the path ends there,
    the vehicle arrives delta behind the target and the last item is still reported and the
    mission completes (closest-approach arming must not wait for a target beyond the path's end)."""
    from pymavlink.dialects.v20 import common as mav
    from test_flightplan import do, wp

    last = (do(2, mav.MAV_CMD_NAV_LAND) if end == "land"
            else wp(2, 110.0, 0.0, 3.0, cmd=mav.MAV_CMD_NAV_LOITER_TURNS, p1=0.25, p3=45.0))
    items = [wp(0, 10.0, 0.0, 3.0), wp(1, 60.0, 0.0, 3.0), last]
    ex, events, t = _fly_remus(items, tmax=900.0)
    assert not _kinds(events, "Fault"), events
    assert [e.seq for e in _kinds(events, "ItemReached")] == [0, 1, 2], (t, events[-3:])
    assert _kinds(events, "Completed") and not ex.running


def test_fin_limits_follow_a_speed_change():
    """DO_CHANGE_SPEED on remus100: the law's tau limits are the fins' at the new held speed
    (U^2), in the running controller and for the next start; each control step then takes
    them at the vehicle's own speed."""
    from mission_patterns import HOME, mission_items

    from auvmission.service.app import build_gains
    from auvmission.service.config import load_config
    from auvmission.service.executor import Executor, MissionLimits

    cfg = load_config(None)
    gains, _ = build_gains(cfg, REMUS)
    ex = Executor(REMUS.lumped(), gains, cfg["control"]["disturbance_bound"], 7, "bspline",
                  MissionLimits(turn_radius=35.0), 1.5, tau_limits(REMUS, speed=1.5), roll="passive",
                  limits_at=lambda u: tau_limits(REMUS, speed=u))
    ex.start(mission_items([(60.0, 0.0, 3.0)]), HOME, 0.0, np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
    n15 = ex.ctrl.tau_limits[1][5]
    ex.set_speed(1.0)
    assert ex.ctrl.tau_limits[1][5] == pytest.approx(n15 / 1.5 ** 2, rel=1e-9)
    assert ex.tau_limits[1][5] == pytest.approx(n15 / 1.5 ** 2, rel=1e-9)
    # under way the law saturates where the actuators do at the vehicle's own speed (0.05 m/s
    # steps): a vehicle at 1.9 m/s has the fins' U^2 moments and the propeller's thrust there
    eta = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    for u in (1.9, 0.4, 0.0):
        ex.step(0.0, eta, np.array([u, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.02)
        want = tau_limits(REMUS, speed=max(u, 0.05))
        assert np.allclose(ex.ctrl.tau_limits[0], want[0]) and np.allclose(ex.ctrl.tau_limits[1], want[1])
    assert tau_limits(REMUS, speed=1.9)[1][0] < tau_limits(REMUS, speed=1.5)[1][0]  # advance number
