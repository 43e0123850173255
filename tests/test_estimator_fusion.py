"""Estimator: velocity bias learnt from the positions; GNSS fixes fused, not snapped (issue 10).

Tolerances: the closed-loop band as tests/test_estimator.py (the acceptance's 10 %); the
position error of the fused estimate against the navigation's own stated bound
(NavModel.error_bound, 5 sigma); the per-sample correction against the configured clip.
"""

import math
from dataclasses import replace

import numpy as np
from scipy.linalg import expm

from auvmission.control.estimator import EstimatorConfig, StateEstimator
from auvmission.service.tools.scenarios import run
from auvmission.vehicle_sim import Simulator, load_preset
from auvmission.vehicle_sim.navigation import NavModel, profile

from test_estimator import BASE, T, assert_same_band, exact  # noqa: F401  (fixture)

PARAMS = load_preset()


def test_velocity_bias_learnt_and_gnss_corrections_bounded():
    """Straight flight, exact state at 5 Hz except a constant 5 mm/s velocity bias and 1 m GNSS
    fixes every second: the first fix snaps (one reference jump: no stream yet), the rest stream
    (no further snap), the estimate moves by
    at most v_correction per second through them, and learns the bias. Residual allowed: the
    linear position/bias loop's own decay over the run (s^2 + K s + k_b, streaming constants),
    times the bias, plus the bias noise the fixes leave, 5 x sigma_f sqrt(k_b^2 I) with
    I = int |1/(s^2 + K s + k_b)|^2 dw / pi (the fixes as white noise of density sigma_f^2 x 1 s)."""
    c = EstimatorConfig()
    b = 0.005
    p = profile("ideal", rate_hz=5.0, latency_s=0.05, bias={"velocity": b}, bias_tau_s=1e9, fix_interval_s=1.0,
                fix_sigma_m=1.0)
    nav = NavModel(p, seed=4)
    nav._bias[6:9] = (b, -b, b)  # a known bias (the model draws it at the start)
    sim = Simulator(PARAMS, "rk4", None, eta0=(0.0, 0.0, 5.0, 0.0, 0.0, 0.0), nu0=(0.5, 0, 0, 0, 0, 0))
    est = StateEstimator.for_vehicle(PARAMS, c, 0.02)
    tau = (12.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    t_end, h = 600.0, 0.02
    pc_prev, ta_prev, worst_rate = (0.0, 0.0, 0.0), 0.0, 0.0
    for k in range(int(t_end / h)):
        t = k * h
        x = sim._x
        est.update(t, nav.sample(t, x[:6], x[6:]))
        est.command(t, tau)
        if est._ta != ta_prev:
            pc = est.position_correction
            worst_rate = max(worst_rate, math.dist(pc, pc_prev) / (est._ta - ta_prev))
            pc_prev, ta_prev = pc, est._ta
        for _ in range(4):
            sim.step(tau, h / 4)
    assert est.streaming and est.jumps == 1
    assert worst_rate <= c.v_correction * (1 + 1e-9)
    K, kb = 1.0 / c.T_fix, 1.0 / (c.T_fix * c.T_fix_bias)
    M = np.array([[-K, -1.0], [kb, 0.0]])  # (position error, bias error)
    decay = abs((expm(M * t_end) @ [0.0, 1.0])[1])
    w = np.linspace(1e-6, 20.0, 400001)
    s = 1j * w
    noise = 5.0 * p.fix_sigma_m * math.sqrt(np.trapezoid(np.abs(kb / (s * s + K * s + kb)) ** 2, w) / math.pi)
    err = np.abs(np.array(est.velocity_bias) - nav._bias[6:9])
    assert np.all(err <= decay * b + noise), (err, decay * b, noise)


def test_surface_gnss_flies_u_on(exact):
    """1 m GNSS fixes every second used to fault within 44 s (the target waits 0.22 m ahead);
    fused into the dead reckoning they fly U-ON in the exact run's band, and the estimate's
    position stays within what the navigation itself states (5 sigma)."""
    r = run(replace(BASE, nav="surface-gnss"), t_end=T)
    assert_same_band(r, exact)
    s = r.series
    err = np.abs(s["eta_est"][:, :3] - s["eta"][:, :3])
    nav = NavModel("surface-gnss", BASE.nav_seed)
    assert np.all(err.max(axis=0) <= nav.error_bound(5.0)[:3]), err.max(axis=0)
