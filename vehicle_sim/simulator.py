"""Simulator objects: one vehicle (`Simulator`) or many at once (`BatchSimulator`).

State (eta, nu, t) with eta = (x, y, z, phi, theta, psi), nu = (u, v, w, p, q, r).
``step(tau, dt)`` holds tau over the step (zero-order hold), integrates with the
chosen fixed-step scheme and wraps phi and psi to [-pi, pi]. The Euler-angle
kinematics (3.3) is singular at theta = +-90 deg (the dissertation assumes
|theta| < 90 deg, (5.152)); a step that reaches |theta| > theta_limit (85 deg
by default) raises SimulationError instead of producing garbage.
Deterministic: the same inputs give the same outputs bit for bit.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .environment import Disturbance
from .integrators import INTEGRATORS
from .kernel import make_rhs
from .params import VehicleParams

__all__ = ["SimulationError", "Simulator", "BatchSimulator"]

TWO_PI = 2.0 * math.pi


class SimulationError(RuntimeError):
    pass


def _integrator(name: str):
    try:
        return INTEGRATORS[name]
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}; choose one of {sorted(INTEGRATORS)}") from None


class Simulator:
    def __init__(self, params: VehicleParams, integrator: str = "rk4", disturbance: Disturbance | None = None,
                 current_ned=(0.0, 0.0, 0.0), eta0=None, nu0=None, t0: float = 0.0,
                 theta_limit: float = math.radians(85.0)):
        self.params = params
        self.integrator = integrator
        self._step = _integrator(integrator)
        self.disturbance = disturbance
        self.current_ned = tuple(float(c) for c in current_ned)
        if len(self.current_ned) != 3 or not all(map(math.isfinite, self.current_ned)):
            raise ValueError(f"current must be 3 finite numbers (NED m/s), got {current_ned!r}")
        self._with_current = any(self.current_ned)
        self._rhs = make_rhs(params, self._with_current)
        self.theta_limit = theta_limit
        self.reset(eta0, nu0, t0)

    def reset(self, eta0=None, nu0=None, t0: float = 0.0) -> None:
        eta = np.zeros(6) if eta0 is None else np.asarray(eta0, float)
        nu = np.zeros(6) if nu0 is None else np.asarray(nu0, float)
        if eta.shape != (6,) or nu.shape != (6,) or not (np.all(np.isfinite(eta)) and np.all(np.isfinite(nu))):
            raise ValueError("eta0 and nu0 must be 6 finite numbers each")
        self._x = tuple(eta.tolist() + nu.tolist())
        self.t = float(t0)

    @property
    def eta(self) -> np.ndarray:
        return np.array(self._x[:6])

    @property
    def nu(self) -> np.ndarray:
        return np.array(self._x[6:])

    @property
    def state(self) -> np.ndarray:
        return np.array(self._x)

    def _deriv(self, tau: tuple) -> Callable:
        rhs, dist, cur = self._rhs, self.disturbance, self.current_ned if self._with_current else ()
        if dist is None:
            args = tau + cur
            return lambda t, x: rhs(*x, *args)
        return lambda t, x: rhs(*x, *[a + b for a, b in zip(tau, dist(t))], *cur)

    def step(self, tau, dt: float) -> np.ndarray:
        """Advance by dt with tau held; returns the new 12-state."""
        tau = tuple(float(v) for v in tau)
        if len(tau) != 6 or not all(map(math.isfinite, tau)):
            raise ValueError(f"tau must be 6 finite numbers, got {tau!r}")
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        self._advance(self._deriv(tau), dt, 1)
        return self.state

    def _advance(self, f, dt: float, n: int, out: list | None = None) -> None:
        x, t, step, lim = self._x, self.t, self._step, self.theta_limit
        for k in range(n):
            x = step(f, t, x, dt)
            t = self.t + (k + 1) * dt
            th = x[4]
            if not abs(th) < lim:  # also catches NaN
                self._x, self.t = x, t
                raise SimulationError(f"t={t:.3f} s: |theta| = {abs(th):.3f} rad exceeds the Euler-angle limit "
                                      f"{lim:.3f} rad (J2 of (3.3) is singular at 90 deg)")
            x = (x[0], x[1], x[2], math.remainder(x[3], TWO_PI), th, math.remainder(x[5], TWO_PI)) + x[6:]
            if out is not None:
                out.append(x)
        self._x, self.t = x, t

    def run(self, tau, dt: float, n: int) -> np.ndarray:
        """n steps with constant tau (the fast path); returns the (n+1, 12) trajectory."""
        tau = tuple(float(v) for v in tau)
        if len(tau) != 6 or not all(map(math.isfinite, tau)):
            raise ValueError(f"tau must be 6 finite numbers, got {tau!r}")
        out = [self._x]
        self._advance(self._deriv(tau), dt, n, out)
        return np.array(out)


class BatchSimulator:
    """N vehicles stepped together (e.g. Monte-Carlo over disturbances).

    State is a (12, N) array; tau is (6,) or (6, N); the disturbance, if any,
    is a callable t -> (6,) or (6, N). Same equations as `Simulator` (the
    generated kernel on numpy arrays).
    """

    def __init__(self, params: VehicleParams, n: int, integrator: str = "rk4",
                 disturbance: Callable | None = None, current_ned=(0.0, 0.0, 0.0), x0=None, t0: float = 0.0):
        self.n = int(n)
        self._step = _integrator(integrator)
        self.disturbance = disturbance
        self.current_ned = tuple(float(c) for c in current_ned)
        self._with_current = any(self.current_ned)
        self._rhs = make_rhs(params, self._with_current, batch=True)
        x = np.zeros((12, self.n)) if x0 is None else np.broadcast_to(np.asarray(x0, float).reshape(12, -1), (12, self.n))
        self.x = np.array(x, float)
        self.t = float(t0)

    def step(self, tau, dt: float) -> np.ndarray:
        tau = np.broadcast_to(np.asarray(tau, float).reshape(6, -1), (6, self.n))
        rhs, dist = self._rhs, self.disturbance
        cur = self.current_ned if self._with_current else ()

        def f(t, x):
            force = tau if dist is None else tau + np.asarray(dist(t), float).reshape(6, -1)
            return rhs(*x, *force, *cur)

        x = self._step(f, self.t, tuple(self.x), dt)
        self.x = np.array(x)
        self.x[3] = np.remainder(self.x[3] + math.pi, TWO_PI) - math.pi
        self.x[5] = np.remainder(self.x[5] + math.pi, TWO_PI) - math.pi
        self.t += dt
        return self.x
