"""Streaming sliding-window planner (dissertation ch. 2, Fig. 2.2; spec section 2.4).

Way-points are pushed one at a time. Once the buffer holds W of them the window
is solved and only its first segment is committed; the next window starts at
the committed segment's end with its velocity and acceleration (C2 joints).
``finish()`` commits every remaining segment of the last window. A mission
shorter than W is planned as one window of its own length (the generalised
systems are square for any n >= 2); a single way-point gives a one-point path.
"""

from __future__ import annotations

from collections import deque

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
        self._buf: deque[np.ndarray] = deque()
        self._count = 0  # way-points pushed
        self._sigma = float(sigma0)  # sigma of the first buffered way-point
        self._state: np.ndarray | None = None  # (v, a) at the first buffered way-point
        self._first: Segment | None = None  # last committed first-segment, window solved at W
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

    def _z(self, pts) -> np.ndarray:
        return np.vstack([*pts, self._state])

    def push(self, q) -> list[Segment]:
        """Add a way-point (x, y, z NED metres); return the segments it committed."""
        if self.finished:
            raise PlannerError("planner is finished; no more way-points accepted", self._count)
        try:
            q = np.asarray(q, dtype=float).reshape(3)
        except (TypeError, ValueError):
            raise PlannerError(f"expected 3 coordinates, got {q!r}", self._count) from None
        if not np.all(np.isfinite(q)):
            raise PlannerError(f"coordinates must be finite, got {q.tolist()}", self._count)
        if self._buf and np.linalg.norm(q - self._buf[-1]) < self.min_spacing:
            raise PlannerError(f"duplicates way-point {self._count - 1} (zero-length segment)", self._count)
        self._buf.append(q)
        self._count += 1
        if self._state is None and len(self._buf) == 2:
            v0 = self._buf[1] - self._buf[0] if self._v0 is None else self._v0
            self._state = np.vstack([v0, self._a0])
        if len(self._buf) < self.window:
            return []
        z = self._z(self._buf)
        seg, end = self.scheme.first_segment(z, self.window, self._sigma, self._count - self.window)
        self.path.append(seg)
        self._last_window = (self._sigma, z)
        self._buf.popleft()
        self._sigma += 1.0
        self._state = end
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
            self.path.set_single_point(self._buf[0], self._sigma)
            return []
        if self._count >= self.window:
            # the last full window already committed its first segment; commit the rest of it
            sigma_j, z = self._last_window
            segs = self.scheme.solve(z, self.window, self.window - 1, sigma_j, self._count - self.window)[1:]
        else:
            n = len(self._buf)
            segs = self.scheme.solve(self._z(self._buf), n, n - 1, self._sigma, 0)
        for s in segs:
            self.path.append(s)
        self._buf.clear()
        return segs


def plan(waypoints, kind: str = "bspline", window: int = 4, **kw) -> Path:
    """Batch convenience: push every way-point, finish, return the path."""
    p = StreamingPlanner(kind, window, **kw)
    p.extend(np.asarray(waypoints, dtype=float).reshape(-1, 3))
    p.finish()
    return p.path
