"""Mission shaping in front of the sliding-window planner.

The window planner interpolates way-points at unit sigma spacing. Mission legs
of very different lengths, sharp corners, depth steps and vertical legs make the
B-spline window overshoot or ask for paths a torpedo cannot fly. This stage
turns the mission into primitives the vehicle can fly -- lines, circular arcs of
radius >= R_min and helices (dissertation section 2.2, Remark 2.2.3, Fig. 2.4;
Dubins curves for the sharp turns) -- samples them evenly (spacing ds along the
3-D arc length) and streams the samples into the window.

Geometry (horizontal plane; conventions of ``dubins.py``):

* Every mission point is an *element*: a point, or a circle centred at the
  point (pass radius / orbit). Consecutive targets within ``merge_distance``
  (3-D) are merged (same anchor). A target horizontally within
  ``merge_distance`` of the previous one but at another depth is *stacked* on
  the same element (a vertical leg): the path passes the element's point and
  flies helix turns tangent there until it reaches the stacked depth.
* Legs are the tangent lines between consecutive elements (point-point: the
  segment; point-circle / circle-circle: the directed tangent).
* Corner at a point: fly-by fillet of radius R in [R_min, R_acc, R_leg] where
  R_acc = a / (sec(dpsi/2) - 1), a = acceptance - ds^2 / (8 R_min) (the sample
  chord lies up to ds^2/(8R) inside the arc, so the *samples* still pass within
  the acceptance), and R_leg = (L/2) / tan(dpsi/2) for the shorter adjacent leg
  (a fillet never uses more than half a leg, so neighbouring corners never
  overlap). The largest such R is used: it is the smoothest turn that honours
  the acceptance, growing up to the leg midpoints for gentle corners. If no
  R >= R_min fits (or ``through``), a fly-over turn: pass exactly through the
  point on the incoming leg, then the shortest Dubins path (R_min) to a pose on
  the outgoing leg at distance t in [0, L/2] (t of 9 candidates minimising the
  length to the leg midpoint).
* Pass radius: the arc of the circle between the incoming and outgoing tangent
  points; anchor at the arc's middle. Falls back to fly-by (info) if the
  previous element or the next point lies inside the circle.
* Orbit: the circle is entered on the incoming tangent (anchor there), flown
  orbit_turns times at the target's depth and left on the outgoing tangent.
  A stacked next target (same horizontal point, other depth -- the
  NAV_LOITER_TO_ALT case) makes the orbit the helix to that depth (more turns
  if the flight-path angle needs them). Simplification of "next target within
  the orbit radius": only a target at the centre (within merge_distance) is a
  depth goal of the orbit; any other target inside the circle makes the circle
  impossible and the orbit is flown as whole turns of a circle tangent at the
  point instead (info). An infinite orbit is generated lazily; targets pushed
  after it are never reached (no anchor).
* Depth is piecewise linear in horizontal arc length between depth knots
  (anchors, orbit ends). If a knot-to-knot piece climbs steeper than
  max_climb, whole turns (a helix) are inserted at its start, tangent to the
  path there (same sense and radius as the arc it sits on, R_min otherwise), so
  position and heading stay continuous.
* Start pose: a Dubins lead-in from the start pose to the first element's
  entry pose (heading of the first leg), with helix turns if too steep.

Sampling: within a *stretch* samples are at arc lengths j * ds from the
stretch origin. A stretch ends at every point the path must pass exactly
(fly-over / through points, the end, entries of gentle stretches); there the
last up to three regular steps and the remainder are shared equally, so each
step there is in [0.75 ds, ds) (a stretch shorter than ds is one short step),
and the exact point is a sample.

Gentle stretches pass through unchanged: an interior corner k is gentle if
targets k-1, k, k+1 are plain single points (no pass radius, orbit, stacking),
its horizontal turn is <= 20 deg, the horizontal three-point circumradius is
>= 2 R_min, both adjacent legs are 3-D lengths in [ds/2, 1.5 ds] with length
ratio <= 1.5 and slope within max_climb. A run of gentle corners a..b emits the
targets a-1..b+1 themselves as samples (anchors at their integer indices).
Runs may not share a boundary target (a corner right after a run's exit
target cannot start a new run). The path enters a run with a Dubins that
arrives at target a-1 with the heading of the chord (a-1, a) and leaves it at
b+1 with a fly-over turn from the chord (b, b+1). The [ds/2, 1.5 ds] band keeps
spacing jumps at run boundaries within 2x.

Streaming: each decision uses only a few neighbouring targets; samples are
released once no later push can change them (every sample is a pure function
of its index and of final primitives, so streaming output equals batch output
bit for bit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from math import atan2, cos, hypot, isfinite, pi, sin, sqrt

import numpy as np

from . import dubins as _d
from .dubins import TAU, arc_angle, dubins, end_pose, tangent

__all__ = ["ShapeLimits", "Target", "Pose", "MissionShaper", "ShapedPath", "ShapingError", "shape"]

GENTLE_TURN = math.radians(20.0)
GENTLE_RATIO = 1.5
GENTLE_BAND = (0.5, 1.5)  # gentle legs: 3-D length in this band times ds
_FIT = 3  # regular steps shared with the remainder at a stretch end
_TINY = 1e-9


class ShapingError(ValueError):
    """Input the shaper cannot serve; ``key`` names the target if any."""

    def __init__(self, message: str, key: int | None = None):
        super().__init__(message if key is None else f"target {key}: {message}")
        self.key = key


def _finite(x) -> bool:
    try:
        return isfinite(float(x))
    except (TypeError, ValueError):
        return False


@dataclass(frozen=True)
class ShapeLimits:
    turn_radius: float
    max_climb_deg: float = 25.0
    spacing: float = 3.0
    merge_distance: float = 0.1

    def __post_init__(self):
        for name in ("turn_radius", "max_climb_deg", "spacing", "merge_distance"):
            v = getattr(self, name)
            if isinstance(v, bool) or not _finite(v):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        if self.turn_radius <= 0:
            raise ValueError(f"turn_radius must be > 0, got {self.turn_radius!r}")
        if not 0 < self.max_climb_deg < 90:
            raise ValueError(f"max_climb_deg must be in (0, 90), got {self.max_climb_deg!r}")
        if self.spacing <= 0:
            raise ValueError(f"spacing must be > 0, got {self.spacing!r}")
        if self.merge_distance < 0:
            raise ValueError(f"merge_distance must be >= 0, got {self.merge_distance!r}")


@dataclass(frozen=True)
class Target:
    ned: tuple[float, float, float]
    key: int
    acceptance: float = 2.0
    pass_radius: float = 0.0
    through: bool = False
    orbit_turns: float = 0.0
    orbit_radius: float = 0.0


@dataclass(frozen=True)
class Pose:
    ned: tuple[float, float, float]
    psi: float


@dataclass(frozen=True)
class ShapedPath:
    points: np.ndarray
    anchors: dict[int, float]
    info: list[str]


def _ned(v, what, key=None) -> tuple[float, float, float]:
    try:
        x, y, z = v
        p = (float(x), float(y), float(z))
    except (TypeError, ValueError):
        raise ShapingError(f"{what} must be 3 numbers, got {v!r}", key) from None
    if not all(isfinite(c) for c in p):
        raise ShapingError(f"{what} must be finite, got {list(p)}", key)
    return p


class _Elem:
    """A horizontal mission point with one or more depth goals (stacked targets)."""

    __slots__ = ("t", "xy", "goals", "circle", "rho", "loiter_rho", "turns", "orbit")

    def __init__(self, t: Target, ned):
        self.t = t
        self.xy = (ned[0], ned[1])
        self.goals: list[list] = [[ned[2], [t.key], ned]]  # [z, keys, ned of the first target]
        self.circle: bool | None = None  # decided type
        self.rho = 0.0  # signed radius if circle
        self.orbit = t.orbit_turns > 0
        self.turns = float(t.orbit_turns)
        self.loiter_rho = 0.0

    @property
    def plain(self) -> bool:
        return len(self.goals) == 1 and self.t.pass_radius == 0 and not self.orbit


# path items
class _Knot:
    __slots__ = ("x", "y", "psi", "z", "goal", "exact", "refine", "loiter")

    def __init__(self, x, y, psi, z, goal=None, exact=False, refine=True, loiter=1.0):
        self.x, self.y, self.psi, self.z = x, y, psi, z
        self.goal, self.exact, self.refine, self.loiter = goal, exact, refine, loiter


class _Gentle:
    __slots__ = ("pos", "goal")

    def __init__(self, pos, goal):
        self.pos, self.goal = pos, goal


class MissionShaper:
    """Streaming mission shaper: push targets, take final samples and anchors."""

    def __init__(self, limits: ShapeLimits, start: Pose | None = None):
        if not isinstance(limits, ShapeLimits):
            raise ValueError("limits must be a ShapeLimits")
        self.limits = limits
        self.R = float(limits.turn_radius)
        self.ds = float(limits.spacing)
        self.tan = math.tan(math.radians(limits.max_climb_deg))
        self.merge = float(limits.merge_distance)
        if start is not None:
            p = _ned(start.ned, "start position")
            if not _finite(start.psi):
                raise ShapingError(f"start heading must be finite, got {start.psi!r}")
            start = Pose(p, float(start.psi))
        self.start = start
        self.info: list[str] = []
        self._el: list[_Elem] = []
        self._last_ned = None
        self._finished = False
        self._infinite = False
        # decision progress
        self._ntype = 0  # elements whose circle/point type is decided
        self._legs: list = []  # leg k between elements k and k+1: (A, B, psi, L)
        self._eg: list[bool] = []  # effective gentle corner flags
        self._nbody = 0
        self._c_out = 0.0  # consumption of the last built element on its outgoing leg
        # segment processor
        self._seg_knot: _Knot | None = None
        self._seg_prims: list = []
        # sampler
        self._st_open = False
        self._st_i0 = 0  # global index of the stretch origin sample
        self._st_prims: list = []  # (S0, L3, prim, z0, m, f)
        self._st_p0 = 0  # first primitive still needed for sampling
        self._st_S = 0.0  # 3-D length of final primitives in the stretch
        self._st_j = 1  # next regular sample index
        self._st_pos: np.ndarray | None = None  # positions after closing
        self._st_anchors: list = []  # (S, knot) awaiting resolution
        self._st_inf = False
        self._pts = np.empty((1024, 3))
        self._n = 0  # samples computed
        self._taken = 0
        self._anchors_out: list[tuple[int, float]] = []
        self._anchors_given = 0

    # ------------------------------------------------------------------ input
    def push(self, target: Target) -> None:
        if self._finished:
            raise ShapingError("shaper is finished; no more targets accepted", getattr(target, "key", None))
        if not isinstance(target, Target):
            raise ShapingError(f"expected a Target, got {target!r}")
        key = target.key
        ned = _ned(target.ned, "position", key)
        for name in ("acceptance", "pass_radius", "orbit_radius"):
            v = getattr(target, name)
            if isinstance(v, bool) or not _finite(v):
                raise ShapingError(f"{name} must be a finite number, got {v!r}", key)
        if target.acceptance < 0:
            raise ShapingError(f"acceptance must be >= 0, got {target.acceptance!r}", key)
        ot = target.orbit_turns
        try:
            ot = float(ot)
        except (TypeError, ValueError):
            raise ShapingError(f"orbit_turns must be a number, got {target.orbit_turns!r}", key) from None
        if math.isnan(ot) or ot < 0 or ot == -math.inf:
            raise ShapingError(f"orbit_turns must be >= 0 (or math.inf), got {target.orbit_turns!r}", key)
        if self._infinite or (self._el and self._el[-1].orbit and self._el[-1].turns == math.inf):
            self.info.append(f"target {key}: after an infinite orbit, never reached")
        last = self._last_ned
        if last is not None and math.dist(ned, last) < self.merge:
            self._el[-1].goals[-1][1].append(key)
            self._strictest(self._el[-1], target)
            self.info.append(f"target {key}: within {self.merge} m of the previous target, merged")
        elif last is not None and hypot(ned[0] - self._el[-1].xy[0], ned[1] - self._el[-1].xy[1]) < self.merge:
            self._el[-1].goals.append([ned[2], [key], ned])
            self._strictest(self._el[-1], target)
            self.info.append(f"target {key}: vertical leg ({ned[2] - last[2]:+.2f} m), helix at the point")
            self._last_ned = ned
        else:
            self._el.append(_Elem(target, ned))
            self._last_ned = ned
        self._advance()

    @staticmethod
    def _strictest(e: _Elem, t: Target) -> None:
        """A merged or stacked target shares its element's corner: the strictest requirement wins."""
        if t.acceptance < e.t.acceptance or (t.through and not e.t.through):
            e.t = replace(e.t, acceptance=min(t.acceptance, e.t.acceptance), through=e.t.through or t.through)

    def finish(self) -> None:
        if self._finished:
            return
        self._finished = True
        self._advance()
        if self._nbody == 0 and self.start is not None and self._seg_knot is None and not self._infinite:
            s = self.start
            self._item(_Knot(s.ned[0], s.ned[1], s.psi, s.ned[2], exact=True, loiter=self.R))
        if self._st_open and not self._infinite:
            k = self._seg_knot
            self._close((k.x, k.y, k.z))
        self._st_open = False

    # ---------------------------------------------------------------- output
    @property
    def emitted(self) -> int:
        return self._taken

    @property
    def done(self) -> bool:
        return self._finished and not self._st_inf and self._taken == self._n

    def take(self, max_samples: int | None = None):
        if max_samples is not None and max_samples < 0:
            raise ValueError("max_samples must be >= 0")
        avail = self._n - self._taken
        want = avail if max_samples is None else min(max_samples, avail)
        if self._st_inf and (max_samples is None or want < max_samples):
            extra = self._turn_samples() if max_samples is None else max_samples - want
            self._extend_infinite(extra)
            avail = self._n - self._taken
            want = avail if max_samples is None else min(max_samples, avail)
        a, b = self._taken, self._taken + want
        pts = [tuple(r) for r in self._pts[a:b].tolist()]
        self._taken = b
        out = []
        while self._anchors_given < len(self._anchors_out):
            key, s = self._anchors_out[self._anchors_given]
            if math.ceil(s) >= b:
                break
            out.append((key, s))
            self._anchors_given += 1
        return pts, out

    # ------------------------------------------------------------ decisions
    def _closed(self, k: int) -> bool:
        return k + 1 < len(self._el) or self._finished

    def _is_last(self, k: int) -> bool:
        return self._finished and k == len(self._el) - 1

    def _advance(self) -> None:
        el = self._el
        progress = True
        while progress:
            progress = False
            k = self._ntype
            if k < len(el) and self._closed(k):
                self._decide_type(k)
                self._ntype += 1
                progress = True
            k = len(self._legs)
            if k + 1 < self._ntype:
                a, b = el[k], el[k + 1]
                t = tangent(a.xy, a.rho, b.xy, b.rho)
                if t is None:  # cannot happen after the type decisions; be safe
                    t = tangent(a.xy, 0.0, b.xy, 0.0)
                self._legs.append(t)
                progress = True
            k = len(self._eg)
            if self._eg_known(k):
                self._eg.append(self._gentle(k) and (k < 1 or self._eg[k - 1] or k < 2 or not self._eg[k - 2]))
                progress = True
            k = self._nbody
            if k < self._ntype and not self._infinite and self._body_ready(k):
                self._body(k)
                self._nbody += 1
                progress = True

    def _eg_known(self, k: int) -> bool:
        n = len(self._el)
        return k < n and (self._closed(k + 1) if k + 1 < n else self._finished)

    def _body_ready(self, k: int) -> bool:
        if k > 0 and len(self._legs) < k:
            return False
        if not self._is_last(k) and len(self._legs) < k + 1:
            return False
        need = k + 1 if self._is_last(k) else k + 2
        return len(self._eg) >= min(need, len(self._el))

    def _eg_at(self, k: int) -> bool:
        return 0 <= k < len(self._eg) and self._eg[k]

    def _decide_type(self, k: int) -> None:
        e = self._el[k]
        t = e.t
        e.circle = False
        if not (t.pass_radius != 0 or e.orbit):
            return
        if e.orbit:
            r = max(abs(t.orbit_radius), self.R)
            rho = -r if t.orbit_radius < 0 else r
        else:
            r = max(abs(t.pass_radius), self.R)
            rho = r if t.pass_radius > 0 else -r
        ok, why = True, ""
        if k > 0:
            p = self._el[k - 1]
            tg = tangent(p.xy, p.rho, e.xy, rho)
            if tg is None or tg[3] < 1e-6 * r:
                ok, why = False, "previous point inside the circle"
        if ok and k + 1 < len(self._el):
            n = self._el[k + 1]
            if hypot(n.xy[0] - e.xy[0], n.xy[1] - e.xy[1]) <= r * (1 + 1e-6):
                ok, why = False, "next point inside the circle"
        if ok:
            e.circle, e.rho = True, rho
            if e.orbit:
                self.info.append(f"target {t.key}: orbit r={r:g} m, {e.turns:g} turns")
            else:
                self.info.append(f"target {t.key}: pass at radius {r:g} m ({'cw' if rho > 0 else 'ccw'})")
        elif e.orbit:
            n = math.ceil(e.turns) if e.turns != math.inf else math.inf
            self.info.append(f"target {t.key}: orbit circle impossible ({why}); {n} turns of r={r:g} m tangent at the point")
            e.turns = n
            e.rho = 0.0
            e.loiter_rho = rho
        else:
            self.info.append(f"target {t.key}: pass radius impossible ({why}), fly-by")

    def _gentle(self, k: int) -> bool:
        el = self._el
        if k < 1 or k + 1 >= len(el):
            return False
        a, b, c = el[k - 1], el[k], el[k + 1]
        if not (a.plain and b.plain and c.plain):
            return False
        P = [np.array(e.goals[0][2]) for e in (a, b, c)]
        ds = self.ds
        lens = []
        for p, q in ((P[0], P[1]), (P[1], P[2])):
            L3 = float(np.linalg.norm(q - p))
            Lh = hypot(*(q - p)[:2])
            if not (GENTLE_BAND[0] * ds <= L3 <= GENTLE_BAND[1] * ds) or abs(q[2] - p[2]) > Lh * self.tan:
                return False
            lens.append(Lh)
        if max(lens) > GENTLE_RATIO * min(lens):
            return False
        u, v = P[1][:2] - P[0][:2], P[2][:2] - P[1][:2]
        cr = u[0] * v[1] - u[1] * v[0]
        turn = abs(atan2(cr, u @ v))
        if turn > GENTLE_TURN:
            return False
        if abs(cr) > 0:
            w = P[2][:2] - P[0][:2]
            if lens[0] * lens[1] * hypot(*w) / (2 * abs(cr)) < 2 * self.R:
                return False
        return True

    # -------------------------------------------------------------- geometry
    def _dubins_best(self, pose0, line_p, psi1, Lmax, forward: bool):
        """Fly-over (forward) or entry (backward) Dubins with the leg offset t in [0, Lmax]."""
        best = None
        u = (cos(psi1), sin(psi1))
        for j in range(9):
            t = Lmax * j / 8
            if forward:
                p1 = (line_p[0] + t * u[0], line_p[1] + t * u[1])
                L, _ = dubins(pose0[:2], pose0[2], p1, psi1, self.R)
            else:
                p0 = (line_p[0] - t * u[0], line_p[1] - t * u[1])
                L, _ = dubins(p0, psi1, pose0[:2], pose0[2], self.R)
            if best is None or L - t < best[0] - 1e-12:
                best = (L - t, t)
        t = best[1]
        if forward:
            _, prims = dubins(pose0[:2], pose0[2], (line_p[0] + t * u[0], line_p[1] + t * u[1]), psi1, self.R)
        else:
            _, prims = dubins((line_p[0] - t * u[0], line_p[1] - t * u[1]), psi1, pose0[:2], pose0[2], self.R)
        return t, prims

    def _body(self, k: int) -> None:
        el, e = self._el, self._el[k]
        R = self.R
        last = self._is_last(k)
        leg_in = self._legs[k - 1] if k > 0 else None
        leg_out = None if last else self._legs[k]
        g_prev, g_k, g_next = self._eg_at(k - 1), self._eg_at(k), self._eg_at(k + 1)
        lead = k == 0 and self.start is not None
        x, y = e.xy
        z0 = e.goals[0][2]
        key = e.t.key
        items: list = []
        c_in = c_out = 0.0

        def knot(px, py, psi, goal, exact, refine=True, loiter=R):
            return _Knot(px, py, psi, goal[0], goal, exact, refine, loiter)

        if lead:
            s = self.start
            items.append(_Knot(s.ned[0], s.ned[1], s.psi, s.ned[2], exact=True, loiter=R))

        def lead_in(px, py, psi):
            s = self.start
            _, pr = dubins(s.ned[:2], s.psi, (px, py), psi, R)
            items.extend(pr)
            if pr:
                items[0].loiter = math.copysign(R, pr[0][3]) if pr[0][3] else R

        tail: list = []  # outgoing construction
        stop = False  # an infinite orbit: nothing after it
        if g_k:
            items.append(_Gentle(e.goals[0][2], e.goals[0]))
        elif g_next:  # entry of a gentle run: arrive at the point with the chord heading
            n = el[k + 1].xy
            psi_c = atan2(n[1] - y, n[0] - x)
            if leg_in is not None:
                c_in, pr = self._dubins_best((x, y, psi_c), (x, y), leg_in[2], 0.5 * leg_in[3], forward=False)
                items.extend(pr)
            elif lead:
                lead_in(x, y, psi_c)
            items.append(knot(x, y, psi_c, e.goals[0], True))
            self.info.append(f"target {key}: gentle stretch starts, way-points passed through as samples")
        elif g_prev:  # exit of a gentle run
            p = el[k - 1].xy
            psi_c = atan2(y - p[1], x - p[0])
            kn = knot(x, y, psi_c, e.goals[0], True)
            items.append(kn)
            if leg_out is not None:
                c_out, tail = self._dubins_best((x, y, psi_c), leg_out[0], leg_out[2], 0.5 * leg_out[3], forward=True)
                if tail and tail[0][3]:
                    kn.loiter = math.copysign(R, tail[0][3])
        elif e.circle:
            rho, r = e.rho, abs(e.rho)
            sg = 1.0 if rho > 0 else -1.0
            if leg_out is not None:
                xo, yo, psio = leg_out[0][0], leg_out[0][1], leg_out[2]
            if leg_in is not None:
                xe, ye, psie = leg_in[1][0], leg_in[1][1], leg_in[2]
            elif lead:
                s = self.start
                tg = tangent(s.ned[:2], 0.0, e.xy, rho)
                if tg is not None and tg[3] > 1e-6 * r:
                    (xe, ye), psie = tg[1], tg[2]
                else:
                    psie = s.psi
                    xe, ye = x + rho * sin(psie), y - rho * cos(psie)
                lead_in(xe, ye, psie)
            elif leg_out is not None:
                xe, ye, psie = xo, yo, psio
            else:
                xe, ye, psie = x + rho * sin(0.0), y - rho * cos(0.0), 0.0
            if leg_out is None:
                xo, yo, psio = xe, ye, psie
            a = arc_angle(sg, psie, psio) if (leg_in is not None or lead) and leg_out is not None else 0.0
            goals = e.goals
            if e.orbit:
                items.append(knot(xe, ye, psie, goals[0], False, False, rho))
                L = TAU * r * e.turns
                orb = (xe, ye, psie, 1.0 / rho, L)
                items.append(orb)
            if e.orbit and L == math.inf:
                stop = True
            elif e.orbit:
                xq, yq, psiq = end_pose(orb)
                if len(goals) == 1:
                    items.append(_Knot(xq, yq, psiq, goals[0][0], None, False, False, rho))
                for g in goals[1:]:
                    items.append(knot(xq, yq, psiq, g, False, False, rho))
                a = arc_angle(sg, psiq, psio) if leg_out is not None else 0.0
                if a > 0:
                    items.append((xq, yq, psiq, 1.0 / rho, r * a))
            else:
                half = (xe, ye, psie, 1.0 / rho, 0.5 * r * a)
                if a > 0:
                    items.append(half)
                xm, ym, psim = end_pose(half)
                for g in goals:
                    items.append(knot(xm, ym, psim, g, False, False, rho))
                if a > 0:
                    items.append((xm, ym, psim, 1.0 / rho, 0.5 * r * a))
        else:  # a point: start, end, fly-by or fly-over
            through = e.t.through
            if leg_in is None or leg_out is None:
                if leg_in is None and lead:
                    if leg_out is not None:
                        psi_t = leg_out[2]
                    else:
                        s = self.start
                        dx, dy = x - s.ned[0], y - s.ned[1]
                        psi_t = atan2(dy, dx) if hypot(dx, dy) >= self.merge else s.psi
                    lead_in(x, y, psi_t)
                    psi = psi_t
                else:
                    psi = leg_in[2] if leg_in is not None else (leg_out[2] if leg_out is not None else 0.0)
                anchor = [knot(x, y, psi, e.goals[0], True)]
            else:
                pi_, po = leg_in[2], leg_out[2]
                dpsi = math.remainder(po - pi_, TAU)
                th = abs(dpsi)
                Rf = 0.0
                # a depth kink at the anchor: the sample chord misses the anchor's depth by
                # up to ds/4 |m_in - m_out| <= ds/4 (|m_in| + |m_out|), |m| <= tan(max_climb)
                z_prev = el[k - 1].goals[-1][0]
                z_next = el[k + 1].goals[0][0]
                kinks = (z0 != z_prev) + (e.goals[-1][0] != z_next or len(e.goals) > 1)
                dz_kink = 0.25 * self.ds * self.tan * kinks
                if th <= 1e-9 and e.t.acceptance < dz_kink + 1e-12:
                    through = True
                if th > 1e-9 and not through:
                    acc = e.t.acceptance - self.ds ** 2 / (8 * R) - dz_kink
                    sec1 = 1.0 / cos(0.5 * th) - 1.0 if th < pi else math.inf
                    r_acc = (acc / sec1 if sec1 > 0 else math.inf) if acc > 0 else 0.0
                    r_leg = 0.5 * min(leg_in[3], leg_out[3]) / math.tan(0.5 * th) if th < pi else 0.0
                    Rf = min(r_acc, r_leg)
                if th <= 1e-9:
                    anchor = [knot(x, y, pi_, e.goals[0], through)]
                elif Rf >= R:
                    T = Rf * math.tan(0.5 * th)
                    c_in = c_out = T
                    kap = math.copysign(1.0 / Rf, dpsi)
                    a1 = (x - T * cos(pi_), y - T * sin(pi_), pi_, kap, 0.5 * Rf * th)
                    items.append(a1)
                    xm, ym, psim = end_pose(a1)
                    anchor = [knot(xm, ym, psim, e.goals[0], False, True, math.copysign(R, dpsi))]
                    tail = [(xm, ym, psim, kap, 0.5 * Rf * th)]
                else:
                    why = "through (spline) way-point" if through else (
                        f"corner {math.degrees(th):.0f} deg too sharp for fly-by")
                    c_out, tail = self._dubins_best((x, y, pi_), leg_out[0], po, 0.5 * leg_out[3], forward=True)
                    lo = math.copysign(R, tail[0][3]) if tail and tail[0][3] else R
                    anchor = [knot(x, y, pi_, e.goals[0], True, True, lo)]
                    self.info.append(f"target {key}: {why}, fly-over turn")
            kn = anchor[0]
            items.append(kn)
            if e.orbit:  # orbit fallback: whole turns of a circle tangent at the point
                rho = e.loiter_rho
                kn.loiter = rho
                orb = (kn.x, kn.y, kn.psi, 1.0 / rho, TAU * abs(rho) * e.turns)
                items.append(orb)
                stop = e.turns == math.inf
                if len(e.goals) == 1 and not stop:
                    items.append(_Knot(kn.x, kn.y, kn.psi, kn.z, None, kn.exact, kn.refine, rho))
            for g in ([] if stop else e.goals[1:]):
                items.append(_Knot(kn.x, kn.y, kn.psi, g[0], g, kn.exact, kn.refine, kn.loiter))
        # the incoming leg's middle straight line goes first
        if leg_in is not None and not (g_prev or g_k):
            L = leg_in[3] - self._c_out - c_in
            if L > 1e-12:
                px, py = leg_in[0]
                ps = leg_in[2]
                items.insert(0, (px + self._c_out * cos(ps), py + self._c_out * sin(ps), ps, 0.0, L))
        if not stop:
            items.extend(tail)
        self._c_out = c_out
        self._emit(items)

    # -------------------------------------------------- segments and sampling
    def _emit(self, items) -> None:
        for it in items:
            self._item(it)
            if self._infinite:
                return

    def _item(self, it) -> None:
        if isinstance(it, tuple):
            if it[4] <= 0:
                return
            self._seg_prims.append(it)
            if it[4] == math.inf:
                self._finalize_segment(None)
            return
        if isinstance(it, _Gentle):
            if self._st_open:
                self._close(None)
            self._seg_knot = None
            self._seg_prims = []
            self._sample(np.array([it.pos], float))
            for key in it.goal[1]:
                self._anchors_out.append((key, float(self._n - 1)))
            return
        # a knot
        if not self._st_open:
            self._open(it)
        else:
            self._finalize_segment(it)
            if it.exact:
                self._close((it.x, it.y, it.z))
                self._open(it, emit=False)
            elif it.goal is not None:
                self._st_anchors.append((self._st_S, it))
        self._seg_knot = it
        self._seg_prims = []
        self._release()

    def _finalize_segment(self, end: _Knot | None) -> None:
        k0 = self._seg_knot
        prims = self._seg_prims
        Lh = sum(p[4] for p in prims)
        if end is None:  # infinite orbit: flat
            m, dz = 0.0, 0.0
        else:
            dz = end.z - k0.z
            if abs(dz) > Lh * self.tan * (1 + 1e-12) + 1e-12:
                r = abs(k0.loiter)
                n = math.ceil((abs(dz) / self.tan - Lh) / (TAU * r) - 1e-9)
                n = max(n, 1)
                prims = [(k0.x, k0.y, k0.psi, 1.0 / k0.loiter, TAU * r * n)] + prims
                Lh += TAU * r * n
                key = end.goal[1][0] if end.goal else "orbit"
                self.info.append(f"target {key}: {abs(dz):.1f} m depth change on {Lh - TAU * r * n:.1f} m of path, "
                                 f"{n}-turn helix (r={r:g} m)")
            m = dz / Lh if Lh > 0 else 0.0
        f = sqrt(1.0 + m * m)
        zs = k0.z
        for p in prims:
            L3 = p[4] * f
            self._st_prims.append((self._st_S, L3, p, zs, m, f))
            if L3 == math.inf:
                self._st_inf = True
                self._infinite = True
                self.info.append("infinite orbit: samples generated on demand")
                return
            self._st_S += L3
            zs = zs + m * p[4]

    def _open(self, kn: _Knot, emit: bool = True) -> None:
        if emit:
            self._sample(np.array([[kn.x, kn.y, kn.z]]))
        self._st_open = True
        self._st_i0 = self._n - 1
        self._st_prims = []
        self._st_p0 = 0
        self._st_S = 0.0
        self._st_j = 1
        self._st_anchors = []
        if kn.goal is not None:
            for key in kn.goal[1]:
                self._anchors_out.append((key, float(self._st_i0)))

    def _positions(self, j0: int, j1: int) -> np.ndarray:
        return np.arange(j0, j1, dtype=float) * self.ds

    def _release(self) -> None:
        if not self._st_open or self._st_inf:
            return
        jmax = math.floor((self._st_S - (_FIT + 1) * self.ds) / self.ds)
        if jmax >= self._st_j:
            self._sample(self._eval(self._positions(self._st_j, jmax + 1)))
            self._st_j = jmax + 1
        self._resolve(False)

    def _close(self, end) -> None:
        """End the open stretch at its final length, the last sample being ``end``."""
        Lam = self._st_S
        ds = self.ds
        if Lam > 1e-9 * max(1.0, ds) and end is not None:
            N = math.floor(Lam / ds)
            r = Lam - N * ds
            if r < 1e-9 * ds and N >= 1:
                pos = np.concatenate([self._positions(1, N), [Lam]])
            else:
                mfit = min(_FIT, N)
                step = (mfit * ds + r) / (mfit + 1)
                pos = np.concatenate([self._positions(1, N - mfit + 1), (N - mfit) * ds + step * np.arange(1, mfit + 1), [Lam]])
            new = pos[self._st_j - 1:]
            pts = self._eval(new[:-1]) if len(new) > 1 else np.empty((0, 3))
            self._sample(np.vstack([pts, np.array([end], float)]))
            self._st_pos = np.concatenate([[0.0], pos])
        else:
            self._st_pos = np.array([0.0])
        self._resolve(True)
        self._st_open = False

    def _resolve(self, closed: bool) -> None:
        """Fractional sample index of pending anchors whose neighbourhood is sampled."""
        ds, i0 = self.ds, self._st_i0
        while self._st_anchors:
            S, kn = self._st_anchors[0]
            if closed:
                idx = float(np.interp(S, self._st_pos, np.arange(len(self._st_pos))))
                hi = i0 + len(self._st_pos) - 1
            else:
                idx = S / ds
                if idx + 3 > self._st_j - 1:
                    return
                hi = self._n - 1
            s = i0 + idx
            if kn.refine and hi > i0:
                q = np.array(kn.goal[2])
                lo = max(i0, math.floor(s) - 1)
                up = min(hi - 1, math.floor(s) + 1)
                a = self._pts[lo:up + 1]
                b = self._pts[lo + 1:up + 2]
                d = b - a
                dd = np.einsum("ij,ij->i", d, d)
                t = np.clip(np.einsum("ij,ij->i", q - a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
                dist = np.linalg.norm(a + t[:, None] * d - q, axis=1)
                i = int(np.argmin(dist))
                s = lo + i + float(t[i])
            for key in kn.goal[1]:
                self._anchors_out.append((key, s))
            self._st_anchors.pop(0)

    def _eval(self, S: np.ndarray) -> np.ndarray:
        out = np.empty((len(S), 3))
        if not len(S):
            return out
        # primitives wholly before the first requested position are never needed again
        prims, p0 = self._st_prims, self._st_p0
        first = S[0]
        while p0 + 1 < len(prims) and prims[p0 + 1][0] <= first:
            p0 += 1
        self._st_p0 = p0
        prims = prims[p0:]
        starts = np.array([p[0] for p in prims])
        idx = np.clip(np.searchsorted(starts, S, side="right") - 1, 0, len(prims) - 1)
        for i in np.unique(idx):
            S0, L3, p, z0, m, f = prims[i]
            sel = idx == i
            sh = np.clip(S[sel] - S0, 0.0, L3) / f
            xs, ys = _d.evaluate(p, sh)
            out[sel, 0], out[sel, 1], out[sel, 2] = xs, ys, z0 + m * sh
        return out

    def _sample(self, pts: np.ndarray) -> None:
        n = len(pts)
        if self._n + n > len(self._pts):
            grown = np.empty((max(2 * len(self._pts), self._n + n), 3))
            grown[: self._n] = self._pts[: self._n]
            self._pts = grown
        self._pts[self._n : self._n + n] = pts
        self._n += n

    def _turn_samples(self) -> int:
        p = self._st_prims[-1]
        return max(1, math.ceil(TAU / abs(p[2][3]) / self.ds))

    def _extend_infinite(self, count: int) -> None:
        if count <= 0:
            return
        j0 = self._st_j
        self._sample(self._eval(self._positions(j0, j0 + count)))
        self._st_j = j0 + count
        self._resolve(False)


def shape(targets, limits: ShapeLimits, start: Pose | None = None) -> ShapedPath:
    """Batch shaping: push all targets, finish, take every sample."""
    targets = list(targets)
    for t in targets:
        if isinstance(t, Target) and _finite_turns(t.orbit_turns) is False:
            raise ShapingError("an infinite orbit has no end; use MissionShaper for lazy samples", t.key)
    sh = MissionShaper(limits, start)
    for t in targets:
        sh.push(t)
    sh.finish()
    pts, anchors = sh.take()
    return ShapedPath(np.array(pts, float).reshape(-1, 3), dict(anchors), list(sh.info))


def _finite_turns(v) -> bool:
    try:
        return float(v) != math.inf
    except (TypeError, ValueError):
        return True
