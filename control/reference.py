"""References for path following: the path p_d(sigma) and the speed profile u0.

A reference path returns p_d, p_d' and p_d'' at sigma as 3-tuples of floats
(the controller's hot path avoids small numpy arrays). Two kinds: the analytic
spiral (7.1) of the off-line scenario, and the planner's committed path
(B-spline or quintic), which grows while the vehicle follows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["SpiralPath", "PlannedPath", "SpeedProfile", "DerivedReference", "ShiftedReference"]


class SpiralPath:
    """(7.1): x_d = -R cos s, y_d = R sin s, z_d = c s (R = 50 m, c = 3 m/rad)."""

    final = False

    def __init__(self, radius: float = 50.0, pitch: float = 3.0, sigma_end: float = math.inf):
        self.radius, self.pitch, self._end = radius, pitch, sigma_end

    @property
    def sigma_range(self) -> tuple[float, float]:
        return 0.0, self._end

    def at(self, sigma: float):
        R, c = self.radius, self.pitch
        cs, ss = math.cos(sigma), math.sin(sigma)
        return (-R * cs, R * ss, c * sigma), (R * ss, R * cs, c), (R * cs, -R * ss, 0.0)


class PlannedPath:
    """Adapter for a planner ``Path`` (which may still be growing).

    ``final`` says the path ends at the mission's last way-point (the planner
    was finished), so the controller must come to rest there.
    """

    def __init__(self, path, final: bool = False):
        self.path = path
        self.final = final

    @property
    def sigma_range(self) -> tuple[float, float]:
        return self.path.sigma_range

    def at(self, sigma: float):
        d = self.path.at(sigma).tolist()
        return tuple(d[0]), tuple(d[1]), tuple(d[2])


class DerivedReference:
    """A reference made from ``base`` (delegates ``sigma_range``, ``final``; ``base_end`` is the
    base's end point); subclasses change ``at``."""

    def __init__(self, base):
        self.base = base

    @property
    def sigma_range(self):
        return self.base.sigma_range

    @property
    def final(self):
        return self.base.final

    @property
    def base_end(self):
        b = self.base
        return b.end_point if hasattr(b, "end_point") else b.at(b.sigma_range[1])[0]


class ShiftedReference(DerivedReference):
    """``base`` translated by ``shift`` (a 3-vector the owner may move slowly between control
    steps; p_d' and p_d'' are the base's). The executor's current lead (service/executor.py)."""

    def __init__(self, base):
        super().__init__(base)
        self.shift = (0.0, 0.0, 0.0)

    @property
    def end_point(self):
        e = self.base_end
        return tuple(e[k] + self.shift[k] for k in range(3))

    def at(self, sigma: float):
        p, t, a = self.base.at(sigma)
        o = self.shift
        return (p[0] + o[0], p[1] + o[1], p[2] + o[2]), t, a


@dataclass(frozen=True)
class SpeedProfile:
    """u0(t, d_e) = min(u0* (1 - u1* exp(-u2* t)) exp(-u3* d_e), u_max)   (5.170), (7.2) with t0 = 0.

    ``u_max`` is not in the dissertation: its profile peaks at u0* (d_e = 0), which is
    e^(u3* delta) = 1.25 times the held speed for its delta = 0.22 m, but e^5.6 times for a
    look-ahead of metres (a fin-steered vehicle, service/vehicle.py), where a vehicle a few
    metres inside delta would send the target off at many times its speed. Capped, the
    profile's derivatives are zero (the law sees a constant target speed)."""

    u0: float
    u1: float = 0.5
    u2: float = 2.0
    u3: float = 1.0
    u_max: float = math.inf

    def __post_init__(self):
        if not (self.u0 > 0 and 0 < self.u1 < 1 and self.u2 > 0 and self.u3 > 0 and self.u_max > 0):
            raise ValueError(f"speed profile needs u0* > 0, 0 < u1* < 1, u2*, u3*, u_max > 0: {self}")

    def __call__(self, t: float, d_e: float) -> tuple[float, float, float]:
        """(u0, du0/dt at fixed d_e, du0/dd_e at fixed t)."""
        e2 = math.exp(-self.u2 * t)
        e3 = math.exp(-self.u3 * d_e)
        u0 = self.u0 * (1.0 - self.u1 * e2) * e3
        if u0 > self.u_max:
            return self.u_max, 0.0, 0.0
        return u0, self.u0 * self.u1 * self.u2 * e2 * e3, -self.u3 * u0
