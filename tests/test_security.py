"""The admission gate (pure, no sockets): classes, allow-lists, the write lock, rate limits, denial replies;
and the security configuration keys."""

from __future__ import annotations

import copy

import pytest
from pymavlink.dialects.v20 import common as mav

from auvmission.service.security import Gate, classify, denial_reply, mark_signed
from auvmission.service.security_config import SECURITY_DEFAULTS, validate

GCS_A = ("10.0.0.2", 14550)
GCS_B = ("10.0.0.3", 14550)
OUTSIDE = ("192.168.7.9", 40000)


def frame(msg, sysid=255, compid=190, signed=False):
    """A message as the link hands it over (decoded, with its source ids)."""
    enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    m = mav.MAVLink(None).decode(bytearray(msg.pack(enc)))
    if signed:
        mark_signed(m)
    return m


def cmd(c, *p, **kw):
    p = list(p) + [0.0] * (7 - len(p))
    return frame(mav.MAVLink_command_long_message(1, 1, c, 0, *p), **kw)


def cfg(**sec):
    c = copy.deepcopy(SECURITY_DEFAULTS)
    c["mavlink"].update({"sysid": 1, "compid": 1})
    for k, v in sec.items():
        if k in c["mavlink"]:
            c["mavlink"][k] = v
        else:
            c["security"][k] = v
    return c


class Log:
    def __init__(self):
        self.lines = []

    def __call__(self, name, level=None, **fields):
        self.lines.append((name, fields))


def test_classes():
    reads = [frame(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)),
             frame(mav.MAVLink_mission_request_list_message(1, 1, 0)),
             frame(mav.MAVLink_mission_request_int_message(1, 1, 0, 0)),
             frame(mav.MAVLink_mission_ack_message(1, 1, 0, 0)),
             frame(mav.MAVLink_param_request_list_message(1, 1)),
             frame(mav.MAVLink_param_request_read_message(1, 1, b"X", -1)),
             cmd(mav.MAV_CMD_REQUEST_MESSAGE, 148), cmd(mav.MAV_CMD_GET_HOME_POSITION)]
    writes = [frame(mav.MAVLink_mission_count_message(1, 1, 3, 0)),
              frame(mav.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, 1, 1, 1.0)),
              frame(mav.MAVLink_mission_item_message(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, 1, 1, 1.0)),
              frame(mav.MAVLink_mission_write_partial_list_message(1, 1, 0, 1)),
              frame(mav.MAVLink_mission_clear_all_message(1, 1, 255)),
              frame(mav.MAVLink_mission_set_current_message(1, 1, 2)),
              frame(mav.MAVLink_param_set_message(1, 1, b"CTRL_K1", 1.0, 9)),
              cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1), cmd(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 1e5),
              frame(mav.MAVLink_command_int_message(1, 1, 0, mav.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0, 0)),
              frame(mav.MAVLink_request_data_stream_message(1, 1, 0, 4, 1)),       # not listed: a write
              frame(mav.MAVLink_manual_control_message(1, 0, 0, 0, 0, 0))]
    assert [classify(m) for m in reads] == ["read"] * len(reads)
    assert [classify(m) for m in writes] == ["write"] * len(writes)


def test_defaults_allow_every_station_but_one_writer_at_a_time():
    g = Gate(cfg(), log=Log())
    arm = cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert g.check(arm, GCS_A, 0.0).action == "allow"
    assert g.lock_holder(0.0) == (255, GCS_A)
    other = cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, sysid=254)
    v = g.check(other, GCS_B, 1.0)
    assert v.action == "deny" and "write lock held by system 255 at 10.0.0.2:14550" in v.reason
    # others read
    assert g.check(frame(mav.MAVLink_mission_request_list_message(1, 1, 0), sysid=254), GCS_B, 1.0).allowed
    # the holder's heartbeats renew the lock; it lapses write_lock_s after its last packet
    for t in range(2, 30, 1):
        g.check(frame(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)), GCS_A, float(t))
        assert g.check(other, GCS_B, t + 0.5).action in ("deny", "drop")
    assert g.check(other, GCS_B, 29.0 + 10.5).action == "allow"
    assert g.lock_holder(40.0) == (254, GCS_B)


def test_any_allowed_station_may_stop_the_vehicle_while_another_holds_the_lock():
    g = Gate(cfg(), log=Log())
    assert g.check(cmd(mav.MAV_CMD_MISSION_START), GCS_A, 0.0).allowed
    hold = cmd(mav.MAV_CMD_DO_SET_MODE, 1, 16, sysid=254)
    disarm = cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196, sysid=254)
    auto = cmd(mav.MAV_CMD_DO_SET_MODE, 1, 3, sysid=254)
    assert g.check(hold, GCS_B, 1.0).allowed and g.check(disarm, GCS_B, 1.0).allowed
    assert g.check(auto, GCS_B, 1.0).action == "deny"
    assert g.lock_holder(1.0) == (255, GCS_A)  # stopping does not take the lock
    g2 = Gate(cfg(stop_bypasses_lock=False), log=Log())
    g2.check(cmd(mav.MAV_CMD_MISSION_START), GCS_A, 0.0)
    assert g2.check(hold, GCS_B, 1.0).action == "deny"


def test_allow_lists_of_system_ids_and_networks():
    log = Log()
    g = Gate(cfg(allow_sysids=[255], allow_sources=["10.0.0.0/24", "fd00::/8"], write_lock_s=0.0), log=log)
    up = frame(mav.MAVLink_mission_count_message(1, 1, 3, 0))
    assert g.check(up, GCS_A, 0.0).allowed
    v = g.check(frame(mav.MAVLink_mission_count_message(1, 1, 3, 0), sysid=42), GCS_A, 0.0)
    assert v.action == "deny" and "system id 42" in v.reason
    v = g.check(up, OUTSIDE, 0.0)
    assert v.action == "deny" and "192.168.7.9" in v.reason
    assert g.check(up, ("fd00::5", 14550, 0, 0), 0.0).allowed
    for sysid in (0, 1):  # 0 is never a sender; 1/1 is the vehicle itself
        assert g.check(frame(mav.MAVLink_mission_clear_all_message(1, 1, 0), sysid=sysid, compid=1), GCS_A,
                       0.0).action == "deny"
    # reads from outside the allow-lists still served
    assert g.check(frame(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), sysid=42), OUTSIDE, 0.0).allowed
    # logged once per source and reason per minute
    for t in range(50):
        g.check(frame(mav.MAVLink_mission_count_message(1, 1, 3, 0), sysid=42), GCS_A, 1.0 + t * 0.1)
    assert sum(1 for n, f in log.lines if n == "gate_deny" and f["source"].startswith("10.0.0.2")
               and "42" in f["reason"]) == 1
    g.check(frame(mav.MAVLink_mission_count_message(1, 1, 3, 0), sysid=42), GCS_A, 70.0)
    assert sum(1 for n, f in log.lines if n == "gate_deny" and "42" in f["reason"]) == 2


def test_rate_limits_per_source_host():
    g = Gate(cfg(write_lock_s=0.0), log=Log())
    rl = frame(mav.MAVLink_mission_request_list_message(1, 1, 0))
    got = [g.check(rl, GCS_A, 0.0).action for _ in range(5)]
    assert got == ["allow"] * 3 + ["drop"] * 2  # mission_download = [3, 10 s]
    assert g.check(rl, GCS_B, 0.0).allowed  # another source has its own budget
    assert g.check(rl, ("10.0.0.2", 50000), 0.5).action == "drop"  # per host, not per port
    assert g.check(rl, GCS_A, 3.4).allowed  # refilled at 3 per 10 s
    pl = frame(mav.MAVLink_param_request_list_message(1, 1))
    assert [g.check(pl, GCS_A, 0.0).action for _ in range(3)] == ["allow", "allow", "drop"]
    assert [g.allow_answer(GCS_A, 0.0) for _ in range(11)].count(True) == 10
    assert g.counts["rate_mission_download"] == 3 and g.counts["rate_statustext"] == 1


def test_denied_floods_get_a_bounded_number_of_replies():
    g = Gate(cfg(allow_sysids=[255], write_lock_s=0.0), log=Log())
    bad = cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, sysid=42)
    acts = [g.check(bad, OUTSIDE, 0.0).action for _ in range(100)]
    assert acts.count("deny") == 10 and acts.count("drop") == 90


def test_require_signing_drops_unsigned_writes_reaching_the_gate():
    g = Gate(cfg(signing="require"), log=Log())
    assert g.check(cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1), GCS_A, 0.0).action == "drop"
    assert g.check(cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, signed=True), GCS_A, 0.0).allowed
    hb = frame(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), sysid=200)
    assert g.check(hb, GCS_B, 0.0).action == "drop"
    assert Gate(cfg(signing="require", allow_unsigned_reads=True), log=Log()).check(hb, GCS_B, 0.0).allowed


def test_denial_replies():
    v = Gate(cfg(allow_sysids=[255]), log=Log()).check(frame(mav.MAVLink_mission_clear_all_message(1, 1, 255),
                                                             sysid=42, compid=7), GCS_A, 0.0)
    (ack,) = denial_reply(frame(mav.MAVLink_mission_clear_all_message(1, 1, 255), sysid=42, compid=7), v)
    assert (ack.get_type(), ack.type, ack.mission_type, ack.target_system, ack.target_component) == \
        ("MISSION_ACK", mav.MAV_MISSION_DENIED, 255, 42, 7)
    (ack,) = denial_reply(frame(mav.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, 1, 1, 1.0, 0),
                                sysid=42), v)
    assert ack.type == mav.MAV_MISSION_DENIED
    (ack,) = denial_reply(cmd(mav.MAV_CMD_MISSION_START, sysid=42), v)
    assert (ack.get_type(), ack.command, ack.result, ack.target_system) == \
        ("COMMAND_ACK", mav.MAV_CMD_MISSION_START, mav.MAV_RESULT_DENIED, 42)
    (st,) = denial_reply(frame(mav.MAVLink_mission_set_current_message(1, 1, 2), sysid=42), v)
    assert st.get_type() == "STATUSTEXT" and len(st.text) <= 50
    assert denial_reply(frame(mav.MAVLink_param_set_message(1, 1, b"A", 1.0, 9), sysid=42), v) == []


def test_security_config_validation():
    validate(cfg())
    ok = cfg(signing="require", signing_key="/k", allow_sysids=[255, 254], allow_sources=["10.0.0.0/8", "::1"])
    validate(ok)
    for bad in (cfg(signing="maybe"), cfg(signing="require"), cfg(allow_sysids=[0]), cfg(allow_sysids=["255"]),
                cfg(allow_sources=["10.0.0.0/33"]), cfg(allow_sources="10.0.0.0/8"), cfg(write_lock_s=-1.0),
                cfg(signing_save_s=600.0), cfg(signing_link_id=300)):
        with pytest.raises(ValueError):
            validate(bad)
    c = cfg()
    c["security"]["rate_limits"]["param_list"] = [2, 0]
    with pytest.raises(ValueError, match="rate_limits.param_list"):
        validate(c)
