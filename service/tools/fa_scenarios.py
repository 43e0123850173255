"""Fully actuated scenarios of App. 9 (spec 8.3, 8.4): F-NOM and F-GESO.

Phase 1 (0 .. T_z = 93.75 s): vertical manoeuvre (4.1)-(4.4) from way-point 1
to 2 (z 0 -> 20 m, w_max = 0.4 m/s) with yaw planned to the start heading of
phase 2; the phase-1 end state is held until t = 100 s (A25, configurable).
Phase 2: way-points 2-11 of Table 9.1 through the quintic window (W = 4, v0 =
a0 = 0); sigma from (4.12) with u0 the first-order low-pass (5 s) of the
way-point speeds interpolated in sigma; theta_d, psi_d from (4.13) with atan2,
unwrapped; sigma starts at 1e-3 (the 0/0 start, A25). The plant is the Euler
model (4.14)-(4.15) at T = 0.1 s with all six DOF actuated (ideal actuators).
F-GESO adds 10 sin(2 pi 0.01 t) on surge and yaw from 300 s and is run with and
without the observer.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ...control.fully_actuated import GESO, ComputedTorquePD, vertical_quintic
from ...planner import StreamingPlanner
from ...vehicle_sim import Simulator, load_preset
from ...vehicle_sim import model as vmodel
from ...vehicle_sim.environment import f_geso_disturbance

__all__ = ["TABLE_9_1", "reference_9_1", "run_fully_actuated", "VehicleModel"]

TABLE_9_1 = np.array([
    [0, 0, 40, 80, 120, 160, 200, 240, 280, 320, 360],
    [0, 0, 60, 80, 60, 80, 80, 80, 80, 80, 80],
    [0, 20, 20, 20, 20, 20, 20, 30, 40, 50, 40],
    [0, 0, 1, 1, 1, 1, 1, 1, 1, 1, 0]], float).T  # x, y, z, u per way-point


class VehicleModel:
    """The known model the computed-torque law uses (M, (C + D) nu, g, J)."""

    def __init__(self, params):
        self.params = params
        self.M = params.M

    def cd(self, nu):
        p = self.params
        return vmodel.coriolis_times(p.M_RB, nu) + vmodel.coriolis_times(p.M_A, nu) + vmodel.damping_times(p, nu)

    def g(self, eta):
        return vmodel.restoring(self.params, eta)

    def J(self, eta):
        return vmodel.J(eta)


def reference_9_1(T: float = 0.1, t_switch: float = 100.0, t_end: float = 650.0, w_max: float = 0.4,
                  lpf_tau: float = 5.0, sigma0: float = 1e-3):
    """eta_d(k) for k = 0 .. N+2 and the phase-2 path; returns (t, eta_d, info)."""
    wp = TABLE_9_1
    sp = StreamingPlanner("quintic", 4, v0=np.zeros(3))
    sp.extend(wp[1:, :3])
    sp.finish()
    path = sp.path
    hi = path.sigma_range[1]
    d1 = path.at(0.01)[1]
    psi_f = math.atan2(d1[1], d1[0])  # 0.9409 rad, printed in App. 9.1
    Tz, zq = vertical_quintic(wp[0, 2], wp[1, 2], w_max)
    _, psiq = vertical_quintic(0.0, psi_f, 15 * psi_f / (8 * Tz))  # same T_z
    n = int(round(t_end / T)) + 3
    t = np.arange(n) * T
    eta_d = np.zeros((n, 6))
    sigma, u0 = sigma0, 0.0
    speeds = wp[1:, 3]
    last_angles = (0.0, psi_f)
    for k, tk in enumerate(t):
        if tk < t_switch:
            eta_d[k] = (0.0, 0.0, zq(tk)[0], 0.0, 0.0, psiq(tk)[0])
            continue
        d = path.at(min(sigma, hi))
        p, dp = d[0], d[1]
        hn = math.hypot(dp[0], dp[1])
        if np.linalg.norm(dp) > 1e-6:
            last_angles = (math.atan2(-dp[2], hn), math.atan2(dp[1], dp[0]))  # (4.13)
        eta_d[k] = (*p, 0.0, *last_angles)
        target = float(np.interp(sigma, np.arange(len(speeds)), speeds))
        u0 += T / lpf_tau * (target - u0)
        sigma = min(sigma + T * u0 / max(np.linalg.norm(dp), 0.5), hi)  # (4.12), guarded at the path end
    eta_d[:, 5] = np.unwrap(eta_d[:, 5])
    return t, eta_d, {"T_z": Tz, "psi_f": psi_f, "path": path}


@dataclass
class FAResult:
    metrics: dict
    series: dict


def run_fully_actuated(name: str = "F-NOM", geso: bool | None = None, t_end: float = 650.0, T: float = 0.1,
                       eta0_error=None, consistent_start: bool = False) -> FAResult:
    """F-NOM (no disturbance) or F-GESO (surge/yaw disturbance from 300 s).

    geso: use the observer (default: True for F-GESO, False for F-NOM).
    consistent_start: start with nu(0) = J^-1 (eta_d(1) - eta_d(0)) / T so that
    e(0) = e(1) = 0 (the hard check of spec 8.3); by default the vehicle starts at rest."""
    if name not in ("F-NOM", "F-GESO"):
        raise ValueError("fully actuated scenarios: F-NOM, F-GESO")
    use_geso = (name == "F-GESO") if geso is None else geso
    params = load_preset()
    t, eta_d, info = reference_9_1(T, t_end=t_end)
    dist = f_geso_disturbance() if name == "F-GESO" else None
    eta0 = eta_d[0] + (np.zeros(6) if eta0_error is None else np.asarray(eta0_error, float))
    nu0 = None
    if consistent_start:
        from ...control.fully_actuated import J_inverse

        nu0 = J_inverse(eta_d[0]) @ (eta_d[1] - eta_d[0]) / T
    sim = Simulator(params, "euler", disturbance=dist, eta0=eta0, nu0=nu0)
    ctrl = ComputedTorquePD(VehicleModel(params), T, geso=GESO(T) if use_geso else None)
    n = len(t) - 2
    eta_h, tau_h, q1_h = np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6))
    wall = time.perf_counter()
    for k in range(n):
        eta, nu = sim.eta, sim.nu
        tau = ctrl.step(eta, nu, eta_d[k], eta_d[k + 1], eta_d[k + 2])
        eta_h[k], tau_h[k] = eta, tau
        if ctrl.geso is not None:
            q1_h[k] = ctrl.geso.q1
        sim.step(tau, T)
    wall = time.perf_counter() - wall
    err = eta_h - eta_d[:n]
    err[:, 3:] = (err[:, 3:] + math.pi) % (2 * math.pi) - math.pi
    win = t[:n] >= 300.0
    if not win.any():
        win = np.ones(n, bool)  # short runs: statistics over the whole run
    metrics = {
        "scenario": name, "geso": use_geso, "T_s": T, "t_end_s": float(t[n - 1]), "wall_time_s": round(wall, 2),
        "K_P": ctrl.KP, "K_D": ctrl.KD, "T_z_s": info["T_z"], "psi_f_rad": info["psi_f"],
        "rms_position_error_m_after_300s": float(np.sqrt(np.mean(np.sum(err[win, :3] ** 2, axis=1)))),
        "rms_attitude_error_rad_after_300s": float(np.sqrt(np.mean(np.sum(err[win, 3:] ** 2, axis=1)))),
        "max_abs_error": [float(v) for v in np.abs(err).max(axis=0)],
        "tau_rms_after_300s": [float(v) for v in np.sqrt(np.mean(tau_h[win] ** 2, axis=0))],
        "tau_peak": [float(v) for v in np.abs(tau_h).max(axis=0)],
    }
    return FAResult(metrics, {"t": t[:n], "eta": eta_h, "eta_d": eta_d[:n], "tau": tau_h, "q1_hat": q1_h})
