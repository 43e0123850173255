"""Zenoh interface benchmark: payload cost, lockstep round trip, lockstep vs in-process wall time.

    python tests/bench/zenoh.py [--steps 2000]

1. encode / decode per payload: the struct-packed hot-path messages against rosbags' CDR
   for the same .msg, and the telemetry messages (rosbags).
2. round trip command -> simulator -> state over loopback (two processes, peer mode,
   tcp/127.0.0.1): one ZenohSimBackend.advance(0.02) = actuator_cmd out, the simulator takes
   the step (4 RK4 sub-steps of the torpedo-2.3m plant), nav_state and sim/clock back;
   express vs batched publishers on both sides. The plant step's own cost is listed (in-process
   SitlBackend.advance) so the transport's share can be read off.
3. wall time of N lockstep steps over Zenoh against the in-process SitlBackend.
"""

from __future__ import annotations

import argparse
import math
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# this file is named zenoh.py: keep its folder off the path so "import zenoh" finds the binding
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from auvmission.service.backend import ActuatorCommand  # noqa: E402
from auvmission.service.config import DEFAULTS  # noqa: E402
from auvmission.service.sitl import SitlBackend  # noqa: E402
from auvmission.service.zenoh import payloads as P  # noqa: E402
from auvmission.service.zenoh.sim_process import ZenohSimBackend  # noqa: E402
from auvmission.service.zenoh.telemetry import TelemetrySnapshot, encode_odometry, encode_wrench  # noqa: E402
from auvmission.vehicle_sim import Allocation, load_preset  # noqa: E402


def per_call_us(fn, n=20000) -> float:
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def payload_table() -> list:
    ts = P.typestore()
    eta, nu = np.array([1.0, 2, 3, 0.1, 0.2, 0.3]), np.arange(6.0)
    rows = []
    nav = P.encode_nav_state(7, 1.5, eta, nu)
    rnav = ts.types[P.NAV_STATE_TYPE](version=1, valid=1, source=0, flags=0, step=7, stamp=1.5, eta=eta, nu=nu)
    rows.append(("NavState", "struct", len(nav), per_call_us(lambda: P.encode_nav_state(7, 1.5, eta, nu)),
                 per_call_us(lambda: P.decode_nav_state(nav))))
    rows.append(("NavState", "rosbags", len(nav), per_call_us(lambda: ts.serialize_cdr(rnav, P.NAV_STATE_TYPE), 5000),
                 per_call_us(lambda: ts.deserialize_cdr(nav, P.NAV_STATE_TYPE), 5000)))
    norm, cmd, tau = [0.1, -0.2, 0.3, 0.4], [10.0, 0.1, 0.2, 0.3], np.arange(6.0)
    act = P.encode_actuator_cmd(7, 1.5, tau, norm, cmd, 3, 0, 0.02)
    ract = ts.types[P.ACTUATOR_CMD_TYPE](version=1, mode=3, n_actuators=4, saturated=0, step=7, stamp=1.5, dt=0.02,
                                         tau=tau, normalised=np.r_[norm, [0.0] * 4], command=np.r_[cmd, [0.0] * 4])
    rows.append(("ActuatorCmd", "struct", len(act), per_call_us(lambda: P.encode_actuator_cmd(7, 1.5, tau, norm, cmd, 3, 0, 0.02)),
                 per_call_us(lambda: P.decode_actuator_cmd(act))))
    rows.append(("ActuatorCmd", "rosbags", len(act), per_call_us(lambda: ts.serialize_cdr(ract, P.ACTUATOR_CMD_TYPE), 5000),
                 per_call_us(lambda: ts.deserialize_cdr(act, P.ACTUATOR_CMD_TYPE), 5000)))
    clk = P.encode_sim_clock(7, 0.14, 0.02, True, True, 7, 0)
    rows.append(("SimClock", "struct", len(clk), per_call_us(lambda: P.encode_sim_clock(7, 0.14, 0.02, True, True, 7, 0)),
                 per_call_us(lambda: P.decode_sim_clock(clk))))
    snap = TelemetrySnapshot(t=1.5, eta=eta, nu=nu, tau=tau)
    od, wr = encode_odometry(snap), encode_wrench(snap)
    rows.append(("Odometry", "rosbags", len(od), per_call_us(lambda: encode_odometry(snap), 3000),
                 per_call_us(lambda: ts.deserialize_cdr(od, "nav_msgs/msg/Odometry"), 3000)))
    rows.append(("WrenchStamped", "rosbags", len(wr), per_call_us(lambda: encode_wrench(snap), 3000),
                 per_call_us(lambda: ts.deserialize_cdr(wr, "geometry_msgs/msg/WrenchStamped"), 3000)))
    return rows


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def lockstep_run(steps: int, express: bool, tmp: Path):
    port = free_port()
    cfg = tmp / f"sim-{port}.toml"
    cfg.write_text(f'[zenoh]\nsim_listen = "tcp/127.0.0.1:{port}"\nexpress = {"true" if express else "false"}\n')
    sim = subprocess.Popen([sys.executable, "-m", "auvmission.service.cli", "--log-level", "warning", "vehicle-sim",
                            "--zenoh", "--lockstep", "--config", str(cfg)], stdout=subprocess.DEVNULL)
    params = load_preset("torpedo-2.3m")
    alloc = Allocation.from_params(params)
    r = alloc.allocate(np.array([25.0, 0, 2, 0, 1, 0.5]))
    cmd = ActuatorCommand(r.tau, r.command, r.normalised, r.saturated)
    try:
        b = ZenohSimBackend({"connect": f"tcp/127.0.0.1:{port}", "express": express}, start_timeout=10)
        try:
            lat = np.empty(steps)
            for _ in range(50):  # warm up
                b.read(), b.apply(cmd), b.advance(0.02)
            t0 = time.perf_counter()
            for k in range(steps):
                t1 = time.perf_counter()
                b.read()
                b.apply(cmd)
                b.advance(0.02)
                lat[k] = time.perf_counter() - t1
            wall = time.perf_counter() - t0
            resends = b.resends
        finally:
            b.close()
    finally:
        sim.terminate()
        sim.wait(5)
    return lat * 1e6, wall, resends


def inprocess_run(steps: int):
    params = load_preset("torpedo-2.3m")
    s = DEFAULTS["sitl"]
    ref = SitlBackend(params, s["integrator"], s["plant_step"], s["disturbance"], s["current"], s["start"])
    r = Allocation.from_params(params).allocate(np.array([25.0, 0, 2, 0, 1, 0.5]))
    cmd = ActuatorCommand(r.tau, r.command, r.normalised, r.saturated)
    lat = np.empty(steps)
    t0 = time.perf_counter()
    for k in range(steps):
        t1 = time.perf_counter()
        ref.read(), ref.apply(cmd), ref.advance(0.02)
        lat[k] = time.perf_counter() - t1
    return lat * 1e6, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=2000)
    a = ap.parse_args()
    print("## Payload encode / decode (best of 3)\n")
    print("| message | codec | size (B) | encode (us) | decode (us) |\n|---|---|---|---|---|")
    for name, codec, size, e, d in payload_table():
        print(f"| {name} | {codec} | {size} | {e:.2f} | {d:.2f} |")
    print(f"\n## Lockstep step round trip, {a.steps} steps of 20 ms (command -> simulator -> state)\n")
    print("| backend | median (us) | p99 (us) | max (us) | wall (s) | x in-process | resends |\n|---|---|---|---|---|---|---|")
    lat, wall = inprocess_run(a.steps)
    base = wall
    print(f"| in-process SitlBackend (plant step only) | {np.median(lat):.0f} | {np.percentile(lat, 99):.0f} | "
          f"{lat.max():.0f} | {wall:.2f} | 1.0 | - |")
    with tempfile.TemporaryDirectory() as d:
        for express in (True, False):
            lat, wall, rs = lockstep_run(a.steps, express, Path(d))
            print(f"| Zenoh lockstep, {'express' if express else 'batched'} | {np.median(lat):.0f} | "
                  f"{np.percentile(lat, 99):.0f} | {lat.max():.0f} | {wall:.2f} | {wall / base:.1f} | {rs} |")


if __name__ == "__main__":
    main()
