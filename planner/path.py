"""Piecewise-polynomial reference path p_d(sigma) = (x_d, y_d, z_d)(sigma).

A path is data (cf. ``scipy.interpolate.PPoly``): break points in sigma and, per
piece, Taylor coefficients about the piece start, p(s) = sum_k c_k (s - b_i)^k.
Both planners (quintic and cubic B-spline, dissertation ch. 2) emit segments in
this form, so the controller sees one kind of object whatever the planner.
"""

from __future__ import annotations

from bisect import bisect_right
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


class Segment:
    """One committed path segment between way-points ``index`` and ``index + 1``.

    It spans sigma0 <= sigma <= sigma0 + 1 (unit way-point spacing, Remark
    2.2.2) in p equal pieces; coeffs (p, k+1, 3) are the Taylor coefficients of
    each piece about its start. A cubic B-spline segment has two cubic pieces
    (inner knot at the midpoint), a quintic segment one degree-5 piece.
    """

    __slots__ = ("index", "sigma0", "coeffs")

    def __init__(self, index: int, sigma0: float, coeffs: np.ndarray):
        self.index, self.sigma0, self.coeffs = index, sigma0, coeffs

    @property
    def breaks(self) -> np.ndarray:
        return self.sigma0 + np.linspace(0.0, 1.0, len(self.coeffs) + 1)

    @property
    def sigma_range(self) -> tuple[float, float]:
        return self.sigma0, self.sigma0 + 1.0

    def evaluate(self, sigma, nder: int = 3) -> np.ndarray:
        """Position and derivatives 1..nder at ``sigma``: shape (nder+1, len, 3)."""
        sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
        b = self.breaks
        i = np.clip(np.searchsorted(b, sigma, side="right") - 1, 0, len(self.coeffs) - 1)
        return evaluate_taylor(self.coeffs[i], sigma - b[i], nder)

    def end_state(self) -> np.ndarray:
        """(p, p', p'') at the segment end, shape (3, 3)."""
        return self.evaluate(self.sigma0 + 1.0, 2)[:, 0, :]


class Path:
    """The committed reference path: segments appended in sigma order.

    Appending never modifies stored pieces, so a vehicle following the path is
    unaffected by way-points that arrive later. Appends go to a list (cheap:
    the planner's hot path); evaluation moves new pieces into geometrically
    grown arrays, so long missions stay amortised O(1) per segment.
    """

    def __init__(self, degree: int):
        self.degree = degree
        self._segs: list[np.ndarray] = []  # per segment: (pieces, degree+1, 3) Taylor coefficients
        self._pps = 0  # pieces per segment (uniform: 2 for the cubic B-spline, 1 for the quintic)
        self._break_list: list[float] = []  # piece boundaries
        self._coeffs = np.empty((0, degree + 1, 3))  # consolidated storage
        self._breaks = np.empty(1)
        self._m = 0  # segments consolidated into the arrays
        self._start_point: np.ndarray | None = None
        self._weights = [np.array([_falling(j, d) for j in range(degree + 1)]) for d in range(4)]

    # -- building ---------------------------------------------------------
    def append(self, seg: Segment) -> None:
        coeffs, s0 = seg.coeffs, seg.sigma0
        if not self._break_list:
            self._pps = len(coeffs)
            self._local = [k / self._pps for k in range(1, self._pps + 1)]
            self._break_list.append(s0)
        elif abs(s0 - self._break_list[-1]) > 1e-9:
            raise ValueError(f"segment {seg.index} starts at sigma={s0}, path ends at {self._break_list[-1]}")
        if coeffs.shape != (self._pps, self.degree + 1, 3):
            raise ValueError(f"segment shape {coeffs.shape} does not fit this path")
        self._segs.append(coeffs)
        self._break_list += [s0 + b for b in self._local]

    def set_single_point(self, q: np.ndarray, sigma: float) -> None:
        """A one-way-point mission: the path is that point (all derivatives zero)."""
        self._start_point = np.asarray(q, dtype=float).copy()
        self._break_list = [float(sigma)]

    def _consolidate(self) -> None:
        n, m, pps = len(self._segs), self._m, self._pps
        if n == m:
            return
        if n * pps > len(self._coeffs):
            cap = max(16, 2 * n * pps)
            grown = np.empty((cap, self.degree + 1, 3))
            grown[: m * pps] = self._coeffs[: m * pps]
            self._coeffs = grown
            self._breaks = np.empty(cap + 1)
            self._breaks[: m * pps + 1] = self._break_list[: m * pps + 1]
        self._coeffs[m * pps : n * pps] = np.concatenate(self._segs[m:n])
        self._breaks[m * pps : n * pps + 1] = self._break_list[m * pps : n * pps + 1]
        self._m = n

    # -- queries -----------------------------------------------------------
    @property
    def n_segments(self) -> int:
        return len(self._segs)

    @property
    def sigma_range(self) -> tuple[float, float]:
        if not self._break_list:
            raise ValueError("path is empty")
        return self._break_list[0], self._break_list[-1]

    @property
    def breaks(self) -> np.ndarray:
        return np.array(self._break_list)

    @property
    def coeffs(self) -> np.ndarray:
        self._consolidate()
        return self._coeffs[: self._m * self._pps].copy()

    def segment(self, i: int) -> Segment:
        pps = self._pps
        return Segment(i, self._break_list[i * pps], self._segs[i].copy())

    def evaluate(self, sigma, nder: int = 3) -> np.ndarray:
        """p_d and its first ``nder`` sigma-derivatives, vectorised.

        Returns shape (nder+1, len(sigma), 3). sigma outside the committed
        range raises ValueError: the path is not defined there yet.
        """
        sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
        lo, hi = self.sigma_range
        if sigma.size and (sigma.min() < lo - 1e-12 or sigma.max() > hi + 1e-12 or not np.all(np.isfinite(sigma))):
            raise ValueError(f"sigma outside the committed range [{lo}, {hi}]")
        if not self._segs:
            out = np.zeros((nder + 1, sigma.size, 3))
            out[0] = self._start_point
            return out
        self._consolidate()
        i = np.searchsorted(self._breaks[1 : self._m * self._pps], sigma, side="right")
        return evaluate_taylor(self._coeffs[i], sigma - self._breaks[i], nder)

    def at(self, sigma: float) -> np.ndarray:
        """Scalar fast path for the control loop: (4, 3) array of p, p', p'', p'''."""
        bl = self._break_list
        if not bl[0] - 1e-12 <= sigma <= bl[-1] + 1e-12:
            raise ValueError(f"sigma={sigma} outside the committed range [{bl[0]}, {bl[-1]}]")
        out = np.zeros((4, 3))
        if not self._segs:
            out[0] = self._start_point
            return out
        i = min(max(bisect_right(bl, sigma) - 1, 0), len(bl) - 2)
        s, k, c = sigma - bl[i], self.degree, self._segs[i // self._pps][i % self._pps]
        powers = s ** np.arange(k + 1)
        for d in range(4):
            out[d] = (self._weights[d][d:] * powers[: k + 1 - d]) @ c[d:]
        return out
