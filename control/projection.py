"""Lipschitz-continuous projection operator (dissertation section 5.4, (5.115)-(5.131)).

For an estimate varpi with norm bound varpi_M and tolerance eps,
f(varpi) = (|varpi|^2 - varpi_M^2) / (eps^2 + 2 eps varpi_M)            (5.116)
is 0 on the ball |varpi| = varpi_M (E_0) and 1 on |varpi| = varpi_M + eps (E_1).
Proj(varpi, s) removes the outward component of the update direction s,
scaled by f, when f > 0 and s points outward (5.118). The scalar form (5.130)
uses the direction test (df/dvarpi) s > 0 (FIX-6: the print tests varpi, which
is always true). Arguments are (estimate, direction) as in (5.118) (FIX-7).

Discrete safeguard (spec VALIDATED-FIX 3): the invariance of E_1 (Lemma 5.4.3)
holds for the continuous flow only; after every explicit step ``clip_to_ball``
pulls an estimate that left E_1 radially back onto it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["f_convex", "proj_vector", "proj_scalar", "clip_to_ball"]


def f_convex(varpi, varpi_M, eps):
    """(5.116) for a vector (norm) or elementwise for arrays of scalars."""
    return (np.square(varpi) - np.square(varpi_M)) / (eps * eps + 2.0 * eps * varpi_M)


def proj_vector(theta: np.ndarray, s: np.ndarray, varpi_M: float, eps: float) -> np.ndarray:
    """(5.118): vector projection with one norm bound for the whole vector."""
    n2 = float(theta @ theta)
    f = (n2 - varpi_M * varpi_M) / (eps * eps + 2.0 * eps * varpi_M)
    st = float(s @ theta)  # grad f is parallel to theta
    if f > 0.0 and st > 0.0:
        return s - theta * (st / n2 * f)
    return s


def proj_scalar(theta: np.ndarray, s: np.ndarray, varpi_M: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """(5.130) with FIX-6, elementwise over arrays of independent scalar estimates."""
    f = f_convex(theta, varpi_M, eps)
    return np.where((f > 0.0) & (theta * s > 0.0), s - s * f, s)


def clip_to_ball(theta: np.ndarray, varpi_M: float, eps: float) -> np.ndarray:
    n = float(np.sqrt(theta @ theta))
    r = varpi_M + eps
    return theta * (r / n) if n > r else theta
