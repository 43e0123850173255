"""The service over real UDP sockets on 127.0.0.1, pymavlink (mavutil) as the ground station."""

import math
import random
import socket
import threading
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from auvmission.planner import table_7_1
from auvmission.service.mission.geodesy import Home, geodetic_to_ned
from auvmission.service.tools.gcs import GroundStation, UploadFailed, items_from_ned
from auvmission.service.mission import MissionItem

from service_helpers import ServiceProcess, free_udp_port
from test_flightplan import wpl_items

HOME = Home(47.3977, 8.5456, 0.0)  # the service's default home


@pytest.fixture
def svc(tmp_path):
    s = ServiceProcess(tmp_path)
    yield s
    s.stop()


def mission(n, depth=5.0, spacing=10.0):
    return items_from_ned([(k * spacing, 0.0, depth) for k in range(n)], HOME)


def same(downloaded, items):
    assert len(downloaded) == len(items)
    for d, it in zip(downloaded, items):
        assert (d.frame, d.command) == (it.frame, it.command)
        assert d.x == round(it.x * 1e7) and d.y == round(it.y * 1e7) and d.z == pytest.approx(it.z)


def test_upload_download_clear_set_current_and_legacy(svc):
    g = svc.gcs()
    items = mission(5)
    g.upload(items)
    same(g.download(), items)
    # a station that never used the _INT messages gets legacy MISSION_ITEMs; one that did gets MISSION_ITEM_INT
    # even for a legacy MISSION_REQUEST (float32 degrees have ~1 m steps)
    old = svc.gcs()
    legacy = old.download(legacy=True)
    assert [m.get_type() for m in legacy] == ["MISSION_ITEM"] * 5 and legacy[2].x == pytest.approx(items[2].x, abs=1e-6)
    g.mav.mission_request_list_send(1, 1, mav.MAV_MISSION_TYPE_MISSION)
    assert g.recv("MISSION_COUNT", 2.0) is not None
    g.mav.mission_request_send(1, 1, 0, mav.MAV_MISSION_TYPE_MISSION)
    assert g.recv(["MISSION_ITEM", "MISSION_ITEM_INT"], 2.0).get_type() == "MISSION_ITEM_INT"
    g.mav.mission_ack_send(1, 1, mav.MAV_MISSION_ACCEPTED, mav.MAV_MISSION_TYPE_MISSION)
    g.mav.mission_set_current_send(1, 1, 3)
    cur = g.recv("MISSION_CURRENT", 3.0, cond=lambda m: m.seq == 3)
    assert cur is not None and cur.total == 5
    g.mav.mission_set_current_send(1, 1, 9)
    assert g.said("not in the mission", 3.0)
    # legacy upload: the vehicle switches to MISSION_REQUEST when the GCS answers with MISSION_ITEM
    g.upload(mission(3, depth=7.0), legacy=True)
    assert [round(m.z, 3) for m in g.download()] == [-7.0] * 3
    assert g.clear() == mav.MAV_MISSION_ACCEPTED
    assert g.download() == []


def test_thousand_item_upload(svc):
    g = svc.gcs()
    items = mission(1000, spacing=2.0)
    g.upload(items)
    down = g.download()
    same(down[::97], items[::97])
    assert len(down) == 1000


@pytest.mark.parametrize("bad,code", [
    (MissionItem(0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT, x=91.0, y=8.5, z=-2), "INVALID_PARAM5_X"),
    (MissionItem(0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT, x=47.0, y=181.0, z=-2), "INVALID_PARAM6_Y"),
    (MissionItem(0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT, x=47.0, y=8.5, z=3.0), "INVALID_PARAM7"),
    (MissionItem(0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT, x=47.0, y=8.5, z=math.nan), "INVALID_PARAM7"),
    (MissionItem(0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_DO_SET_SERVO, x=47.0, y=8.5, z=-1), "UNSUPPORTED"),
    (MissionItem(0, mav.MAV_FRAME_BODY_FRD, mav.MAV_CMD_NAV_WAYPOINT, x=1.0, y=1.0, z=1), "UNSUPPORTED_FRAME"),
])
def test_every_error_code_keeps_the_previous_mission(svc, bad, code):
    g = svc.gcs()
    good = mission(3)
    g.upload(good)
    with pytest.raises(UploadFailed) as e:
        g.upload(mission(2) + [MissionItem(2, *list(bad.__dict__.values())[1:])])
    assert e.value.code == getattr(mav, f"MAV_MISSION_{code}")
    same(g.download(), good)


def test_no_space_unsupported_type_and_invalid_sequence(tmp_path):
    s = ServiceProcess(tmp_path, "--set", "mavlink.max_items=10")
    try:
        g = s.gcs()
        good = mission(3)
        g.upload(good)
        with pytest.raises(UploadFailed) as e:
            g.upload(mission(11))
        assert e.value.code == mav.MAV_MISSION_NO_SPACE
        g.mav.mission_count_send(1, 1, 2, mav.MAV_MISSION_TYPE_FENCE)
        ack = g.recv("MISSION_ACK", 3.0)
        assert ack.type == mav.MAV_MISSION_UNSUPPORTED and ack.mission_type == mav.MAV_MISSION_TYPE_FENCE
        g.mav.mission_request_int_send(1, 1, 7, 0)
        assert g.recv("MISSION_ACK", 3.0).type == mav.MAV_MISSION_INVALID_SEQUENCE
        same(g.download(), good)
    finally:
        s.stop()


class LossyProxy(threading.Thread):
    """UDP proxy between a GCS and the service dropping a fraction of datagrams each way (seeded)."""

    def __init__(self, target_port: int, loss: float, seed: int):
        super().__init__(daemon=True)
        self.rng = random.Random(seed)
        self.loss = loss
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.up = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.up.bind(("127.0.0.1", 0))
        self.target = ("127.0.0.1", target_port)
        self.client = None
        self.running = True
        self.dropped = self.passed = 0

    def run(self):
        import select

        while self.running:
            r, _, _ = select.select([self.sock, self.up], [], [], 0.1)
            for s in r:
                data, addr = s.recvfrom(65535)
                if s is self.sock:
                    self.client = addr
                    dest, out = self.target, self.up
                else:
                    dest, out = self.client, self.sock
                if dest is None:
                    continue
                if self.rng.random() < self.loss:
                    self.dropped += 1
                else:
                    self.passed += 1
                    out.sendto(data, dest)


@pytest.fixture
def svc_shared(tmp_path):
    """Two stations write one after the other here: the one-writer lock (security.write_lock_s) off."""
    s = ServiceProcess(tmp_path, "--set", "security.write_lock_s=0")
    yield s
    s.stop()


@pytest.mark.parametrize("seed", [1])  # one real-UDP run; 120 seeded runs sans I/O: test_protocol_lossy.py
def test_lossy_link_upload_completes_or_cancels_cleanly(svc_shared, seed):
    svc = svc_shared
    direct = svc.gcs()
    previous = mission(4, depth=3.0)
    direct.upload(previous)
    proxy = LossyProxy(svc.port, 0.3, seed)
    proxy.start()
    try:
        lossy = GroundStation(f"127.0.0.1:{proxy.port}", sysid=254)
        new = mission(20, depth=9.0)
        try:
            lossy.upload(new)
            outcome = "accepted"
        except UploadFailed as e:
            outcome = "failed"
            assert e.code in (None, mav.MAV_MISSION_OPERATION_CANCELLED)
        lossy.close()
    finally:
        proxy.running = False
    assert proxy.dropped > 0
    stored = direct.download()
    if outcome == "accepted":
        same(stored, new)
    else:  # never half a mission: either the old one or the complete new one (final ACK lost)
        assert len(stored) in (4, 20)
        same(stored, previous if len(stored) == 4 else new)


def test_garbage_and_truncated_frames_do_not_stop_the_service(svc):
    g = svc.gcs()
    g.upload(mission(3))
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = random.Random(7)
    frame = mav.MAVLink_mission_request_list_message(1, 1, 0).pack(mav.MAVLink(None, 200, 1))
    for k in range(300):
        raw.sendto(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))), ("127.0.0.1", svc.port))
        raw.sendto(frame[: rng.randint(1, len(frame) - 1)], ("127.0.0.1", svc.port))
        if k % 50 == 0:
            raw.sendto(b"\xfd" + bytes(rng.getrandbits(8) for _ in range(40)), ("127.0.0.1", svc.port))
    assert len(g.download()) == 3
    assert g.recv("HEARTBEAT", 3.0) is not None
    assert svc.proc.poll() is None


def test_commands_modes_params_and_requests(svc):
    g = svc.gcs()
    assert g.set_mode(3) == mav.MAV_RESULT_DENIED  # AUTO while disarmed
    assert g.said("disarmed")
    assert g.arm() == mav.MAV_RESULT_ACCEPTED
    assert g.set_mode(3) == mav.MAV_RESULT_DENIED  # no mission
    assert g.said("no mission")
    hb = g.recv("HEARTBEAT", 3.0, cond=lambda m: m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.type == mav.MAV_TYPE_SUBMARINE and hb.autopilot == mav.MAV_AUTOPILOT_GENERIC
    assert g.set_mode(7) == mav.MAV_RESULT_DENIED
    assert g.command(mav.MAV_CMD_REQUEST_MESSAGE, 148) == mav.MAV_RESULT_ACCEPTED
    av = g.recv("AUTOPILOT_VERSION", 2.0)
    assert av.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert g.command(mav.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 47.5, 8.6, 10.0) == mav.MAV_RESULT_ACCEPTED
    assert g.command(mav.MAV_CMD_REQUEST_MESSAGE, 242) == mav.MAV_RESULT_ACCEPTED
    hp = g.recv("HOME_POSITION", 2.0)
    assert hp.latitude == 475000000 and hp.altitude == 10000
    assert g.command(mav.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 95.0, 8.6, 10.0) == mav.MAV_RESULT_DENIED
    assert g.command(mav.MAV_CMD_NAV_TAKEOFF) == mav.MAV_RESULT_UNSUPPORTED
    g.mav.param_request_list_send(1, 1)
    p = g.recv("PARAM_VALUE", 2.0)
    assert p.param_count >= 5
    g.mav.param_set_send(1, 1, b"CTRL_K1", 9.0, mav.MAV_PARAM_TYPE_REAL32)
    pv = g.recv("PARAM_VALUE", 2.0, cond=lambda m: m.param_id == "CTRL_K1")
    assert pv.param_value == pytest.approx(0.1) and g.said("read-only")
    assert g.command(mav.MAV_CMD_DO_CHANGE_SPEED, 1, -3.0) == mav.MAV_RESULT_DENIED
    assert g.command(mav.MAV_CMD_DO_CHANGE_SPEED, 1, 0.8) == mav.MAV_RESULT_ACCEPTED
    g.mav.command_int_send(1, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, 0,
                           473000000, 85000000, 2.0)
    ack = g.recv("COMMAND_ACK", 2.0, cond=lambda m: m.command == mav.MAV_CMD_DO_SET_HOME)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    assert g.command(mav.MAV_CMD_GET_HOME_POSITION) == mav.MAV_RESULT_ACCEPTED
    assert g.recv("HOME_POSITION", 2.0, cond=lambda m: m.latitude == 473000000) is not None
    assert g.arm(False) == mav.MAV_RESULT_ACCEPTED


def test_several_ground_stations_receive_telemetry(svc):
    a, b = svc.gcs(), svc.gcs(sysid=253)
    for g in (a, b):
        assert g.recv("ATTITUDE", 3.0) is not None and g.recv("GLOBAL_POSITION_INT", 3.0) is not None


def test_restart_after_sigkill_keeps_the_mission(tmp_path):
    s = ServiceProcess(tmp_path)
    g = s.gcs()
    items = items_from_ned(table_7_1()[:20], HOME)
    g.upload(items)
    assert g.arm() == mav.MAV_RESULT_ACCEPTED and g.mission_start() == mav.MAV_RESULT_ACCEPTED
    assert g.recv("MISSION_CURRENT", 3.0, cond=lambda m: m.mission_state == mav.MISSION_STATE_ACTIVE) is not None
    g.close()
    s.kill()
    s2 = ServiceProcess(tmp_path, store=s.store, port=s.port)
    try:
        same(s2.gcs().download(), items)
    finally:
        s2.stop()


def test_end_to_end_table_7_1_lockstep(tmp_path):
    """Upload the 76 way-points, arm, start, run as fast as possible with the U-ON
    disturbances: every MISSION_ITEM_REACHED in order, the vehicle ends near the last
    way-point, and d_e stays within the control issue's U-ON band after the transient."""
    tlog = tmp_path / "e2e.tlog"
    s = ServiceProcess(tmp_path, "--disturbance", "u-on", "--tlog", str(tlog), speedup=0)
    try:
        g = s.gcs()
        # deploy/missions/table-7.1.waypoints as MAVProxy's `wp load` sends it: its home row is item 0
        items = wpl_items(Path(__file__).resolve().parents[1] / "deploy" / "missions" / "table-7.1.waypoints")
        assert len(items) == 77 and items[0].frame == mav.MAV_FRAME_GLOBAL
        g.upload(items)
        assert g.arm() == mav.MAV_RESULT_ACCEPTED and g.mission_start() == mav.MAV_RESULT_ACCEPTED
        reached, de, last_pos = [], [], None
        while True:
            m = g.recv(["MISSION_ITEM_REACHED", "NAMED_VALUE_FLOAT", "MISSION_CURRENT", "GLOBAL_POSITION_INT"], 60.0)
            assert m is not None, "vehicle went silent"
            k = m.get_type()
            if k == "MISSION_ITEM_REACHED":
                if not reached or reached[-1] != m.seq:  # broadcast once per reach
                    reached.append(m.seq)
            elif k == "NAMED_VALUE_FLOAT" and m.name == "d_e":
                de.append((m.time_boot_ms / 1000, m.value))
            elif k == "GLOBAL_POSITION_INT":
                last_pos = m
            elif k == "MISSION_CURRENT" and m.mission_state == mav.MISSION_STATE_COMPLETE:
                break
        assert reached == list(range(1, 77))  # the home row is never flown
        x, y, _ = geodetic_to_ned(HOME, last_pos.lat * 1e-7, last_pos.lon * 1e-7, 0.0)
        depth = -last_pos.relative_alt / 1000
        # complete once inside the last item's acceptance radius (2 m by default), then coasting in HOLD
        assert np.linalg.norm(np.array([x, y, depth]) - table_7_1()[-1]) < 2.0 + 0.3
        de = np.array(de)
        after = de[de[:, 0] > de[0, 0] + 60, 1]  # 60 s after the mission started (vehicle time)
        assert after.size > 10 and after.max() < 0.30  # U-ON band [0.18, 0.26] plus the 50 Hz loop's margin
    finally:
        s.stop()
    log = mavutil.mavlink_connection(str(tlog))
    kinds = set()
    while (m := log.recv_match()) is not None:
        kinds.add(m.get_type())
    assert {"HEARTBEAT", "MISSION_ITEM_INT", "MISSION_ITEM_REACHED", "ATTITUDE"} <= kinds


def test_growing_mission_extends_then_a_different_one_restarts(tmp_path):
    s = ServiceProcess(tmp_path, speedup=0)
    try:
        g = s.gcs()
        wps = table_7_1()
        g.upload(items_from_ned(wps[:20], HOME))
        assert g.arm() == mav.MAV_RESULT_ACCEPTED and g.mission_start() == mav.MAV_RESULT_ACCEPTED
        g.upload(items_from_ned(wps[:30], HOME))  # same prefix: extends the running mission
        assert g.said("mission extended to 30 items", 5.0)
        reached = []
        while not reached or reached[-1] < 24:
            m = g.recv("MISSION_ITEM_REACHED", 60.0)
            assert m is not None
            if not reached or m.seq != reached[-1]:
                reached.append(m.seq)
        assert reached == list(range(reached[0], 25)) and reached[0] <= 1
        shifted = wps[:40] + np.array([0.0, 0.0, 1.0])  # a different mission
        g.upload(items_from_ned(shifted, HOME))
        assert g.said("restarting at item", 5.0)
        nxt = g.recv("MISSION_ITEM_REACHED", 60.0, cond=lambda m: m.seq > 24)
        assert nxt is not None and nxt.seq >= 25
    finally:
        s.stop()


def test_bad_configuration_is_refused_with_the_key(tmp_path, capsys):
    from auvmission.service.cli import main

    cfg = tmp_path / "c.toml"
    cfg.write_text("[control]\nrate_hz = -5\n")
    assert main(["sitl", "--config", str(cfg)]) == 2
    assert "control.rate_hz" in capsys.readouterr().err
    cfg.write_text("[control]\nwindo = 7\n")
    assert main(["sitl", "--config", str(cfg)]) == 2
    assert "control.windo" in capsys.readouterr().err
    assert main(["sitl", "--set", "sitl.speedup='fast'"]) == 2
    assert "sitl.speedup" in capsys.readouterr().err
    for bad in ("control.speed=-1", "control.speed=true", "control.delta='fast'", "control.delta=0"):
        assert main(["sitl", "--set", bad]) == 2, bad
        assert bad.split("=")[0] + ' must be "auto" or a positive number' in capsys.readouterr().err
    preset = tmp_path / "p.toml"  # a preset whose cruise speed is not a speed
    from auvmission.vehicle_sim.params import _PRESETS

    preset.write_text((_PRESETS / "remus100.toml").read_text().replace("cruise_speed = 1.5", 'cruise_speed = "x"'))
    assert main(["sitl", "--set", f"vehicle.preset='{preset}'"]) == 2
    assert "vehicle.cruise_speed" in capsys.readouterr().err
    # a design current the vehicle cannot make way against (it sizes the turn radius and, on a
    # fin-steered preset, the look-ahead: 92 m on remus100 for 4.9 m/s, a mission never flown)
    for preset, cur in (("remus100", "1.5"), ("torpedo-2.3m", "0.7")):
        assert main(["sitl", "--set", f"vehicle.preset={preset}", "--set", f"mission.design_current={cur}",
                     "--store", str(tmp_path / "s.json")]) == 2
        assert "mission.design_current" in capsys.readouterr().err
    assert not (tmp_path / "s.json").exists()


def test_inadmissible_rate_and_gains_are_refused(tmp_path, capsys):
    from auvmission.service.cli import main

    store = str(tmp_path / "m.json")
    port = f"127.0.0.1:{free_udp_port()}"
    # the dissertation's k3 = 580 at 50 Hz: roll loop unstable (h k_eff / m = 7.96)
    assert main(["sitl", "--listen", port, "--store", store, "--set", "control.k3=[580.0, 580.0, 580.0]"]) == 2
    err = capsys.readouterr().err
    assert "not admissible" in err and "roll (k31)" in err and "UNSTABLE" in err
    assert main(["sitl", "--listen", port, "--store", store, "--rate", "5"]) == 2
    assert "no positive gain is admissible" in capsys.readouterr().err


def test_store_is_atomic_and_a_corrupt_file_is_moved_aside(tmp_path):
    from auvmission.service.mission.store import MissionStore

    st = MissionStore(tmp_path / "m.json")
    items = tuple(mission(4))
    st.save(items, HOME)
    got, home, problem = st.load()
    assert repr(got) == repr(items) and home == HOME and problem is None  # repr: NaN param4 compares equal
    assert not list(tmp_path.glob(".m.json.tmp*"))
    (tmp_path / "m.json").write_text('{"version": 1, "items": [{"seq": 0')
    got, home, problem = st.load()
    assert got == () and "unreadable" in problem and list(tmp_path.glob("m.json.corrupt-*"))
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        import os

        if os.geteuid() != 0:  # root ignores directory permissions
            from auvmission.service.mission.store import StoreError

            with pytest.raises(StoreError):
                MissionStore(ro / "m.json").save(items, HOME)
    finally:
        ro.chmod(0o700)


def test_set_current_while_running_jumps_ahead(tmp_path):
    s = ServiceProcess(tmp_path, speedup=0)
    try:
        g = s.gcs()
        g.upload(items_from_ned(table_7_1()[:30], HOME))
        assert g.arm() == mav.MAV_RESULT_ACCEPTED and g.mission_start() == mav.MAV_RESULT_ACCEPTED
        assert g.recv("MISSION_ITEM_REACHED", 30.0, cond=lambda m: m.seq == 1) is not None
        g.mav.mission_set_current_send(1, 1, 12)
        assert g.recv("MISSION_CURRENT", 5.0, cond=lambda m: m.seq == 12) is not None
        nxt = g.recv("MISSION_ITEM_REACHED", 60.0, cond=lambda m: m.seq > 1)
        assert nxt is not None and nxt.seq == 12
    finally:
        s.stop()


def test_a_second_service_on_the_same_port_refuses_to_start(svc, tmp_path):
    """No SO_REUSEADDR: the second instance must not silently take the ground station's traffic."""
    import subprocess
    import sys

    assert svc.gcs().wait_heartbeat(5.0) is not None  # the first one is up and bound
    r = subprocess.run([sys.executable, "-m", "auvmission.service.cli", "sitl", "--listen", svc.address,
                        "--store", str(tmp_path / "other.json"), "--max-time", "1"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "cannot bind UDP" in r.stderr and "Traceback" not in r.stderr
    assert svc.gcs().wait_heartbeat(5.0) is not None  # the first one still serves
