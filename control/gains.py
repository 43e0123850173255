"""The gain policy for a fixed control rate (next to the sampled-data check, ``sampled.py``).

k3 = "auto": the dissertation's 580 on every axis (section 7.1.2), lowered by the
sampled-data check only where the rate requires it. Explicit k3 (and every
other gain) are checked as given; an inadmissible set raises GainError with
the per-loop report. The speed is the surge speed to *hold*: (5.170) scales u0*
by exp(-u3* d_e) and the law holds d_e at delta, so u0* = speed exp(u3* delta).
"""

from __future__ import annotations

import math
from dataclasses import replace

from .backstepping import UnderactuatedGains
from .sampled import admissible_gains, check

__all__ = ["GainError", "gains_for_rate", "u0_for_speed", "holding"]


class GainError(ValueError):
    pass


def u0_for_speed(speed: float, gains: UnderactuatedGains) -> float:
    """u0* of (5.170) that makes the vehicle hold ``speed`` in steady state (d_e = delta)."""
    return speed * math.exp(gains.speed.u3 * gains.delta)


TARGET_SPEED_MAX = 1.25  # x the held speed: above the dissertation's own peak, e^0.22 = 1.246 (SpeedProfile)


def holding(gains: UnderactuatedGains, speed: float) -> UnderactuatedGains:
    """``gains`` with the speed profile set to hold ``speed`` (its transient and u3* kept), the
    target's speed capped at TARGET_SPEED_MAX times it."""
    return replace(gains, speed=replace(gains.speed, u0=u0_for_speed(speed, gains), u_max=TARGET_SPEED_MAX * speed))


def gains_for_rate(lumped: dict, rate_hz: float, *, speed: float, delta: float, k1: float, c_u: float, k2, k3,
                   disturbance_bound, roll: str = "actuated") -> tuple[UnderactuatedGains, str]:
    """The section 7.1.2 gains with the given overrides, admissible at ``rate_hz``; and the report."""
    base = UnderactuatedGains.u_on()
    auto = k3 == "auto"
    g = replace(base, delta=delta, k1=k1, c_u=c_u, K2=tuple(k2), K3=base.K3 if auto else tuple(float(k) for k in k3))
    g = holding(g, speed)
    rep = check(g, lumped, rate_hz, disturbance_bound, roll)
    if rep.admissible:
        return g, rep.explain()
    if not auto:
        raise GainError("the configured gains are not admissible at the control rate "
                        "(set control.k3 = \"auto\" or lower them):\n" + rep.explain())
    try:
        g2, rep2 = admissible_gains(g, lumped, rate_hz, disturbance_bound, roll)
    except ValueError as e:
        raise GainError(f"control rate {rate_hz:g} Hz: {e}") from None
    lowered = [f"  {a.name}: {a.gain:g} lowered to {b.gain:.4g} for {rate_hz:g} Hz (as printed it would give "
               f"h k_eff/m = {a.ratio:.3g})" for a, b in zip(rep.loops, rep2.loops) if a.gain != b.gain]
    return g2, "\n".join([f"k3 = auto: the dissertation's gains, lowered for {rate_hz:g} Hz where needed:", *lowered,
                          rep2.explain()])
