"""Simulator objects: one vehicle (`Simulator`) or many at once (`BatchSimulator`).

State (eta, nu, t) with eta = (x, y, z, phi, theta, psi), nu = (u, v, w, p, q, r).
``step(tau, dt)`` holds tau over the step (zero-order hold), integrates with the
chosen fixed-step scheme and wraps phi and psi to [-pi, pi]. The Euler-angle
kinematics (3.3) is singular at theta = +-90 deg (the dissertation assumes
|theta| < 90 deg, (5.152)); a step that reaches |theta| > theta_limit (85 deg
by default) raises SimulationError instead of producing garbage.
Deterministic: the same inputs give the same outputs bit for bit.

With ``actuators="<set>"`` the simulator also carries the actuator states of
that preset set (vehicle_sim.actuators): ``step_commands(command, dt)`` holds
the commands (rpm, rad, normalised setpoints) over the step, and the actuator
lags are integrated with the body by the same scheme; the actuators' forces are
computed from their states and the relative velocity at every stage. ``step(tau)``
then adds tau to the actuator forces, the last commands held.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .environment import Disturbance
from .integrators import ARRAY_INTEGRATORS, INTEGRATORS
from .actuators import ActuatorSet
from .kernel import make_batch_rhs, make_rhs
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
                 theta_limit: float = math.radians(85.0), actuators: str | None = None, actuator0=None):
        self.params = params
        self.actuators = None if actuators is None else ActuatorSet.from_params(params, actuators)
        self.integrator = integrator
        self._step = _integrator(integrator)
        self.disturbance = disturbance
        self.current_ned = tuple(float(c) for c in current_ned)
        if len(self.current_ned) != 3 or not all(map(math.isfinite, self.current_ned)):
            raise ValueError(f"current must be 3 finite numbers (NED m/s), got {current_ned!r}")
        self._with_current = any(self.current_ned)
        self._rhs = make_rhs(params, self._with_current)
        if self.actuators is not None:
            self._act = self.actuators.make_force_fn()
        self.theta_limit = theta_limit
        self.reset(eta0, nu0, t0, actuator0)

    def reset(self, eta0=None, nu0=None, t0: float = 0.0, actuator0=None) -> None:
        """actuator0: initial actuator states (settled: the commands equal them); zeros by default."""
        eta = np.zeros(6) if eta0 is None else np.asarray(eta0, float)
        nu = np.zeros(6) if nu0 is None else np.asarray(nu0, float)
        if eta.shape != (6,) or nu.shape != (6,) or not (np.all(np.isfinite(eta)) and np.all(np.isfinite(nu))):
            raise ValueError("eta0 and nu0 must be 6 finite numbers each")
        self._x = tuple(eta.tolist() + nu.tolist())
        if self.actuators is not None:
            a0 = self._check_command(np.zeros(self.actuators.n) if actuator0 is None else actuator0)
            self.command = a0
            self._x += a0
        self.t = float(t0)

    def _check_command(self, command) -> tuple:
        c = np.asarray(command, float)
        if c.shape != (self.actuators.n,) or not np.all(np.isfinite(c)):
            raise ValueError(f"actuator command must be {self.actuators.n} finite numbers "
                             f"({', '.join(f'{n} [{u}]' for n, u in zip(self.actuators.names, self.actuators.units))}), got {command!r}")
        return tuple(self.actuators.clip(c).tolist())

    @property
    def actuator_state(self) -> np.ndarray:
        """Actual actuator states (after their dynamics), in the set's units; empty without actuators."""
        return np.array(self._x[12:])

    @property
    def eta(self) -> np.ndarray:
        return np.array(self._x[:6])

    @property
    def nu(self) -> np.ndarray:
        return np.array(self._x[6:12])

    @property
    def state(self) -> np.ndarray:
        return np.array(self._x[:12])

    def _deriv(self, tau: tuple) -> Callable:
        rhs, dist, cur = self._rhs, self.disturbance, self.current_ned if self._with_current else ()
        if self.actuators is not None:
            return self._deriv_actuated(tau)
        if dist is None:
            args = tau + cur
            return lambda t, x: rhs(*x, *args)
        return lambda t, x: rhs(*x, *[a + b for a, b in zip(tau, dist(t))], *cur)

    def _fast_actuated(self):
        """Generated f(*state, *tau, *commands): kernel + actuator forces + lags in one call (no current, no
        disturbance: the common case)."""
        if getattr(self, "_fa", None) is None:
            A = self.actuators
            n = A.n
            st = ", ".join(f"s{k}" for k in range(n))
            cs = ", ".join(f"c{k}" for k in range(n))
            lags = []
            for k in range(n):
                T, rate = float(A.tc[k]), float(A.rate[k])
                e = "0.0" if T == 0 else f"(c{k} - s{k}) * {1.0 / T!r}"
                if T and math.isfinite(rate):
                    e = f"min(max({e}, {-rate!r}), {rate!r})"
                lags.append(e)
            src = (f"def fa(x, y, z, phi, th, psi, u, v, w, p, q, r, {st}, X, Y, Z, K, M, N, {cs}):\n"
                   f"    a0, a1, a2, a3, a4, a5 = act(u, v, w, {st})\n"
                   f"    return rhs(x, y, z, phi, th, psi, u, v, w, p, q, r, X + a0, Y + a1, Z + a2, K + a3, M + a4, "
                   f"N + a5) + ({', '.join(lags)},)\n")
            ns = {"act": self._act, "rhs": self._rhs, "min": min, "max": max}
            exec(compile(src, "<vehicle_sim.simulator actuated>", "exec"), ns)
            self._fa = ns["fa"]
        return self._fa

    def _deriv_actuated(self, tau: tuple) -> Callable:
        rhs, act, dist = self._rhs, self._act, self.disturbance
        cur = self.current_ned if self._with_current else ()
        A = self.actuators
        if dist is None and not cur:
            fa, args = self._fast_actuated(), tuple(tau) + tuple(self.command)
            return lambda t, x: fa(*x, *args)
        # first-order lags (c - x) / T, rate-limited; actuators without dynamics follow the command (x_dot = 0)
        lags = []
        for k in range(A.n):
            T, rate = float(A.tc[k]), float(A.rate[k])
            lags.append((self.command[k], 1.0 / T if T > 0 else 0.0, rate))
        has_rate = any(math.isfinite(r) for _, _, r in lags)
        cvn, cve, cvd = self.current_ned

        def f(t, x):
            s = x[12:]
            if cur:  # relative velocity: nu - J1^T v_c
                cf, sf, ct, st = math.cos(x[3]), math.sin(x[3]), math.cos(x[4]), math.sin(x[4])
                cp, sp = math.cos(x[5]), math.sin(x[5])
                ur = x[6] - (cp * ct * cvn + sp * ct * cve - st * cvd)
                vr = x[7] - ((sf * st * cp - sp * cf) * cvn + (cp * cf + sf * st * sp) * cve + sf * ct * cvd)
                wr = x[8] - ((sp * sf + st * cp * cf) * cvn + (st * sp * cf - cp * sf) * cve + cf * ct * cvd)
                F = act(ur, vr, wr, *s)
            else:
                F = act(x[6], x[7], x[8], *s)
            if dist is None:
                force = [a + b for a, b in zip(tau, F)]
            else:
                force = [a + b + c for a, b, c in zip(tau, F, dist(t))]
            if has_rate:
                sd = tuple(min(max((c - xs) * it, -rt), rt) for (c, it, rt), xs in zip(lags, s))
            else:
                sd = tuple((c - xs) * it for (c, it, _), xs in zip(lags, s))
            return rhs(*x[:12], *force, *cur) + sd
        return f

    def step_commands(self, command, dt: float, tau=(0.0,) * 6) -> np.ndarray:
        """Advance by dt with the actuator commands (and an extra tau) held; returns the new 12-state."""
        if self.actuators is None:
            raise ValueError("this simulator has no actuator models: Simulator(..., actuators='<set>')")
        self.command = self._check_command(command)
        self._x = self._x[:12] + tuple(c if T == 0 else xs for c, T, xs in zip(self.command, self.actuators.tc, self._x[12:]))
        return self.step(tau, dt)

    def run_commands(self, command, dt: float, n: int, tau=(0.0,) * 6) -> np.ndarray:
        """n steps with constant commands; returns the (n+1, 12 + n_actuators) trajectory."""
        if self.actuators is None:
            raise ValueError("this simulator has no actuator models: Simulator(..., actuators='<set>')")
        self.command = self._check_command(command)
        self._x = self._x[:12] + tuple(c if T == 0 else xs for c, T, xs in zip(self.command, self.actuators.tc, self._x[12:]))
        tau = tuple(float(v) for v in tau)
        out = [self._x]
        self._advance(self._deriv(tau), dt, n, out)
        return np.array(out)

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
    matrix form on stacked arrays, ``kernel.make_batch_rhs``).
    """

    def __init__(self, params: VehicleParams, n: int, integrator: str = "rk4",
                 disturbance: Callable | None = None, current_ned=(0.0, 0.0, 0.0), x0=None, t0: float = 0.0):
        self.n = int(n)
        _integrator(integrator)
        self._step = ARRAY_INTEGRATORS[integrator]
        self.disturbance = disturbance
        self.current_ned = tuple(float(c) for c in current_ned)
        self._with_current = any(self.current_ned)
        self._rhs = make_batch_rhs(params, self._with_current)
        x = np.zeros((12, self.n)) if x0 is None else np.broadcast_to(np.asarray(x0, float).reshape(12, -1), (12, self.n))
        self.x = np.array(x, float)
        self.t = float(t0)

    def step(self, tau, dt: float) -> np.ndarray:
        tau = np.broadcast_to(np.asarray(tau, float).reshape(6, -1), (6, self.n))
        rhs, dist = self._rhs, self.disturbance
        cur = self.current_ned if self._with_current else ()

        cur = cur or None

        def f(t, x):
            force = tau if dist is None else tau + np.asarray(dist(t), float).reshape(6, -1)
            return rhs(x, force, cur)

        self.x = self._step(f, self.t, self.x, dt)
        self.x[3] = np.remainder(self.x[3] + math.pi, TWO_PI) - math.pi
        self.x[5] = np.remainder(self.x[5] + math.pi, TWO_PI) - math.pi
        self.t += dt
        return self.x
