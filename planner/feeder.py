"""Streams shaped samples into the planning window as the path variable advances.

The shaping stage (``shaping.MissionShaper``) turns the mission's legs into
evenly spaced samples; the window planner interpolates them at unit sigma
spacing, so sample k sits at sigma = k. The first W + 1 samples are pushed at
once and sample k + W when sigma crosses k, so the committed path stays at
least one segment ahead (spec 8.2). The shaper's own end (``finish``: the last
leg, which depends on nothing after it) and the planner's ``finish()`` (the
tail ending at rest on the last sample) are deferred until sigma is within
``finish_margin`` of the committed end: until then the mission can still grow
(``extend``) without disturbing anything already committed. Targets are pushed
into the shaper only when its samples are needed, so no tick shapes the whole
mission.

``run_out`` (m, default 0): when the mission ends, one more target that far past the
last one, level, along the last leg's horizontal direction. The path-following law
keeps the vehicle d_e ~ delta behind the virtual target, so it stops delta short of
the path's end; with a look-ahead of metres (a fin-steered vehicle) the executor sets
run_out = delta and the vehicle passes over its last way-point instead.
"""

from __future__ import annotations

import math
from dataclasses import replace

from .window import StreamingPlanner

__all__ = ["SampleFeeder", "RawSamples"]


class RawSamples:
    """A sample source over fixed way-points, taken as they are (no shaping): the dissertation's own
    evenly spaced missions, e.g. Table 7.1 in the scenarios."""

    def __init__(self, points):
        self.points = [tuple(map(float, p)) for p in points]
        if not self.points:
            raise ValueError("no way-points")
        self._next = 0
        self._finished = False

    def push(self, target) -> None:
        raise TypeError("RawSamples takes its way-points at construction")

    def finish(self) -> None:
        self._finished = True

    def take(self, max_samples: int | None = None):
        n = len(self.points) - self._next if max_samples is None else min(max_samples, len(self.points) - self._next)
        out = self.points[self._next:self._next + n]
        self._next += n
        return out, {}

    @property
    def done(self) -> bool:
        return self._finished and self._next >= len(self.points)


class SampleFeeder:
    def __init__(self, shaper, targets=(), kind: str = "bspline", window: int = 7, v0=None,
                 finish_margin: float = 1.0, run_out: float = 0.0):
        self.shaper = shaper
        self.run_out = run_out
        self._ran_out = False
        self.targets = list(targets)  # pushed into the shaper one at a time, when its samples are needed
        self._next_target = 0
        self.window = window
        self.planner = StreamingPlanner(kind, window, v0=v0)
        self.finish_margin = finish_margin
        self.anchors: dict[int, float] = {}  # shaping key -> sigma of the closest path point
        self.pushed = 0
        self.shaper_finished = False
        self._pull(window + 1)
        self.update(0.0)

    @property
    def path(self):
        return self.planner.path

    @property
    def finished(self) -> bool:
        """The committed path ends at the mission's last sample."""
        return self.planner.finished

    def _pull(self, upto: int) -> None:
        while self.pushed < upto:
            pts, anchors = self.shaper.take(upto - self.pushed)
            self.anchors.update(anchors)
            if not pts:
                if self._next_target >= len(self.targets):
                    return
                self.shaper.push(self.targets[self._next_target])
                self._next_target += 1
                continue
            for p in pts:
                self.planner.push(p)
            self.pushed += len(pts)

    def update(self, sigma: float) -> None:
        want = int(math.floor(sigma)) + self.window + 1
        self._pull(want)
        if self.planner.finished or self.pushed >= want:
            return
        committed_end = self.planner.path.sigma_range[1] if self.planner.path.n_segments else 0.0
        if self.planner.path.n_segments and sigma < committed_end - self.finish_margin:
            return
        if self.run_out > 0 and not self._ran_out:
            self._ran_out = True
            if self._push_run_out():
                self._pull(want)
                if self.pushed >= want:
                    return
        if not self.shaper_finished:
            self.shaper.finish()
            self.shaper_finished = True
            self._pull(want)
        if self.shaper.done and self.pushed < want:
            self.planner.finish()

    def _push_run_out(self) -> bool:
        """The run-out target along the chord into the last target. Not where the path's arrival
        heading can differ from that chord (the last target orbits; the one before has a pass
        radius or an orbit, whose tangent the path leaves along; the chord is shorter than a
        sample spacing): a point delta ahead off the arrival heading would take a turning circle."""
        if not self.targets or self.targets[-1].orbit_turns > 0:
            return False
        last = self.targets[-1]
        if len(self.targets) > 1:
            before = self.targets[-2]
            if before.pass_radius != 0 or before.orbit_turns > 0:
                return False
            prev = before.ned
        else:
            prev = self.shaper.start.ned
        dx, dy = last.ned[0] - prev[0], last.ned[1] - prev[1]
        h = math.hypot(dx, dy)
        if h < max(getattr(self.shaper, "ds", 0.0), 1e-6):
            return False
        k = self.run_out / h
        end = replace(last, ned=(last.ned[0] + k * dx, last.ned[1] + k * dy, last.ned[2]), key=-1, acceptance=0.0,
                      pass_radius=0.0, through=False)
        self.targets.append(end)
        return True

    def extend(self, targets) -> bool:
        """Append shaping targets; False if the shaper's end was already committed (replan instead)."""
        if self.shaper_finished or self._ran_out:
            return False
        self.targets += list(targets)
        return True
