"""Window systems of the two on-line planners (dissertation sections 2.1 and 2.2).

A window holds n way-points q_0..q_{n-1} at sigma = sigma_j + 0..n-1 (unit
spacing, Remark 2.2.2) and n-1 segments. The linear system A c = S z, with
z = (q_0, ..., q_{n-1}, v_0, a_0) stacked as rows and one column per axis,
determines the segment coefficients c. Each segment is written in its own local
coordinate s = sigma - sigma_i in [0, 1]; A then depends on n only, so it is
built and factored once per (scheme, n) and reduced to the explicit operator
A^{-1} S (an "explicit precomputed solve"): a window update is one small
matrix product.

Quintic (2.1)-(2.14) generalised to n points: start a, v, p given; each interior
way-point: position of both segments plus continuity of v, a, jerk and snap;
end v = a = 0. 6(n-1) unknowns.

Cubic B-spline (2.16)-(2.36), per segment the knot vector
(0,0,0,0, 1/2, 1,1,1,1) with 5 basis functions (the text's (2.18) knots give
only 4, contradicting (2.31); spec section 2.3 resolves it this way); start p, v, a
given; each interior way-point: position of both segments, continuity of v and
a, jerk of the next segment zero at its start (Remark 2.2.1); end v = 0.
5(n-1) unknowns.

The dissertation's own quintic form uses monomials in the absolute sigma; that
matrix loses ~log10(cond) digits and becomes numerically singular for large
sigma (the "numerical problem" of section 2.1). ``GlobalQuintic`` keeps it for
the benchmark and the robustness test.
"""

from __future__ import annotations

from functools import lru_cache
from math import factorial

import numpy as np
import scipy.linalg
from scipy.interpolate import BSpline

from .path import Segment

__all__ = ["BSplineScheme", "QuinticScheme", "GlobalQuintic", "scheme_for"]


def _monomial_row(s: float, d: int, degree: int = 5) -> np.ndarray:
    """d-th derivative of (1, s, ..., s^degree) at s."""
    row = np.zeros(degree + 1)
    for k in range(d, degree + 1):
        row[k] = factorial(k) // factorial(k - d) * s ** (k - d)
    return row


_KNOTS = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 1.0])
_BASIS = BSpline(_KNOTS, np.eye(5), 3)


def _bspline_row(s: float, d: int) -> np.ndarray:
    """d-th derivative of the 5 cubic basis functions B_{i,0..4} (2.31)-(2.34) at s.

    At the inner knot and at s = 0 the jerk is the right-hand limit, i.e. on
    the piece being started (spec section 2.3).
    """
    return _BASIS.derivative(d)(s) if d else _BASIS(s)


class _Scheme:
    name: str
    ncoef: int
    degree: int
    end_orders: tuple[int, ...]  # derivative orders fixed to zero at the mission end

    def row(self, s: float, d: int) -> np.ndarray:
        raise NotImplementedError

    def interior_rows(self) -> list[tuple[str, int]]:
        """Conditions at an interior way-point besides the two positions."""
        raise NotImplementedError

    # -- system ---------------------------------------------------------------
    def system(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """A (N x N) and S (N x (n+2)) for a window of n >= 2 way-points."""
        return self._assemble(n, lambda seg, s, d: self.row(s, d))

    def _assemble(self, n: int, row) -> tuple[np.ndarray, np.ndarray]:
        """Build the window system; row(seg, s, d) gives segment seg's d-th derivative row at local s."""
        if n < 2:
            raise ValueError("a window needs at least 2 way-points")
        nc, nseg = self.ncoef, n - 1
        N = nc * nseg
        A = np.zeros((N, N))
        S = np.zeros((N, n + 2))
        r = 0

        def put(seg: int, s: float, d: int, sign: float = 1.0) -> None:
            A[r, seg * nc : (seg + 1) * nc] += sign * row(seg, s, d)

        # start: position, velocity, acceleration of segment 0
        for d, z in ((0, 0), (1, n), (2, n + 1)):
            put(0, 0.0, d)
            S[r, z] = 1.0
            r += 1
        put(0, 1.0, 0)
        S[r, 1] = 1.0
        r += 1
        for k in range(1, n - 1):  # interior way-point k: segment k-1 ends, k starts
            put(k, 0.0, 0)
            S[r, k] = 1.0
            r += 1
            for kind, d in self.interior_rows():
                if kind == "cont":
                    put(k - 1, 1.0, d, -1.0)
                    put(k, 0.0, d)
                else:  # "zero": derivative d of segment k vanishes at its start
                    put(k, 0.0, d)
                r += 1
            put(k, 1.0, 0)
            S[r, k + 1] = 1.0
            r += 1
        for d in self.end_orders:
            put(n - 2, 1.0, d)
            r += 1
        assert r == N
        return A, S

    @lru_cache(maxsize=None)
    def operator(self, n: int) -> np.ndarray:
        """A^{-1} S, computed once per window size from an LU factorisation."""
        A, S = self.system(n)
        return scipy.linalg.lu_solve(scipy.linalg.lu_factor(A), S)

    def condition_number(self, n: int, sigma_j: float = 0.0) -> float:
        return float(np.linalg.cond(self.system(n)[0]))

    # -- solving --------------------------------------------------------------
    def solve(self, z: np.ndarray, n: int, nseg: int, sigma_j: float, index0: int) -> list[Segment]:
        """First ``nseg`` segments of the window whose inputs are ``z``."""
        c = self.operator(n)[: nseg * self.ncoef] @ z
        return [self.to_segment(c[i * self.ncoef : (i + 1) * self.ncoef], index0 + i, sigma_j + i) for i in range(nseg)]

    def to_segment(self, c: np.ndarray, index: int, sigma0: float) -> Segment:
        raise NotImplementedError

    def end_rows(self) -> np.ndarray:
        """Rows giving (p', p'') at a segment's end from its coefficients."""
        return np.array([self.row(1.0, 1), self.row(1.0, 2)])

    @lru_cache(maxsize=None)
    def first_segment_op(self, n: int) -> np.ndarray:
        """One precomputed map z -> (Taylor pieces of the first segment; its end v, a)."""
        first = self.operator(n)[: self.ncoef]
        pieces = self.piece_matrix().reshape(-1, self.ncoef) @ first
        return np.vstack([pieces, self.end_rows() @ first])

    def piece_matrix(self) -> np.ndarray:
        """(pieces, degree+1, ncoef): segment coefficients -> Taylor pieces."""
        raise NotImplementedError

    def first_segment_fn(self, n: int):
        """f(z, sigma_j, index) -> (first segment, its end (v, a)) for windows of n points.

        One small matrix product with the precomputed operator per call."""
        op = self.first_segment_op(n)
        shape = (len(self.breaks_local) - 1, self.degree + 1, 3)

        def first_segment(z, sigma_j, index):
            out = op @ z
            return Segment(index, sigma_j, out[:-2].reshape(shape)), out[-2:]

        return first_segment


class BSplineScheme(_Scheme):
    name = "bspline"
    ncoef = 5
    degree = 3
    end_orders = (1,)

    # Taylor coefficients of the two cubic pieces from the 5 B-spline coefficients
    _TO_PIECES = np.array(
        [[_bspline_row(s0, k) / factorial(k) for k in range(4)] for s0 in (0.0, 0.5)]
    )  # (2 pieces, 4 orders, 5 basis)

    breaks_local = np.array([0.0, 0.5, 1.0])

    def row(self, s, d):
        return _bspline_row(s, d)

    def piece_matrix(self):
        return self._TO_PIECES

    def interior_rows(self):
        return [("cont", 1), ("cont", 2), ("zero", 3)]

    def to_segment(self, c, index, sigma0):
        return Segment(index, sigma0, self._TO_PIECES @ c)


class QuinticScheme(_Scheme):
    name = "quintic"
    ncoef = 6
    degree = 5
    end_orders = (1, 2)

    breaks_local = np.array([0.0, 1.0])

    def row(self, s, d):
        return _monomial_row(s, d)

    def piece_matrix(self):
        return np.eye(6)[None]

    def interior_rows(self):
        return [("cont", 1), ("cont", 2), ("cont", 3), ("cont", 4)]

    def to_segment(self, c, index, sigma0):
        return Segment(index, sigma0, c[None, :, :].copy())


class GlobalQuintic(QuinticScheme):
    """The quintic window exactly as printed: monomials in the absolute sigma.

    The matrix changes with every window, so it is solved afresh each time
    (``numpy.linalg.solve``); the coefficients are converted to the local
    Taylor form in float64, which is where the lost digits show.
    """

    name = "quintic-global"

    def system_global(self, n: int, sigma_j: float) -> tuple[np.ndarray, np.ndarray]:
        """The printed (2.12)-(2.14) form: segment i's condition at local s uses sigma_j + i + s."""
        return self._assemble(n, lambda seg, s, d: _monomial_row(sigma_j + seg + s, d))

    def condition_number(self, n, sigma_j=0.0):
        return float(np.linalg.cond(self.system_global(n, sigma_j)[0]))

    def first_segment_fn(self, n):
        def first_segment(z, sigma_j, index):
            seg = self.solve(z, n, 1, sigma_j, index)[0]
            return seg, seg.end_state()[1:]

        return first_segment

    def solve(self, z, n, nseg, sigma_j, index0):
        Ag, S = self.system_global(n, sigma_j)
        try:
            c = np.linalg.solve(Ag, S @ z)
        except np.linalg.LinAlgError:
            from .window import PlannerError

            raise PlannerError(f"global-sigma window at sigma={sigma_j:g} is numerically singular "
                               f"(cond={np.linalg.cond(Ag):.2e}); use local coordinates", index0 + n - 1) from None
        segs = []
        for i in range(nseg):
            g = c[i * 6 : (i + 1) * 6]  # global monomial coefficients
            s0 = sigma_j + i
            taylor = np.array([_monomial_row(s0, k) @ g / factorial(k) for k in range(6)])
            segs.append(Segment(index0 + i, s0, taylor[None]))
        return segs


_SCHEMES = {"bspline": BSplineScheme(), "quintic": QuinticScheme(), "quintic-global": GlobalQuintic()}


def scheme_for(kind: str, global_sigma: bool = False) -> _Scheme:
    key = "quintic-global" if (kind == "quintic" and global_sigma) else kind
    if key not in _SCHEMES:
        raise ValueError(f"unknown planner kind {kind!r}: expected 'bspline' or 'quintic'")
    if global_sigma and kind != "quintic":
        raise ValueError("global_sigma applies to the quintic planner only")
    return _SCHEMES[key]
