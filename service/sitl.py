"""In-process software-in-the-loop backend: the vehicle_sim model behind actuators.

Backend interface (kept small so the Zenoh backends can follow): ``read_state()``
-> (eta, nu), ``apply(tau)`` -> the allocation result (saturated commands and
the generalised force actually applied), ``advance(dt)`` integrates the plant
(SITL only; a real vehicle's time just passes).
"""

from __future__ import annotations

import math

import numpy as np

from ..vehicle_sim import Allocation, Simulator, load_preset
from ..vehicle_sim.environment import u_on_disturbance

__all__ = ["SitlBackend"]


class SitlBackend:
    def __init__(self, preset: str = "torpedo-2.3m", integrator: str = "rk4", plant_step: float = 0.005,
                 disturbance: str = "none", current=(0.0, 0.0, 0.0), start=(0.0, 0.0, 0.5, 0.0), seed: int = 0):
        self.params = load_preset(preset)
        self.alloc = Allocation.from_params(self.params)
        dist = None
        if disturbance == "u-on":
            dist = u_on_disturbance()
        x, y, z, psi = start
        # the vehicle starts at rest in the water, i.e. drifting with the current (nu is over ground)
        c, s = math.cos(psi), math.sin(psi)
        cn, ce, cd = (float(v) for v in current)
        nu0 = [c * cn + s * ce, -s * cn + c * ce, cd, 0.0, 0.0, 0.0]
        self.sim = Simulator(self.params, integrator, dist, current, eta0=[x, y, z, 0.0, 0.0, psi], nu0=nu0)
        self.plant_step = plant_step
        self.last = self.alloc.allocate(np.zeros(6))

    @property
    def time(self) -> float:
        return self.sim.t

    def read_state(self):
        return self.sim.eta, self.sim.nu

    def apply(self, tau):
        self.last = self.alloc.allocate(np.asarray(tau, float))
        return self.last

    def shift_origin(self, shift) -> None:
        """The local frame's origin moved: the same vehicle at ``eta[:3] + shift``."""
        eta = self.sim.eta
        eta[:3] += np.asarray(shift, float)
        self.sim.reset(eta, self.sim.nu, self.sim.t)

    def advance(self, dt: float) -> None:
        n = max(1, math.ceil(dt / self.plant_step - 1e-9))
        tau = self.last.tau
        for _ in range(n):
            self.sim.step(tau, dt / n)
