"""Time parametrisation of a path: sigma_dot = u0 / |p_d'(sigma)| (2.15), (4.12).

The underactuated controller uses the waiting form (5.139), which multiplies
this rate by a1/d_e; that lives in control/. Here the path is simply traversed
at the tangential speed u0.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

from .path import Path

__all__ = ["sigma_rate", "integrate_sigma"]


def sigma_rate(path: Path, sigma, u0) -> np.ndarray:
    """Path-variable rate (2.15) for tangential speed u0 (m/s), vectorised over sigma."""
    d1 = path.evaluate(sigma, 1)[1]
    norm = np.linalg.norm(d1, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(norm > 0, np.asarray(u0, float) / norm, np.inf)


def integrate_sigma(path: Path, speed: float | Callable[[float, float], float], t_end: float,
                    sigma0: float | None = None, dt: float | None = None, rtol: float = 1e-9,
                    atol: float = 1e-12):
    """Integrate sigma(t) for a speed profile u0(t, sigma) (or a constant).

    Stops at ``t_end`` or when sigma reaches the end of the committed path.
    Returns (t, sigma) sampled every ``dt`` s if given, else at solver steps.
    The rate diverges where |p_d'| -> 0 (a zero end velocity); the terminal
    event stops the integration just before the path end.
    """
    lo, hi = path.sigma_range
    s0 = lo if sigma0 is None else float(sigma0)
    u = speed if callable(speed) else (lambda t, s, c=float(speed): c)

    def rhs(t, y):
        s = min(max(y[0], lo), hi)
        n = np.linalg.norm(path.at(s)[1])
        return [u(t, s) / max(n, 1e-9)]

    def at_end(t, y):
        return hi - y[0]

    at_end.terminal = True
    t_eval = None if dt is None else np.arange(0.0, t_end + 0.5 * dt, dt)
    sol = solve_ivp(rhs, (0.0, t_end), [s0], t_eval=t_eval, events=at_end, rtol=rtol, atol=atol,
                    max_step=1.0 if dt is None else dt)
    return sol.t, np.minimum(sol.y[0], hi)
