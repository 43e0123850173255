"""Sampled-data gain check and the service default rate, shown by simulation."""

from dataclasses import replace

import numpy as np
import pytest

from auvmission.control import UnderactuatedGains
from auvmission.control.sampled import DEFAULT_RATE_HZ, admissible_gains, check
from auvmission.service.tools.scenarios import run, scenario
from auvmission.vehicle_sim import load_preset

L = load_preset().lumped()


def test_dissertation_gains_at_50_hz_are_flagged():
    rep = check(UnderactuatedGains.u_off(), L, 50.0)
    assert not rep.admissible
    roll = rep.loops[1]
    # k_eff = 580 + d4 + (2.2^2 / 0.1) = 629.4; h k_eff / m4 = 0.02 * 629.4 / 1.491 = 8.4
    assert roll.k_eff == pytest.approx(580 + 1 + 48.4, abs=0.05)
    assert roll.ratio == pytest.approx(8.44, abs=0.01) and not roll.stable
    assert "UNSTABLE" in rep.explain()
    assert check(UnderactuatedGains.u_off(), L, 250.0).loops[1].stable  # 1.69: stable, rings
    assert not check(UnderactuatedGains.u_off(), L, 250.0).loops[1].admissible
    assert check(UnderactuatedGains.u_off(), L, 1000.0).admissible


def test_admissible_gains_only_lower_what_must_be_lowered():
    g, rep = admissible_gains(UnderactuatedGains.u_off(), L, DEFAULT_RATE_HZ)
    assert rep.admissible
    assert g.K3[0] == pytest.approx(1.491 / 0.02 - 1 - 48.4, abs=0.05)  # 25.2
    assert g.K3[1:] == (580.0, 580.0) and g.c_u == 73.09
    with pytest.raises(ValueError, match="no positive gain"):
        admissible_gains(UnderactuatedGains.u_off(), L, 10.0)


def test_default_rate_and_gains_converge_with_zero_order_hold():
    """Controller at 50 Hz (ZOH), plant RK4 at 1 kHz, U-OFF: same band as the continuous case."""
    sc = scenario("U-OFF")
    g, _ = admissible_gains(sc.gains, L, DEFAULT_RATE_HZ)
    r = run(replace(sc, gains=g, h_control=1 / DEFAULT_RATE_HZ, h_plant=1e-3, integrator="rk4"), t_end=120)
    s = r.series
    late = s["t"] >= 20
    assert 0.093 <= s["d_e"][late].min() and s["d_e"][late].max() <= 0.115
    assert np.abs(s["eta"][s["t"] >= 100, 3]).max() < 0.05  # roll error grows with the lower gain, stays small
    assert r.metrics["n_faults"] == 0


def test_dissertation_gains_at_50_hz_diverge():
    sc = scenario("U-OFF")
    r = run(replace(sc, h_control=0.02, h_plant=1e-3, integrator="rk4"), t_end=3)
    assert r.metrics["n_faults"] >= 1 and r.metrics["faults"][0][0] < 1.0
