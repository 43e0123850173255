"""The body -> NED rotation J1 (3.2, FIX-1) and angle wrapping on scalars, for the controllers' hot paths.

vehicle_sim has its own (vectorised, and generated) forms; control/ does not
depend on vehicle_sim, and small numpy arrays would cost more than the law.
"""

from __future__ import annotations

from math import cos, pi, remainder, sin

__all__ = ["rotation", "wrap"]


def rotation(phi: float, theta: float, psi: float) -> tuple:
    """(j11, j12, j13, j21, j22, j23, j31, j32, j33) of J1(eta_2), row by row."""
    cf, sf, ct, st, cp, sp = cos(phi), sin(phi), cos(theta), sin(theta), cos(psi), sin(psi)
    return (cp * ct, sf * st * cp - sp * cf, sp * sf + st * cp * cf,
            sp * ct, cp * cf + sf * st * sp, st * sp * cf - cp * sf,
            -st, sf * ct, cf * ct)


def wrap(a: float) -> float:
    """An angle in [-pi, pi]."""
    return remainder(a, 2.0 * pi)
