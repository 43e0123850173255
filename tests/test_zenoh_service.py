"""The service over MAVLink driving a vehicle over Zenoh (real sessions on loopback, real UDP).

* lockstep: the simulator as its own process (`vehicle-sim --zenoh --lockstep`) and the service
  with `--backend zenoh-sim` fly a mission with the same way-point reached times and final
  position as the in-process SITL, to the millisecond of vehicle time;
* real time: the simulator process killed mid-mission -> the actuator backend's state turns
  invalid, the service zeroes thrust, reports the failsafe (STATUSTEXT, system_status CRITICAL);
  restarted -> reported valid again.
"""

import socket
import subprocess
import sys
import time

import pytest
from mission_patterns import mission_items
from pymavlink.dialects.v20 import common as mav
from service_helpers import ServiceProcess

pytest.importorskip("zenoh")

PTS = [(20.0, 0.0, 2.0), (40.0, 0.0, 3.0), (40.0, 20.0, 3.0)]


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sim_process(cfg, *extra):
    cmd = [sys.executable, "-m", "auvmission.service.cli", "--log-level", "warning", "vehicle-sim", "--zenoh",
           "--config", str(cfg), *extra]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def stop(p):
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)


def fly(svc, items=None):
    """Upload (PTS by default), arm, start; [(seq, vehicle ms when reached)] and the final position."""
    g = svc.gcs()
    g.upload(items if items is not None else mission_items(PTS))
    assert g.arm() == 0 and g.mission_start() == 0
    reached, pos = [], None
    while True:
        m = g.recv(["MISSION_ITEM_REACHED", "GLOBAL_POSITION_INT", "MISSION_CURRENT", "STATUSTEXT"], 60.0)
        assert m is not None, "vehicle went silent"
        k = m.get_type()
        if k == "MISSION_ITEM_REACHED" and (not reached or reached[-1][0] != m.seq):
            reached.append([m.seq, None])
        elif k == "GLOBAL_POSITION_INT":
            if reached and reached[-1][1] is None:
                reached[-1][1] = m.time_boot_ms  # sent in the tick the item was reached
            pos = (m.lat, m.lon, m.relative_alt)
        elif k == "STATUSTEXT":
            assert "fault" not in m.text and "failsafe" not in m.text, m.text
        elif k == "MISSION_CURRENT" and m.mission_state == mav.MISSION_STATE_COMPLETE:
            return [tuple(r) for r in reached], pos


@pytest.mark.parametrize("preset", ["torpedo-2.3m", "remus100"])
def test_lockstep_over_zenoh_flies_like_the_in_process_sitl(tmp_path, preset):
    """remus100: the simulator process steps the fin and propeller commands through the actuator
    models, as the in-process SITL does."""
    port = free_tcp_port()
    cfg = tmp_path / "vehicle.toml"
    cfg.write_text(f'[vehicle]\npreset = "{preset}"\n[sitl]\nstart = [0.0, 0.0, 1.0, 0.0]\n'
                   f'[zenoh]\nsim_listen = "tcp/127.0.0.1:{port}"\nconnect = "tcp/127.0.0.1:{port}"\n')
    ref = ServiceProcess(tmp_path, "--config", str(cfg), speedup=0)
    try:
        expected, end = fly(ref)
    finally:
        ref.stop()
    sim = sim_process(cfg, "--lockstep")
    svc = ServiceProcess(tmp_path, "--config", str(cfg), "--backend", "zenoh-sim", speedup=0)
    try:
        got, end2 = fly(svc)
    finally:
        svc.stop()
        stop(sim)
    assert [s for s, _ in got] == [0, 1, 2]
    assert got == expected and end2 == end, (got, expected, svc.output()[-2000:])


def test_simulator_killed_mid_mission_is_a_reported_failsafe(tmp_path):
    port = free_tcp_port()
    cfg = tmp_path / "vehicle.toml"
    cfg.write_text(f'[sitl]\nstart = [0.0, 0.0, 1.0, 0.0]\n[zenoh]\nsim_listen = "tcp/127.0.0.1:{port}"\n'
                   f'connect = "tcp/127.0.0.1:{port}"\nrequire_actuators = false\n')
    sim = sim_process(cfg)
    svc = ServiceProcess(tmp_path, "--config", str(cfg), "--backend", "zenoh")
    try:
        g = svc.gcs()
        g.upload(mission_items([(200.0, 0.0, 2.0)]))
        deadline = time.monotonic() + 20
        while g.arm() != 0 or g.mission_start() != 0:  # until the simulator's first state arrived
            assert time.monotonic() < deadline, svc.output()[-2000:]
            time.sleep(0.3)
        time.sleep(2.0)
        t_kill = time.monotonic()
        sim.kill()
        sim.wait(5)
        assert g.said("failsafe", 5.0), svc.output()[-2000:]
        latency = time.monotonic() - t_kill
        hb = g.recv("HEARTBEAT", 3.0, cond=lambda m: m.system_status == mav.MAV_STATE_CRITICAL)
        assert hb is not None and latency < 0.5 + 1.0  # the 0.5 s state timeout plus delivery over loopback
        sim = sim_process(cfg)
        assert g.said("valid again", 15.0), svc.output()[-2000:]
    finally:
        svc.stop()
        stop(sim)


def test_the_service_publishes_telemetry_a_ros2_tool_can_decode(tmp_path):
    """zenoh.telemetry_enabled with the in-process SITL: a separate subscriber (rosbags' CDR) receives
    nav_msgs/Odometry from the running service at its configured rate, with the vehicle's state."""
    from auvmission.service.zenoh import payloads as P
    from auvmission.service.zenoh.keys import Keys
    from auvmission.service.zenoh.session import open_session

    port = free_tcp_port()
    sub_s = open_session({"listen": f"tcp/127.0.0.1:{port}", "connect": ""})
    ts = P.typestore()
    got = []
    sub = sub_s.declare_subscriber(Keys("fleet/auv1").odom,
                                   lambda s: got.append(ts.deserialize_cdr(s.payload.to_bytes(), "nav_msgs/msg/Odometry")))
    cfg = tmp_path / "tel.toml"
    cfg.write_text(f'[sitl]\nstart = [3.0, 4.0, 5.0, 0.0]\n[zenoh]\ntelemetry_enabled = true\n'
                   f'connect = "tcp/127.0.0.1:{port}"\n[zenoh.telemetry]\nodom = 10.0\n')
    svc = ServiceProcess(tmp_path, "--config", str(cfg), speedup=1)
    try:
        svc.gcs()
        t0 = time.monotonic()
        while len(got) < 20 and time.monotonic() - t0 < 15:
            time.sleep(0.1)
        assert len(got) >= 20, svc.output()[-2000:]
        p = got[-1].pose.pose.position
        assert (p.x, p.y, p.z) == pytest.approx((3.0, 4.0, 5.0), abs=0.2)  # NED, the vehicle where it started
        stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got[-10:]]
        assert all(abs(d - 0.1) < 0.03 for d in (b - a for a, b in zip(stamps, stamps[1:])))  # 10 Hz vehicle time
    finally:
        svc.stop()
        sub.undeclare()
        sub_s.close()
