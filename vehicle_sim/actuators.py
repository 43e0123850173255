"""Thruster and fin allocation: tau -> actuator commands with saturation -> achieved tau.

tau = B u with one column of B per actuator (from the preset). Allocation is
the unconstrained minimum-norm solution on the commanded DOFs, u = B_c^+ tau_c
(pseudo-inverse from an SVD, computed once), then each command is clipped to
its [min, max]; the achieved generalised force B u_sat is what the plant gets
(Fossen 2021, ch. 11). Commands are also given normalised to [-1, 1] for a
thruster-output interface.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .params import Actuator, VehicleParams

__all__ = ["Allocation", "AllocationResult"]

UNDERACTUATED_DOFS = (0, 3, 4, 5)  # surge force, roll/pitch/yaw moments (3.46)


@dataclass(frozen=True)
class AllocationResult:
    command: np.ndarray  # saturated commands, actuator units
    normalised: np.ndarray  # in [-1, 1]: command / max (>= 0) or / -min (< 0)
    saturated: np.ndarray  # bool per actuator
    tau: np.ndarray  # achieved generalised force (6,)

    @property
    def any_saturated(self) -> bool:
        return bool(self.saturated.any())


class Allocation:
    def __init__(self, actuators: Sequence[Actuator], dofs: Sequence[int] = UNDERACTUATED_DOFS):
        if not actuators:
            raise ValueError("no actuators")
        self.actuators = tuple(actuators)
        self.names = [a.name for a in actuators]
        self.B = np.array([a.column for a in actuators], float).T  # (6, n)
        self.dofs = tuple(dofs)
        Bc = self.B[list(self.dofs)]
        if np.linalg.matrix_rank(Bc) < len(self.dofs):
            raise ValueError(f"actuators {self.names} cannot produce every commanded DOF {self.dofs}")
        self._pinv = np.linalg.pinv(Bc)
        self.lo = np.array([a.min for a in actuators], float)
        self.hi = np.array([a.max for a in actuators], float)

    @classmethod
    def from_params(cls, params: VehicleParams, name: str = "underactuated") -> "Allocation":
        if name not in params.actuators:
            raise ValueError(f"preset {params.name} has no actuator set {name!r}; it has {sorted(params.actuators)}")
        dofs = UNDERACTUATED_DOFS if name == "underactuated" else tuple(range(6))
        return cls(params.actuators[name], dofs)

    @classmethod
    def ideal(cls, dofs: Sequence[int] = UNDERACTUATED_DOFS) -> "Allocation":
        """Unlimited generalised-force actuators on ``dofs`` (the dissertation's assumption)."""
        acts = [Actuator(f"tau_{i}", tuple(float(i == j) for j in range(6)), "N or N m", -np.inf, np.inf) for i in dofs]
        return cls(acts, dofs)

    def allocate(self, tau) -> AllocationResult:
        tau = np.asarray(tau, float)
        if tau.shape != (6,) or not np.all(np.isfinite(tau)):
            raise ValueError(f"tau must be 6 finite numbers, got {tau!r}")
        u = self._pinv @ tau[list(self.dofs)]
        sat = np.clip(u, self.lo, self.hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            norm = np.where(sat >= 0, sat / self.hi, -sat / self.lo)
        norm = np.nan_to_num(norm)
        return AllocationResult(sat, norm, (u < self.lo) | (u > self.hi), self.B @ sat)

    def forces(self, command) -> np.ndarray:
        """Generalised force from (already limited) actuator commands."""
        c = np.clip(np.asarray(command, float), self.lo, self.hi)
        return self.B @ c
