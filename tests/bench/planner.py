"""Planner benchmark: per-way-point push cost vs re-fitting scipy splines.

    python tests/bench/planner.py [--quick]

For each scheme, window W and mission length it times every push (median and
p95 in microseconds) and, in the same run, the peer: rebuilding
``scipy.interpolate.make_interp_spline`` over the same window for every new
way-point, with the same boundary conditions where the degree allows (k=3:
start velocity, end velocity 0; k=5: start velocity and acceleration, end
velocity and acceleration 0). The ratio is peer median / ours.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.interpolate import make_interp_spline

from auvmission.planner import StreamingPlanner


def spiral(n: int) -> np.ndarray:
    k = np.arange(n)
    a = np.deg2rad(10.0 * k)
    return np.column_stack([50 * np.sin(a), 50 * np.cos(a), 0.4 + 0.2 * k])


def time_pushes(kind: str, w: int, q: np.ndarray) -> np.ndarray:
    sp = StreamingPlanner(kind, w)
    out = np.empty(len(q))
    clock = time.perf_counter_ns
    for i, qi in enumerate(q):
        t0 = clock()
        sp.push(qi)
        out[i] = clock() - t0
    sp.finish()
    return out[w - 1 :] / 1e3  # pushes that solve a window


def time_scipy(k: int, w: int, q: np.ndarray, limit: int) -> np.ndarray:
    x = np.arange(w, dtype=float)
    v0 = q[1] - q[0]
    zero = np.zeros(3)
    bc = ([(1, v0)], [(1, zero)]) if k == 3 else ([(1, v0), (2, zero)], [(1, zero), (2, zero)])
    clock = time.perf_counter_ns
    n = min(len(q) - w + 1, limit)
    out = np.empty(n)
    for j in range(n):
        t0 = clock()
        make_interp_spline(x + j, q[j : j + w], k=k, bc_type=bc)
        out[j] = clock() - t0
    return out / 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the 100,000-way-point missions")
    args = ap.parse_args()
    lengths = [10, 1000] + ([] if args.quick else [100_000])
    rows = []
    for w in (4, 7):
        for n in lengths:
            q = spiral(n)
            peers = {k: time_scipy(k, w, q, 5000) for k in (3, 5)}
            for kind, k in (("bspline", 3), ("quintic", 5)):
                ours = np.concatenate([time_pushes(kind, w, q) for _ in range(3 if n < 1000 else 1)])
                peer = peers[k]
                rows.append((kind, w, n, np.median(ours), np.percentile(ours, 95), k, np.median(peer),
                             np.percentile(peer, 95), np.median(peer) / np.median(ours)))
    print("| scheme | W | way-points | push median (us) | push p95 (us) | scipy k | re-fit median (us) | re-fit p95 (us) | ratio |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]:,} | {r[3]:.1f} | {r[4]:.1f} | {r[5]} | {r[6]:.1f} | {r[7]:.1f} | {r[8]:.1f}x |")


if __name__ == "__main__":
    main()
