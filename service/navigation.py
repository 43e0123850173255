"""Between the backend's navigation state and the law: the state estimator of ``control.estimator``.

The backend reports what its navigation system reports (``NavState``: the time
the state refers to, possibly old, noisy, at 5-50 Hz, with fix jumps). Each tick
the service asks ``Navigation.update`` for the state at the tick: "exact" passes
the backend's state through untouched (the SITL's ideal profile: today's figures
bit for bit); "predictor" propagates the last sample to the tick with the vehicle
model and the tau actually applied (latency compensated, noise filtered to the
loop's bandwidth), and hands position-fix jumps and the along-track part of
small corrections to the executor as reference shifts (``corrections``), so the
law never differentiates a step.
"""

from __future__ import annotations

from ..control.estimator import KINDS, EstimatorConfig, StateEstimator
from .backend import NavState

__all__ = ["Navigation", "KINDS"]


class _Sample:
    __slots__ = ("t", "eta", "nu", "fix")

    def __init__(self, s: NavState):
        self.t, self.eta, self.nu, self.fix = s.t, s.eta, s.nu, s.fix


class Navigation:
    def __init__(self, params, kind: str = "exact", h: float = 0.02):
        self.kind = kind
        self.est = None if kind == "exact" else StateEstimator.for_vehicle(params, EstimatorConfig(kind), max_step=h)
        self._last_t = None
        self._pc_used = (0.0, 0.0, 0.0)

    @property
    def config(self) -> EstimatorConfig:
        return self.est.config if self.est is not None else EstimatorConfig("exact")

    def update(self, t: float, s: NavState):
        """(eta, nu) for the law at tick time t, or None while there is no usable state."""
        if self.est is None:
            return (s.eta, s.nu) if s.valid else None
        new = s.valid and s.t != self._last_t
        if new:
            self._last_t = s.t
        return self.est.update(t, _Sample(s) if new else None)

    def command(self, t: float, tau) -> None:
        if self.est is not None:
            self.est.command(t, tau)

    def corrections(self):
        """(shift, jump): the along-track-relevant position correction since the last call and a
        position-fix jump, each a 3-vector or None."""
        if self.est is None:
            return None, None
        pc = self.est.position_correction
        shift = None
        if pc != self._pc_used:
            shift = tuple(a - b for a, b in zip(pc, self._pc_used))
            self._pc_used = pc
        return shift, self.est.pop_jump()
