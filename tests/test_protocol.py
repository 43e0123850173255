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
    assert legacy.get_type() == "MISSION_ITEM" and legacy.x == pytest.approx(47.0)  # prefer_int=False: as asked
    assert p.receive(W(mav.MAVLink_mission_ack_message(1, 1, 0, 0)), GCS, 1.3) == []
    assert p.state(GCS) == "idle"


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
    assert p.stations[GCS].next_seq == 1 and len(p.stations[GCS].staged) == 1


def test_timeouts_retry_then_cancel_and_keep_the_old_mission():
    p = MissionProtocol()
    upload(p, 2)
    old = p.items
    p.receive(W(mav.MAVLink_mission_count_message(1, 1, 5, 0)), GCS, 10.0)
    p.receive(W(item(0)), GCS, 10.0)
    t, retries = 10.0, 0
    while p.state(GCS) != "idle":
        t += ITEM_TIMEOUT + 1e-3
        out = p.tick(t)
        if p.state(GCS) != "idle":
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
    assert p.items == old and p.opaque_id == oid and p.state(GCS) == "idle"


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


# -- issue 9: explicit states, one last outcome, snapshots, two-phase commit ----------------------------------------

def count(n, mtype=0):
    return W(mav.MAVLink_mission_count_message(1, 1, n, mtype))


def acks(out):
    return [m.type for m in sends(out) if m.get_type() == "MISSION_ACK"]


def test_a_cancelled_upload_does_not_poison_the_next_one():
    p = MissionProtocol()
    p.receive(count(3), GCS, 0.0)
    p.receive(W(item(0)), GCS, 0.0)
    t = 0.0
    for _ in range(MAX_RETRIES + 1):
        t += ITEM_TIMEOUT + 1e-3
        out = p.tick(t)
    assert acks(out) == [mav.MAV_MISSION_OPERATION_CANCELLED]
    out = upload(p, 2, now=t + 0.5)  # the next upload, within ACK_MEMORY of the cancellation
    assert acks(out) == [mav.MAV_MISSION_ACCEPTED] and len(p.items) == 2
    # its final ACK was lost: the repeated final item is told ACCEPTED, not OPERATION_CANCELLED
    assert acks(p.receive(W(item(1, 47.0001)), GCS, t + 0.6)) == [mav.MAV_MISSION_ACCEPTED]


def test_a_refused_item_sent_again_gets_the_same_code_and_nothing_else_lingers():
    p = MissionProtocol()
    p.receive(count(2), GCS, 0)
    assert acks(p.receive(W(item(0, alt=3.0)), GCS, 0)) == [mav.MAV_MISSION_INVALID_PARAM7]
    assert acks(p.receive(W(item(0, alt=3.0)), GCS, 0.1)) == [mav.MAV_MISSION_INVALID_PARAM7]  # our ACK was lost
    upload(p, 2, now=0.2)  # a new transfer clears that outcome
    assert acks(p.receive(W(item(0)), GCS, 0.3)) == []  # stale duplicate of the accepted upload


def test_a_download_overlapped_by_another_stations_upload_serves_its_snapshot():
    p = MissionProtocol()
    upload(p, 3)  # mission A: 47.0000, 47.0001, 47.0002
    a = p.items
    assert sends(p.receive(W(mav.MAVLink_mission_request_list_message(1, 1, 0)), OTHER, 1.0))[0].count == 3
    got = [sends(p.receive(W(mav.MAVLink_mission_request_int_message(1, 1, 0, 0)), OTHER, 1.0))[0]]
    # GCS uploads mission B (4 items at 48.x) while OTHER downloads; OTHER is served during the upload too
    out = p.receive(count(4), GCS, 1.1)
    got.append(sends(p.receive(W(mav.MAVLink_mission_request_int_message(1, 1, 1, 0)), OTHER, 1.1))[0])
    for k in range(4):
        out = p.receive(W(item(k, 48 + k * 1e-4)), GCS, 1.2)
    assert acks(out) == [mav.MAV_MISSION_ACCEPTED] and p.items[0].x == pytest.approx(48.0)
    got.append(sends(p.receive(W(mav.MAVLink_mission_request_int_message(1, 1, 2, 0)), OTHER, 1.3))[0])
    assert [m.get_type() for m in got] == ["MISSION_ITEM_INT"] * 3
    assert [m.x for m in got] == [round(i.x * 1e7) for i in a]  # A0, A1, A2: not A0, A1, B2
    assert p.receive(W(mav.MAVLink_mission_ack_message(1, 1, 0, 0)), OTHER, 1.4) == []
    assert p.state(OTHER) == "idle"
    # the next download serves B
    assert sends(p.receive(W(mav.MAVLink_mission_request_list_message(1, 1, 0)), OTHER, 2.0))[0].count == 4


def test_a_request_beyond_the_snapshot_fails_the_download_cleanly():
    p = MissionProtocol()
    upload(p, 2)
    p.receive(W(mav.MAVLink_mission_request_list_message(1, 1, 0)), OTHER, 1.0)
    out = p.receive(W(mav.MAVLink_mission_request_int_message(1, 1, 5, 0)), OTHER, 1.0)
    assert acks(out) == [mav.MAV_MISSION_INVALID_SEQUENCE] and p.state(OTHER) == "idle"
    assert p.tick(10.0) == []  # nothing resent after the failure


def test_clear_all_with_mission_type_all_clears_the_mission():
    p = MissionProtocol()
    upload(p, 2)
    out = p.receive(W(mav.MAVLink_mission_clear_all_message(1, 1, mav.MAV_MISSION_TYPE_ALL)), GCS, 1.0)
    ack = sends(out)[0]
    assert ack.type == mav.MAV_MISSION_ACCEPTED and ack.mission_type == mav.MAV_MISSION_TYPE_ALL and p.items == ()
    assert any(isinstance(a, MissionCommitted) and a.items == () for a in out)
    # other types are still refused, and ALL is only valid for a clear
    assert acks(p.receive(W(mav.MAVLink_mission_clear_all_message(1, 1, mav.MAV_MISSION_TYPE_FENCE)), GCS, 1.1)) == [
        mav.MAV_MISSION_UNSUPPORTED]
    assert acks(p.receive(count(2, mav.MAV_MISSION_TYPE_ALL), GCS, 1.2)) == [mav.MAV_MISSION_UNSUPPORTED]


@pytest.mark.parametrize("code", [mav.MAV_MISSION_ERROR, mav.MAV_MISSION_DENIED, mav.MAV_MISSION_OPERATION_CANCELLED,
                                  mav.MAV_MISSION_INVALID_SEQUENCE])
def test_a_gcs_error_ack_aborts_its_upload(code):
    p = MissionProtocol()
    upload(p, 2)
    old = p.items
    p.receive(count(3), GCS, 1.0)
    p.receive(W(item(0, 50.0)), GCS, 1.0)
    out = p.receive(W(mav.MAVLink_mission_ack_message(1, 1, code, 0)), GCS, 1.1)
    assert any(isinstance(a, Status) and "previous mission kept" in a.text for a in out)
    assert p.state(GCS) == "idle" and p.items == old
    assert p.tick(2.0) == []  # no more requests for item 1
    assert acks(p.receive(W(item(1)), GCS, 2.1)) == [mav.MAV_MISSION_ERROR]  # no transfer any more
    # an ACCEPTED ack during an upload (stale, from an earlier download) does not abort it
    p.receive(count(2), GCS, 3.0)
    assert p.receive(W(mav.MAVLink_mission_ack_message(1, 1, mav.MAV_MISSION_ACCEPTED, 0)), GCS, 3.0) == []
    assert p.state(GCS) == "uploading"


def test_legacy_request_is_answered_with_item_int_once_the_station_speaks_int():
    p = MissionProtocol(prefer_int=True)
    upload(p, 2)  # GCS sent MISSION_ITEM_INT: it speaks _INT
    p.receive(W(mav.MAVLink_mission_request_list_message(1, 1, 0)), GCS, 1.0)
    it = sends(p.receive(W(mav.MAVLink_mission_request_message(1, 1, 1, 0)), GCS, 1.0))[0]
    assert it.get_type() == "MISSION_ITEM_INT" and it.seq == 1 and it.x == round(47.0001 * 1e7)
    p.receive(W(mav.MAVLink_mission_request_list_message(1, 1, 0)), OTHER, 1.0)  # never spoke _INT
    assert sends(p.receive(W(mav.MAVLink_mission_request_message(1, 1, 1, 0)), OTHER, 1.0))[0].get_type() == "MISSION_ITEM"


def test_opaque_id_in_ack_and_count_when_the_dialect_has_it(monkeypatch):
    import auvmission.service.protocol as proto

    class Ack(mav.MAVLink_mission_ack_message):
        fieldnames = mav.MAVLink_mission_ack_message.fieldnames + ["opaque_id"]

        def __init__(self, *a, opaque_id=0):
            super().__init__(*a)
            self.opaque_id = opaque_id

    class Count(mav.MAVLink_mission_count_message):
        fieldnames = mav.MAVLink_mission_count_message.fieldnames + ["opaque_id"]

        def __init__(self, *a, opaque_id=0):
            super().__init__(*a)
            self.opaque_id = opaque_id

    monkeypatch.setattr(proto.mav, "MAVLink_mission_ack_message", Ack)
    monkeypatch.setattr(proto.mav, "MAVLink_mission_count_message", Count)
    p = MissionProtocol()
    out = p.receive(W(mav.MAVLink_mission_count_message(1, 1, 1, 0)), GCS, 0)
    ack = sends(p.receive(W(item(0)), GCS, 0))[0]
    assert ack.opaque_id == p.opaque_id != 0
    cnt = sends(p.receive(W(mav.MAVLink_mission_request_list_message(1, 1, 0)), GCS, 1))[0]
    assert cnt.opaque_id == p.opaque_id
    clear = sends(p.receive(W(mav.MAVLink_mission_clear_all_message(1, 1, 0)), GCS, 2))[0]
    assert clear.opaque_id == 0 and p.opaque_id == 0


def test_opaque_id_is_left_out_when_the_dialect_lacks_it():
    p = MissionProtocol()
    ack = sends(upload(p, 1))[0]
    assert "opaque_id" not in mav.MAVLink_mission_ack_message.fieldnames or ack.opaque_id == p.opaque_id
    ack.pack(mav.MAVLink(None))


def deferred_upload(p, n, now=0.0, peer=GCS, lat0=47.0):
    out = p.receive(count(n), peer, now)
    for k in range(n):
        out = p.receive(W(item(k, lat0 + k * 1e-4)), peer, now)
    return out


def test_two_phase_commit_acks_only_after_the_write_and_not_twice_before_it():
    from auvmission.service.protocol import MissionChanged, StoreMission

    p = MissionProtocol(deferred_commit=True)
    out = deferred_upload(p, 2)
    store = [a for a in out if isinstance(a, StoreMission)]
    assert len(store) == 1 and len(store[0].items) == 2 and sends(out) == []  # no ACK yet
    assert p.items == () and p.state(GCS) == "storing" and p.storing
    assert p.receive(W(item(1, 47.0001)), GCS, 0.1) == []  # repeated final item: not ACKed before the write
    out = p.commit_result(True, 0.2)
    assert acks(out) == [mav.MAV_MISSION_ACCEPTED] and sends(out)[0].get_type() == "MISSION_ACK"
    changed = [a for a in out if isinstance(a, MissionChanged)]
    assert changed and changed[0].items == store[0].items == p.items and p.opaque_id == store[0].opaque_id
    assert p.state(GCS) == "idle"
    assert acks(p.receive(W(item(1, 47.0001)), GCS, 0.3)) == [mav.MAV_MISSION_ACCEPTED]  # lost ACK: again, now
    assert p.commit_result(True, 0.4) == []  # nothing pending


def test_a_failed_store_write_answers_error_and_keeps_the_previous_mission():
    from auvmission.service.protocol import MissionChanged, StoreMission

    p = MissionProtocol(deferred_commit=True)
    deferred_upload(p, 2)
    p.commit_result(True, 0.0)
    old, oid = p.items, p.opaque_id
    out = deferred_upload(p, 3, now=1.0, lat0=48.0)
    assert any(isinstance(a, StoreMission) for a in out)
    # while the write is under way: another station downloads the mission in force, uploads and clears wait
    assert sends(p.receive(W(mav.MAVLink_mission_request_list_message(1, 1, 0)), OTHER, 1.1))[0].count == 2
    assert acks(p.receive(count(2), OTHER, 1.1)) == [mav.MAV_MISSION_DENIED]
    assert acks(p.receive(W(mav.MAVLink_mission_clear_all_message(1, 1, 0)), OTHER, 1.1)) == [mav.MAV_MISSION_ERROR]
    assert acks(p.receive(count(2), GCS, 1.1)) == [mav.MAV_MISSION_ERROR]
    out = p.commit_result(False, 1.2, reason="No space left on device")
    assert acks(out) == [mav.MAV_MISSION_ERROR] and not any(isinstance(a, MissionChanged) for a in out)
    assert any(isinstance(a, Status) and "NOT stored" in a.text and "No space" in a.text for a in out)
    assert p.items == old and p.opaque_id == oid and p.state(GCS) == "idle"
    assert acks(p.receive(W(item(2, 48.0002)), GCS, 1.3)) == [mav.MAV_MISSION_ERROR]  # the same answer again
    it = sends(p.receive(W(mav.MAVLink_mission_request_int_message(1, 1, 1, 0)), OTHER, 1.4))[0]
    assert it.x == round(old[1].x * 1e7)


def test_two_phase_clear_keeps_the_mission_when_the_write_fails():
    from auvmission.service.protocol import MissionChanged, StoreMission

    p = MissionProtocol(deferred_commit=True)
    deferred_upload(p, 2)
    p.commit_result(True, 0.0)
    out = p.receive(W(mav.MAVLink_mission_clear_all_message(1, 1, mav.MAV_MISSION_TYPE_ALL)), GCS, 1.0)
    assert [a.items for a in out if isinstance(a, StoreMission)] == [()] and sends(out) == []
    out = p.commit_result(False, 1.1)
    ack = sends(out)[0]
    assert ack.type == mav.MAV_MISSION_ERROR and ack.mission_type == mav.MAV_MISSION_TYPE_ALL and len(p.items) == 2
    p.receive(count(0), GCS, 2.0)
    out = p.commit_result(True, 2.1)
    assert acks(out) == [mav.MAV_MISSION_ACCEPTED] and p.items == () and p.opaque_id == 0
    assert [a.items for a in out if isinstance(a, MissionChanged)] == [()]


def test_items_that_cannot_be_sent_as_item_int_are_refused_and_encoding_never_raises():
    from auvmission.service.mission import MissionItem
    from auvmission.service.protocol import item_to_message

    p = MissionProtocol()
    p.receive(count(1), GCS, 0)
    far = mav.MAVLink_mission_item_message(1, 1, 0, mav.MAV_FRAME_LOCAL_NED, 16, 0, 1, 0, 0, 0, 0, 3e38, 0, 1, 0)
    assert acks(p.receive(W(far), GCS, 0)) == [mav.MAV_MISSION_INVALID_PARAM5_X]
    speed = MissionItem(0, mav.MAV_FRAME_MISSION, mav.MAV_CMD_DO_CHANGE_SPEED, 1, 0.8, -1, 0, float("nan"), 3e38, 0)
    m = item_to_message(speed, 0, 1, 1)
    assert (m.x, m.y) == (0, 0)
    m.pack(mav.MAVLink(None))


def test_station_records_are_bounded():
    from auvmission.service.protocol import MAX_STATIONS

    p = MissionProtocol()
    upload(p, 1)
    p.receive(count(2), GCS, 0.0)  # an upload in progress is never forgotten
    for k in range(5 * MAX_STATIONS):
        p.receive(W(mav.MAVLink_mission_request_list_message(1, 1, 0)), ("10.0.0.1", 20000 + k), 0.0)
    assert len(p.stations) <= MAX_STATIONS and p.state(GCS) == "uploading"
    p.receive(W(mav.MAVLink_mission_ack_message(1, 1, 0, 0)), GCS, 0.0)  # ACCEPTED: ignored during upload
    out = []
    for k in range(MAX_RETRIES + 1):  # every transfer times out (the upload is cancelled) ...
        out += p.tick(1000.0 + 100 * k)
    assert mav.MAV_MISSION_OPERATION_CANCELLED in acks(out) and not p.busy
    p.tick(2000.0)  # ... and idle stations with no live outcome are forgotten
    assert p.stations == {}


# -- seeded fuzz: 10^4 random / mutated MISSION_* messages from several stations -------------------------------------

_FUZZ_TYPES = [mav.MAVLink_mission_count_message, mav.MAVLink_mission_item_int_message, mav.MAVLink_mission_item_message,
               mav.MAVLink_mission_request_list_message, mav.MAVLink_mission_request_int_message,
               mav.MAVLink_mission_request_message, mav.MAVLink_mission_ack_message,
               mav.MAVLink_mission_clear_all_message, mav.MAVLink_mission_set_current_message,
               mav.MAVLink_mission_write_partial_list_message, mav.MAVLink_mission_request_partial_list_message]
_INT_RANGE = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
              "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1)}
_FLOATS = [float("nan"), float("inf"), float("-inf"), 3.4e38, -3.4e38, 1e-45, -0.0, 0.0, 1.0, -1.0, -2.0, 47.0, 8.0,
           -5.0, 1e7, 95.0, 181.0]


def _value(rng, name, ftype):
    if name == "target_system":
        return rng.choice([1, 1, 1, 0, 7])
    if name == "target_component":
        return rng.choice([1, 1, 0, 190])
    if name == "mission_type":
        return rng.choice([0, 0, 0, 0, 255, 1, 2, rng.randint(3, 255)])
    if ftype == "float":
        return rng.choice(_FLOATS) if rng.random() < 0.6 else rng.uniform(-1e3, 1e3)
    lo, hi = _INT_RANGE[ftype]
    r = rng.random()
    if r < 0.3:
        return rng.choice([lo, hi, 0, 1])
    if r < 0.7 and lo <= 0 <= 5 <= hi:
        return rng.randint(0, 5)
    return rng.randint(lo, hi)


def _random_message(rng):
    cls = rng.choice(_FUZZ_TYPES)
    return cls(**{n: _value(rng, n, t) for n, t in zip(cls.fieldnames, cls.fieldtypes)})


def _refresh_crc(frame: bytearray) -> bytes:
    """A MAVLink 2 frame whose payload bytes were changed, with a valid CRC again (so it parses)."""
    n = frame[1]
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16
    crc = mav.x25crc(bytes(frame[1:10 + n]))
    crc.accumulate([mav.mavlink_map[msgid].crc_extra])
    frame[10 + n:12 + n] = bytes([crc.crc & 0xFF, crc.crc >> 8])
    return bytes(frame)


def _valid_item(rng, seq, legacy):
    lat, lon, alt = 47.0 + rng.uniform(-0.01, 0.01), 8.0 + rng.uniform(-0.01, 0.01), -rng.uniform(0.5, 20)
    if legacy:
        return mav.MAVLink_mission_item_message(1, 1, seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 0, 1, 0, 1.0, 0,
                                                float("nan"), lat, lon, alt, 0)
    return mav.MAVLink_mission_item_int_message(1, 1, seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, 0, 1, 0, 1.0, 0,
                                                float("nan"), round(lat * 1e7), round(lon * 1e7), alt, 0)


def _check_answers(out, peers, vehicle):
    for a in out:
        assert isinstance(a, (Send, Status, MissionCommitted, SetCurrent)) or type(a).__name__ in (
            "StoreMission", "MissionChanged"), a
        if isinstance(a, Send):
            assert a.peer in peers
            name = a.msg.get_type()
            assert name in ("MISSION_ACK", "MISSION_COUNT", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ITEM",
                            "MISSION_ITEM_INT"), name
            back = mav.MAVLink(None).parse_buffer(a.msg.pack(vehicle))  # packs: every field in its wire range
            assert len(back) == 1 and back[0].get_type() == name
        elif isinstance(a, Status):
            assert isinstance(a.text, str) and a.text and 0 <= a.severity <= 7


@pytest.mark.parametrize("deferred", [False, True])
def test_fuzz_protocol_never_raises_and_only_uploads_or_clears_change_the_mission(deferred):
    import random

    from auvmission.service.protocol import MAX_STATIONS, MissionChanged, StoreMission

    rng = random.Random(9_2026 + deferred)  # fixed seed
    guard = {"why": None}
    p = MissionProtocol(max_items=40, deferred_commit=deferred, prefer_int=rng.random() < 0.5,
                        clear_guard=lambda: guard["why"])
    peers = [(f"10.0.0.{k}", 14550 + k) for k in range(6)]
    enc = {peer: mav.MAVLink(None, srcSystem=250 + k % 3, srcComponent=190) for k, peer in enumerate(peers)}
    dec = mav.MAVLink(None)
    vehicle = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    wanted = {}  # peer -> (seq, legacy) the vehicle last asked that station for
    recent = []
    pending = None
    snap, final = {}, {}  # per station: mission at its REQUEST_LIST; last final answer to its upload
    accepted = {}  # per station: the opaque id of its last accepted upload
    now, changes = 0.0, {"upload": 0, "clear": 0}
    for n in range(5000):
        now += rng.choice([0.001, 0.01, 0.05, 0.3, 2.0]) if rng.random() < 0.9 else rng.uniform(0, 10)
        peer = rng.choice(peers)
        r = rng.random()
        if r < 0.08:
            msg = mav.MAVLink_mission_count_message(1, 1, rng.randint(0, 6), 0)
        elif r < 0.35 and peer in wanted:
            msg = _valid_item(rng, *wanted[peer])
            if rng.random() < 0.2:  # the requested seq, every other field random (NaN, inf, extreme, odd frames)
                rnd = _random_message(rng)
                if rnd.get_type() in ("MISSION_ITEM", "MISSION_ITEM_INT"):
                    rnd.seq, rnd.target_system, rnd.target_component, rnd.mission_type = msg.seq, 1, 1, 0
                    msg = rnd
        elif r < 0.40:
            msg = mav.MAVLink_mission_request_list_message(1, 1, 0)
        elif r < 0.45:
            msg = mav.MAVLink_mission_request_int_message(1, 1, rng.randint(0, 6), 0)
        elif r < 0.75:
            msg = _random_message(rng)
        else:
            msg = rng.choice(recent) if recent else _random_message(rng)
        frame = bytearray(msg.pack(enc[peer]))
        if r >= 0.75 and rng.random() < 0.7:  # mutate payload bytes of a recent message, CRC made valid again
            for _ in range(rng.randint(1, 4)):
                frame[10 + rng.randrange(frame[1])] = rng.getrandbits(8)
            frame = bytearray(_refresh_crc(frame))
        got = dec.parse_buffer(bytes(frame)) or []
        for m in got:
            recent = (recent + [m])[-20:]
            before = p.items
            was = p.state(peer)
            downloading = was == "downloading"
            if rng.random() < 0.02:
                guard["why"] = rng.choice([None, "running in AUTO"])
            out = p.receive(m, peer, now)
            _check_answers(out, peers, vehicle)
            fresh = p.items != before
            for a in out:
                if isinstance(a, Send) and a.msg.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
                    wanted[a.peer] = (a.msg.seq, a.msg.get_type() == "MISSION_REQUEST")
                if isinstance(a, StoreMission):
                    assert pending is None
                    pending = (a, peer)
                if not isinstance(a, Send):
                    continue
                t = a.msg.get_type()
                if t == "MISSION_COUNT":
                    snap[peer] = before  # a download serves the mission in force at MISSION_REQUEST_LIST ...
                elif t in ("MISSION_ITEM", "MISSION_ITEM_INT") and downloading:  # ... and only that one
                    ref = p.item_message(snap[peer][a.msg.seq], a.msg.seq, 0, 0, t == "MISSION_ITEM")
                    assert (a.msg.x, a.msg.y, a.msg.command) == (ref.x, ref.y, ref.command) or (
                        a.msg.x != a.msg.x and ref.x != ref.x)
                elif t == "MISSION_ACK" and m.get_type() in ("MISSION_ITEM", "MISSION_ITEM_INT"):
                    if fresh or (was == "uploading" and p.state(peer) == "idle"):  # this answer ends the upload
                        final[peer] = a.msg.type
                        if a.msg.type == mav.MAV_MISSION_ACCEPTED:
                            accepted[peer] = p.opaque_id
                    elif a.msg.type == mav.MAV_MISSION_ACCEPTED:  # repeated: true only while that upload is in force
                        assert accepted.get(peer) == p.opaque_id, (accepted.get(peer), p.opaque_id)
                    elif a.msg.type == mav.MAV_MISSION_OPERATION_CANCELLED:  # repeated: the last final answer it got
                        assert final.get(peer) == a.msg.type, (final.get(peer), a.msg.type)
                elif t == "MISSION_ACK" and m.get_type() in ("MISSION_COUNT", "MISSION_CLEAR_ALL"):
                    final.pop(peer, None)
            if p.items != before:  # only a completed upload or a clear, and announced as such
                assert not deferred, "two-phase: the mission changes only in commit_result"
                com = [a for a in out if isinstance(a, MissionCommitted)]
                assert len(com) == 1 and com[0].items == p.items
                assert [x.msg.type for x in out if isinstance(x, Send)] == [mav.MAV_MISSION_ACCEPTED]
                if m.get_type() in ("MISSION_ITEM", "MISSION_ITEM_INT"):
                    assert p.items and p.items[m.seq].command == m.command and p.items[m.seq].frame == m.frame
                    changes["upload"] += 1
                else:
                    assert m.get_type() in ("MISSION_CLEAR_ALL", "MISSION_COUNT") and p.items == ()
                    assert guard["why"] is None
                    changes["clear"] += 1
        if rng.random() < 0.3:
            before = p.items
            out = p.tick(now)
            _check_answers(out, peers, vehicle)
            assert p.items == before
            for a in out:
                if isinstance(a, Send) and a.msg.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
                    wanted[a.peer] = (a.msg.seq, a.msg.get_type() == "MISSION_REQUEST")
                if isinstance(a, Send) and a.msg.get_type() == "MISSION_ACK":
                    final[a.peer] = a.msg.type  # timed out: OPERATION_CANCELLED
        if pending is not None and rng.random() < 0.5:
            ok = rng.random() < 0.7
            before = p.items
            pending, by = pending
            out = p.commit_result(ok, now, "disk full")
            _check_answers(out, peers, vehicle)
            final[by] = [a.msg.type for a in out if isinstance(a, Send)][0]
            if ok:
                accepted[by] = p.opaque_id
            if ok:
                assert p.items == pending.items and [a.items for a in out if isinstance(a, MissionChanged)] == [
                    pending.items]
                changes["upload" if pending.items else "clear"] += 1
            else:
                assert p.items == before and not any(isinstance(a, MissionChanged) for a in out)
            pending = None
        assert len(p.stations) <= MAX_STATIONS
        for it in p.items:  # the mission in force is always one the vehicle can serve
            item_to_message_ok(p, it)
    assert changes["upload"] >= 5 and changes["clear"] >= 5, changes  # the fuzz reached both


def item_to_message_ok(p, it):
    p.item_message(it, it.seq, 255, 190, False).pack(mav.MAVLink(None))
    p.item_message(it, it.seq, 255, 190, True).pack(mav.MAVLink(None))


def test_a_clear_leaves_no_answer_for_stray_items():
    p = MissionProtocol()
    upload(p, 2)
    p.receive(W(mav.MAVLink_mission_clear_all_message(1, 1, 0)), GCS, 1.0)
    assert acks(p.receive(W(item(0)), GCS, 1.1)) == [mav.MAV_MISSION_ERROR]  # no transfer, not "ACCEPTED"
