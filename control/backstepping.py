"""Robust adaptive backstepping path following for the underactuated AUV (section 5.6).

Inputs tau = (tau_u, 0, 0, tau_p, tau_q, tau_r): surge force (5.174)-(5.189)
and roll/pitch/yaw torques (5.190)-(5.206). Error coordinates (5.132)-(5.164):
e = p_d - eta_1, d_e = |e|, a = J1^T e (5.134), a_e = |(x_e, y_e)|, the angles
gamma_1, gamma_2 from their sines and cosines (5.155)-(5.160) via atan2, and
eta_gamma = (phi, gamma_1, gamma_2) (5.164). The path variable obeys the
waiting law sigma_dot = (a_1/d_e) u0 / |p_d'| (5.139).

Resolutions (spec section 9): FIX-4 (uq in heave), FIX-6/7 (projection), FIX-9
and FIX-11 (J2^{-1} in (5.194)), FIX-12 (tau_rd in theta_4, n4 = 12), A30
(sigma_dot substituted before differentiating). f_gamma of (5.167) is used in
the algebraically identical form f_gamma = (0, thetadot_a, -psidot_a) with
thetadot_a = (a_e zdot_e - z_e adot_e)/d_e^2 and psidot_a = (x_e ydot_e -
y_e xdot_e)/a_e^2: (5.158)/(5.162) divide by cos(gamma) and multiply it back,
a removable singularity. T_5 of (5.184) and X of (5.210) are exact directional
derivatives written in closed form (tested against complex-step derivatives),
B = dv2d/dv1 = J2^{-1} N J1 (5.209).

The controller is a pure step function: ``step(t, eta, nu, state, ref, h)``
returns tau, the next ``AdaptiveState`` (sigma and the estimates advanced by
h with the projected laws, then clipped into E_1, VALIDATED-FIX 3) and the
diagnostics. Guards: a state on a singular set (d_e -> 0, a_e -> 0, a_1 <= 0,
|theta| -> 90 deg) or a non-finite result gives a safe fallback (no thrust,
rate damping only, sigma frozen) and names the reason; near the end of a final
path u0 is tapered with the remaining distance so sigma_dot stays bounded
while |p_d'| -> 0 (spec 8.2); a vehicle that catches the target stopping there (it
cannot brake as fast as the taper) is ``arrived``, sigma set to the end, not a fault.

Bounded commands (optional, ``tau_limits=(lo, hi)`` per DOF, e.g. the preset's actuator
limits): tau is clipped into [lo, hi] inside the step, and the adaptation is frozen in
the saturated channels (surge: theta_1 and the surge bounds, driven by u~; roll/pitch/yaw:
the terms driven by that row of v2~), so the estimates do not wind up while the actuator
cannot deliver what the law asks. ``Diagnostics.saturated`` names the clipped DOFs. With
``tau_limits=None`` (default) the step is unchanged bit for bit.

Passive roll (``roll="passive"``, for vehicles with no roll actuator, e.g. REMUS 100; the
dissertation assumes a roll moment): roll is left to the vehicle's metacentric
restoring moment alpha_g sin(phi) and its damping, which keep it bounded and decaying.
phi then drops out of the Lyapunov function: V_2 keeps (gamma_1, gamma_2) and the pitch
and yaw rate errors only, so the desired roll rate is the measured one (p_d = p,
v2~_1 = 0, no roll adaptation), tau_p = 0, and the cross terms J2^T eta_gamma of
(5.202) lose their phi column: tau_q gets -(cos phi gamma_1 + sin phi / cos theta
gamma_2), tau_r -(-sin phi gamma_1 + cos phi / cos theta gamma_2). q_d, r_d of (5.194)
already solve theta_dot, psi_dot for the current phi, so pitch and yaw follow the path
at any roll angle the vehicle settles at (e.g. the propeller's torque heel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kinematics import rotation
from .projection import clip_to_ball, proj_vector
from .reference import SpeedProfile

__all__ = ["UnderactuatedGains", "AdaptiveState", "Diagnostics", "BacksteppingController",
           "theta1_of", "theta3_of", "theta2_of", "theta4_of"]

# -- parameter vectors (5.185), (5.186), (5.208), (5.216) from the lumped model (3.49)


def theta1_of(L: dict) -> np.ndarray:
    m1, m2, m3 = L["m1"], L["m2"], L["m3"]
    return np.array([m2, m3, L["d1"], L["d_u"], m1, m1 * m3 / m2, m1 * m1 / m2, m1 * L["d2"] / m2,
                     m1 * L["d_v"] / m2, m1 * m1 / m3, m1 * m2 / m3, m1 * L["d3"] / m3, m1 * L["d_w"] / m3])


def theta3_of(L: dict) -> np.ndarray:
    m1, m2, m3, m4, m5, m6 = (L[f"m{i}"] for i in range(1, 7))
    d1, d2, d3, du, dv, dw = L["d1"], L["d2"], L["d3"], L["d_u"], L["d_v"], L["d_w"]

    def block(mj):  # entries 9-21 / 25-37 / 40-52 of the table: mj times ...
        return [mj * m3 / m2, mj * m2 / m3, mj * m3 / m1, mj * m1 / m3, mj * m2 / m1, mj * m1 / m2,
                mj * d1 / m1, mj * du / m1, mj * d2 / m2, mj * dv / m2, mj * d3 / m3, mj * dw / m3, mj / m1]

    return np.array([m2, m3, m5, m6, L["d4"], L["d_p"], L["alpha_g"], m4, *block(m4), m1, L["d5"], L["alpha_g"],
                     *block(m5), L["d6"], L["d_r"], *block(m6), L["d_q"]])


def theta2_of(L: dict, bound) -> np.ndarray:
    """Disturbance bounds (5.186) for |tau_d,i| <= bound[i]."""
    return np.array([bound[0], L["m1"] / L["m2"] * bound[1], L["m1"] / L["m3"] * bound[2]])


def theta4_of(L: dict, bound) -> np.ndarray:
    """(5.216) with tau_rd inserted as entry 9 (FIX-12)."""
    m1, m2, m3 = L["m1"], L["m2"], L["m3"]
    out = []
    for j, mj in zip((3, 4, 5), (L["m4"], L["m5"], L["m6"])):
        out += [bound[j], mj * bound[0] / m1, mj * bound[1] / m2, mj * bound[2] / m3]
    return np.array(out)


def _bounds(true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Spec 6.5 default: varpi_M = 2 |theta| (1 for zero entries), eps = 0.1 varpi_M."""
    vm = np.where(true != 0, 2.0 * np.abs(true), 1.0)
    return vm, 0.1 * vm


@dataclass(frozen=True)
class UnderactuatedGains:
    """Gains and design constants (spec 6.5). Defaults marked there as [RECOMMEND]."""

    delta: float
    k1: float
    c_u: float
    K2: tuple[float, float, float]
    K3: tuple[float, float, float]
    speed: SpeedProfile
    gamma1: float = 100.0  # Gamma_1 = gamma1 I (A33: scalar keeps E_1 invariant)
    gamma2: tuple[float, float, float] = (100.0, 100.0, 100.0)
    gamma3: float = 100.0  # Gamma_3 = 100 I_53 (A6)
    gamma4: float = 100.0  # Gamma_4 = 100 I_12
    eps_u: tuple[float, float, float] = (0.1, 0.1, 0.1)
    eps_tau: float = 0.1  # all eps_ji of (5.205)
    taper_distance: float = 2.0  # m before a final path end over which u0 is tapered
    fallback_rate_gain: float = 20.0  # N m s/rad, rate damping in the safe fallback

    @classmethod
    def u_off(cls) -> "UnderactuatedGains":
        """Section 7.1.1 (off-line spiral)."""
        return cls(0.104, 0.4, 73.09, (0.05, 0.05, 0.05), (580.0, 580.0, 580.0), SpeedProfile(1.1, 0.5, 2.0, 1.0))

    @classmethod
    def u_on(cls) -> "UnderactuatedGains":
        """Section 7.1.2 (on-line B-spline path of Table 7.1)."""
        return cls(0.22, 0.1, 1.0, (0.1, 0.1, 0.1), (580.0, 580.0, 580.0), SpeedProfile(0.6344, 0.5, 2.0, 1.0))


_SPECIAL = np.array([1, 2, 3, 4, 5, 6, 7, 8, 22, 23, 24, 38, 39, 53]) - 1
# theta_3 is kept internally as [14 special entries, then the three 13-entry
# blocks of F_1, F_2, F_3 (table entries 9-21, 25-37, 40-52)], so that F is
# [F_s | blockdiag] and no scatter is needed in the hot path.
_PERM3 = np.concatenate([_SPECIAL, np.arange(8, 21), np.arange(24, 37), np.arange(39, 52)])


@dataclass(frozen=True)
class AdaptiveState:
    """Controller state: path variable sigma and the adaptive estimates.

    theta1 (13) has the vector projection; the 68 scalar-projected estimates
    (theta2: 3, theta3: 53, theta4: 12) are stored together in ``scalars``.
    """

    sigma: float
    theta1: np.ndarray
    scalars: np.ndarray

    @classmethod
    def from_parts(cls, sigma, theta1, theta2, theta3, theta4) -> "AdaptiveState":
        th3 = np.asarray(theta3, float)
        return cls(float(sigma), np.asarray(theta1, float).copy(),
                   np.concatenate([np.asarray(theta2, float), th3[_PERM3], np.asarray(theta4, float)]))

    @property
    def theta2(self) -> np.ndarray:
        return self.scalars[:3].copy()

    @property
    def theta3(self) -> np.ndarray:
        out = np.empty(53)
        out[_PERM3] = self.scalars[3:56]
        return out

    @property
    def theta4(self) -> np.ndarray:
        return self.scalars[56:].copy()


class Diagnostics:
    """Per-step figures of the controller (None/NaN where not computed)."""

    __slots__ = ("d_e", "u_tilde", "eta_gamma", "v2_tilde", "a1_over_de", "ae_over_de", "cos_gamma", "u0", "u_d",
                 "sigma_dot", "at_end", "arrived", "fault", "invariant_violations", "extras", "saturated")

    def __init__(self):
        nan = math.nan
        self.d_e = self.u_tilde = self.a1_over_de = self.ae_over_de = self.u0 = self.u_d = nan
        self.eta_gamma = self.v2_tilde = (nan, nan, nan)
        self.cos_gamma = (nan, nan)
        self.sigma_dot = 0.0
        self.at_end = False
        self.arrived = False  # at the end of a final path and at the target (d_e ~ delta): path following is done
        self.fault: str | None = None
        self.invariant_violations: list[str] = []
        self.extras: dict | None = None  # internals (T5, X, B, F, G, f1, v2d) when the controller's debug is on
        self.saturated: tuple = ()  # DOFs (0..5) whose tau was clipped to tau_limits in this step


_BLOCK_IDX = np.array([1, 2, 0, 2, 0, 1, 0, 0, 1, 1, 2, 2, 0])  # which b_jk each block entry uses


def rate_damping(nu, k: float) -> np.ndarray:
    """The safe state of an underactuated torpedo (it cannot keep station): no thrust, roll, pitch and
    yaw rates damped with gain k (N m s/rad). The law's fallback and the service's HOLD."""
    return np.array([0.0, 0.0, 0.0, -k * nu[3], -k * nu[4], -k * nu[5]])


class BacksteppingController:
    """The underactuated controller of section 5.6 with projection bounds from nominal values.

    lumped: the 19 parameters of (3.49) used as the *nominal* values for the
    projection bounds (and, perturbed, for the initial estimates);
    disturbance_bound: per-DOF |tau_d| bounds of the disturbance model;
    tau_limits: (lo, hi) per DOF, saturation inside the step (module docstring);
    roll: "actuated" (the dissertation) or "passive" (no roll actuator, module docstring).
    """

    def __init__(self, gains: UnderactuatedGains, lumped: dict, disturbance_bound=(1.0,) * 6, tau_limits=None,
                 roll: str = "actuated"):
        self.gains = g = gains
        if roll not in ("actuated", "passive"):
            raise ValueError(f"roll must be 'actuated' or 'passive', got {roll!r}")
        self.passive_roll = roll == "passive"
        self.tau_limits = None
        if tau_limits is not None:
            lo, hi = (np.asarray(b, float).reshape(6) for b in tau_limits)
            if np.any(lo > 0) or np.any(hi < 0):
                raise ValueError("tau_limits must contain 0 in every DOF")
            self.tau_limits = (lo, hi)
        self.lumped = dict(lumped)
        self.theta1_true = theta1_of(lumped)
        self.theta3_true = theta3_of(lumped)
        self.theta2_true = theta2_of(lumped, disturbance_bound)
        self.theta4_true = theta4_of(lumped, disturbance_bound)
        self.b1 = 2.0 * float(np.linalg.norm(self.theta1_true))  # VALIDATED-FIX 1: one norm bound
        self.e1 = 0.1 * self.b1
        true = np.concatenate([self.theta2_true, self.theta3_true[_PERM3], self.theta4_true])
        self.bs, self.es = _bounds(true)  # projection bounds of the 68 scalar estimates
        self._bs2 = self.bs * self.bs
        self._inv_den = 1.0 / (self.es * self.es + 2.0 * self.es * self.bs)
        self._rs = self.bs + self.es
        self._gain_s = np.concatenate([np.asarray(g.gamma2, float), np.full(53, g.gamma3), np.full(12, g.gamma4)])
        self._K2, self._K3 = g.K2, g.K3
        self._eps_tau = g.eps_tau
        self.debug = False

    def initial_state(self, sigma0: float = 0.0, error: float = 0.2, pattern: int = 1) -> AdaptiveState:
        """Estimates at nominal * (1 +- error), alternating signs (A23); bounds estimates 0."""
        s1 = np.where(np.arange(13) % 2 == 0, 1.0, -1.0) * pattern
        s3 = np.where(np.arange(53) % 2 == 0, 1.0, -1.0) * pattern
        return AdaptiveState.from_parts(sigma0, self.theta1_true * (1 + error * s1), np.zeros(3),
                                        self.theta3_true * (1 + error * s3), np.zeros(12))

    def check_state(self, s: AdaptiveState) -> list[str]:
        """Estimates outside E_1 (should never happen: clipped every step)."""
        out = []
        if np.linalg.norm(s.theta1) > self.b1 + self.e1 + 1e-9:
            out.append("theta1 outside E_1")
        bad = np.abs(s.scalars) > self._rs + 1e-9
        for nm, sl in (("theta2", slice(0, 3)), ("theta3", slice(3, 56)), ("theta4", slice(56, 68))):
            if bad[sl].any():
                out.append(f"{nm} outside E_1")
        return out

    # ------------------------------------------------------------------------
    def _fallback(self, nu, state: AdaptiveState, diag: Diagnostics, reason: str):
        diag.fault = reason
        diag.sigma_dot = 0.0
        return rate_damping(nu, self.gains.fallback_rate_gain), state, diag

    def step(self, t: float, eta, nu, state: AdaptiveState, ref, h: float):
        g = self.gains
        diag = Diagnostics()
        x, y, z, phi, th, psi = eta.tolist() if isinstance(eta, np.ndarray) else eta
        u, v, w, p, q, r = nu.tolist() if isinstance(nu, np.ndarray) else nu
        if abs(th) > math.radians(80.0):
            return self._fallback(nu, state, diag, f"|theta| = {abs(th):.3f} rad too close to 90 deg")
        lo, hi = ref.sigma_range
        sigma = min(max(state.sigma, lo), hi)
        (pdx, pdy, pdz), (tx, ty, tz), (sx, sy, sz) = ref.at(sigma)
        cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
        j11, j12, j13, j21, j22, j23, j31, j32, j33 = rotation(phi, th, psi)
        xe, ye, ze = pdx - x, pdy - y, pdz - z  # (5.132)
        ae2 = xe * xe + ye * ye
        ae = math.sqrt(ae2)
        de2 = ae2 + ze * ze
        de = math.sqrt(de2)  # (5.133)
        a1 = j11 * xe + j21 * ye + j31 * ze  # (5.134)
        a2 = j12 * xe + j22 * ye + j32 * ze
        a3 = j13 * xe + j23 * ye + j33 * ze
        diag.d_e = de
        if de < 1e-6:
            return self._fallback(nu, state, diag, "d_e = 0: vehicle on the virtual target")
        diag.a1_over_de, diag.ae_over_de = a1 / de, ae / de
        if ae < 0.05 * de:
            return self._fallback(nu, state, diag, f"a_e/d_e = {ae / de:.3f}: target straight above/below")
        if a1 < 0.05 * de:
            if ref.final and math.dist(ref.end_point if hasattr(ref, "end_point") else _end_point(ref),
                                       (pdx, pdy, pdz)) < g.taper_distance:
                # the vehicle has caught up with the target slowing to a stop at the final path end
                # (a vehicle that cannot brake as fast as the taper): arrived, not a fault
                diag.arrived = diag.at_end = True
                diag.sigma_dot = 0.0
                return rate_damping(nu, g.fallback_rate_gain), AdaptiveState(hi, state.theta1, state.scalars), diag
            return self._fallback(nu, state, diag, f"a_1/d_e = {a1 / de:.3f}: virtual target not ahead")
        n2 = tx * tx + ty * ty + tz * tz
        n = math.sqrt(n2)
        c = xe * tx + ye * ty + ze * tz
        # speed profile (5.170), tapered near a final path end
        u0, u0t, u0e = g.speed(t, de)
        vx = j11 * u + j12 * v + j13 * w  # J1 v1
        vy = j21 * u + j22 * v + j23 * w
        vz = j31 * u + j32 * v + j33 * w
        taper, taper_rate_coef = 1.0, 0.0
        if ref.final:
            ex, ey, ez = ref.end_point if hasattr(ref, "end_point") else _end_point(ref)
            rx, ry, rz = ex - pdx, ey - pdy, ez - pdz
            srem = math.sqrt(rx * rx + ry * ry + rz * rz)
            if srem < g.taper_distance:
                taper = math.sqrt(srem / g.taper_distance)
                # d taper/dt = taper/(2 srem) * dsrem/dt, dsrem/dt = -(r . t_d) sigma_dot / srem
                taper_rate_coef = -taper * (rx * tx + ry * ty + rz * tz) / (2.0 * srem * srem) if srem > 1e-12 else 0.0
        at_end = sigma >= hi - 1e-12 or n < 1e-9 or (ref.final and taper < 1e-9)
        diag.at_end = at_end
        u0 *= taper
        u0t *= taper
        u0e *= taper
        k_sd = 0.0 if at_end else u0 / n  # sigma_dot = (a1/de) * k_sd   (5.139)
        sdot = a1 / de * k_sd
        exd, eyd, ezd = tx * sdot - vx, ty * sdot - vy, tz * sdot - vz  # e_dot
        ded = (xe * exd + ye * eyd + ze * ezd) / de  # (5.140)
        u0d = u0t + (taper_rate_coef * sdot * u0 / taper if taper > 0 else 0.0) + u0e * ded  # (5.183)
        diag.u0, diag.sigma_dot = u0, sdot
        # arrival: the virtual target rests on the last way-point and the vehicle is at delta from it, or
        # has started to pass it; beyond this point (5.139) has no target to follow (spec 8.2)
        diag.arrived = at_end and ref.final and (de <= g.delta + 0.05 or ded > 0.0 or ae < 0.5 * de)
        # --- surge: virtual command (5.174) with sigma_dot substituted, and T5 of (5.184)
        gterm = 0.0 if at_end else u0 * c / (de * n)
        ud = g.k1 * (de - g.delta) - (a2 * v + a3 * w) / a1 + gterm
        ut = u - ud
        dv, dw = -a2 / a1, -a3 / a1
        ra1 = j11 * exd + j21 * eyd + j31 * ezd  # R^T e_dot
        ra2 = j12 * exd + j22 * eyd + j32 * ezd
        ra3 = j13 * exd + j23 * eyd + j33 * ezd
        da1, da2, da3 = ra1 + a2 * r - a3 * q, ra2 + a3 * p - a1 * r, ra3 + a1 * q - a2 * p  # d/dt a at fixed v1
        ts = tx * sx + ty * sy + tz * sz
        dc = exd * tx + eyd * ty + ezd * tz + (xe * sx + ye * sy + ze * sz) * sdot
        dn = ts * sdot / n if n > 0 else 0.0
        dg = 0.0 if at_end else (u0d * c + u0 * dc) / (de * n) - gterm * (ded / de + dn / n)
        T5 = -(g.k1 * ded - (da2 * v + da3 * w) / a1 + (a2 * v + a3 * w) * da1 / (a1 * a1) + dg)
        f1 = np.array([v * r, -w * q, -ud, -abs(u) * ud, T5, -dv * w * p, dv * u * r, dv * v, dv * abs(v) * v,
                       -dw * u * q, dw * v * p, dw * w, dw * abs(w) * w])
        th1, ths = state.theta1, state.scalars
        e21, e22, e23 = g.eps_u
        t21, t22, t23 = ths[:3].tolist()
        tau_u = (-g.c_u * ut - float(th1 @ f1) - t21 * math.tanh(ut * t21 / e21)
                 - t22 * dv * math.tanh(dv * ut * t22 / e22) - t23 * dw * math.tanh(dw * ut * t23 / e23))  # (5.188)
        # --- orientation errors (5.155)-(5.164)
        cg1, sg1 = (ae * ct - ze * st) / de, (ze * ct + ae * st) / de
        cg2, sg2 = (xe * cp + ye * sp) / ae, (-ye * cp + xe * sp) / ae
        g1, g2 = math.atan2(sg1, cg1), math.atan2(sg2, cg2)
        diag.cos_gamma = (cg1, cg2)
        aed = (xe * exd + ye * eyd) / ae
        thad = (ae * ezd - ze * aed) / de2
        psad = (xe * eyd - ye * exd) / ae2
        k21, k22, k23 = self._K2
        y0, y1, y2 = -k21 * phi, -thad - k22 * g1, psad - k23 * g2  # -f_gamma - K2 eta_gamma
        pd_ = p if self.passive_roll else y0 - st * y2  # (5.194) with J2^{-1} (FIX-11); passive: p_d = p
        qd_ = cf * y1 + sf * ct * y2
        rd_ = -sf * y1 + cf * ct * y2
        w1, w2, w3 = p - pd_, q - qd_, r - rd_  # v2_tilde (5.193)
        # --- B = J2^{-1} N J1 (5.209)
        n21, n22, n23 = -ze * xe / (ae * de2), -ze * ye / (ae * de2), ae / de2
        n31, n32 = ye / ae2, -xe / ae2
        N2 = (n21 * j11 + n22 * j21 + n23 * j31, n21 * j12 + n22 * j22 + n23 * j32, n21 * j13 + n22 * j23 + n23 * j33)
        N3 = (n31 * j11 + n32 * j21, n31 * j12 + n32 * j22, n31 * j13 + n32 * j23)
        b1 = (-st * N3[0], -st * N3[1], -st * N3[2])
        b2 = tuple(cf * N2[k] + sf * ct * N3[k] for k in range(3))
        b3 = tuple(-sf * N2[k] + cf * ct * N3[k] for k in range(3))
        # --- X (5.210): d/dt v2d at fixed v1
        dsdot = 0.0 if at_end else ((da1 / de - a1 * ded / de2) * k_sd + a1 / de * (u0d / n - u0 * dn / n2))
        ox, oy, oz = q * w - r * v, r * u - p * w, p * v - q * u  # omega x v1
        s2 = sdot * sdot
        dexd = sx * s2 + tx * dsdot - (j11 * ox + j12 * oy + j13 * oz)
        deyd = sy * s2 + ty * dsdot - (j21 * ox + j22 * oy + j23 * oz)
        dezd = sz * s2 + tz * dsdot - (j31 * ox + j32 * oy + j33 * oz)
        daed = (exd * exd + eyd * eyd + xe * dexd + ye * deyd - aed * aed) / ae
        dthad = (ae * dezd - ze * daed) / de2 - 2.0 * thad * ded / de
        dpsad = (xe * deyd - ye * dexd) / ae2 - 2.0 * psad * aed / ae
        tt = st / ct
        phid = p + (sf * q + cf * r) * tt
        thd = cf * q - sf * r
        psid = (sf * q + cf * r) / ct
        dy0, dy1, dy2 = -k21 * phid, -dthad - k22 * (thd + thad), dpsad - k23 * (psid - psad)
        X1 = -ct * thd * y2 + dy0 - st * dy2
        X2 = -sf * phid * y1 + (cf * ct * phid - sf * st * thd) * y2 + cf * dy1 + sf * ct * dy2
        X3 = -cf * phid * y1 - (sf * ct * phid + cf * st * thd) * y2 - sf * dy1 + cf * ct * dy2
        # --- regressors F (3x53) and G (3x12) (5.208)-(5.220); F = [F_s | blocks]
        Fs = np.array([
            [v * w, -v * w, q * rd_, -r * qd_, -pd_, -pd_ * abs(p), -sf * ct, -X1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, w * u, -X2, r * pd_, 0.0, 0.0, 0.0, -p * rd_, -w * u, -qd_, -st, 0.0, 0.0, -qd_ * abs(q)],
            [-v * u, 0.0, -q * pd_, -X3, 0.0, 0.0, 0.0, p * qd_, v * u, 0.0, 0.0, -rd_, -rd_ * abs(r), 0.0]])
        hv = np.array([-p * w, p * v, q * w, -q * u, -r * v, r * u, u, u * abs(u), v, v * abs(v), w, w * abs(w), -tau_u])
        Bm = np.array([b1, b2, b3])
        blk = Bm[:, _BLOCK_IDX] * hv  # (3, 13): row j is the block of F_j
        th3s, th3b, th4 = ths[3:17], ths[17:56].reshape(3, 13), ths[56:].reshape(3, 4)
        Gb = np.array([[1.0, -b1[0], -b1[1], -b1[2]], [1.0, -b2[0], -b2[1], -b2[2]], [1.0, -b3[0], -b3[1], -b3[2]]])
        gt = Gb * th4
        v2t = np.array([w1, w2, w3])
        Gtheta = (gt * np.tanh(v2t[:, None] * gt / self._eps_tau)).sum(axis=1)  # (5.205)
        Ftheta = Fs @ th3s + (blk * th3b).sum(axis=1)
        k31, k32, k33 = self._K3
        # (5.202): tau_2 = -K3 v2~ - J2^T eta_gamma - F theta3 - G_theta
        e2 = (Ftheta + Gtheta).tolist()
        if self.passive_roll:  # phi is not in V_2: no roll moment, no phi column in J2^T eta_gamma
            tau_p = 0.0
            tau_q = -k32 * w2 - (cf * g1 + sf / ct * g2) - e2[1]
            tau_r = -k33 * w3 - (-sf * g1 + cf / ct * g2) - e2[2]
        else:
            tau_p = -k31 * w1 - phi - e2[0]
            tau_q = -k32 * w2 - (sf * tt * phi + cf * g1 + sf / ct * g2) - e2[1]
            tau_r = -k33 * w3 - (cf * tt * phi - sf * g1 + cf / ct * g2) - e2[2]
        if not (math.isfinite(tau_u) and math.isfinite(tau_p) and math.isfinite(tau_q) and math.isfinite(tau_r)):
            return self._fallback(nu, state, diag, "non-finite control output")
        tau = np.array([tau_u, 0.0, 0.0, tau_p, tau_q, tau_r])
        ua, v2a, frozen1 = ut, v2t, False  # what drives the adaptation
        if self.tau_limits is not None:
            tlo, thi = self.tau_limits
            sat = (tau < tlo) | (tau > thi)
            if sat.any():
                tau = np.minimum(np.maximum(tau, tlo), thi)
                diag.saturated = tuple(int(i) for i in np.flatnonzero(sat))
                if sat[0]:
                    ua, frozen1 = 0.0, True
                if sat[3:].any():
                    v2a = np.where(sat[3:], 0.0, v2t)
        # --- adaptation (5.189), (5.204), (5.206), Euler over h, then back into E_1
        if frozen1:
            new1 = th1  # surge saturated: theta_1 frozen
        else:
            new1 = clip_to_ball(th1 + h * g.gamma1 * proj_vector(th1, f1 * ut, self.b1, self.e1), self.b1, self.e1)
        sdir = np.concatenate([(abs(ua), abs(ua * dv), abs(ua * dw)), v2a @ Fs, (blk * v2a[:, None]).ravel(),
                               np.abs(v2a[:, None] * Gb).ravel()])
        f = (ths * ths - self._bs2) * self._inv_den  # (5.116), elementwise
        sdir *= 1.0 - f * ((f > 0.0) & (ths * sdir > 0.0))  # (5.130), FIX-6
        news = np.minimum(np.maximum(ths + h * self._gain_s * sdir, -self._rs), self._rs)
        new_sigma = min(max(sigma + h * sdot, lo), hi)
        diag.u_tilde, diag.u_d = ut, ud
        diag.eta_gamma = (phi, g1, g2)
        diag.v2_tilde = (w1, w2, w3)
        if cg1 <= 0 or cg2 <= 0:
            diag.invariant_violations.append("cos(gamma) <= 0")
        if self.debug:
            Ffull = np.zeros((3, 53))
            Ffull[:, _PERM3] = np.concatenate([Fs, blk[0:1] * [[1], [0], [0]], blk[1:2] * [[0], [1], [0]],
                                               blk[2:3] * [[0], [0], [1]]], axis=1)
            Gfull = np.zeros((3, 12))
            for j in range(3):
                Gfull[j, 4 * j:4 * j + 4] = Gb[j]
            diag.extras = {"T5": T5, "X": np.array([X1, X2, X3]), "B": Bm, "F": Ffull, "G": Gfull, "f1": f1,
                           "v2d": np.array([pd_, qd_, rd_]), "du_dv": dv, "du_dw": dw}
        return tau, AdaptiveState(new_sigma, new1, news), diag


def _end_point(ref):
    hi = ref.sigma_range[1]
    return ref.at(hi)[0]
