"""Path primitives sampled into way-points (dissertation figs. 2.4-2.6, eq. 7.1).

Interpolating these samples with either planner regenerates the primitive.
All positions are local NED metres (z down, so positive z is depth).
"""

from __future__ import annotations

import numpy as np

__all__ = ["line", "arc", "helix", "spiral_7_1", "table_7_1"]


def _count(n: int) -> int:
    if int(n) != n or n < 2:
        raise ValueError(f"need at least 2 samples, got {n!r}")
    return int(n)


def line(start, end, n: int) -> np.ndarray:
    """n equally spaced way-points from ``start`` to ``end``."""
    t = np.linspace(0.0, 1.0, _count(n))[:, None]
    a, b = np.asarray(start, float), np.asarray(end, float)
    return a + t * (b - a)


def helix(center, radius: float, angle0: float, angle1: float, n: int, z0: float = 0.0,
          dz_per_rad: float = 0.0) -> np.ndarray:
    """n way-points on a helix about a vertical axis through ``center`` (x, y).

    The angle is measured from north (x) towards east (y); depth changes by
    ``dz_per_rad`` metres per radian. dz_per_rad = 0 gives a circular arc.
    """
    if radius <= 0:
        raise ValueError(f"radius must be positive, got {radius}")
    a = np.linspace(angle0, angle1, _count(n))
    cx, cy = np.asarray(center, float)[:2]
    return np.column_stack([cx + radius * np.cos(a), cy + radius * np.sin(a), z0 + dz_per_rad * (a - angle0)])


def arc(center, radius: float, angle0: float, angle1: float, n: int, z: float = 0.0) -> np.ndarray:
    """n way-points on a horizontal circular arc at depth z."""
    return helix(center, radius, angle0, angle1, n, z0=z)


def spiral_7_1(sigma) -> np.ndarray:
    """The descending spiral (7.1): x = -50 cos s, y = 50 sin s, z = 3 s."""
    s = np.asarray(sigma, float)
    return np.stack([-50 * np.cos(s), 50 * np.sin(s), 3 * s], axis=-1)


def table_7_1(printed: bool = False) -> np.ndarray:
    """The 76 way-points of Table 7.1 (on-line scenario, section 7.1.2).

    Point k (0-based) is (50 sin 10k deg, 50 cos 10k deg, 0.4 + 0.2 k), rounded
    to 2 decimals as printed. The printed x_3 = 18.35 is a typo for 17.10
    (= 50 sin 20 deg); ``printed=True`` reproduces the printed table.
    """
    k = np.arange(76)
    a = np.deg2rad(10.0 * k)
    pts = np.column_stack([np.round(50 * np.sin(a), 2), np.round(50 * np.cos(a), 2), np.round(0.4 + 0.2 * k, 2)])
    pts[pts == 0.0] = 0.0  # no negative zeros
    if printed:
        pts[2, 0] = 18.35
    return pts
