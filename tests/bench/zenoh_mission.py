"""Table 7.1 flown over MAVLink in lockstep twice: the in-process SITL, and the simulator as its own
process over Zenoh (`sitl --backend zenoh-sim` + `vehicle-sim --zenoh --lockstep`). Prints wall times,
their ratio, and whether the way-point reached times and final position are identical.

    python tests/bench/zenoh_mission.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mission_patterns import HOME  # noqa: E402
from service_helpers import ServiceProcess  # noqa: E402
from test_zenoh_service import fly, free_tcp_port, sim_process, stop  # noqa: E402

from auvmission.planner import table_7_1  # noqa: E402
from auvmission.service.tools.gcs import items_from_ned  # noqa: E402


def main():
    items = items_from_ned(table_7_1(), HOME)
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        port = free_tcp_port()
        cfg = d / "vehicle.toml"
        cfg.write_text(f'[zenoh]\nsim_listen = "tcp/127.0.0.1:{port}"\nconnect = "tcp/127.0.0.1:{port}"\n')
        rows = []
        for name, backend in (("in-process SITL", None), ("simulator process over Zenoh", "zenoh-sim")):
            sim = sim_process(cfg, "--lockstep") if backend else None
            extra = ["--backend", backend] if backend else []
            svc = ServiceProcess(d, "--config", str(cfg), *extra, speedup=0)
            try:
                svc.gcs()
                t0 = time.monotonic()
                reached, end = fly(svc, items)
                rows.append((name, time.monotonic() - t0, reached, end))
            finally:
                svc.stop()
                if sim is not None:
                    stop(sim)
    (n0, w0, r0, e0), (n1, w1, r1, e1) = rows
    print("| run | items reached | vehicle time (s) | wall (s) | wall ratio |")
    print("|---|---|---|---|---|")
    for name, w, r, _ in rows:
        print(f"| {name} | {len(r)} | {r[-1][1] / 1000:.1f} | {w:.1f} | {w / w0:.2f} |")
    print(f"\nreached times identical: {r0 == r1}; final position identical: {e0 == e1}")


if __name__ == "__main__":
    main()
