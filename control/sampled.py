"""Sampled-data admissibility of the backstepping gains (spec 6.5, VALIDATED-FIX 4).

The dissertation's gains come from continuous-time simulation. Run at a fixed
rate 1/h with zero-order hold, each rate loop m dv~/dt ~ -k_eff v~ becomes the
discrete map v~(k+1) = (1 - h k_eff / m) v~(k): stable iff h k_eff / m < 2 and
free of sign-alternating ringing iff h k_eff / m <= 1. The effective gain adds
the damping and the linear gain of the robust tanh term near zero,
sum_i g_ji^2 theta4_i^2 / eps_ji with the bound estimate at its ceiling
varpi_M + eps (VALIDATED-FIX 2), counted for the unit entries of G (the b_ji
terms vanish when the vehicle points at the target).

With passive roll (no roll actuator, ``roll="passive"``) the law has no roll loop and
the roll check is left out: roll is the plant's own restoring mode.

``check`` reports every loop; ``admissible_gains`` lowers each k_3j (and c_u)
to the largest value with h k_eff / m <= 1. A gain set is *admissible* when
every loop satisfies that bound.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .backstepping import BacksteppingController, UnderactuatedGains

__all__ = ["LoopCheck", "RateReport", "check", "admissible_gains", "DEFAULT_RATE_HZ"]

DEFAULT_RATE_HZ = 50.0  # service default; see admissible_gains for the gains it implies
RINGING_LIMIT = 1.0
STABILITY_LIMIT = 2.0


@dataclass(frozen=True)
class LoopCheck:
    name: str
    gain: float
    k_eff: float
    inertia: float
    ratio: float  # h k_eff / m

    @property
    def stable(self) -> bool:
        return self.ratio < STABILITY_LIMIT

    @property
    def admissible(self) -> bool:
        return self.ratio <= RINGING_LIMIT * (1 + 1e-9)


@dataclass(frozen=True)
class RateReport:
    rate_hz: float
    loops: tuple[LoopCheck, ...]

    @property
    def admissible(self) -> bool:
        return all(lp.admissible for lp in self.loops)

    def explain(self) -> str:
        lines = [f"control rate {self.rate_hz:g} Hz (h = {1e3 / self.rate_hz:.3g} ms):"]
        for lp in self.loops:
            verdict = "ok" if lp.admissible else ("rings (h k_eff/m > 1)" if lp.stable else "UNSTABLE (h k_eff/m >= 2)")
            lines.append(f"  {lp.name}: gain {lp.gain:g}, k_eff {lp.k_eff:.4g}, m {lp.inertia:.4g}, "
                         f"h k_eff/m = {lp.ratio:.3g}: {verdict}")
        return "\n".join(lines)


def _robust(ctrl: BacksteppingController, idx: int, eps: float) -> float:
    top = ctrl.bs[idx] + ctrl.es[idx]
    return top * top / eps


def check(gains: UnderactuatedGains, lumped: dict, rate_hz: float, disturbance_bound=(1.0,) * 6,
          roll: str = "actuated") -> RateReport:
    if not rate_hz > 0:
        raise ValueError(f"control rate must be > 0 Hz, got {rate_hz}")
    if roll not in ("actuated", "passive"):
        raise ValueError(f"roll must be 'actuated' or 'passive', got {roll!r}")
    h = 1.0 / rate_hz
    ctrl = BacksteppingController(gains, lumped, disturbance_bound)
    L = lumped
    loops = [LoopCheck("surge (c_u)", gains.c_u, gains.c_u + L["d1"] + _robust(ctrl, 0, gains.eps_u[0]), L["m1"],
                       0.0)]
    # unit entries of G: theta4 indices 0 (roll), 4 (pitch), 8 (yaw); scalars offset 56
    for j, nm in enumerate(("roll (k31)", "pitch (k32)", "yaw (k33)")):
        if j == 0 and roll == "passive":
            continue
        m, d = L[f"m{j + 4}"], L[f"d{j + 4}"]
        k = gains.K3[j]
        loops.append(LoopCheck(nm, k, k + d + _robust(ctrl, 56 + 4 * j, gains.eps_tau), m, 0.0))
    loops = tuple(replace(lp, k_eff=float(lp.k_eff), ratio=float(h * lp.k_eff / lp.inertia)) for lp in loops)
    return RateReport(rate_hz, loops)


def admissible_gains(gains: UnderactuatedGains, lumped: dict, rate_hz: float,
                     disturbance_bound=(1.0,) * 6, roll: str = "actuated") -> tuple[UnderactuatedGains, RateReport]:
    """Lower c_u and each k_3j to the largest value with h k_eff / m <= 1 (never raise them)."""
    rep = check(gains, lumped, rate_hz, disturbance_bound, roll)
    h = 1.0 / rate_hz
    new = []
    for lp in rep.loops:
        extra = lp.k_eff - lp.gain
        kmax = lp.inertia / h * RINGING_LIMIT - extra
        if kmax <= 0:
            raise ValueError(f"{lp.name}: no positive gain is admissible at {rate_hz:g} Hz "
                             f"(damping and robust term alone give h k_eff/m = {h * extra / lp.inertia:.3g})")
        new.append(float(min(lp.gain, kmax)))
    if roll == "passive":  # no roll loop: k31 is unused, kept as given
        new.insert(1, gains.K3[0])
    g2 = replace(gains, c_u=new[0], K3=(new[1], new[2], new[3]))
    return g2, check(g2, lumped, rate_hz, disturbance_bound, roll)
