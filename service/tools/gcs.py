"""A small ground-station client on pymavlink (mavutil): what the demo and the tests use.

It speaks the mission protocol from the GCS side with the spec's timeouts
(1.5 s, 5 retries), sends heartbeats, and collects what the vehicle says.
"""

from __future__ import annotations

import os
import socket
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from ..mission.geodesy import Home, ned_to_geodetic  # noqa: E402
from ..mission import MissionItem  # noqa: E402
from ..protocol import item_to_message  # noqa: E402

__all__ = ["GroundStation", "UploadFailed", "items_from_ned"]


class UploadFailed(RuntimeError):
    def __init__(self, code, text):
        super().__init__(text)
        self.code = code


def items_from_ned(points, home: Home, speed: float | None = None) -> list[MissionItem]:
    """NAV_WAYPOINT items in MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (altitude = -depth)."""
    items = []
    if speed:
        items.append(MissionItem(0, mav.MAV_FRAME_MISSION, mav.MAV_CMD_DO_CHANGE_SPEED, 1.0, float(speed), -1.0, 0.0))
    for x, y, z in points:
        lat, lon, _ = ned_to_geodetic(home, float(x), float(y), 0.0)
        items.append(MissionItem(len(items), mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT,
                                 0.0, 0.0, 0.0, float("nan"), float(lat), float(lon), -float(z)))
    return items


class GroundStation:
    def __init__(self, address: str = "127.0.0.1:14550", sysid: int = 255, compid: int = 190, target=(1, 1),
                 timeout: float = 1.5, retries: int = 5, source_port: int | None = None):
        self.conn = mavutil.mavlink_connection(f"udpout:{address}", source_system=sysid, source_component=compid,
                                               dialect="common")
        if source_port is not None:
            self.conn.port.bind(("127.0.0.1", source_port))
        # a lockstep vehicle can send bursts of events: do not let the kernel drop them
        self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.ts, self.tc = target
        self.timeout, self.retries = timeout, retries
        self.seen: list = []  # every message received, in order (for the tests)
        self._last_hb = 0.0
        self._chunks: dict = {}  # STATUSTEXT id -> {chunk_seq: bytes}

    @property
    def mav(self):
        return self.conn.mav

    def close(self) -> None:
        self.conn.close()

    def heartbeat(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or now - self._last_hb > 0.5:
            self.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._last_hb = now

    def recv(self, types=None, timeout: float = 1.0, cond=None):
        """Next message of the given types (and matching cond) within timeout, else None."""
        end = time.monotonic() + timeout
        types = {types} if isinstance(types, str) else (set(types) if types else None)
        while True:
            self.heartbeat()
            left = end - time.monotonic()
            if left <= 0:
                return None
            m = self.conn.recv_match(blocking=True, timeout=min(left, 0.1))
            if m is None or m.get_type() == "BAD_DATA":
                continue
            if m.get_type() == "STATUSTEXT" and getattr(m, "id", 0):
                m = self._reassemble(m)  # MAVLink 2 chunked text: deliver it whole
                if m is None:
                    continue
            self.seen.append(m)
            if (types is None or m.get_type() in types) and (cond is None or cond(m)):
                return m

    def _reassemble(self, m):
        raw = m.text.encode() if isinstance(m.text, str) else bytes(m.text)
        chunks = self._chunks.setdefault(m.id, {})
        chunks[m.chunk_seq] = raw.rstrip(b"\x00")
        if len(chunks[m.chunk_seq]) == 50:
            return None
        whole = self._chunks.pop(m.id)
        m.text = b"".join(whole[k] for k in sorted(whole)).decode(errors="replace")
        return m

    def said(self, text: str, timeout: float = 2.0) -> bool:
        """Did the vehicle send (or does it send within timeout) a STATUSTEXT containing text?"""
        if any(m.get_type() == "STATUSTEXT" and text in m.text for m in self.seen):
            return True
        return self.recv("STATUSTEXT", timeout, cond=lambda m: text in m.text) is not None

    def wait_heartbeat(self, timeout: float = 10.0):
        return self.recv("HEARTBEAT", timeout, cond=lambda m: m.get_srcSystem() == self.ts)

    # -- mission protocol, GCS side ----------------------------------------------
    def upload(self, items, legacy: bool = False) -> None:
        """Upload; raises UploadFailed with the MAV_MISSION_RESULT on refusal or timeout."""
        count = mav.MAVLink_mission_count_message(self.ts, self.tc, len(items), mav.MAV_MISSION_TYPE_MISSION)
        last, tries = count, 0
        self.mav.send(count)
        while True:
            m = self.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], self.timeout)
            if m is None:
                tries += 1
                if tries > self.retries:
                    raise UploadFailed(None, "upload timed out")
                self.mav.send(last)
                continue
            tries = 0
            if m.get_type() == "MISSION_ACK":
                if m.type == mav.MAV_MISSION_ACCEPTED:
                    return
                raise UploadFailed(m.type, f"vehicle refused the mission: {mav.enums['MAV_MISSION_RESULT'][m.type].name}")
            if not 0 <= m.seq < len(items):
                continue
            last = item_to_message(items[m.seq], m.seq, self.ts, self.tc, legacy or m.get_type() == "MISSION_REQUEST")
            self.mav.send(last)

    def download(self, legacy: bool = False) -> list:
        self.mav.mission_request_list_send(self.ts, self.tc, mav.MAV_MISSION_TYPE_MISSION)
        m = None
        for _ in range(self.retries + 1):
            m = self.recv("MISSION_COUNT", self.timeout)
            if m is not None:
                break
            self.mav.mission_request_list_send(self.ts, self.tc, mav.MAV_MISSION_TYPE_MISSION)
        if m is None:
            raise TimeoutError("no MISSION_COUNT")
        items = []
        want = "MISSION_ITEM" if legacy else "MISSION_ITEM_INT"
        for seq in range(m.count):
            for _ in range(self.retries + 1):
                if legacy:
                    self.mav.mission_request_send(self.ts, self.tc, seq, mav.MAV_MISSION_TYPE_MISSION)
                else:
                    self.mav.mission_request_int_send(self.ts, self.tc, seq, mav.MAV_MISSION_TYPE_MISSION)
                it = self.recv(want, self.timeout, cond=lambda x, s=seq: x.seq == s)
                if it is not None:
                    break
            else:
                raise TimeoutError(f"no item {seq}")
            items.append(it)
        self.mav.mission_ack_send(self.ts, self.tc, mav.MAV_MISSION_ACCEPTED, mav.MAV_MISSION_TYPE_MISSION)
        return items

    def clear(self) -> int:
        self.mav.mission_clear_all_send(self.ts, self.tc, mav.MAV_MISSION_TYPE_MISSION)
        m = self.recv("MISSION_ACK", self.timeout)
        return None if m is None else m.type

    def command(self, cmd: int, *params, timeout: float | None = None) -> int | None:
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(self.ts, self.tc, cmd, 0, *p)
        m = self.recv("COMMAND_ACK", timeout or self.timeout, cond=lambda x: x.command == cmd)
        return None if m is None else m.result

    def arm(self, on: bool = True) -> int | None:
        return self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if on else 0.0)

    def set_mode(self, custom_mode: int) -> int | None:
        return self.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, float(custom_mode))

    def mission_start(self) -> int | None:
        return self.command(mav.MAV_CMD_MISSION_START, 0.0, 0.0)
