"""Closed-loop regression: shortened U-OFF and U-ON runs that include the disturbance onset.

Tolerances: the spec (Appendix C) validated an independent implementation on the
same surrogate vehicle: U-OFF d_e in [0.0983, 0.1099] m for t >= 20 s, U-ON
d_e in [0.181, 0.261] m after the disturbances start at 100 s. Integrator and
sampling differences move these by ~1e-4 m; the bands below add 5 mm (U-OFF)
and 1 cm (U-ON) margin, small against delta, so a wrong sign or a missing term
(which shifts d_e by centimetres or diverges) fails.
"""

import math

import numpy as np
import pytest

from auvmission.service.tools.scenarios import run, scenario


@pytest.fixture(scope="module")
def u_off():
    return run(scenario("U-OFF"), t_end=120.0)


@pytest.fixture(scope="module")
def u_on():
    return run(scenario("U-ON"), t_end=160.0)


def test_u_off_steady_state_is_the_one_the_law_predicts(u_off):
    """On the spiral (7.1) |p_d'| = sqrt(50^2 + 3^2) = 50.09 m/rad, so (5.139) with a_1/d_e -> 1 gives
    sigma_dot = u0 / 50.09; the path descends 3 m per 50 m, so the vehicle pitches at -atan(3/50) =
    -0.0599 rad with w ~ 0, and the surge loop holds u at u0 (u~ -> 0). Tolerances: 1 % on sigma_dot and
    u (the residual a_1/d_e and v, w of the settled run), 5 mrad on pitch (eta_gamma < 0.05 rad is checked
    below and the pitch error is a fraction of it)."""
    s = u_off.series
    after = s["t"] >= 100
    n = math.hypot(50.0, 3.0)
    assert np.mean(s["sigma_dot"][after]) * n == pytest.approx(np.mean(s["u0"][after]), rel=0.01)
    assert np.mean(s["eta"][after, 4]) == pytest.approx(-math.atan2(3.0, 50.0), abs=0.005)
    assert np.mean(s["nu"][after, 0]) == pytest.approx(np.mean(s["u0"][after]), rel=0.01)


def test_u_off_settles_in_the_band_around_delta(u_off):
    s = u_off.series
    late = s["t"] >= 20
    assert 0.093 <= s["d_e"][late].min() and s["d_e"][late].max() <= 0.115
    assert abs(s["d_e"][s["t"] >= 100].mean() - 0.104) < 0.004
    after = s["t"] >= 100
    r = np.hypot(s["eta"][after, 0], s["eta"][after, 1])
    assert np.all(np.abs(r - 50) < 0.2)  # fig. 7.1: a circle of radius 50 m
    assert np.abs(s["u_tilde"][after]).max() < 0.01
    assert np.linalg.norm(s["eta_gamma"][after], axis=1).max() < 0.05
    assert np.abs(s["nu"][after, 1]).max() < 0.1 * s["nu"][after, 0].mean()  # v, w an order below u
    assert np.abs(s["nu"][after, 2]).max() < 0.1 * s["nu"][after, 0].mean()
    m = u_off.metrics
    assert m["invariant_violations"] == 0 and m["estimates_outside_E1"] == 0 and m["n_faults"] == 0
    assert m["tau_peak"]["tau_u"] == pytest.approx(96, abs=2)  # spec: 96 N at t = 0


def test_u_off_steady_references(u_off):
    s = u_off.series
    after = s["t"] >= 100
    assert np.median(s["sigma_dot"][after]) == pytest.approx(0.01979, abs=2e-4)
    assert np.median(s["u0"][after]) == pytest.approx(0.991, abs=3e-3)
    assert np.median(s["nu"][after, 5]) == pytest.approx(-0.0198, abs=5e-4)


def test_u_on_stays_bounded_after_the_disturbances_start(u_on):
    s = u_on.series
    before = (s["t"] >= 50) & (s["t"] < 100)
    after = s["t"] >= 100
    assert 0.21 <= s["d_e"][before].min() and s["d_e"][before].max() <= 0.24
    assert 0.17 <= s["d_e"][after].min() and s["d_e"][after].max() <= 0.27
    assert np.abs(s["u_tilde"][after]).max() < 0.025
    assert np.linalg.norm(s["eta_gamma"][after], axis=1).max() < 0.035
    assert np.abs(s["nu"][after, 1]).max() < 0.05 and np.abs(s["nu"][after, 2]).max() < 0.065
    m = u_on.metrics
    assert m["invariant_violations"] == 0 and m["estimates_outside_E1"] == 0 and m["n_faults"] == 0
    assert m["min_a1_over_de"] > 0.99
    assert np.median(s["u0"][before]) == pytest.approx(0.6344 * np.exp(-0.22), abs=0.01)  # 0.509 m/s


def test_controller_follows_a_quintic_window_path_too():
    """The same law on the quintic planner's committed path (segment switching every sigma unit)."""
    from dataclasses import replace

    r = run(replace(scenario("U-ON"), planner="quintic", disturbance=None), t_end=90.0)
    s = r.series
    late = s["t"] >= 50
    assert 0.19 <= s["d_e"][late].min() and s["d_e"][late].max() <= 0.26
    assert s["sigma"][-1] > 3 and r.metrics["n_faults"] == 0
