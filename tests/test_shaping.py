"""Mission shaping (planner/shaping.py): flyable primitives sampled evenly.

Tolerances (R = R_min, ds = spacing, chords of arcs of radius >= R):
* sample chord of an arc: length 2 r sin(ds / 2r) >= ds (1 - ds^2 / (24 R^2)), so
  uniform steps lie in [ds (1 - EPS_CHORD), ds] with EPS_CHORD = ds^2/(24 R^2) (+ 1e-9);
* the three-point circumradius of samples on one circle is that circle's radius
  exactly; across G1 joins of lines and arcs of radius >= R it is >= R as well
  (the discrete turning never exceeds the arc's), so curvature <= (1 + 1e-6) / R;
* flight-path angle on samples: a helix chord shortens the horizontal step by
  the same factor as above, so |dz| / step_h <= tan(gamma) / (1 - EPS_CHORD) + 1e-9;
* fly-by fillets are sized for acceptance - ds^2 / (8 R) (sagitta of a chord),
  so the sample polyline passes within the acceptance itself (+ 1e-9 rounding);
  exact (through / fly-over / end) points are samples: distance <= 1e-9;
  pass-radius / orbit targets: |distance - r| <= ds^2 / (8 r) + ds tan(gamma) / 2 + 1e-9
  (sagitta plus the depth kink at the anchor, which fly-by fillets budget for).
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from auvmission.planner import StreamingPlanner, table_7_1
from auvmission.planner.shaping import (MissionShaper, Pose, ShapeLimits, ShapingError, Target, shape)

SETTINGS = dict(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ------------------------------------------------------------------ missions
@st.composite
def missions(draw, special=True, fine=False):
    R = draw(st.sampled_from([10.0, 20.0] if fine else [5.0, 10.0, 20.0]))
    ds = draw(st.sampled_from([1.0, 2.0] if fine else [1.0, 3.0, 5.0]))
    lim = ShapeLimits(turn_radius=R, spacing=ds, max_climb_deg=draw(st.sampled_from([10.0, 25.0, 45.0])))
    n = draw(st.integers(1, 9))
    psi = draw(st.floats(-math.pi, math.pi))
    p = np.array([draw(st.floats(-100, 100)), draw(st.floats(-100, 100)), draw(st.floats(0, 50))])
    targets = []
    for k in range(n):
        kind = draw(st.sampled_from(["leg"] * 5 + (["dup", "vertical", "through", "pass", "orbit", "zero"] if special else [])))
        if k and kind == "dup":
            q = p.copy()
        elif k and kind == "vertical":
            q = p + [0.0, 0.0, draw(st.floats(-40, 40).filter(lambda v: abs(v) > 0.5))]
        else:
            psi += math.radians(draw(st.floats(-180, 180)))
            L = draw(st.floats(1, 200))
            q = p + [L * math.cos(psi), L * math.sin(psi), draw(st.floats(-30, 30)) if draw(st.booleans()) else 0.0]
        kw = {}
        if kind == "through":
            kw["through"] = True
        elif kind == "pass":
            kw["pass_radius"] = draw(st.sampled_from([-25.0, -3.0, 4.0, 15.0]))
        elif kind == "orbit":
            kw["orbit_turns"] = draw(st.sampled_from([0.5, 1.0, 2.0]))
            kw["orbit_radius"] = draw(st.sampled_from([-12.0, 0.0, 8.0]))
        elif kind == "zero":
            kw["acceptance"] = 0.0
        else:
            kw["acceptance"] = draw(st.sampled_from([0.5, 2.0, 10.0]))
        targets.append(Target(tuple(float(c) for c in q), k, **kw))
        p = q
    start = None
    if draw(st.booleans()):
        where = draw(st.sampled_from(["behind", "below", "close", "far"]))
        t0 = np.array(targets[0].ned)
        off = {"behind": [-30.0, 5.0, 0.0], "below": [0.0, 0.0, 20.0], "close": [0.5, -0.3, 0.0],
               "far": [150.0, -80.0, 10.0]}[where]
        start = Pose(tuple(float(c) for c in t0 + off), draw(st.floats(-math.pi, math.pi)))
    return lim, targets, start


def kinds(path, targets):
    """Per key: 'pass'/'orbit' (circle used), 'flyover' (exact), None otherwise, from the info log;
    and the owner target (first of the element) of merged / stacked keys."""
    out, same, owner = {}, {}, {}
    for line in path.info:
        head, _, rest = line.partition(":")
        if head.startswith("target "):
            key = int(head.split()[1])
            if "pass at radius" in rest:
                out[key] = "pass"
            elif "orbit r=" in rest:
                out[key] = "orbit"
            elif "fly-over" in rest:
                out[key] = "flyover"
            elif "merged" in rest or "vertical leg" in rest:
                same[key] = "merged" if "merged" in rest else "stacked"
    for i, t in enumerate(targets):  # merged / stacked targets share the previous one's element
        if t.key in same and i and out.get(targets[i - 1].key) in ("pass", "orbit", "flyover"):
            if same[t.key] == "merged" or out[targets[i - 1].key] != "flyover":
                out[t.key] = out[targets[i - 1].key]
                owner[t.key] = owner.get(targets[i - 1].key, targets[i - 1])
    return out, owner


def point_at(pts, s):
    i = min(int(math.floor(s)), len(pts) - 2)
    return pts[i] + (s - i) * (pts[i + 1] - pts[i]) if len(pts) > 1 else pts[0]


def polyline_distance(pts, q, lo=0, hi=None):
    hi = len(pts) - 1 if hi is None else hi
    if hi <= lo:
        return float(np.linalg.norm(pts[lo] - q))
    a, b = pts[lo:hi], pts[lo + 1:hi + 1]
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    t = np.clip(np.einsum("ij,ij->i", q - a, d) / dd, 0, 1)
    return float(np.linalg.norm(a + t[:, None] * d - q, axis=1).min())


def menger(pts):
    """Horizontal three-point curvature of consecutive samples."""
    a, b, c = pts[:-2, :2], pts[1:-1, :2], pts[2:, :2]
    ab, bc, ca = (np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1), np.linalg.norm(a - c, axis=1))
    u, v = b - a, c - b
    cross = np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    den = ab * bc * ca
    return np.where(den > 1e-12, 2 * cross / np.where(den > 1e-12, den, 1), 0.0)


# --------------------------------------------------------------- properties
@settings(**SETTINGS)
@given(missions())
def test_shaped_path_is_flyable(m):
    lim, targets, start = m
    path = shape(targets, lim, start)
    pts = path.points
    R, ds = lim.turn_radius, lim.spacing
    eps_chord = ds * ds / (24 * R * R) + 1e-9
    assert len(pts) >= 1 and np.all(np.isfinite(pts))
    assert set(path.anchors) == {t.key for t in targets}
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert np.all(steps > 0)
    # curvature of the samples
    if len(pts) >= 3:
        assert menger(pts).max() <= (1 + 1e-6) / R
    # flight-path angle
    h = np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1)
    dz = np.abs(np.diff(pts[:, 2]))
    slope_ok = dz <= (math.tan(math.radians(lim.max_climb_deg)) / (1 - eps_chord) + 1e-9) * h + 1e-9
    assert slope_ok.all()
    # spacing: uniform except the (<= 4) fitted steps before an exact sample (integral anchor / end)
    xy = {(t.ned[0], t.ned[1]) for t in targets}
    zs = {t.ned[2] for t in targets}
    if start is not None:
        xy.add(start.ned[:2])
        zs.add(start.ned[2])
    exact = {i for i, q in enumerate(pts.tolist()) if (q[0], q[1]) in xy and q[2] in zs}
    exact |= {int(s) for s in path.anchors.values() if s == int(s)} | {0, len(pts) - 1}
    assert np.all(steps <= 1.5 * ds * (1 + 1e-9))
    # a step across a depth knot (anchor) spans a kink of the flight-path angle (at most
    # 2 gamma): its chord is >= ds (1 - EPS_CHORD) cos(gamma) instead
    kinks = {int(math.floor(s)) for s in path.anchors.values()}
    grade = np.diff(pts[:, 2]) / np.maximum(h, 1e-12)  # depth knots without a key (orbit ends) show as grade changes
    kinks |= {i for i in range(1, len(grade) - 1) if abs(grade[i + 1] - grade[i - 1]) > 1e-6}
    cos_g = math.cos(math.radians(lim.max_climb_deg))
    for i, d in enumerate(steps):
        if not any(0 < e - i <= 4 for e in exact) and not (i in exact and i + 1 in exact):
            lo = ds * (1 - eps_chord) * (cos_g if i in kinks else 1.0)
            assert lo <= d <= ds * (1 + 1e-9), (i, d)
        elif not (i in exact and i + 1 in exact):  # fitted steps (gentle pairs excepted)
            assert d <= ds * (1 + 1e-9)
    # every target served
    kind, owner = kinds(path, targets)
    for t in targets:
        s = path.anchors[t.key]
        assert 0 <= s <= len(pts) - 1
        q = np.array(t.ned)
        d = float(np.linalg.norm(point_at(pts, s) - q))
        stack = lim.merge_distance  # stacked / merged targets share the element's horizontal point
        if kind.get(t.key) in ("pass", "orbit"):
            o = owner.get(t.key, t)
            r = max(abs(o.orbit_radius if kind[t.key] == "orbit" else o.pass_radius), R)
            # + the depth kink at the anchor: the chord misses its depth by <= ds/4 * 2 tan(gamma)
            assert abs(d - r) <= ds * ds / (8 * r) + ds * math.tan(math.radians(lim.max_climb_deg)) / 2 + stack + 1e-9
            continue
        if t.through or t.acceptance == 0 or kind.get(t.key) == "flyover":
            assert d <= 1e-9 + stack
        else:
            assert d <= t.acceptance + stack + 1e-9
        # the anchor is the closest point of the sample polyline near it
        lo, hi = max(0, int(s) - 2), min(len(pts) - 1, int(s) + 3)
        assert d <= polyline_distance(pts, q, lo, hi) + 1e-9


def sample_curvature(points: np.ndarray, R: float) -> np.ndarray:
    """The samples' own horizontal curvature around each segment k: the largest
    |p[i+1] - 2 p[i] + p[i-1]| / min(step)^2 over samples k-4..k+3, at least 1/R.
    On an arc of radius r sampled at even steps ds this is 1/r (to O(ds^2/r^2)); where
    two exact points sit closer than ds (targets closer than the spacing) it grows
    with the uneven steps, as the interpolating spline's curvature does."""
    h = points[:, :2]
    a, b = h[1:-1] - h[:-2], h[2:] - h[1:-1]
    step = np.minimum(np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1))
    d2 = np.linalg.norm(b - a, axis=1) / np.maximum(step, 1e-12) ** 2
    n = len(points) - 1
    return np.array([max(d2[max(0, k - 4):min(n - 1, k + 3)].max(initial=0.0), 1.0 / R) for k in range(n)])


@settings(max_examples=25, deadline=None)
@given(missions(fine=True))
def test_window_planner_curvature(m):
    """The B-spline window (W=7) through the samples keeps the horizontal curvature
    within 2x the samples' own curvature (sample_curvature: 1/R_min on the shaper's
    arcs when the spacing resolves them, ds <= R_min / 5).

    Not a derived bound: an interpolating cubic spreads each curvature step (line to
    arc, arc to opposite arc, an uneven step next to an exact point) over about one
    segment and overshoots it. Over 4,000 random missions the worst ratio was 1.75
    (median 1.49). Against 1/R_min alone the ratio has a long tail (4.6 where two
    targets sit ds/2 apart), which is why the reference is the samples' curvature.
    Depth is piecewise linear (vertical kinks at the anchors), so only the horizontal
    curvature is bounded; see the report for coarse spacing."""
    lim, targets, start = m
    path = shape(targets, lim, start)
    n = len(path.points) - 1
    if n < 2:
        return
    sp = StreamingPlanner("bspline", 7)
    sp.extend(path.points)
    sp.finish()
    # the window ends with p' = 0 (planner end condition): curvature is undefined at the
    # mission end, so the last segment is left out
    sig = np.linspace(0, n - 1, 20 * (n - 1) + 1)
    d = sp.path.evaluate(sig, 2)
    v, a = d[1][:, :2], d[2][:, :2]
    speed = np.linalg.norm(v, axis=1)
    kappa = np.abs(v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / np.maximum(speed, 1e-12) ** 3
    ref = sample_curvature(np.asarray(path.points), lim.turn_radius)[np.minimum(sig.astype(int), n - 1)]
    assert np.all(kappa <= 2.0 * ref)


def drive(targets, lim, start, rng):
    sh = MissionShaper(lim, start)
    pts, anc = [], []
    for t in targets:
        sh.push(t)
        while rng.random() < 0.5:
            p, a = sh.take(rng.choice([None, 0, 1, 3, 50]))
            pts += p
            anc += a
    sh.finish()
    while not sh.done:
        p, a = sh.take(rng.choice([None, 1, 7]))
        pts += p
        anc += a
    assert sh.emitted == len(pts)
    return pts, anc


@settings(**SETTINGS)
@given(missions(), st.integers(0, 2**31))
def test_streaming_equals_batch(m, seed):
    lim, targets, start = m
    batch = shape(targets, lim, start)
    pts, anc = drive(targets, lim, start, random.Random(seed))
    assert np.array_equal(np.array(pts).reshape(-1, 3), batch.points)
    assert dict(anc) == batch.anchors
    assert [k for k, _ in anc] == [t.key for t in targets]  # one anchor each, in push order


# ---------------------------------------------------------------- examples
def test_table_7_1_unchanged():
    q = table_7_1()
    path = shape([Target(tuple(r), i) for i, r in enumerate(q)], ShapeLimits(turn_radius=10.0, spacing=8.7))
    assert np.array_equal(path.points, q)
    assert path.anchors == {i: float(i) for i in range(76)}


def test_straight_leg_stays_straight():
    lim = ShapeLimits(turn_radius=10.0, spacing=3.0)
    path = shape([Target((0, 0, 5), 0), Target((40, 30, 5), 1), Target((200, 150, 5), 2)], lim)
    p = path.points
    u = (p[-1] - p[0]) / np.linalg.norm(p[-1] - p[0])
    off = (p - p[0]) - np.outer((p - p[0]) @ u, u)
    assert np.abs(off).max() < 1e-10
    assert path.anchors[0] == 0 and path.anchors[2] == len(p) - 1
    assert np.abs(np.diff(np.linalg.norm(np.diff(p, axis=0), axis=1))[:-4]).max() < 1e-9


def test_duplicates_merged():
    lim = ShapeLimits(turn_radius=10.0)
    path = shape([Target((0, 0, 0), 7), Target((50, 0, 0), 8), Target((50, 0, 0.05), 9), Target((50, 60, 0), 10)], lim)
    assert path.anchors[8] == path.anchors[9]
    assert any("merged" in s for s in path.info)


def test_vertical_leg_is_helix_through_the_point():
    lim = ShapeLimits(turn_radius=10.0, max_climb_deg=20.0)
    path = shape([Target((0, 0, 0), 0), Target((50, 0, 0), 1, through=True), Target((50, 0, 40), 2),
                  Target((100, 0, 40), 3)], lim)
    p = path.points
    for k in (1, 2):
        s = path.anchors[k]
        assert s == int(s)
    assert np.allclose(p[int(path.anchors[1])], (50, 0, 0)) and np.allclose(p[int(path.anchors[2])], (50, 0, 40))
    assert any("helix" in s for s in path.info)


def test_sharp_corner_fly_over_and_gentle_fly_by():
    lim = ShapeLimits(turn_radius=10.0)
    path = shape([Target((0, 0, 0), 0), Target((100, 0, 0), 1), Target((0, 5, 0), 2)], lim)
    assert any("target 1" in s and "fly-over" in s for s in path.info)
    assert np.min(np.linalg.norm(path.points - (100, 0, 0), axis=1)) < 1e-9
    path = shape([Target((0, 0, 0), 0), Target((100, 0, 0), 1), Target((200, 20, 0), 2)], lim)
    assert not any("fly-over" in s for s in path.info)
    assert 0 < polyline_distance(path.points, np.array([100.0, 0, 0])) <= 2.0


def test_infinite_orbit_is_lazy():
    lim = ShapeLimits(turn_radius=10.0, spacing=2.0)
    sh = MissionShaper(lim)
    sh.push(Target((0, 0, 0), 0))
    sh.push(Target((80, 0, 0), 1, orbit_turns=math.inf, orbit_radius=-15))
    sh.push(Target((0, 80, 0), 2))
    sh.finish()
    pts, anc = sh.take()
    turn = math.ceil(2 * math.pi * 15 / 2.0)
    assert len(pts) <= 80 / 2.0 + turn + 2 and [k for k, _ in anc] == [0, 1]
    more, _ = sh.take(500)
    assert len(more) == 500 and not sh.done
    r = np.linalg.norm(np.array(more)[:, :2] - (80, 0), axis=1)
    assert np.allclose(r, 15.0)
    with pytest.raises(ValueError):
        shape([Target((0, 0, 0), 0, orbit_turns=math.inf)], lim)


def test_start_pose_lead_in():
    lim = ShapeLimits(turn_radius=10.0)
    start = Pose((0.0, 0.0, 0.0), math.pi)  # heading away from the mission
    path = shape([Target((20, 0, 50), 0), Target((120, 0, 50), 1)], lim, start)
    assert np.allclose(path.points[0], (0, 0, 0))
    assert np.allclose(path.points[int(path.anchors[0])], (20, 0, 50))
    assert any("helix" in s for s in path.info)


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize("kw, field", [(dict(turn_radius=0.0), "turn_radius"),
                                       (dict(turn_radius=math.nan), "turn_radius"),
                                       (dict(turn_radius=5, max_climb_deg=90), "max_climb_deg"),
                                       (dict(turn_radius=5, spacing=-1), "spacing"),
                                       (dict(turn_radius=5, merge_distance=math.inf), "merge_distance")])
def test_bad_limits(kw, field):
    with pytest.raises(ValueError, match=field):
        ShapeLimits(**kw)


@pytest.mark.parametrize("t", [Target((math.nan, 0, 0), 42), Target((0, math.inf, 0), 42),
                               Target((0, 0, 0), 42, acceptance=-1), Target((0, 0, 0), 42, orbit_turns=-2),
                               Target((0, 0, 0), 42, pass_radius=math.nan), Target((0, 0), 42)])
def test_bad_targets(t):
    sh = MissionShaper(ShapeLimits(turn_radius=5))
    with pytest.raises(ShapingError, match="target 42"):
        sh.push(t)


def _fed_to_the_end(targets, run_out, start=Pose((0.0, 0.0, 1.0), 0.0)):
    from auvmission.planner.feeder import SampleFeeder

    f = SampleFeeder(MissionShaper(ShapeLimits(turn_radius=10.0), start), targets, run_out=run_out)
    s = 0.0
    while not f.finished:
        s += 0.5
        f.update(s)
    return f


@pytest.mark.parametrize("run_out", [4.0, 6.0, 9.5])
def test_run_out_continues_level_past_the_last_way_point(run_out):
    """planner.feeder run_out: the path passes through the last way-point and ends run_out beyond it,
    along the last leg's horizontal direction at its depth (a dive does not go on deeper); nothing
    can be appended once the run-out is shaped (the executor re-plans)."""
    last = np.array([40.0, 30.0, 8.0])
    f = _fed_to_the_end([Target((10.0, 0.0, 3.0), 0), Target(tuple(last), 1)], run_out)
    lo, hi = f.path.sigma_range
    sig = np.linspace(lo, hi, 4001)
    pts = f.path.evaluate(sig, 0)[0]
    u = (last - [10.0, 0.0, 3.0])[:2] / np.linalg.norm((last - [10.0, 0.0, 3.0])[:2])
    end = last + np.r_[run_out * u, 0.0]
    assert np.linalg.norm(pts[-1] - end) < 1e-6
    assert np.linalg.norm(pts - last, axis=1).min() < 0.1  # through the way-point (the C2 spline eases the climb)
    beyond = sig >= f.anchors[1]
    z = pts[beyond, 2]  # level after the way-point (samples at its depth; the C2 spline eases into them)
    assert np.abs(z - last[2]).max() < 0.1
    assert not f.extend([Target((90.0, 0.0, 5.0), 2)])


def test_no_run_out_after_a_vertical_last_leg_an_orbit_or_a_tangent():
    """A last leg straight down has no horizontal direction to run out along, an orbit no end
    to stop short of, a leg leaving a pass-radius circle no chord to run out on: the path ends at
    the last target as without a run-out."""
    down = _fed_to_the_end([Target((20.0, 0.0, 3.0), 0), Target((20.0, 0.0, 9.0), 1)], 6.0)
    plain = _fed_to_the_end([Target((20.0, 0.0, 3.0), 0), Target((20.0, 0.0, 9.0), 1)], 0.0)
    assert down.path.sigma_range == plain.path.sigma_range
    orbit = [Target((20.0, 0.0, 3.0), 0), Target((40.0, 0.0, 3.0), 1, orbit_turns=1.0, orbit_radius=12.0)]
    a, b = _fed_to_the_end(orbit, 6.0), _fed_to_the_end(orbit, 0.0)
    assert a.path.sigma_range == b.path.sigma_range
    # a pass radius before the last target: the path arrives along a tangent, not the chord, and a
    # point delta ahead on the chord would take a turning circle (81 m wide on remus100)
    tangent = [Target((20.0, 0.0, 3.0), 0, pass_radius=5.0), Target((40.0, 10.0, 3.0), 1)]
    a, b = _fed_to_the_end(tangent, 6.0), _fed_to_the_end(tangent, 0.0)
    assert a.path.sigma_range == b.path.sigma_range
