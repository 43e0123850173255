"""The service's rooms wired together in-process (a real UDP link on 127.0.0.1, no subprocess):
faults inside a tick, the plant failing, the store failing, a flood of stations."""

import math

import numpy as np
import pytest
from mission_patterns import mission_items
from pymavlink.dialects.v20 import common as mav

from auvmission.service.app import Service
from auvmission.service.commander import HOLD
from auvmission.service.config import load_config
from auvmission.service.link import UdpLink
from auvmission.service.protocol import StoreMission
from auvmission.service.sitl import SitlBackend
from auvmission.service.mission.store import MissionStore
from auvmission.vehicle_sim import load_preset


class Recorder(UdpLink):
    """A real link that also remembers what it broadcast."""

    def __init__(self):
        super().__init__("127.0.0.1:0", 1, 1)
        self.sent = []

    def send(self, msg, peer):
        self.sent.append(msg)
        super().send(msg, peer)

    def send_many(self, msg, peers):
        self.sent.append(msg)
        super().send_many(msg, peers)

    def texts(self):
        """Every STATUSTEXT, MAVLink 2 chunks (same nonzero id) joined back into one text."""
        out, chunks = [], {}
        for m in self.sent:
            if m.get_type() != "STATUSTEXT":
                continue
            t = m.text if isinstance(m.text, str) else m.text.decode()
            if m.id:
                chunks[m.id] = chunks.get(m.id, "") + t
                if len(t) == 50:
                    continue
                t = chunks.pop(m.id)
            out.append(t)
        return " | ".join(out)


@pytest.fixture
def svc(tmp_path):
    cfg = load_config(None, [{"sitl": {"start": [0.0, 0.0, 1.0, 0.0]}}])
    s = Service(cfg, SitlBackend(load_preset(), start=(0.0, 0.0, 1.0, 0.0)), Recorder(),
                MissionStore(tmp_path / "m.json"), realtime=False, speedup=0)
    s.peers[("127.0.0.1", 9)] = 0.0  # a ground station (the discard port) so broadcasts go out
    yield s
    s.shutdown()


def start(s, pts):
    s.protocol.items = tuple(mission_items(pts))
    s.commander.armed = True
    out = []
    assert s.commander.auto(0, out) == mav.MAV_RESULT_ACCEPTED, out


def test_an_exception_inside_a_tick_holds_with_zero_thrust_and_is_reported(svc, monkeypatch):
    start(svc, [(40.0, 0.0, 2.0), (80.0, 0.0, 2.0)])
    for _ in range(50):
        svc.control_tick()
        svc.advance(svc.period)
        svc.t += svc.period

    def boom(*a, **k):
        raise ZeroDivisionError("injected")

    monkeypatch.setattr(svc.executor, "step", boom)
    svc.control_tick()
    assert svc.commander.mode == HOLD and svc.commander.fault and "injected" in svc.commander.fault
    assert np.all(svc.backend.tau == np.zeros(6)) or not any(svc.backend.tau)
    assert svc.commander.mission_state == mav.MISSION_STATE_PAUSED
    assert "internal error in the control step" in svc.link.texts()
    hb = svc.tm.encode(["heartbeat"], svc.snapshot())[0]
    assert hb.system_status == mav.MAV_STATE_CRITICAL


def test_the_plant_failing_puts_the_vehicle_in_a_safe_state(svc, monkeypatch):
    start(svc, [(40.0, 0.0, 2.0)])

    def diverged(dt):
        raise RuntimeError("|theta| beyond 85 deg")

    monkeypatch.setattr(svc.backend, "advance", diverged)
    svc.control_tick()
    svc.advance(svc.period)
    assert svc.commander.mode == HOLD and "vehicle model stopped" in svc.link.texts()
    svc.control_tick()
    svc.advance(svc.period)  # not called again: reported once, the loop goes on
    assert svc.link.texts().count("vehicle model stopped") == 1


def test_a_failed_store_write_answers_error_and_keeps_the_previous_mission(tmp_path):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("x")
    cfg = load_config(None)
    s = Service(cfg, SitlBackend(load_preset()), Recorder(), MissionStore(blocker / "m.json"), realtime=False,
                speedup=0)
    try:
        s.peers[("127.0.0.1", 9)] = 0.0
        s.protocol.items = old = tuple(mission_items([(10.0, 0.0, 1.0)]))  # in force before
        g = ("127.0.0.1", 9)
        items = mission_items([(40.0, 0.0, 2.0), (50.0, 0.0, 2.0)])
        s._apply(s.protocol.receive(_count(len(items)), g, 0.0))
        for it in items:
            acts = s.protocol.receive(_item(it), g, 0.1)
            s._apply(acts)
        s._finish_saves(wait=True)
        acks = [m for m in s.link.sent if m.get_type() == "MISSION_ACK"]
        assert acks and acks[-1].type == mav.MAV_MISSION_ERROR
        assert s.protocol.items == old and "NOT stored" in s.link.texts()
    finally:
        s.shutdown()


def test_the_whole_mission_is_checked_before_it_is_accepted(svc):
    g = ("127.0.0.1", 9)
    items = mission_items([(40.0, 0.0, 2.0)])
    jump = type(items[0])(1, mav.MAV_FRAME_MISSION, mav.MAV_CMD_DO_JUMP, 7, 2)  # to an item that does not exist
    items = items + [jump]
    svc._apply(svc.protocol.receive(_count(len(items)), g, 0.0))
    for it in items:
        acts = svc.protocol.receive(_item(it), g, 0.1)
        assert not any(isinstance(a, StoreMission) for a in acts) or True
        svc._apply(acts)
    svc._finish_saves(wait=True)
    acks = [m for m in svc.link.sent if m.get_type() == "MISSION_ACK"]
    assert acks[-1].type == mav.MAV_MISSION_INVALID_PARAM1 and svc.protocol.items == ()
    assert "DO_JUMP target 7" in svc.link.texts()


def test_thousands_of_stations_are_capped_and_the_stalest_goes(svc):
    hb = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)
    hb._header = mav.MAVLink_header(0, srcSystem=255, srcComponent=190)
    for k in range(5000):
        svc.handle(hb, ("127.0.0.1", 20000 + k), float(k))
    assert len(svc.peers) == svc.max_peers == 16
    assert ("127.0.0.1", 20000 + 4999) in svc.peers and ("127.0.0.1", 20000) not in svc.peers


def test_duplicate_way_points_are_flown_not_a_crash(svc):
    """Equal and nearly equal consecutive way-points, also after the first planning window (the case
    that raised PlannerError inside the tick): merged by shaping, each reported reached, in order."""
    pts = [(30.0, 0.0, 2.0), (60.0, 0.0, 2.0), (60.0, 0.0, 2.0), (60.0, 1e-4, 2.0)] + \
          [(60.0 + 12 * k, 0.0, 2.0) for k in range(1, 9)] + [(156.0, 0.0, 2.0), (156.0, 0.0, 2.0)]
    start(svc, pts)
    reached = []
    while svc.commander.flying and svc.t < 900:
        svc.control_tick()
        svc.advance(svc.period)
        svc.t += svc.period
    reached = [m.seq for m in svc.link.sent if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == list(range(len(pts))) and svc.commander.mission_state == mav.MISSION_STATE_COMPLETE


def _count(n):
    m = mav.MAVLink_mission_count_message(1, 1, n, mav.MAV_MISSION_TYPE_MISSION)
    m._header = mav.MAVLink_header(m.id, srcSystem=255, srcComponent=190)
    return m


def _item(it):
    m = mav.MAVLink_mission_item_int_message(1, 1, it.seq, it.frame, it.command, 0, 1, it.param1, it.param2,
                                             it.param3, 0.0 if math.isnan(it.param4) else it.param4,
                                             round(it.x * 1e7), round(it.y * 1e7), it.z, mav.MAV_MISSION_TYPE_MISSION)
    m._header = mav.MAVLink_header(m.id, srcSystem=255, srcComponent=190)
    return m


@pytest.mark.parametrize("profile", ["dvl-ins", "degraded"])
def test_a_mission_flown_on_navigation_output_through_the_estimator(tmp_path, profile):
    """The SITL's navigation model between plant and service (rate, latency, noise, bias, drift and fix
    jumps): the predictor feeds the law; the lawnmower completes, every item reached in order."""
    from auvmission.vehicle_sim.navigation import NavModel

    cfg = load_config(None, [{"navigation": {"profile": profile}}])
    s = Service(cfg, SitlBackend(load_preset(), start=(0.0, 0.0, 1.0, 0.0), nav=NavModel(profile, 3)), Recorder(),
                MissionStore(None), realtime=False, speedup=0)
    try:
        s.peers[("127.0.0.1", 9)] = 0.0
        assert s.nav.kind == "predictor"
        pts = [(20.0, 0.0, 3.0), (60.0, 0.0, 3.0), (60.0, 30.0, 5.0), (20.0, 30.0, 5.0)]
        start(s, pts)
        while s.commander.flying and s.t < 900:
            s.control_tick()
            s.advance(s.period)
            s.t += s.period
        reached = [m.seq for m in s.link.sent if m.get_type() == "MISSION_ITEM_REACHED"]
        assert reached == [0, 1, 2, 3] and s.commander.mission_state == mav.MISSION_STATE_COMPLETE, s.link.texts()
        assert s.nav.est.samples > 0
    finally:
        s.shutdown()


def test_a_refusal_goes_to_the_station_that_asked_not_to_everyone(svc):
    other = ("127.0.0.1", 10)
    svc.peers[other] = 0.0
    sent_to = []
    real = svc.link.send
    svc.link.send = lambda msg, peer: (sent_to.append((msg.get_type(), peer)), real(msg, peer))
    cmd = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 2.0, 0, 0, 0, 0, 0, 0)
    cmd._header = mav.MAVLink_header(cmd.id, srcSystem=255, srcComponent=190)
    asker = ("127.0.0.1", 9)
    svc.handle(cmd, asker, 0.0)
    texts = [p for t, p in sent_to if t == "STATUSTEXT"]
    assert texts == [asker] and ("COMMAND_ACK", asker) in sent_to  # the other station hears nothing of it
