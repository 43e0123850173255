"""Mission protocol state machine, driven by plain calls (no sockets): every branch."""

import pytest
from pymavlink.dialects.v20 import common as mav

from auvmission.service.protocol import ITEM_TIMEOUT, MAX_RETRIES, MissionCommitted, MissionProtocol, Send, SetCurrent, Status

GCS = ("127.0.0.1", 14550)
OTHER = ("127.0.0.1", 14551)


class Wire:
    """Pack with a GCS encoder and parse with a vehicle parser: real message objects."""

    def __init__(self, sysid=255):
        self.enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.dec = mav.MAVLink(None)

    def __call__(self, msg):
        return self.dec.parse_buffer(msg.pack(self.enc))[0]


W = Wire()


def item(seq, lat=47.0, lon=8.0, alt=-5.0, cmd=mav.MAV_CMD_NAV_WAYPOINT, frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
         p1=0.0, p2=0.0):
    return mav.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, p1, p2, 0, 0, round(lat * 1e7),
                                                round(lon * 1e7), alt, 0)


def sends(out):
    return [a.msg for a in out if isinstance(a, Send)]


def upload(p, n, now=0.0, peer=GCS, make=item):
    out = p.receive(W(mav.MAVLink_mission_count_message(1, 1, n, 0)), peer, now)
    for k in range(n):
        req = sends(out)[-1]
        assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == k
        out = p.receive(W(make(k, 47 + k * 1e-4)), peer, now)
    return out


def test_upload_round_trip_commits_atomically():
    p = MissionProtocol()
    out = upload(p, 3)
    ack = sends(out)[0]
    assert ack.get_type() == "MISSION_ACK" and ack.type == mav.MAV_MISSION_ACCEPTED and p.opaque_id != 0
    com = [a for a in out if isinstance(a, MissionCommitted)][0]
    assert len(com.items) == 3 and com.items[2].x == pytest.approx(47.0002, abs=1e-7) and com.items[0].z == -5.0


def test_download_and_legacy_pair():
    p = MissionProtocol()
    upload(p, 2)
    out = p.receive(W(mav.MAVLink_mission_request_list_message(1, 1, 0)), GCS, 1.0)
    cnt = sends(out)[0]
    assert cnt.get_type() == "MISSION_COUNT" and cnt.count == 2
    it = sends(p.receive(W(mav.MAVLink_mission_request_int_message(1, 1, 1, 0)), GCS, 1.1))[0]
    assert it.get_type() == "MISSION_ITEM_INT" and it.x == round(47.0001 * 1e7)
    legacy = sends(p.receive(W(mav.MAVLink_mission_request_message(1, 1, 0, 0)), GCS, 1.2))[0]
    assert legacy.get_type() == "MISSION_ITEM" and legacy.x == pytest.approx(47.0)
    assert p.receive(W(mav.MAVLink_mission_ack_message(1, 1, 0, 0)), GCS, 1.3) == []
    assert p.transfer is None


def test_legacy_upload_switches_to_legacy_requests():
    p = MissionProtocol()
    out = p.receive(W(mav.MAVLink_mission_count_message(1, 1, 2, 0)), GCS, 0)
    leg = mav.MAVLink_mission_item_message(1, 1, 0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 0, 1, 0, 0, 0, 0, 47.0, 8.0, -3, 0)
    out = p.receive(W(leg), GCS, 0)
    assert sends(out)[0].get_type() == "MISSION_REQUEST" and sends(out)[0].seq == 1


def test_out_of_sequence_items_are_dropped_and_re_requested():
    p = MissionProtocol()
    p.receive(W(mav.MAVLink_mission_count_message(1, 1, 3, 0)), GCS, 0)
    p.receive(W(item(0)), GCS, 0)
    out = p.receive(W(item(2)), GCS, 0)
    assert sends(out)[0].get_type() == "MISSION_REQUEST_INT" and sends(out)[0].seq == 1
    assert p.transfer.next_seq == 1 and len(p.transfer.staged) == 1


def test_timeouts_retry_then_cancel_and_keep_the_old_mission():
    p = MissionProtocol()
    upload(p, 2)
    old = p.items
    p.receive(W(mav.MAVLink_mission_count_message(1, 1, 5, 0)), GCS, 10.0)
    p.receive(W(item(0)), GCS, 10.0)
    t, retries = 10.0, 0
    while p.transfer is not None:
        t += ITEM_TIMEOUT + 1e-3
        out = p.tick(t)
        if p.transfer is not None:
            assert sends(out)[0].seq == 1
            retries += 1
    assert retries == MAX_RETRIES
    assert sends(out)[0].type == mav.MAV_MISSION_OPERATION_CANCELLED
    assert p.items == old
    # the GCS (which may have lost that ACK) keeps sending: it is told again
    assert sends(p.receive(W(item(1)), GCS, t + 0.1))[0].type == mav.MAV_MISSION_OPERATION_CANCELLED


@pytest.mark.parametrize("bad,code", [
    (item(0, lat=95.0), mav.MAV_MISSION_INVALID_PARAM5_X),
    (item(0, lon=190.0), mav.MAV_MISSION_INVALID_PARAM6_Y),
    (item(0, alt=3.0), mav.MAV_MISSION_INVALID_PARAM7),
    (item(0, alt=float("nan")), mav.MAV_MISSION_INVALID_PARAM7),
    (item(0, cmd=mav.MAV_CMD_DO_SET_SERVO), mav.MAV_MISSION_UNSUPPORTED),
    (item(0, frame=mav.MAV_FRAME_BODY_NED), mav.MAV_MISSION_UNSUPPORTED_FRAME),
    (item(0, p1=-1.0), mav.MAV_MISSION_INVALID_PARAM1),
    (item(0, p2=float("nan")), mav.MAV_MISSION_INVALID_PARAM2),
])
def test_bad_items_get_their_code_and_nothing_is_lost(bad, code):
    p = MissionProtocol()
    upload(p, 2)
    old, oid = p.items, p.opaque_id
    p.receive(W(mav.MAVLink_mission_count_message(1, 1, 3, 0)), GCS, 5)
    out = p.receive(W(bad), GCS, 5)
    assert sends(out)[0].type == code
    assert any(isinstance(a, Status) for a in out)
    assert p.items == old and p.opaque_id == oid and p.transfer is None


def test_no_space_unsupported_type_denied_and_invalid_sequence():
    p = MissionProtocol(max_items=10)
    assert sends(p.receive(W(mav.MAVLink_mission_count_message(1, 1, 11, 0)), GCS, 0))[0].type == mav.MAV_MISSION_NO_SPACE
    fence = sends(p.receive(W(mav.MAVLink_mission_count_message(1, 1, 2, mav.MAV_MISSION_TYPE_FENCE)), GCS, 0))[0]
    assert fence.type == mav.MAV_MISSION_UNSUPPORTED and fence.mission_type == mav.MAV_MISSION_TYPE_FENCE
    p.receive(W(mav.MAVLink_mission_count_message(1, 1, 2, 0)), GCS, 0)
    assert sends(p.receive(W(mav.MAVLink_mission_count_message(1, 1, 2, 0)), OTHER, 0))[0].type == mav.MAV_MISSION_DENIED
    q = MissionProtocol()
    upload(q, 1)
    bad = sends(q.receive(W(mav.MAVLink_mission_request_int_message(1, 1, 4, 0)), GCS, 0))[0]
    assert bad.type == mav.MAV_MISSION_INVALID_SEQUENCE


def test_lost_final_ack_is_resent_and_stale_duplicates_ignored():
    p = MissionProtocol()
    upload(p, 2)
    again = sends(p.receive(W(item(1)), GCS, 1.0))[0]
    assert again.type == mav.MAV_MISSION_ACCEPTED
    assert p.receive(W(item(0)), GCS, 1.1) == []  # crossed a re-request: not an error
    assert sends(p.receive(W(item(0)), OTHER, 1.1))[0].type == mav.MAV_MISSION_ERROR  # no transfer with this GCS


def test_clear_and_count_zero_and_guard():
    p = MissionProtocol()
    upload(p, 2)
    out = p.receive(W(mav.MAVLink_mission_clear_all_message(1, 1, 0)), GCS, 0)
    assert sends(out)[0].type == mav.MAV_MISSION_ACCEPTED and p.items == ()
    upload(p, 2)
    p.clear_guard = lambda: "mission running"
    out = p.receive(W(mav.MAVLink_mission_clear_all_message(1, 1, 0)), GCS, 0)
    assert sends(out)[0].type == mav.MAV_MISSION_ERROR and len(p.items) == 2
    p.clear_guard = lambda: None
    out = p.receive(W(mav.MAVLink_mission_count_message(1, 1, 0, 0)), GCS, 0)
    assert sends(out)[0].type == mav.MAV_MISSION_ACCEPTED and p.items == ()


def test_set_current():
    p = MissionProtocol()
    upload(p, 3)
    assert p.receive(W(mav.MAVLink_mission_set_current_message(1, 1, 2)), GCS, 0) == [SetCurrent(2)]
    out = p.receive(W(mav.MAVLink_mission_set_current_message(1, 1, 7)), GCS, 0)
    assert isinstance(out[0], Status) and "not in the mission" in out[0].text


def test_partial_write_appends_and_replaces():
    p = MissionProtocol()
    upload(p, 3)
    out = p.receive(W(mav.MAVLink_mission_write_partial_list_message(1, 1, 3, 4, 0)), GCS, 0)
    assert sends(out)[0].seq == 3
    p.receive(W(item(3, 48.0)), GCS, 0)
    out = p.receive(W(item(4, 48.1)), GCS, 0)
    com = [a for a in out if isinstance(a, MissionCommitted)][0]
    assert com.partial == (3, 4) and len(p.items) == 5 and p.items[4].x == pytest.approx(48.1)
    assert [i.seq for i in p.items] == list(range(5))
    bad = p.receive(W(mav.MAVLink_mission_write_partial_list_message(1, 1, 9, 10, 0)), GCS, 0)
    assert sends(bad)[0].type == mav.MAV_MISSION_ERROR


def test_local_frame_scaling_is_configurable():
    for scale in (1e4, 1e7):
        p = MissionProtocol(local_int_scale=scale)
        loc = lambda k, _lat: mav.MAVLink_mission_item_int_message(1, 1, k, mav.MAV_FRAME_LOCAL_NED, 16, 0, 1, 0, 0, 0, 0,
                                                                  round(10.5 * scale), round(-3 * scale), 2.0, 0)
        upload(p, 1, make=loc)
        assert p.items[0].x == pytest.approx(10.5) and p.items[0].y == pytest.approx(-3)


def test_messages_for_other_systems_are_ignored():
    p = MissionProtocol()
    assert p.receive(W(mav.MAVLink_mission_count_message(7, 1, 2, 0)), GCS, 0) == []
