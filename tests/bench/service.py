"""Service benchmark: the 76-way-point lockstep run and real-time control-loop jitter.

    python tests/bench/service.py [--jitter-seconds 60]

1. Lockstep: a subprocess service (``sitl --speedup 0``) and a pymavlink ground
   station; wall time of upload + arm + start + execution until MISSION_CURRENT
   reports COMPLETE (Table 7.1, 76 way-points, ~1300 s of vehicle time).
2. Real time at the default 50 Hz: the Table 7.1 mission runs in AUTO while a
   second ground station uploads a 1,000-item mission (an extension of the
   running one); the service's own tick-lateness statistics (median / p99 /
   max over the run) and overrun count, read from its shutdown log line.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mav

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from service_helpers import ServiceProcess  # noqa: E402

from auvmission.planner import table_7_1  # noqa: E402
from auvmission.service.mission.geodesy import Home  # noqa: E402
from auvmission.service.tools.gcs import items_from_ned  # noqa: E402

HOME = Home(47.3977, 8.5456, 0.0)


def lockstep(tmp: Path) -> float:
    s = ServiceProcess(tmp, speedup=0)
    try:
        g = s.gcs()
        t0 = time.perf_counter()
        g.upload(items_from_ned(table_7_1(), HOME))
        g.arm()
        g.mission_start()
        while True:
            m = g.recv("MISSION_CURRENT", 60.0)
            if m is None or m.mission_state == mav.MISSION_STATE_COMPLETE:
                break
        return time.perf_counter() - t0
    finally:
        s.stop()


def jitter(tmp: Path, seconds: float) -> dict:
    s = ServiceProcess(tmp, speedup=1)
    try:
        g = s.gcs()
        base = table_7_1()
        g.upload(items_from_ned(base, HOME))
        g.arm()
        g.mission_start()
        extra = np.array([base[-1] + [0.0, 0.0, 0.1 * (k + 1)] for k in range(924)])
        big = items_from_ned(np.vstack([base, extra]), HOME)
        t_up = time.perf_counter()
        g.upload(big)  # the same station (one writer at a time): extends the running mission
        t_up = time.perf_counter() - t_up
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            g.recv(None, 1.0)
    finally:
        s.stop()
    line = [ln for ln in s.output().splitlines() if "service_stop" in ln][-1]
    vals = dict(re.findall(r"(\w+)=([-\d.e]+)", line))
    return {"upload_1000_s": t_up, **{k: float(vals[k]) for k in ("jitter_median_ms", "jitter_p99_ms", "jitter_max_ms",
                                                                  "jitter_worst_at_s", "overruns")}}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jitter-seconds", type=float, default=60.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        wall = lockstep(Path(d))
        j = jitter(Path(d), args.jitter_seconds)
    print("| measurement | value |")
    print("|---|---|")
    print(f"| lockstep run, Table 7.1 (upload + execution, ~1170 s vehicle time) | {wall:.1f} s wall |")
    print(f"| 1,000-item upload during AUTO | {j['upload_1000_s']:.2f} s |")
    print(f"| control-loop lateness at 50 Hz over {args.jitter_seconds:.0f} s: median / p99 / max | "
          f"{j['jitter_median_ms']:.3f} / {j['jitter_p99_ms']:.3f} / {j['jitter_max_ms']:.3f} ms "
          f"(worst at t = {j['jitter_worst_at_s']:.1f} s) |")
    print(f"| overruns (tick work longer than the period) | {j['overruns']:.0f} |")


if __name__ == "__main__":
    main()
