"""What the mission stage needs to know of the vehicle: top speed and minimum turn radius.

Both are derived from the preset's lumped torpedo parameters (3.49) and its
actuator limits, so another preset gets its own figures:

* **Top speed** the propeller can hold: d1 u + d_u u^2 = 0.8 X_max (a 20 %
  thrust reserve for the controller's transients).
* **Minimum turn radius** at the held speed U. In a steady turn (r = U / R) the
  sway equation of (3.49) with v_dot = 0 reads m1 U r + d2 v + d_v |v| v = 0:
  the Munk/centripetal term is balanced by the hull's side force, so the
  vehicle side-slips with v. The controller keeps the path only while the
  side-slip angle stays moderate; with beta_max = 12 deg (|v| = U tan beta_max)
  R_min = m1 U^2 / (d2 |v| + d_v v^2), never below two vehicle lengths.
* **In a current** c the path is fixed to the ground while the vehicle turns in
  the water: where the current follows, the ground speed is U + c and the same
  ground curvature needs (U + c)^2 / U^2 times the water-relative curvature. The
  radius is sized for ``mission.design_current`` (default 0.3 m/s, an ordinary
  tidal current): R = R_min,water ((U + c) / U)^2. Measured: the 60 x 10 m
  lawnmower and random 3-D sets in 0.3 m/s from four directions with the U-ON
  disturbances complete with R = 13 m at U = 0.63 m/s and fault repeatedly with
  the still-water 6 m.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["max_speed", "turn_radius", "tau_limits", "BETA_MAX_DEG", "THRUST_RESERVE"]

BETA_MAX_DEG = 12.0
THRUST_RESERVE = 0.8


def max_speed(params) -> float:
    L = params.lumped()
    from ..vehicle_sim import Allocation

    # the largest surge force the actuator set delivers (propeller models at their nominal speed)
    x_max = float(Allocation.from_params(params).allocate(np.array([1e6, 0.0, 0.0, 0.0, 0.0, 0.0])).tau[0])
    T = THRUST_RESERVE * x_max
    a, b = L["d_u"], L["d1"]
    if T <= 0:
        return 0.0
    return (-b + math.sqrt(b * b + 4 * a * T)) / (2 * a) if a > 0 else T / b


def turn_radius(params, speed: float, current: float = 0.0) -> float:
    L = params.lumped()
    v = speed * math.tan(math.radians(BETA_MAX_DEG))
    side = L["d2"] * v + L["d_v"] * v * v
    still = max(L["m1"] * speed * speed / side, 2.0 * params.length)
    return still * ((speed + current) / speed) ** 2


def tau_limits(params, actuator_set: str = "underactuated"):
    """Per-DOF (lo, hi) of tau from actuators that each act on one DOF (unit columns); ValueError otherwise."""
    lo, hi = np.zeros(6), np.zeros(6)
    for a in params.actuators.get(actuator_set, ()):
        col = np.asarray(getattr(a, "column", ()), float)
        nz = np.flatnonzero(col)
        if len(nz) != 1 or col[nz[0]] != 1.0:
            raise ValueError(f"{params.name}: actuator {a.name} is not a pure generalised force; "
                             "tau limits need an allocation-aware bound")
        lo[nz[0]] += a.min
        hi[nz[0]] += a.max
    return lo, hi
