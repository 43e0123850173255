"""In-process software-in-the-loop backend: the vehicle_sim model behind the actuators.

Implements ``backend.Backend``: ``read()`` gives the simulator's state (exact,
or through a navigation model: rate, latency, noise, fix jumps), ``apply()``
holds the tick's command and ``advance(dt)`` integrates the plant with it: for a
preset with actuator models (REMUS 100: fins and a propeller) the per-actuator
commands (rad, rpm) through the actuators' dynamics, lift at the flow speed and
thrust from the advance number; for unit-column actuators (the dissertation's
torpedo) the achieved tau of the service's allocation. The vehicle starts at rest in the
water, i.e. drifting with the current (nu is over ground).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..vehicle_sim import Simulator
from ..vehicle_sim.environment import u_on_disturbance
from .backend import ActuatorCommand, NavState

__all__ = ["SitlBackend", "u_on_for", "inertia_ratio"]


def inertia_ratio(params) -> np.ndarray:
    """Per DOF, this vehicle's lumped inertia m_i over the dissertation's torpedo's."""
    from ..vehicle_sim import load_preset

    ref, own = load_preset("torpedo-2.3m").lumped(), params.lumped()
    return np.array([own[f"m{i}"] / ref[f"m{i}"] for i in range(1, 7)])


def u_on_for(params):
    """The U-ON disturbances (section 7.1.2) carried to this vehicle with the same accelerations
    (scaled by ``inertia_ratio``; identity for torpedo-2.3m; for remus100 the 1 N m yaw term becomes
    0.056 N m, against fins that make 1.6)."""
    return u_on_disturbance().scaled(inertia_ratio(params))


class SitlBackend:
    def __init__(self, params, integrator: str = "rk4", plant_step: float = 0.005, disturbance: str = "none",
                 current=(0.0, 0.0, 0.0), start=(0.0, 0.0, 0.5, 0.0), nav=None):
        self.params = params
        dist = u_on_for(params) if disturbance == "u-on" else None
        x, y, z, psi = start
        c, s = math.cos(psi), math.sin(psi)
        cn, ce, cd = (float(v) for v in current)
        nu0 = [c * cn + s * ce, -s * cn + c * ce, cd, 0.0, 0.0, 0.0]
        acts = params.actuators.get("underactuated", ())
        self.models = any(getattr(a, "kind", "column") != "column" for a in acts)
        self.sim = Simulator(params, integrator, dist, current, eta0=[x, y, z, 0.0, 0.0, psi], nu0=nu0,
                             actuators="underactuated" if self.models else None)
        self.plant_step = plant_step
        self.tau = (0.0,) * 6
        self.command = np.zeros(len(acts)) if self.models else None
        self.nav = nav  # vehicle_sim.navigation.NavModel, or None for the exact state
        self._last: NavState | None = None

    def read(self) -> NavState:
        t, eta, nu = self.sim.t, self.sim.eta, self.sim.nu
        if self.nav is None:
            return NavState(t, eta, nu)
        sample = self.nav.sample(t, eta, nu)
        if sample is not None:
            self._last = NavState(sample.t, np.asarray(sample.eta, float), np.asarray(sample.nu, float),
                                  fix=bool(sample.fix))
        if self._last is None:
            return NavState(t, eta, nu, 0.0, False)
        last = self._last
        return NavState(last.t, last.eta, last.nu, t - last.t, True, last.fix and sample is not None)

    def truth(self) -> tuple[np.ndarray, np.ndarray]:
        """The simulator's exact state (for metrics and tests; a real vehicle has none)."""
        return self.sim.eta, self.sim.nu

    def apply(self, command: ActuatorCommand) -> None:
        self.tau = tuple(float(v) for v in command.tau)
        if self.models:
            self.command = np.asarray(command.command, float)

    def advance(self, dt: float) -> None:
        n = max(1, math.ceil(dt / self.plant_step - 1e-9))
        if self.models:
            self.sim.step_commands(self.command, dt / n)  # holds the command for the remaining sub-steps
            for _ in range(n - 1):
                self.sim.step((0.0,) * 6, dt / n)
            return
        for _ in range(n):
            self.sim.step(self.tau, dt / n)

    def shift_origin(self, shift) -> None:
        """The local frame's origin moved: the same vehicle at ``eta[:3] + shift``."""
        eta = self.sim.eta
        eta[:3] += np.asarray(shift, float)
        self.sim.reset(eta, self.sim.nu, self.sim.t, self.sim.actuator_state if self.models else None)
        if self.nav is not None:  # what the navigation system has measured moves with the frame
            self.nav.shift(shift)
            if self._last is not None:
                last = self._last
                self._last = replace(last, eta=np.concatenate([last.eta[:3] + np.asarray(shift, float), last.eta[3:]]))

    def close(self) -> None:
        self.tau = (0.0,) * 6
        if self.models:
            self.command = np.zeros_like(self.command)
