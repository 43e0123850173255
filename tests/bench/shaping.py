"""Mission shaping cost per target vs. pushing raw way-points into the window.

    python tests/bench/shaping.py [--targets 1000] [--repeats 5]

A random 1000-target mission (legs 1-200 m, turns 0-180 deg, depth steps, some
vertical legs, duplicates, through and pass-radius targets) is shaped
target by target: each ``push`` + ``take`` pair is timed, median per target.
The reference is ``StreamingPlanner('bspline', 7).push`` of the same number of
raw way-points (the mission's positions), timed the same way in the same run.
A third row times the shaped samples going into the window (what the executor
pays after shaping), per target and per sample.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from auvmission.planner import StreamingPlanner
from auvmission.planner.shaping import MissionShaper, ShapeLimits, Target


def mission(n: int, seed: int = 1) -> list[Target]:
    rng = np.random.default_rng(seed)
    p = np.zeros(3)
    psi = 0.0
    out = []
    for k in range(n):
        r = rng.random()
        if r < 0.05:
            q = p + [0.0, 0.0, rng.uniform(-20, 20)]  # vertical leg
        elif r < 0.08:
            q = p.copy()  # duplicate
        else:
            psi += math.radians(rng.uniform(-180, 180))
            L = rng.uniform(1, 200)
            q = p + [L * math.cos(psi), L * math.sin(psi), rng.uniform(-10, 10)]
        kw = {}
        u = rng.random()
        if u < 0.1:
            kw["through"] = True
        elif u < 0.15:
            kw["pass_radius"] = float(rng.choice([-20.0, 20.0]))
        out.append(Target(tuple(map(float, q)), k, **kw))
        p = q
    return out


def time_shaping(targets, lim):
    sh = MissionShaper(lim)
    clock = time.perf_counter_ns
    out = np.empty(len(targets))
    samples = []
    for i, t in enumerate(targets):
        t0 = clock()
        sh.push(t)
        pts, _ = sh.take()
        out[i] = clock() - t0
        samples += pts
    sh.finish()
    samples += sh.take()[0]
    return out / 1e3, np.array(samples)


def time_window(points):
    sp = StreamingPlanner("bspline", 7)
    clock = time.perf_counter_ns
    out = np.empty(len(points))
    for i, q in enumerate(points):
        t0 = clock()
        sp.push(q)
        out[i] = clock() - t0
    return out / 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    lim = ShapeLimits(turn_radius=10.0, spacing=3.0)
    targets = mission(args.targets)
    raw = [t.ned for t in targets]
    raw = [q for i, q in enumerate(raw) if i == 0 or math.dist(q, raw[i - 1]) > 1e-6]
    shape_t, win_t, samples = [], [], None
    for _ in range(args.repeats):
        t, samples = time_shaping(targets, lim)
        shape_t.append(t)
        win_t.append(time_window(raw))
    shape_t, win_t = np.concatenate(shape_t), np.concatenate(win_t)
    feed = np.concatenate([time_window(samples) for _ in range(max(1, args.repeats // 2))])
    per_target_feed = np.median(feed) * len(samples) / len(targets)
    med_s, med_w = np.median(shape_t), np.median(win_t)
    print(f"{len(targets)} targets -> {len(samples)} samples (ds = {lim.spacing} m, R_min = {lim.turn_radius} m)\n")
    print("| stage | unit | median (us) | p95 (us) | mean (us) | median ratio to raw window push |")
    print("|---|---|---|---|---|---|")
    print(f"| raw way-point into StreamingPlanner('bspline', 7) | way-point | {med_w:.1f} | "
          f"{np.percentile(win_t, 95):.1f} | {win_t.mean():.1f} | 1.0x |")
    print(f"| MissionShaper push + take | target | {med_s:.1f} | {np.percentile(shape_t, 95):.1f} | "
          f"{shape_t.mean():.1f} | {med_s / med_w:.1f}x |")
    print(f"| shaped samples into StreamingPlanner('bspline', 7) | sample | {np.median(feed):.1f} | "
          f"{np.percentile(feed, 95):.1f} | {feed.mean():.1f} | {np.median(feed) / med_w:.1f}x |")
    print(f"| shaped samples into the window, per target | target | {per_target_feed:.1f} | - | - | "
          f"{per_target_feed / med_w:.1f}x |")


if __name__ == "__main__":
    main()
