"""The 6-DOF model (3.49) in its general matrix form: the readable reference.

    eta_dot = J(eta) nu                                           (3.4)
    M nu_dot = tau + tau_d - C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r - g(eta) + M_A nu_c_dot

M = M_RB + M_A (3.6)-(3.14). C(nu) nu uses the Kirchhoff form, valid for any
symmetric M (Fossen 2021, Thm 3.2): with (p1, p2) = M nu,
C(nu) nu = (w x p1, v x p1 + w x p2), w = (p, q, r); for the symmetric torpedo
it reduces exactly to the dissertation's (3.29) (FIX-3). D(nu) = D_l + diag(d |nu|)
(3.30)-(3.37); g(eta) is the general (3.41). A constant NED ocean current
v_c enters through the relative velocity nu_r = nu - nu_c, nu_c = (J1^T v_c, 0),
whose body-frame rate is nu_c_dot = (-w x nu_c, 0) (Fossen's formulation).

Optional terms of the general model (preset tables, see params.py): the Munk
option removes chosen entries of C_A(nu_r) (``munk_removed``), the linear
damping decays with speed, hull lift and drag (``hull_lift_drag``) and
cross-flow drag (``cross_flow``) add to tau:

    M nu_dot = tau + tau_d + tau_hull(nu_r) + tau_cf(nu_r) - C_RB(nu) nu
               - [C_A(nu_r) - C_A,zeroed(nu_r)] nu_r - D(nu_r) nu_r - g(eta) + M_A nu_c_dot

The fast per-step evaluator in ``kernel.py`` is generated from the same
equations; tests check it against this module. Functions broadcast over
leading batch axes.
"""

from __future__ import annotations

import numpy as np

from .params import MUNK_ZEROED, VehicleParams

__all__ = ["J1", "J2", "J", "coriolis_times", "restoring", "damping_times", "nu_dot", "eta_dot", "state_dot",
           "munk_removed", "hull_lift_drag", "cross_flow", "MUNK_ENTRY"]

# C_A = [[0, -S(p1)], [-S(p1), -S(p2)]] (Fossen 2021, (3.63)), p1 = (M_A nu_r)[:3]: entry (i, j) of an
# off-diagonal block is sign * p1[k]
_NEG_S = {(0, 1): (1, 2), (0, 2): (-1, 1), (1, 0): (-1, 2), (1, 2): (1, 0), (2, 0): (1, 1), (2, 1): (-1, 0)}  # -S(p)[a][b]
MUNK_ENTRY = {(i, j): _NEG_S[(i % 3, j % 3)] for i in range(6) for j in range(6)
              if (i < 3) != (j < 3) and (i % 3, j % 3) in _NEG_S}


def J1(eta2: np.ndarray) -> np.ndarray:
    """Body -> NED rotation (3.2) with FIX-1 (entry (2,1) = s_psi c_theta)."""
    phi, th, psi = np.moveaxis(np.asarray(eta2, float), -1, 0)
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    return np.stack([
        np.stack([cp * ct, -sp * cf + sf * st * cp, sp * sf + st * cp * cf], -1),
        np.stack([sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf], -1),
        np.stack([-st, sf * ct, cf * ct], -1),
    ], -2)


def J2(eta2: np.ndarray) -> np.ndarray:
    """Body rates -> Euler-angle rates (3.3); singular at theta = +-90 deg."""
    phi, th, _ = np.moveaxis(np.asarray(eta2, float), -1, 0)
    cf, sf, ct, tt = np.cos(phi), np.sin(phi), np.cos(th), np.tan(th)
    one, zero = np.ones_like(phi), np.zeros_like(phi)
    return np.stack([
        np.stack([one, sf * tt, cf * tt], -1),
        np.stack([zero, cf, -sf], -1),
        np.stack([zero, sf / ct, cf / ct], -1),
    ], -2)


def J(eta: np.ndarray) -> np.ndarray:
    eta = np.asarray(eta, float)
    out = np.zeros(eta.shape[:-1] + (6, 6))
    out[..., :3, :3] = J1(eta[..., 3:])
    out[..., 3:, 3:] = J2(eta[..., 3:])
    return out


def coriolis_times(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(nu) nu for inertia M in the Kirchhoff form (skew-symmetric C)."""
    pm = nu @ M.T
    w = nu[..., 3:]
    return np.concatenate([np.cross(w, pm[..., :3]), np.cross(nu[..., :3], pm[..., :3]) + np.cross(w, pm[..., 3:])], -1)


def damping_times(params: VehicleParams, nu_r: np.ndarray) -> np.ndarray:
    """D(nu_r) nu_r = D_l nu_r + d |nu_r| nu_r (3.30)-(3.37); row i of D_l nu_r scaled by
    exp(-c_i U_r) when the preset has linear_damping_decay c."""
    lin = nu_r @ params.D_l.T
    if np.any(params.damping_decay):
        U = np.sqrt((nu_r[..., :3] ** 2).sum(-1))[..., None]
        lin = lin * np.exp(-params.damping_decay * U)
    return lin + params.d_quad * np.abs(nu_r) * nu_r


def restoring(params: VehicleParams, eta: np.ndarray) -> np.ndarray:
    """g(eta), the general (3.41)."""
    phi, th = eta[..., 3], eta[..., 4]
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    W, B = params.W, params.B
    xg, yg, zg = params.r_g * W - params.r_b * B  # x_G W - x_B B, ...
    return np.stack([(W - B) * st, -(W - B) * ct * sf, -(W - B) * ct * cf,
                     -yg * ct * cf + zg * ct * sf, zg * st + xg * ct * cf, -xg * ct * sf - yg * st], -1)


def munk_removed(params: VehicleParams, nu_r: np.ndarray) -> np.ndarray:
    """The part of C_A(nu_r) nu_r that the preset's Munk option zeroes (entries MUNK_ZEROED[munk])."""
    out = np.zeros(np.shape(nu_r))
    p1 = (nu_r @ params.M_A.T)[..., :3]
    for i, j in MUNK_ZEROED[params.munk]:
        sign, k = MUNK_ENTRY[(i, j)]
        out[..., i] += sign * p1[..., k] * nu_r[..., j]
    return out


def hull_lift_drag(params: VehicleParams, nu_r: np.ndarray) -> np.ndarray:
    """Hull lift and drag as a low-aspect-ratio wing (params.py docstring); zero without the table."""
    out = np.zeros(np.shape(nu_r))
    h = params.hull
    if h is None:
        return out
    u, v, w = nu_r[..., 0], nu_r[..., 1], nu_r[..., 2]
    alpha = np.arctan2(w, u)
    qS = 0.5 * params.rho * (u * u + v * v + w * w) * h.area
    CL = h.cl_alpha * alpha
    CD = h.cd0 + CL * CL / (np.pi * h.oswald * h.aspect_ratio)
    drag, lift = qS * CD, qS * CL
    out[..., 0] = -np.cos(alpha) * drag + np.sin(alpha) * lift
    out[..., 2] = -np.sin(alpha) * drag - np.cos(alpha) * lift
    return out


def cross_flow(params: VehicleParams, nu_r: np.ndarray) -> np.ndarray:
    """Cross-flow drag by strip theory (params.py docstring); zero without the table."""
    out = np.zeros(np.shape(nu_r))
    cf = params.cross_flow
    if cf is None:
        return out
    x = cf.stations
    dx = cf.length / cf.strips
    if "horizontal" in cf.planes:
        s = nu_r[..., 1:2] + x * nu_r[..., 5:6]  # sway velocity of each strip
        a = np.abs(s) * s
        c = -0.5 * params.rho * cf.draft * cf.cd_2d * dx
        out[..., 1] = c * a.sum(-1)
        out[..., 5] = c * (x * a).sum(-1)
    if "vertical" in cf.planes:
        s = nu_r[..., 2:3] - x * nu_r[..., 4:5]  # heave velocity of each strip
        a = np.abs(s) * s
        c = -0.5 * params.rho * cf.beam * cf.cd_2d * dx
        out[..., 2] = c * a.sum(-1)
        out[..., 4] = -c * (x * a).sum(-1)
    return out


def nu_dot(params: VehicleParams, eta, nu, tau, current_ned=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Body acceleration from (3.49) with relative-velocity hydrodynamics."""
    eta, nu, tau = (np.asarray(a, float) for a in (eta, nu, tau))
    vc_b = np.einsum("...ji,j->...i", J1(eta[..., 3:]), np.asarray(current_ned, float))
    nu_c = np.concatenate([vc_b, np.zeros_like(vc_b)], -1)
    nu_r = nu - nu_c
    nu_c_dot = np.concatenate([-np.cross(nu[..., 3:], vc_b), np.zeros_like(vc_b)], -1)
    f = (tau - coriolis_times(params.M_RB, nu) - coriolis_times(params.M_A, nu_r) - damping_times(params, nu_r)
         - restoring(params, eta) + nu_c_dot @ params.M_A.T)
    if params.munk != "full":
        f = f + munk_removed(params, nu_r)
    if params.hull is not None or params.cross_flow is not None:
        f = f + hull_lift_drag(params, nu_r) + cross_flow(params, nu_r)
    return np.linalg.solve(params.M, f[..., None])[..., 0]


def eta_dot(eta, nu) -> np.ndarray:
    return np.einsum("...ij,...j->...i", J(eta), nu)


def state_dot(params: VehicleParams, x, tau, current_ned=(0.0, 0.0, 0.0)) -> np.ndarray:
    """d/dt of the 12-state x = (eta, nu)."""
    x = np.asarray(x, float)
    return np.concatenate([eta_dot(x[..., :6], x[..., 6:]), nu_dot(params, x[..., :6], x[..., 6:], tau, current_ned)], -1)
