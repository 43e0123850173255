"""Streams way-points into the planning window as the path variable advances.

The first W + 1 way-points are pushed at once; way-point k + W is pushed when
sigma crosses k, so the committed path stays at least one segment ahead
(spec 8.2). ``finish()`` of the planner - which commits the tail ending at
rest on the last way-point - is deferred until sigma is within one segment of
the committed end: until then the mission can still grow (``extend``) without
disturbing anything already committed.
"""

from __future__ import annotations

import math

from ..control import PlannedPath
from ..planner import StreamingPlanner

__all__ = ["WaypointFeeder"]


class WaypointFeeder:
    def __init__(self, points, kind: str = "bspline", window: int = 7, v0=None, finish_margin: float = 1.0):
        self.points = [tuple(map(float, p)) for p in points]
        if not self.points:
            raise ValueError("no way-points")
        self.window = window
        self.planner = StreamingPlanner(kind, window, v0=v0)
        self.ref = PlannedPath(self.planner.path)
        self.finish_margin = finish_margin
        self._next = 0
        self._push(min(window + 1, len(self.points)))
        self._maybe_finish(0.0)

    @property
    def finished(self) -> bool:
        return self.planner.finished

    def _push(self, upto: int) -> None:
        while self._next < upto:
            self.planner.push(self.points[self._next])
            self._next += 1

    def _maybe_finish(self, sigma: float) -> None:
        if self.planner.finished or self._next < len(self.points):
            return
        committed_end = self.planner.path.sigma_range[1] if self.planner.path.n_segments else 0.0
        if self.planner.path.n_segments == 0 or sigma >= committed_end - self.finish_margin:
            self.planner.finish()
            self.ref.final = True

    def update(self, sigma: float) -> None:
        self._push(min(int(math.floor(sigma)) + self.window + 1, len(self.points)))
        self._maybe_finish(sigma)

    def extend(self, points) -> bool:
        """Append way-points; False if the tail was already committed (caller must replan)."""
        if self.planner.finished:
            return False
        self.points += [tuple(map(float, p)) for p in points]
        return True
