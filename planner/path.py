"""Piecewise-polynomial reference path p_d(sigma) = (x_d, y_d, z_d)(sigma).

A path is data (cf. ``scipy.interpolate.PPoly``): break points in sigma and, per
piece, Taylor coefficients about the piece start, p(s) = sum_k c_k (s - b_i)^k.
Both planners (quintic and cubic B-spline, dissertation ch. 2) emit segments in
this form, so the controller sees one kind of object whatever the planner.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass
from math import factorial

import numpy as np

__all__ = ["Segment", "Path", "evaluate_taylor"]


def _falling(k: int, d: int) -> float:
    """k (k-1) ... (k-d+1): factor of d-th derivative of s^k."""
    return float(factorial(k) // factorial(k - d)) if k >= d else 0.0


def evaluate_taylor(coeffs: np.ndarray, s: np.ndarray, nder: int) -> np.ndarray:
    """Evaluate Taylor pieces at local offsets ``s``.

    coeffs: (n, k+1, 3) coefficients of the piece each sample falls in;
    s: (n,) offsets from the piece start. Returns (nder+1, n, 3).
    """
    n, kp1, _ = coeffs.shape
    out = np.empty((nder + 1, n, 3))
    s = s[:, None]
    for d in range(nder + 1):
        acc = np.zeros((n, 3))
        for k in range(kp1 - 1, d - 1, -1):  # Horner on the d-th derivative
            acc = acc * s + _falling(k, d) * coeffs[:, k, :]
        out[d] = acc
    return out


@dataclass(frozen=True)
class Segment:
    """One committed path segment between way-points ``index`` and ``index + 1``.

    breaks: (p+1,) absolute sigma of the piece boundaries (first = sigma_start);
    coeffs: (p, k+1, 3) Taylor coefficients of each piece about its start.
    A cubic B-spline segment has two cubic pieces (inner knot at the midpoint),
    a quintic segment one degree-5 piece.
    """

    index: int
    breaks: np.ndarray
    coeffs: np.ndarray

    @property
    def sigma_range(self) -> tuple[float, float]:
        return float(self.breaks[0]), float(self.breaks[-1])

    def evaluate(self, sigma, nder: int = 3) -> np.ndarray:
        """Position and derivatives 1..nder at ``sigma``: shape (nder+1, len, 3)."""
        sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
        i = np.clip(np.searchsorted(self.breaks, sigma, side="right") - 1, 0, len(self.coeffs) - 1)
        return evaluate_taylor(self.coeffs[i], sigma - self.breaks[i], nder)

    def end_state(self) -> np.ndarray:
        """(p, p', p'') at the segment end, shape (3, 3)."""
        return self.evaluate(self.breaks[-1], 2)[:, 0, :]


class Path:
    """The committed reference path: segments appended in sigma order.

    Appending never modifies stored pieces, so a vehicle following the path is
    unaffected by way-points that arrive later. Storage grows geometrically so
    a 100,000-way-point mission appends in amortised O(1).
    """

    def __init__(self, degree: int):
        self.degree = degree
        self._breaks = np.empty(1)
        self._coeffs = np.empty((0, degree + 1, 3))
        self._n = 0  # pieces stored
        self._nseg = 0
        self._seg_start_piece: list[int] = []
        self._start_point: np.ndarray | None = None
        self._break_list: list[float] = []  # for scalar bisection

    # -- building ---------------------------------------------------------
    def append(self, seg: Segment) -> None:
        if seg.coeffs.shape[1:] != (self.degree + 1, 3):
            raise ValueError(f"segment degree {seg.coeffs.shape[1] - 1} != path degree {self.degree}")
        if self._n and abs(seg.breaks[0] - self._break_list[-1]) > 1e-9:
            raise ValueError(f"segment {seg.index} starts at sigma={seg.breaks[0]}, path ends at {self._breaks[self._n]}")
        p = len(seg.coeffs)
        need = self._n + p
        if need > len(self._coeffs):
            cap = max(16, 2 * need)
            coeffs = np.empty((cap, self.degree + 1, 3))
            coeffs[: self._n] = self._coeffs[: self._n]
            breaks = np.empty(cap + 1)
            breaks[: self._n + 1] = self._breaks[: self._n + 1]
            self._coeffs, self._breaks = coeffs, breaks
        if self._n == 0:
            self._breaks[0] = seg.breaks[0]
            self._break_list.append(float(seg.breaks[0]))
        self._coeffs[self._n : need] = seg.coeffs
        self._breaks[self._n + 1 : need + 1] = seg.breaks[1:]
        self._break_list.extend(seg.breaks[1:].tolist())
        self._seg_start_piece.append(self._n)
        self._n = need
        self._nseg += 1

    def set_single_point(self, q: np.ndarray, sigma: float) -> None:
        """A one-way-point mission: the path is that point (all derivatives zero)."""
        self._start_point = np.asarray(q, dtype=float).copy()
        self._breaks[0] = sigma
        self._break_list = [float(sigma)]

    # -- queries -----------------------------------------------------------
    @property
    def n_segments(self) -> int:
        return self._nseg

    @property
    def sigma_range(self) -> tuple[float, float]:
        if self._n == 0:
            if self._start_point is None:
                raise ValueError("path is empty")
            return float(self._breaks[0]), float(self._breaks[0])
        return float(self._breaks[0]), float(self._breaks[self._n])

    @property
    def breaks(self) -> np.ndarray:
        return self._breaks[: self._n + 1].copy()

    @property
    def coeffs(self) -> np.ndarray:
        return self._coeffs[: self._n].copy()

    def segment(self, i: int) -> Segment:
        a = self._seg_start_piece[i]
        b = self._seg_start_piece[i + 1] if i + 1 < self._nseg else self._n
        return Segment(i, self._breaks[a : b + 1].copy(), self._coeffs[a:b].copy())

    def evaluate(self, sigma, nder: int = 3) -> np.ndarray:
        """p_d and its first ``nder`` sigma-derivatives, vectorised.

        Returns shape (nder+1, len(sigma), 3). sigma outside the committed
        range raises ValueError: the path is not defined there yet.
        """
        sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
        lo, hi = self.sigma_range
        if sigma.size and (sigma.min() < lo - 1e-12 or sigma.max() > hi + 1e-12 or not np.all(np.isfinite(sigma))):
            raise ValueError(f"sigma outside the committed range [{lo}, {hi}]")
        if self._n == 0:
            out = np.zeros((nder + 1, sigma.size, 3))
            out[0] = self._start_point
            return out
        i = np.searchsorted(self._breaks[1 : self._n], sigma, side="right")
        return evaluate_taylor(self._coeffs[i], sigma - self._breaks[i], nder)

    def at(self, sigma: float) -> np.ndarray:
        """Scalar fast path for the control loop: (4, 3) array of p, p', p'', p'''."""
        lo, hi = self.sigma_range
        if not lo - 1e-12 <= sigma <= hi + 1e-12:
            raise ValueError(f"sigma={sigma} outside the committed range [{lo}, {hi}]")
        if self._n == 0:
            out = np.zeros((4, 3))
            out[0] = self._start_point
            return out
        i = min(max(bisect_right(self._break_list, sigma) - 1, 0), self._n - 1)
        c = self._coeffs[i]
        s = sigma - self._break_list[i]
        k = self.degree
        powers = s ** np.arange(k + 1)
        out = np.empty((4, 3))
        for d in range(4):
            w = _DERIV_WEIGHTS[k][d] * np.concatenate((np.zeros(d), powers[: k + 1 - d]))
            out[d] = w @ c
        return out


_DERIV_WEIGHTS = {k: [np.array([_falling(j, d) for j in range(k + 1)]) for d in range(4)] for k in (3, 5)}
