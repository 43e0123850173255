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

The fast per-step evaluator in ``kernel.py`` is generated from the same
equations; tests check it against this module. Functions broadcast over
leading batch axes.
"""

from __future__ import annotations

import numpy as np

from .params import VehicleParams

__all__ = ["J1", "J2", "J", "coriolis_times", "restoring", "damping_times", "nu_dot", "eta_dot", "state_dot"]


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
    """D(nu_r) nu_r = D_l nu_r + d |nu_r| nu_r (3.30)-(3.37)."""
    return nu_r @ params.D_l.T + params.d_quad * np.abs(nu_r) * nu_r


def restoring(params: VehicleParams, eta: np.ndarray) -> np.ndarray:
    """g(eta), the general (3.41)."""
    phi, th = eta[..., 3], eta[..., 4]
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    W, B = params.W, params.B
    xg, yg, zg = params.r_g * W - params.r_b * B  # x_G W - x_B B, ...
    return np.stack([(W - B) * st, -(W - B) * ct * sf, -(W - B) * ct * cf,
                     -yg * ct * cf + zg * ct * sf, zg * st + xg * ct * cf, -xg * ct * sf - yg * st], -1)


def nu_dot(params: VehicleParams, eta, nu, tau, current_ned=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Body acceleration from (3.49) with relative-velocity hydrodynamics."""
    eta, nu, tau = (np.asarray(a, float) for a in (eta, nu, tau))
    vc_b = np.einsum("...ji,j->...i", J1(eta[..., 3:]), np.asarray(current_ned, float))
    nu_c = np.concatenate([vc_b, np.zeros_like(vc_b)], -1)
    nu_r = nu - nu_c
    nu_c_dot = np.concatenate([-np.cross(nu[..., 3:], vc_b), np.zeros_like(vc_b)], -1)
    f = (tau - coriolis_times(params.M_RB, nu) - coriolis_times(params.M_A, nu_r) - damping_times(params, nu_r)
         - restoring(params, eta) + nu_c_dot @ params.M_A.T)
    return np.linalg.solve(params.M, f[..., None])[..., 0]


def eta_dot(eta, nu) -> np.ndarray:
    return np.einsum("...ij,...j->...i", J(eta), nu)


def state_dot(params: VehicleParams, x, tau, current_ned=(0.0, 0.0, 0.0)) -> np.ndarray:
    """d/dt of the 12-state x = (eta, nu)."""
    x = np.asarray(x, float)
    return np.concatenate([eta_dot(x[..., :6], x[..., 6:]), nu_dot(params, x[..., :6], x[..., 6:], tau, current_ned)], -1)
