"""Disturbances tau_d(t) (3.47) and the ocean current, as in chapter 7 / App. 9.

A disturbance is a sum of terms per DOF: amplitude * sin(omega t + phase) or a
constant, each switched on at its own start time (read literally:
1[t >= t_start] * signal(t), spec A22). Units: N for DOF 1-3, N m for 4-6.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

__all__ = ["Term", "Disturbance", "u_off_disturbance", "u_on_disturbance", "f_geso_disturbance"]

DOF = {"surge": 0, "sway": 1, "heave": 2, "roll": 3, "pitch": 4, "yaw": 5}


@dataclass(frozen=True)
class Term:
    dof: int  # 0..5
    amplitude: float
    omega: float = 0.0  # rad/s; 0 with phase pi/2 gives a constant
    phase: float = 0.0  # rad; cos is phase pi/2
    start: float = 0.0  # s

    def __post_init__(self):
        if self.dof not in range(6):
            raise ValueError(f"disturbance dof must be 0..5, got {self.dof}")
        for nm in ("amplitude", "omega", "phase", "start"):
            if not math.isfinite(getattr(self, nm)):
                raise ValueError(f"disturbance {nm} must be finite")

    @staticmethod
    def constant(dof: int, value: float, start: float = 0.0) -> "Term":
        return Term(dof, value, 0.0, math.pi / 2, start)


@dataclass(frozen=True)
class Disturbance:
    terms: tuple[Term, ...] = field(default_factory=tuple)

    def __call__(self, t: float) -> list[float]:
        out = [0.0] * 6
        for k in self.terms:
            if t >= k.start:
                out[k.dof] += k.amplitude * math.sin(k.omega * t + k.phase)
        return out

    def scaled(self, factors) -> "Disturbance":
        """Every term's amplitude times factors[dof] (e.g. to carry a disturbance to another vehicle)."""
        return Disturbance(tuple(replace(k, amplitude=k.amplitude * float(factors[k.dof])) for k in self.terms))

    def bound(self) -> list[float]:
        """|tau_d,i(t)| <= bound_i (3.48)."""
        out = [0.0] * 6
        for k in self.terms:
            out[k.dof] += abs(k.amplitude)
        return out


def u_off_disturbance() -> Disturbance:
    """Section 7.1.1: every DOF perturbed by sin(t) from t = 0."""
    return Disturbance(tuple(Term(i, 1.0, 1.0) for i in range(6)))


def u_on_disturbance(start: float = 100.0) -> Disturbance:
    """Section 7.1.2, from t = 100 s: sin(0.5 t) on X and Y, 2 N on Z, cos(0.1 t) on N."""
    return Disturbance((Term(0, 1.0, 0.5, 0.0, start), Term(1, 1.0, 0.5, 0.0, start),
                        Term.constant(2, 2.0, start), Term(5, 1.0, 0.1, math.pi / 2, start)))


def f_geso_disturbance(start: float = 300.0) -> Disturbance:
    """App. 9.1.2: 10 sin(2 pi 0.01 t) on surge and yaw from t = 300 s (the t is missing in print)."""
    w = 2 * math.pi * 0.01
    return Disturbance((Term(0, 10.0, w, 0.0, start), Term(5, 10.0, w, 0.0, start)))
