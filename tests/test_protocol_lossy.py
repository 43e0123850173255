"""The mission protocol over a seeded lossy channel, sans I/O (virtual clock, milliseconds per run).

A ground station model with the usual retry behaviour (resend the last message after 1.5 s, give up
after 5 resends) uploads a 20-item mission through a channel that drops a fraction of the messages
in both directions. Every run ends either accepted - the vehicle has the new mission and the station
got MISSION_ACK(ACCEPTED) - or failed cleanly - the vehicle still has the previous mission - never
anything in between. tests/test_service.py keeps one real-UDP run of the same through a lossy proxy.
"""

import random

import pytest
from pymavlink.dialects.v20 import common as mav

from auvmission.service.mission import MissionItem
from auvmission.service.protocol import MissionProtocol, Send, StoreMission, item_to_message

GCS = ("127.0.0.1", 5555)


def items(n, depth):
    return tuple(MissionItem(k, mav.MAV_FRAME_LOCAL_NED, mav.MAV_CMD_NAV_WAYPOINT, x=10.0 * k, y=0.0, z=depth)
                 for k in range(n))


def stamp(m):
    m._header = mav.MAVLink_header(m.id, srcSystem=255, srcComponent=190)
    return m


def upload_over_loss(seed: int, loss: float, n: int = 20):
    rng = random.Random(seed)
    old, new = items(4, 3.0), items(n, 9.0)
    vehicle = MissionProtocol(1, 1, old, deferred_commit=True)
    now, last_sent, resends, outcome = 0.0, None, 0, None
    to_vehicle, to_gcs = [], []

    def gcs_send(m):
        nonlocal last_sent, resends
        last_sent = stamp(m)
        if rng.random() >= loss:
            to_vehicle.append(last_sent)

    gcs_send(mav.MAVLink_mission_count_message(1, 1, n, mav.MAV_MISSION_TYPE_MISSION))
    t_last = now
    while outcome is None and now < 300.0:
        now += 0.01
        acts = []
        while to_vehicle:
            acts += vehicle.receive(to_vehicle.pop(0), GCS, now)
        acts += vehicle.tick(now)
        for a in acts:
            if isinstance(a, StoreMission):
                acts += vehicle.commit_result(True, now)  # the store write succeeded
        for a in acts:
            if isinstance(a, Send) and rng.random() >= loss:
                to_gcs.append(a.msg)
        for m in to_gcs:
            k = m.get_type()
            if k in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and 0 <= m.seq < n:
                resends = 0
                gcs_send(item_to_message(new[m.seq], m.seq, 1, 1))
                t_last = now
            elif k == "MISSION_ACK":
                outcome = "accepted" if m.type == mav.MAV_MISSION_ACCEPTED else f"refused {m.type}"
        to_gcs.clear()
        if outcome is None and now - t_last > 1.5:
            if resends >= 5:
                outcome = "timed out"
            else:
                resends += 1
                t_last = now
                gcs_send(last_sent)
    return outcome, vehicle.items, old, new


@pytest.mark.parametrize("loss", [0.1, 0.3, 0.5])
def test_lossy_upload_is_all_or_nothing(loss):
    seen = set()
    for seed in range(40):
        outcome, held, old, new = upload_over_loss(seed, loss)
        seen.add(outcome if outcome in ("accepted", "timed out") else "refused")
        if outcome == "accepted":
            assert held == new
        else:
            # the station gave up or was told OPERATION_CANCELLED: the vehicle may have finished the upload
            # after the station stopped listening (its final ACK lost), but never holds a mix
            assert held in (old, new), (seed, outcome)
            if outcome.startswith("refused"):  # OPERATION_CANCELLED, or ERROR for an item after the vehicle gave up
                assert held == old, (seed, outcome)
    assert "accepted" in seen
