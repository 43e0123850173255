"""Planar constant-curvature primitives and shortest Dubins paths.

Horizontal plane of local NED: x north, y east, heading psi from north towards
east, u(psi) = (cos psi, sin psi). A positive signed curvature kappa = dpsi/ds
turns clockwise seen from above (towards east when heading north). A circle is
given by its centre c and signed radius rho = 1/kappa; a point p on it with
heading u satisfies c = p + rho * perp(u), perp(u) = (-u_y, u_x). A point is
the degenerate circle rho = 0, so one tangent formula serves point-point,
point-circle and circle-circle joins (Dubins CSC words included).
"""

from __future__ import annotations

import math
from math import atan2, cos, hypot, pi, sin, sqrt

import numpy as np

__all__ = ["Prim", "tangent", "arc_angle", "end_pose", "evaluate", "dubins"]

TAU = 2.0 * pi
_SNAP = 1e-11  # an arc angle within this of a full turn (or of zero) is a zero turn (rounding)

# a primitive: (x, y, psi, kappa, length): start pose, signed curvature, horizontal length
Prim = tuple


def arc_angle(sign: float, psi_from: float, psi_to: float) -> float:
    """Turn angle in [0, 2 pi) needed to go from psi_from to psi_to turning with ``sign``."""
    a = (sign * (psi_to - psi_from)) % TAU
    return 0.0 if a > TAU - _SNAP or a < _SNAP else a


def tangent(c1, rho1: float, c2, rho2: float):
    """Directed tangent line leaving oriented circle (c1, rho1), arriving on (c2, rho2).

    Returns (p1, p2, psi, length) or None if it does not exist (|c2-c1| < |rho2-rho1|).
    """
    dx, dy = c2[0] - c1[0], c2[1] - c1[1]
    d2 = dx * dx + dy * dy
    delta = rho2 - rho1
    if d2 < delta * delta:
        return None
    L = sqrt(d2 - delta * delta)
    psi = atan2(dy, dx) - atan2(delta, L)
    px, py = -sin(psi), cos(psi)
    p1 = (c1[0] - rho1 * px, c1[1] - rho1 * py)
    p2 = (c2[0] - rho2 * px, c2[1] - rho2 * py)
    return p1, p2, psi, L


def end_pose(p: Prim) -> tuple[float, float, float]:
    x, y, psi, k, L = p
    if k == 0.0:
        return x + L * cos(psi), y + L * sin(psi), psi
    # chord form p0 + s sinc(k s / 2) u(psi + k s / 2): exact and free of the
    # cancellation of the centre form for huge radii
    h = 0.5 * k * L
    c = L * (sin(h) / h if h else 1.0)
    return x + c * cos(psi + h), y + c * sin(psi + h), psi + k * L


def evaluate(p: Prim, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x, y at horizontal offsets s (array) along primitive p."""
    x, y, psi, k, _ = p
    if k == 0.0:
        return x + s * cos(psi), y + s * sin(psi)
    h = 0.5 * k * s
    c = s * np.sinc(h / pi)
    a = psi + h
    return x + c * np.cos(a), y + c * np.sin(a)


def _heading_on(c, rho: float, p) -> float:
    """Heading at point p of the oriented circle (c, rho)."""
    wx, wy = (c[0] - p[0]) / rho, (c[1] - p[1]) / rho  # = perp(u) = (-u_y, u_x)
    return atan2(-wx, wy)


def dubins_words(p0, psi0: float, p1, psi1: float, R: float):
    """All feasible Dubins words: list of (length, [(kappa, length), ...])."""
    out = []
    n0 = (-sin(psi0), cos(psi0))
    n1 = (-sin(psi1), cos(psi1))
    for s1 in (1.0, -1.0):
        c1 = (p0[0] + s1 * R * n0[0], p0[1] + s1 * R * n0[1])
        for s2 in (1.0, -1.0):
            c2 = (p1[0] + s2 * R * n1[0], p1[1] + s2 * R * n1[1])
            t = tangent(c1, s1 * R, c2, s2 * R)
            if t is not None:
                _, _, psl, L = t
                a1, a2 = arc_angle(s1, psi0, psl), arc_angle(s2, psl, psi1)
                out.append((R * (a1 + a2) + L, [(s1 / R, R * a1), (0.0, L), (s2 / R, R * a2)]))
            if s1 == s2:  # CCC: middle circle of the opposite sense, tangent to both
                dx, dy = c2[0] - c1[0], c2[1] - c1[1]
                D = hypot(dx, dy)
                if 1e-12 * R < D < 4.0 * R:
                    h = sqrt(4.0 * R * R - 0.25 * D * D)
                    ex, ey = -dy / D, dx / D
                    for side in (1.0, -1.0):
                        c3 = (0.5 * (c1[0] + c2[0]) + side * h * ex, 0.5 * (c1[1] + c2[1]) + side * h * ey)
                        t1 = (0.5 * (c1[0] + c3[0]), 0.5 * (c1[1] + c3[1]))
                        t2 = (0.5 * (c2[0] + c3[0]), 0.5 * (c2[1] + c3[1]))
                        q1, q2 = _heading_on(c1, s1 * R, t1), _heading_on(c2, s2 * R, t2)
                        a1, a3, a2 = arc_angle(s1, psi0, q1), arc_angle(-s1, q1, q2), arc_angle(s2, q2, psi1)
                        out.append((R * (a1 + a2 + a3), [(s1 / R, R * a1), (-s1 / R, R * a3), (s2 / R, R * a2)]))
    return out


def dubins(p0, psi0: float, p1, psi1: float, R: float) -> tuple[float, list[Prim]]:
    """Shortest Dubins path (radius R) from pose (p0, psi0) to (p1, psi1).

    Returns (length, primitives); zero-length pieces are dropped.
    """
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    fwd, lat = dx * cos(psi0) + dy * sin(psi0), -dx * sin(psi0) + dy * cos(psi0)
    if fwd >= 0 and abs(lat) <= 1e-9 * max(1.0, R) and abs(math.remainder(psi1 - psi0, TAU)) <= 1e-9:
        # the goal lies straight ahead with the same heading: a line (the six words would
        # return a rounding-sized S-curve here)
        return fwd, ([(float(p0[0]), float(p0[1]), float(psi0), 0.0, fwd)] if fwd > 1e-12 else [])
    words = dubins_words(p0, psi0, p1, psi1, R)
    length, pieces = min(words, key=lambda w: w[0])
    prims: list[Prim] = []
    x, y, psi = float(p0[0]), float(p0[1]), float(psi0)
    for k, L in pieces:
        if L <= 1e-12:
            continue
        p = (x, y, psi, k, L)
        prims.append(p)
        x, y, psi = end_pose(p)
    return length, prims
