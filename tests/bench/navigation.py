"""Full-length U-ON under navigation profiles: faults, d_e, control effort.

    python tests/bench/navigation.py [--t-end 1310] [--workers 2] [--out-dir runs/bench-nav]

Every row is U-ON at the service's 50 Hz control rate with admissible gains
(``scenarios.at_rate``, RK4 plant at 5 ms as the SITL), tau saturated at the preset's
actuator limits, except the "law at nav rate" rows, which run the law at the navigation
rate on held samples (the alternative to the model-based predictor). d_e is the
controller's (estimated) distance to the virtual target after the 100 s transient; the
distance to the path is measured with the exact position.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
from dataclasses import replace
from pathlib import Path

from auvmission.service.tools.scenarios import at_rate, run, scenario
from auvmission.vehicle_sim.navigation import profile

ROWS = [
    # label, profile overrides, estimator, control rate (None: 50 Hz), jumps
    ("exact state", None, None, None, ()),
    ("ideal", ("ideal", {}), None, None, ()),
    ("dvl-ins", ("dvl-ins", {}), None, None, ()),
    ("dvl-ins, 10 Hz, 50 ms", ("dvl-ins", {"rate_hz": 10.0, "latency_s": 0.05}), None, None, ()),
    ("dvl-ins, 5 Hz, 50 ms", ("dvl-ins", {"rate_hz": 5.0, "latency_s": 0.05}), None, None, ()),
    ("exact, 10 Hz, 50 ms", ("ideal", {"rate_hz": 10.0, "latency_s": 0.05}), None, None, ()),
    ("exact, 5 Hz, 50 ms", ("ideal", {"rate_hz": 5.0, "latency_s": 0.05}), None, None, ()),
    ("surface-gnss", ("surface-gnss", {}), None, None, ()),
    ("degraded", ("degraded", {}), None, None, ()),
    ("dvl-ins, no estimator (hold)", ("dvl-ins", {}), "hold", None, ()),
    ("dvl-ins 10 Hz 50 ms, law at 10 Hz (hold)", ("dvl-ins", {"rate_hz": 10.0, "latency_s": 0.05}), "hold", 10.0, ()),
    ("exact 10 Hz 50 ms, law at 10 Hz (hold)", ("ideal", {"rate_hz": 10.0, "latency_s": 0.05}), "hold", 10.0, ()),
    ("exact at 50 Hz, 1 m north jump at 400 s, back at 700 s", ("ideal", {"rate_hz": 50.0}), None, None,
     ((400.0, (1.0, 0.0, 0.0)), (700.0, (-1.0, 0.0, 0.0)))),
    ("dvl-ins, 3 m jump (1.7, -1.7, 1.7) at 400 s, back at 700 s", ("dvl-ins", {}), None, None,
     ((400.0, (1.7, -1.7, 1.7)), (700.0, (-1.7, 1.7, -1.7)))),
]


def _job(args):
    i, t_end, out = args
    label, prof, est, rate, jumps = ROWS[i]
    u = scenario("U-ON")
    sc = replace(at_rate(u, rate or 50.0, h_plant=0.005), saturate=True)
    if prof is not None:
        sc = replace(sc, nav=profile(prof[0], **prof[1]), estimator=est, nav_jumps=jumps)
    r = run(sc, t_end=t_end)
    if out:
        r.save(Path(out) / f"row{i:02d}")
    return i, r.metrics


def fmt(x, nd=3):
    return "-" if x is None else f"{x:.{nd}f}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=1310.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out-dir", default="")
    ap.add_argument("--only", type=int, nargs="*")
    args = ap.parse_args()
    idx = args.only if args.only else range(len(ROWS))
    with mp.get_context("fork").Pool(max(1, args.workers)) as pool:
        res = dict(pool.map(_job, [(i, args.t_end, args.out_dir) for i in idx]))
    print("| navigation | rate (Hz) | latency (ms) | estimator | faults | d_e min / mean / max (m) "
          "| distance to path mean / max (m) | torque rms M, N (N m) | increments rms M, N (N m/s) "
          "| saturation (s) | sim (s) | wall (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for i in idx:
        m = res[i]
        nav = m.get("navigation")
        d, pe = m["d_e_after_transient"], m["path_error_after_transient"]
        rate = "exact" if nav is None else ("every tick" if nav["rate_hz"] is None else f"{nav['rate_hz']:g}")
        lat = "0" if nav is None else f"{1e3 * nav['latency_s']:g}"
        est = "-" if nav is None else nav["estimator"]
        sat = sum(m["saturation_time_s"].values())
        inc = m["tau_increment_rms_per_s"]
        print(f"| {ROWS[i][0]} | {rate} | {lat} | {est} | {m['n_faults']} | {fmt(d['min'])} / {fmt(d['mean'])} / "
              f"{fmt(d['max'])} | {fmt(pe['mean'])} / {fmt(pe['max'])} | {m['tau_rms']['tau_q']:.2f}, "
              f"{m['tau_rms']['tau_r']:.2f} | {inc['tau_q']:.1f}, {inc['tau_r']:.1f} | {sat:.2f} | "
              f"{m['t_end_s']:.0f} | {m['wall_time_s']:.0f} |", flush=True)


if __name__ == "__main__":
    main()
