"""The executor in-process with the SITL plant: held speed, re-acquisition, random missions never crash."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from mission_patterns import HOME, mission_items

from auvmission.service.app import build_gains
from auvmission.service.config import load_config
from auvmission.service.executor import Completed, Executor, Fault, ItemReached, MissionLimits, Reacquired
from auvmission.service.backend import ActuatorCommand
from auvmission.service.sitl import SitlBackend
from auvmission.vehicle_sim import load_preset

H = 0.02


def make(speed=0.6344, start=(0.0, 0.0, 1.0, 0.0), **limits):
    cfg = load_config(None, [{"control": {"speed": speed}}])
    be = SitlBackend(load_preset(), start=start)
    lumped = be.params.lumped()
    gains, _ = build_gains(cfg, be.params)
    ex = Executor(lumped, gains, cfg["control"]["disturbance_bound"], 7, "bspline",
                  MissionLimits(turn_radius=limits.pop("turn_radius", 6.0), **limits), speed)
    return be, ex


def fly(be, ex, t_end, on_tick=None):
    t, events = 0.0, []
    while ex.running and t < t_end:
        eta, nu = be.truth()
        if on_tick:
            eta, nu = on_tick(t, eta, nu)
        tau, ev = ex.step(t, eta, nu, H)
        events += ev
        be.apply(ActuatorCommand(tau, tau, tau))
        be.advance(H)
        t += H
    return t, events


def test_the_configured_speed_is_the_speed_held():
    """(5.170) scales u0* by exp(-u3* d_e) and the law holds d_e at delta: u0* = speed exp(u3* delta)
    makes the vehicle hold the speed itself. Measured on a 150 m straight leg after the start transient
    (exp(-u2* t) < 1e-3 after 4 s); the tolerance is the U-ON d_e band's effect on exp(-u3* d_e):
    d_e within [0.18, 0.26] m of delta = 0.22 gives a factor within exp(+-0.04) = +-4 %."""
    for speed in (0.5, 0.8, 1.2):
        be, ex = make(speed)
        ex.start(mission_items([(160.0, 0.0, 1.0)]), HOME, 0.0, be.truth()[0])
        u = []
        fly(be, ex, 500.0, lambda t, eta, nu: (u.append(nu[0]) if 20 < eta[0] < 140 else None) or (eta, nu))
        assert abs(np.mean(u) / speed - 1.0) < 0.04, (speed, np.mean(u))


def test_a_singular_state_re_acquires_then_holds():
    """A navigation fix that puts the vehicle 10 m past its virtual target (a_1 < 0: target behind) is
    flown through as a re-acquisition (replanned from the vehicle's pose), reported as such; the same
    fault on every tick ends, after reacquire_max re-acquisitions, in a reported Fault."""
    be, ex = make(reacquire_max=2)
    pts = [(40.0, 0.0, 2.0), (80.0, 0.0, 2.0)]
    ex.start(mission_items(pts), HOME, 0.0, be.truth()[0])

    def jump_once(t, eta, nu):
        if 60.0 <= t < 60.0 + H / 2:
            eta = eta.copy()
            eta[5] += math.pi  # the navigation suddenly says the vehicle points the other way
        return eta, nu

    _, events = fly(be, ex, 800.0, jump_once)
    kinds = [type(e).__name__ for e in events]
    assert "Reacquired" in kinds and "Fault" not in kinds, kinds
    assert isinstance(events[-1], Completed) and [e.seq for e in events if isinstance(e, ItemReached)] == [0, 1]



def test_a_fault_that_persists_ends_in_a_reported_fault(monkeypatch):
    """A fault that no re-acquisition clears (the law reports a singular set on every step after 30 s):
    reacquire_max re-acquisitions for the leg, then one Fault naming the count; the executor stops."""
    from auvmission.control.backstepping import BacksteppingController

    real = BacksteppingController.step

    def failing(self, t, eta, nu, state, ref, h):
        tau, st, d = real(self, t, eta, nu, state, ref, h)
        if clock[0] > 30.0:
            d.fault = "a_1/d_e = -1.000: virtual target not ahead"
        return tau, st, d

    clock = [0.0]
    monkeypatch.setattr(BacksteppingController, "step", failing)
    be, ex = make(reacquire_max=2)
    ex.start(mission_items([(40.0, 0.0, 2.0), (80.0, 0.0, 2.0)]), HOME, 0.0, be.truth()[0])
    _, events = fly(be, ex, 100.0, lambda t, eta, nu: (clock.__setitem__(0, t), (eta, nu))[1])
    re = [e for e in events if isinstance(e, Reacquired)]
    faults = [e for e in events if isinstance(e, Fault)]
    assert [e.count for e in re] == [1, 2] and len(faults) == 1 and "after 2 re-acquisitions" in faults[0].reason
    assert not ex.running


leg = st.tuples(st.floats(1.0, 80.0), st.floats(-math.pi, math.pi), st.floats(-8.0, 8.0))


@settings(max_examples=6, deadline=None)
@given(st.lists(leg, min_size=1, max_size=5), st.sampled_from([0.0, 2.0, 5.0]))
def test_random_missions_never_crash_and_never_hold_unreported(legs, acceptance):
    """Random legs 1-80 m long in any direction with depth steps (duplicates and vertical legs included by
    the draw): shaping and 150 s of flight never raise; the executor is running, completed or reported a
    Fault - it never stops silently."""
    p, pts = np.array([15.0, 0.0, 3.0]), []
    for d, a, dz in legs:
        pts.append(tuple(p))
        p = p + [d * math.cos(a), d * math.sin(a), 0.0]
        p[2] = float(np.clip(p[2] + dz, 0.5, 30.0))
    items = mission_items(pts)
    items = [type(it)(*(getattr(it, f) for f in ("seq", "frame", "command", "param1")), acceptance,
                      *(getattr(it, f) for f in ("param3", "param4", "x", "y", "z"))) for it in items]
    be, ex = make()
    ex.start(items, HOME, 0.0, be.truth()[0])
    _, events = fly(be, ex, 150.0)
    assert ex.running or any(isinstance(e, (Completed, Fault)) for e in events)
    reached = [e.seq for e in events if isinstance(e, ItemReached)]
    assert reached == sorted(reached) and len(set(reached)) == len(reached)


def test_actuator_rate_limits_bound_every_tau_increment_without_wind_up(tmp_path):
    """A torpedo whose stern planes and rudder slew at 20 N m/s (column rate_limit): every tick's
    tau_q, tau_r move by at most 20 h, the clipped ticks freeze the adaptation (saturated), and
    the mission is still flown."""
    from auvmission.service.vehicle import tau_limits, tau_rate_limits
    from auvmission.vehicle_sim.params import _PRESETS

    text = (_PRESETS / "torpedo-2.3m.toml").read_text()
    for nm in ("elevator", "rudder"):
        text = text.replace(f'name = "{nm}"\n', f'name = "{nm}"\nrate_limit = 20.0\n', 1)
    path = tmp_path / "slow-fins.toml"
    path.write_text(text)
    params = load_preset(path)
    rate = tau_rate_limits(params)
    assert rate is not None and rate[4] == rate[5] == 20.0 and np.isinf(rate[0])
    cfg = load_config(None)
    be = SitlBackend(params, start=(0.0, 0.0, 1.0, 0.0))
    gains, _ = build_gains(cfg, params)
    ex = Executor(params.lumped(), gains, cfg["control"]["disturbance_bound"], 7, "bspline",
                  MissionLimits(turn_radius=13.0), 0.6344, tau_limits(params), tau_rate=rate)
    ex.start(mission_items([(20.0, 0.0, 2.0), (40.0, 15.0, 3.0)]), HOME, 0.0, be.truth()[0])
    taus = []
    t, events = 0.0, []
    while ex.running and t < 400.0:
        eta, nu = be.truth()
        tau, ev = ex.step(t, eta, nu, H)
        events += ev
        taus.append(tau)
        be.apply(ActuatorCommand(tau, tau, tau))
        be.advance(H)
        t += H
    d = np.abs(np.diff(np.array(taus), axis=0))
    assert d[:, 4].max() <= 20.0 * H * (1 + 1e-9) and d[:, 5].max() <= 20.0 * H * (1 + 1e-9)
    assert ex.saturated_ticks > 0
    assert not [e for e in events if type(e).__name__ == "Fault"], events
    assert not ex.running and [type(e).__name__ for e in events].count("ItemReached") == 2, (t, events)
