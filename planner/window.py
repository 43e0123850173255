"""Streaming sliding-window planner (dissertation ch. 2, Fig. 2.2; spec section 2.4).

Way-points are pushed one at a time. Once the buffer holds W of them the window
is solved and only its first segment is committed; the next window starts at
the committed segment's end with its velocity and acceleration (C2 joints).
``finish()`` commits every remaining segment of the last window. A mission
shorter than W is planned as one window of its own length (the generalised
systems are square for any n >= 2); a single way-point gives a one-point path.
"""

from __future__ import annotations

from math import dist, isfinite

import numpy as np

from .path import Path, Segment
from .schemes import scheme_for

__all__ = ["PlannerError", "StreamingPlanner", "plan"]


class PlannerError(ValueError):
    """Bad planner input; ``index`` names the offending way-point (0-based) if any."""

    def __init__(self, message: str, index: int | None = None):
        super().__init__(message if index is None else f"way-point {index}: {message}")
        self.index = index


class StreamingPlanner:
    """Sliding-window planner producing a committed C2 path.

    kind: "bspline" (default) or "quintic"; window: W >= 4 way-points per window;
    v0, a0: path velocity and acceleration (d/dsigma) at the first way-point;
    v0=None uses the chord q_1 - q_0 (a zero start velocity makes the
    path-variable rate (2.15)/(5.139) singular); a0 defaults to zero.
    min_spacing: consecutive way-points closer than this (m) are rejected,
    because a zero-length segment has no direction.
    global_sigma: quintic only, solve in absolute sigma as printed (ill-conditioned).
    """

    def __init__(self, kind: str = "bspline", window: int = 4, v0=None, a0=None,
                 sigma0: float = 0.0, global_sigma: bool = False, min_spacing: float = 1e-6):
        if not isinstance(window, (int, np.integer)) or window < 4:
            raise PlannerError(f"window length must be an integer >= 4, got {window!r}")
        self.scheme = scheme_for(kind, global_sigma)
        self.kind = kind
        self.window = int(window)
        self.min_spacing = float(min_spacing)
        self._v0 = None if v0 is None else self._vector(v0, "start velocity")
        self._a0 = np.zeros(3) if a0 is None else self._vector(a0, "start acceleration")
        self.path = Path(self.scheme.degree)
        W = self.window
        # window inputs z: rows 0..W-1 the buffered way-points, row W the start
        # velocity, row W+1 the start acceleration (double-buffered: no per-push allocation)
        self._z = np.zeros((W + 2, 3))
        self._zprev = np.zeros((W + 2, 3))
        self._first_segment = self.scheme.first_segment_fn(W)
        self._nbuf = 0
        self._count = 0  # way-points pushed
        self._last: tuple[float, float, float] | None = None
        self._sigma = float(sigma0)  # sigma of the first buffered way-point
        self._have_state = False
        self._have_window = False  # a full window was solved (its z is in _zprev)
        self.finished = False

    @staticmethod
    def _vector(v, what: str) -> np.ndarray:
        a = np.asarray(v, dtype=float).reshape(-1)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise PlannerError(f"{what} must be 3 finite numbers, got {v!r}")
        return a

    @property
    def n_waypoints(self) -> int:
        return self._count

    def condition_number(self) -> float:
        """Condition number of the current window's system matrix."""
        return self.scheme.condition_number(self.window, self._sigma)

    def push(self, q) -> list[Segment]:
        """Add a way-point (x, y, z NED metres); return the segments it committed."""
        if self.finished:
            raise PlannerError("planner is finished; no more way-points accepted", self._count)
        try:
            x, y, zc = q
            p = (float(x), float(y), float(zc))
        except (TypeError, ValueError):
            raise PlannerError(f"expected 3 coordinates, got {q!r}", self._count) from None
        if not (isfinite(p[0]) and isfinite(p[1]) and isfinite(p[2])):
            raise PlannerError(f"coordinates must be finite, got {list(p)}", self._count)
        if self._last is not None and dist(p, self._last) < self.min_spacing:
            raise PlannerError(f"duplicates way-point {self._count - 1} (zero-length segment)", self._count)
        W, z = self.window, self._z
        z[self._nbuf] = p
        self._nbuf += 1
        self._count += 1
        self._last = p
        if not self._have_state and self._nbuf == 2:
            z[W] = z[1] - z[0] if self._v0 is None else self._v0
            z[W + 1] = self._a0
            self._have_state = True
        if self._nbuf < W:
            return []
        seg, end = self._first_segment(z, self._sigma, self._count - W)
        self.path.append(seg)
        # shift the window by one way-point; the next starts at the committed end state
        self._zprev, self._z = z, self._zprev
        self._z[: W - 1] = z[1:W]
        self._z[W:] = end
        self._have_window = True
        self._nbuf = W - 1
        self._sigma += 1.0
        return [seg]

    def extend(self, qs) -> list[Segment]:
        out: list[Segment] = []
        for q in qs:
            out += self.push(q)
        return out

    def finish(self) -> list[Segment]:
        """Commit the tail: all remaining segments of the last window."""
        if self.finished:
            return []
        self.finished = True
        if self._count == 0:
            raise PlannerError("mission has no way-points")
        if self._count == 1:
            self.path.set_single_point(self._z[0], self._sigma)
            return []
        if self._have_window:
            # the last full window already committed its first segment; commit the rest of it
            segs = self.scheme.solve(self._zprev, self.window, self.window - 1, self._sigma - 1.0,
                                     self._count - self.window)[1:]
        else:
            n = self._nbuf
            z = np.vstack([self._z[:n], self._z[self.window :]])
            segs = self.scheme.solve(z, n, n - 1, self._sigma, 0)
        for s in segs:
            self.path.append(s)
        self._nbuf = 0
        return segs


def plan(waypoints, kind: str = "bspline", window: int = 4, **kw) -> Path:
    """Batch convenience: push every way-point, finish, return the path."""
    p = StreamingPlanner(kind, window, **kw)
    p.extend(np.asarray(waypoints, dtype=float).reshape(-1, 3))
    p.finish()
    return p.path
