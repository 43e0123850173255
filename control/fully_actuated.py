"""Fully actuated tracking (dissertation chapter 4, App. 9): discrete computed
torque with PD pole placement and a generalized extended state observer.

With sample time T and the Euler model (4.14)-(4.15), the compensator (4.18)
makes eta(k+2) - 2 eta(k+1) + eta(k) = T^2 gamma(k) (4.17); the PD law (4.19)
with K_D = (2 - l1 - l2)/T, K_P = (l1 l2 - l1 - l2 + 1)/T^2 (4.23)-(4.24)
places both error poles of every DOF at l1, l2 (4.20)-(4.22).

GESO (4.25)-(4.29): per DOF a single-output observer of order l + 2 on
kappa = (eta(k), eta(k+1), q_1..q_l), q_1 the lumped disturbance
J(eta(k+1)) M^-1 d(k) (spec ambiguity G1), gain L by Ackermann's formula, and
gamma = gamma_bar - s_c(t) q_1_hat with the clutch s_c of App. 9.1 against
peaking (A16). The last block row of A_e is the identity (standard GESO,
G2); ``last_block="zero_as_printed"`` keeps the printed zero row.

The model the compensator needs is passed in as an object with ``M`` (6x6),
``cd(nu)`` = (C(nu) + D(nu)) nu, ``g(eta)`` and ``J(eta)`` (6x6): control/ does
not depend on vehicle_sim.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kinematics import rotation

__all__ = ["pd_gains", "vertical_quintic", "clutch", "ackermann", "GESO", "ComputedTorquePD", "J_inverse"]


def pd_gains(T: float, l1: float, l2: float) -> tuple[float, float]:
    """(K_P, K_D) of (4.23)-(4.24) placing the error poles at l1, l2 (|l| < 1)."""
    if not (abs(l1) < 1 and abs(l2) < 1 and T > 0):
        raise ValueError("poles must lie inside the unit circle and T > 0")
    return (l1 * l2 - l1 - l2 + 1.0) / T**2, (2.0 - l1 - l2) / T


def vertical_quintic(z0: float, zf: float, w_max: float, t0: float = 0.0):
    """(4.1)-(4.2): rest-to-rest quintic with peak rate w_max at the midpoint.

    T_z = 15 h / (8 w_max) (L1229, with t0 general, A25). Returns (T_z, f) with
    f(t) -> (z, zdot, zddot); held at zf after t0 + T_z."""
    h = zf - z0
    if w_max <= 0 or h == 0:
        raise ValueError("need w_max > 0 and zf != z0")
    Tz = 15.0 * abs(h) / (8.0 * w_max)
    a5, a4, a3 = 12 * h / (2 * Tz**5), -30 * h / (2 * Tz**4), 20 * h / (2 * Tz**3)

    def f(t):
        s = min(max(t - t0, 0.0), Tz)
        return (z0 + a3 * s**3 + a4 * s**4 + a5 * s**5, 3 * a3 * s**2 + 4 * a4 * s**3 + 5 * a5 * s**4,
                6 * a3 * s + 12 * a4 * s**2 + 20 * a5 * s**3)

    return Tz, f


def clutch(t: float, q_c: float = 10.0, eps_c: float = 6.0) -> float:
    """s_c(t) = sin^q_c(pi t / (2 eps_c)) for t <= eps_c, else 1 (App. 9.1)."""
    if t <= 0:
        return 0.0
    return 1.0 if t > eps_c else math.sin(math.pi * t / (2 * eps_c)) ** q_c


def ackermann(A: np.ndarray, C: np.ndarray, poles) -> np.ndarray:
    """Observer gain L with eig(A - L C) = poles (single output), via Ackermann's formula.

    L = phi(A) O^{-1} e_n, solved with the observability matrix O (no inverse formed)."""
    n = A.shape[0]
    O = np.vstack([C @ np.linalg.matrix_power(A, i) for i in range(n)])
    coeffs = np.poly(poles)  # phi(lambda) = prod (lambda - p_i)
    phiA = sum(c * np.linalg.matrix_power(A, n - i) for i, c in enumerate(coeffs))
    en = np.zeros(n)
    en[-1] = 1.0
    return phiA @ np.linalg.solve(O, en)


def J_inverse(eta) -> np.ndarray:
    """J(eta)^-1 = blockdiag(J1^T, J2^-1) in closed form (spec 1.2)."""
    phi, th, psi = float(eta[3]), float(eta[4]), float(eta[5])
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th)
    out = np.zeros((6, 6))
    out[:3, :3] = np.array(rotation(phi, th, psi)).reshape(3, 3).T
    out[3:, 3:] = np.array([[1.0, 0.0, -st], [0.0, cf, sf * ct], [0.0, -sf, cf * ct]])
    return out


class GESO:
    """Generalized extended state observer (4.28)-(4.29) of order l, all 6 DOF."""

    def __init__(self, T: float, order: int = 4, poles=(0.02, 0.03, 0.04, 0.05, 0.06, 0.07),
                 last_block: str = "identity"):
        n = order + 2
        if len(poles) != n:
            raise ValueError(f"GESO of order {order} needs {n} poles")
        if last_block not in ("identity", "zero_as_printed"):
            raise ValueError("last_block must be 'identity' or 'zero_as_printed'")
        A = np.zeros((n, n))
        A[0, 1] = 1.0
        A[1, 0], A[1, 1], A[1, 2] = -1.0, 2.0, T * T
        for i in range(2, n - 1):
            A[i, i], A[i, i + 1] = 1.0, T
        A[n - 1, n - 1] = 1.0 if last_block == "identity" else 0.0
        self.A, self.T, self.order = A, T, order
        self.Bg = np.zeros(n)
        self.Bg[1] = T * T
        self.C = np.zeros(n)
        self.C[0] = 1.0
        self.L = ackermann(A, self.C, poles)
        self.kappa = np.zeros((n, 6))  # rows: states, columns: DOF

    def reset(self, eta0, eta1) -> None:
        self.kappa[:] = 0.0
        self.kappa[0], self.kappa[1] = eta0, eta1

    @property
    def q1(self) -> np.ndarray:
        """Estimate of J(eta(k+1)) M^-1 d(k)."""
        return self.kappa[2].copy()

    def update(self, gamma: np.ndarray, y: np.ndarray) -> None:
        """(4.29): kappa(k+1) = A kappa + B gamma + L (y - C kappa)."""
        innov = y - self.kappa[0]
        innov[3:] = (innov[3:] + math.pi) % (2 * math.pi) - math.pi  # angle outputs
        self.kappa = self.A @ self.kappa + np.outer(self.Bg, gamma) + np.outer(self.L, innov)


@dataclass
class ComputedTorquePD:
    """(4.18)-(4.19) with optional GESO; reference needed two samples ahead."""

    model: object
    T: float
    poles: tuple = (0.95, 0.95)
    geso: GESO | None = None
    clutch_q: float = 10.0
    clutch_eps: float = 6.0

    def __post_init__(self):
        self.KP, self.KD = pd_gains(self.T, *self.poles)
        self._k = 0

    def predict(self, eta, nu) -> np.ndarray:
        """(4.14): eta(k+1) = eta(k) + T J(eta(k)) nu(k)."""
        return eta + self.T * self.model.J(eta) @ nu

    def step(self, eta, nu, eta_d0, eta_d1, eta_d2) -> np.ndarray:
        T, KP, KD = self.T, self.KP, self.KD
        eta1 = self.predict(eta, nu)
        e0 = _wrap_err(eta - eta_d0)
        e1 = _wrap_err(eta1 - eta - (eta_d1 - eta_d0))
        ff = _wrap_err(eta_d2 - eta_d1) - _wrap_err(eta_d1 - eta_d0)
        gamma_bar = ff / T**2 - KP * e0 - KD / T * e1  # (4.19)
        gamma = gamma_bar
        if self.geso is not None:
            if self._k == 0:
                self.geso.reset(eta, eta1)
            gamma = gamma_bar - clutch(self._k * T, self.clutch_q, self.clutch_eps) * self.geso.q1
        M = self.model.M
        # (4.18): tau = g + (C + D) nu - M nu / T + M J^-1(eta(k+1)) (gamma + J(eta(k)) nu / T)
        tau = (self.model.g(eta) + self.model.cd(nu) - M @ nu / T
               + M @ (J_inverse(eta1) @ (gamma + self.model.J(eta) @ nu / T)))
        if self.geso is not None:
            self.geso.update(gamma, eta)
        self._k += 1
        return tau


def _wrap_err(e: np.ndarray) -> np.ndarray:
    e = np.array(e, float)
    e[3:] = (e[3:] + math.pi) % (2 * math.pi) - math.pi
    return e
