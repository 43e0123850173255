"""Baseline: integral line-of-sight guidance with PID autopilots (Fossen 2021, ch. 12).

What a practitioner would fly instead of the adaptive controller, on the same
vehicle, paths and interface (``step(t, eta, nu, state, ref, h)``):

* path variable: sigma tracks the along-track projection of the vehicle,
  sigma_dot = (t . v_ned + k_s x_e) / |p_d'| with x_e the along-track error;
* ILOS in the horizontal plane: psi_d = chi_p - atan((y_e + kappa y_int)/Delta),
  y_int_dot = Delta y_e / ((y_e + kappa y_int)^2 + Delta^2), which removes the
  steady cross-track error a current or a curve causes; the same in depth with
  theta_d = theta_p + atan((z_e + kappa z_int)/Delta) (nose up when too deep);
* autopilots from the *nominal* model: surge PI with drag feed-forward, pitch
  and yaw PD placed at (omega_n, zeta), roll PD.

The speed reference is the dissertation's profile u0(t, delta) (the vehicle
does not wait for a virtual target), tapered to rest at a final path end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .backstepping import Diagnostics
from .kinematics import rotation, wrap
from .reference import SpeedProfile

__all__ = ["ILOSGains", "ILOSState", "ILOSController"]


@dataclass(frozen=True)
class ILOSGains:
    speed: SpeedProfile
    delta_speed: float = 0.22  # d_e used in u0(t, d_e) for the reference speed
    lookahead: float = 5.0  # Delta (m), about two vehicle lengths
    kappa: float = 0.2
    k_s: float = 1.0  # 1/s, along-track convergence of sigma
    surge_bandwidth: float = 0.5  # rad/s
    surge_ki: float = 0.05
    pitch_wn: float = 0.5
    yaw_wn: float = 0.5
    zeta: float = 1.0
    roll_kp: float = 5.0
    roll_kd: float = 2.0
    taper_distance: float = 2.0


@dataclass(frozen=True)
class ILOSState:
    sigma: float
    y_int: float = 0.0
    z_int: float = 0.0
    u_int: float = 0.0




class ILOSController:
    def __init__(self, gains: ILOSGains, nominal: dict):
        self.gains = g = gains
        self.nominal = dict(nominal)
        L = self.nominal
        self.m1, self.m5, self.m6 = L["m1"], L["m5"], L["m6"]
        self.kq_p, self.kq_d = self.m5 * g.pitch_wn**2, 2 * g.zeta * g.pitch_wn * self.m5 - L["d5"]
        self.kr_p, self.kr_d = self.m6 * g.yaw_wn**2, 2 * g.zeta * g.yaw_wn * self.m6 - L["d6"]

    @classmethod
    def for_vehicle(cls, nominal: dict, speed: SpeedProfile, **kw) -> "ILOSController":
        return cls(ILOSGains(speed, **kw), nominal)

    def initial_state(self, sigma0: float = 0.0, *_args) -> ILOSState:
        return ILOSState(float(sigma0))

    def check_state(self, state) -> list:
        return []

    def step(self, t: float, eta, nu, state: ILOSState, ref, h: float):
        g, L = self.gains, self.nominal
        x, y, z, phi, th, psi = eta.tolist() if isinstance(eta, np.ndarray) else eta
        u, v, w, p, q, r = nu.tolist() if isinstance(nu, np.ndarray) else nu
        diag = Diagnostics()
        lo, hi = ref.sigma_range
        sigma = min(max(state.sigma, lo), hi)
        (xd, yd, zd), (tx, ty, tz), _ = ref.at(sigma)
        hn = math.hypot(tx, ty)
        n = math.sqrt(hn * hn + tz * tz)
        if n < 1e-9:  # at a zero-velocity end: keep the last heading
            chi_p, th_p = psi, 0.0
            ux, uy, uz = math.cos(psi), math.sin(psi), 0.0
        else:
            chi_p, th_p = math.atan2(ty, tx), math.atan2(-tz, hn)
            ux, uy, uz = tx / n, ty / n, tz / n
        dx, dy, dz = x - xd, y - yd, z - zd
        x_e = dx * ux + dy * uy + dz * uz  # along-track (vehicle ahead > 0)
        y_e = -dx * math.sin(chi_p) + dy * math.cos(chi_p)  # cross-track (right of path > 0)
        z_e = dz  # depth error (too deep > 0)
        j11, j12, j13, j21, j22, j23, j31, j32, j33 = rotation(phi, th, psi)
        vx = j11 * u + j12 * v + j13 * w  # ground velocity J1 v1
        vy = j21 * u + j22 * v + j23 * w
        vz = j31 * u + j32 * v + j33 * w
        sf, ct, st = math.sin(phi), math.cos(th), -j31
        sdot = 0.0 if n < 1e-9 else max(0.0, (ux * vx + uy * vy + uz * vz + g.k_s * x_e) / n)
        # ILOS (Fossen 2021 (12.108)-(12.109)) horizontally and in depth
        D, k = g.lookahead, g.kappa
        psi_d = chi_p - math.atan((y_e + k * state.y_int) / D)
        theta_d = th_p + math.atan((z_e + k * state.z_int) / D)
        yid = D * y_e / ((y_e + k * state.y_int) ** 2 + D * D)
        zid = D * z_e / ((z_e + k * state.z_int) ** 2 + D * D)
        # speed reference, tapered to rest near a final end
        u_ref = g.speed(t, g.delta_speed)[0]
        if ref.final:
            ex, ey, ez = ref.at(hi)[0]
            srem = math.sqrt((ex - xd) ** 2 + (ey - yd) ** 2 + (ez - zd) ** 2) + max(0.0, -x_e)
            if srem < g.taper_distance:
                u_ref *= math.sqrt(srem / g.taper_distance)
        eu = u_ref - u
        tau_u = self.m1 * (g.surge_bandwidth * eu + g.surge_ki * state.u_int) + L["d1"] * u + L["d_u"] * abs(u) * u
        e_th, e_psi = th - theta_d, wrap(psi - psi_d)
        tau_q = -self.kq_p * e_th - self.kq_d * q + L["alpha_g"] * st
        tau_r = -self.kr_p * e_psi - self.kr_d * r
        tau_p = -g.roll_kp * phi - g.roll_kd * p + L["alpha_g"] * sf * ct
        tau = np.array([tau_u, 0.0, 0.0, tau_p, tau_q, tau_r])
        de = math.sqrt(dx * dx + dy * dy + dz * dz)
        diag.d_e, diag.u_tilde, diag.u0, diag.u_d, diag.sigma_dot = de, -eu, u_ref, u_ref, sdot
        diag.eta_gamma = (phi, e_th, e_psi)
        diag.at_end = sigma >= hi - 1e-12
        diag.arrived = diag.at_end and ref.final and (de < 0.5 or x_e > 0)
        new = ILOSState(min(sigma + h * sdot, hi), state.y_int + h * yid, state.z_int + h * zid, state.u_int + h * eu)
        return tau, new, diag
