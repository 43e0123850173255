"""The vehicle's command, mode and parameter handling, sans I/O (like ``protocol.py``).

Messages and time in, actions out: ``Send`` (to one station), ``Broadcast``,
``Status`` (a STATUSTEXT), ``PersistHome``. No socket, no clock, no thread, so
every rule here is tested in-process. The commander owns the vehicle's state
(armed, mode, fault, mission state, home) and drives the executor.

Modes carry ArduSub's custom_mode numbers, so MAVProxy and QGroundControl name a
SUBMARINE's modes with their own table: AUTO 3, MANUAL 19, and HOLD as POSHOLD 16
- for a torpedo "hold" means thrust off with roll/pitch/yaw rates damped, since
it cannot keep station. HEARTBEAT.autopilot stays GENERIC: the service does not
claim to be ArduPilot.

Every COMMAND_LONG / COMMAND_INT addressed to us gets exactly one COMMAND_ACK,
whatever its parameters (NaN, inf, out of range: DENIED with the reason).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import common as mav

from .executor import ExecutionError, Executor
from .mission.geodesy import Home, geodetic_to_ned, ned_to_geodetic
from .mission import MissionError
from .protocol import Send, Status
from .telemetry import Snapshot, Telemetry, home_position, mission_current

__all__ = ["Commander", "Broadcast", "PersistHome", "MANUAL", "HOLD", "AUTO", "MODE_NAMES", "VERSION"]

MANUAL, HOLD, AUTO = 19, 16, 3  # ArduSub's MANUAL, POSHOLD, AUTO
MODE_NAMES = {MANUAL: "MANUAL", HOLD: "HOLD", AUTO: "AUTO"}
MODE_HELP = "3 AUTO, 16 HOLD (ArduSub POSHOLD), 19 MANUAL"
FORCE_DISARM = 21196.0  # MAVLink's magic param2 of COMPONENT_ARM_DISARM
VERSION = (0, 1, 0)
R = mav


@dataclass(frozen=True)
class Broadcast:
    msg: object


@dataclass(frozen=True)
class PersistHome:
    """Store the mission with the new home (on the store thread)."""


class Commander:
    def __init__(self, sysid: int, compid: int, executor: Executor, home: Home, mission_items: Callable[[], tuple],
                 pose: Callable[[], np.ndarray], vehicle_time: Callable[[], float],
                 shift_origin: Callable[[np.ndarray], None], telemetry: Telemetry, max_speed: float,
                 params: Callable[[], list]):
        self.sysid, self.compid = sysid, compid
        self.executor, self.home = executor, home
        self.mission_items, self.pose, self.vehicle_time = mission_items, pose, vehicle_time
        self.shift_origin, self.telemetry, self.max_speed = shift_origin, telemetry, max_speed
        self.param_list = params
        self.armed, self.mode = False, HOLD
        self.fault: str | None = None
        self.reached: list[int] = []
        self.mission_state = mav.MISSION_STATE_NOT_STARTED if mission_items() else mav.MISSION_STATE_NO_MISSION

    # -- state ------------------------------------------------------------------
    @property
    def flying(self) -> bool:
        return self.mode == AUTO and self.executor.running

    def mode_flags(self) -> int:
        if self.mode == MANUAL:
            return mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode == AUTO:
            return mav.MAV_MODE_FLAG_STABILIZE_ENABLED | mav.MAV_MODE_FLAG_AUTO_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED
        return mav.MAV_MODE_FLAG_STABILIZE_ENABLED

    def mission_current(self):
        s = Snapshot(0.0, np.zeros(6), np.zeros(6), self.home, mission_seq=self.executor.current_seq,
                     mission_total=len(self.mission_items()), mission_state=self.mission_state, auto=self.mode == AUTO)
        return mission_current(s)

    def hold(self) -> None:
        self.executor.stop()
        self.mode = HOLD

    def on_fault(self, reason: str) -> list:
        out = [] if self.fault == reason else [Status(R.MAV_SEVERITY_CRITICAL, f"controller fault: {reason}; holding")]
        self.fault = reason
        self.hold()
        self.mission_state = R.MISSION_STATE_PAUSED  # never ACTIVE while holding
        return out + [Broadcast(self.mission_current())]

    def on_complete(self) -> None:
        self.mission_state = R.MISSION_STATE_COMPLETE
        self.hold()

    def clear_guard(self) -> str | None:
        return "mission running in AUTO (switch to HOLD first)" if self.flying else None

    # -- commands ---------------------------------------------------------------
    def command(self, msg, peer) -> list:
        """One COMMAND_LONG / COMMAND_INT addressed to us -> its actions, always with one COMMAND_ACK."""
        out: list = []
        try:
            result = self._command(msg, peer, out)
        except Exception as e:  # every command gets an answer, whatever its parameters
            out.append(Status(R.MAV_SEVERITY_WARNING, f"command {msg.command} failed: {type(e).__name__}: {e}"))
            result = R.MAV_RESULT_FAILED
        ack = mav.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        return [Send(peer, ack)] + out

    def _command(self, msg, peer, out: list) -> int:
        c = msg.command
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_INT":
            p += [msg.x * 1e-7, msg.y * 1e-7, msg.z]
        else:
            p += [msg.param5, msg.param6, msg.param7]

        def deny(text: str) -> int:
            out.append(Status(R.MAV_SEVERITY_WARNING, text))
            return R.MAV_RESULT_DENIED

        if c != R.MAV_CMD_DO_CHANGE_SPEED and any(v != v for v in p[:2]):  # NaN where a number is needed
            return deny(f"command {c} refused: NaN parameter")
        if c == R.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm(p, deny, out)
        if c == R.MAV_CMD_MISSION_START:
            if not (math.isfinite(p[0]) and 0 <= p[0] < 65536):
                return deny(f"MISSION_START refused: first item {p[0]:g}")
            return self.auto(int(p[0]), out)
        if c == R.MAV_CMD_DO_SET_MODE:
            return self._set_mode(p, deny, out)
        if c in (R.MAV_CMD_REQUEST_MESSAGE, R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, R.MAV_CMD_GET_HOME_POSITION):
            want = {R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: 148, R.MAV_CMD_GET_HOME_POSITION: 242}.get(c)
            if want is None:
                want = int(p[0]) if math.isfinite(p[0]) and 0 <= p[0] < 1 << 24 else -1
            m = self._requested(want)
            if m is None:
                return deny(f"message {p[0]:g} cannot be requested")
            out.append(Send(peer, m))
            return R.MAV_RESULT_ACCEPTED
        if c == R.MAV_CMD_DO_SET_HOME:
            return self._set_home(p, deny, out)
        if c == R.MAV_CMD_DO_CHANGE_SPEED:
            sp = p[1]
            if sp == -1.0:
                return R.MAV_RESULT_ACCEPTED  # "no change"
            if sp == -2.0:
                sp = self.executor.default_speed
            if not (math.isfinite(sp) and 0 < sp <= self.max_speed):
                return deny(f"speed {sp:g} m/s refused: the vehicle holds at most {self.max_speed:.2f} m/s")
            self.executor.set_speed(float(sp))
            return R.MAV_RESULT_ACCEPTED
        if c == R.MAV_CMD_SET_MESSAGE_INTERVAL:
            why = self.telemetry.set_interval(p[0], p[1])
            return deny(f"message interval refused: {why}") if why else R.MAV_RESULT_ACCEPTED
        return R.MAV_RESULT_UNSUPPORTED

    def _arm(self, p, deny, out) -> int:
        if p[0] not in (0.0, 1.0):
            return deny(f"arm/disarm refused: param1 {p[0]:g} (1 arms, 0 disarms)")
        if p[0] == 1.0:
            self.armed = True
            out.append(Status(R.MAV_SEVERITY_INFO, "armed"))
            return R.MAV_RESULT_ACCEPTED
        if self.flying and p[1] != FORCE_DISARM:
            return deny(f"disarm refused while a mission runs (HOLD first, or param2 = {FORCE_DISARM:g} to force)")
        self.armed = False
        if self.mode == AUTO:
            self.hold()
        out.append(Status(R.MAV_SEVERITY_INFO, "disarmed"))
        return R.MAV_RESULT_ACCEPTED

    def _set_mode(self, p, deny, out) -> int:
        if not (math.isfinite(p[0]) and math.isfinite(p[1])) or not int(p[0]) & R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED \
                or p[1] not in MODE_NAMES:
            return deny(f"mode refused: custom mode {p[1]:g} unknown ({MODE_HELP})")
        mode = int(p[1])
        if mode == AUTO:
            first = self.executor.current_seq if self.mission_state != R.MISSION_STATE_COMPLETE else 0
            return self.auto(first, out)
        self.executor.stop()
        self.mode = mode
        if self.mission_state == R.MISSION_STATE_ACTIVE:
            self.mission_state = R.MISSION_STATE_PAUSED
        out.append(Status(R.MAV_SEVERITY_INFO, f"mode {MODE_NAMES[mode]}"))
        return R.MAV_RESULT_ACCEPTED

    def auto(self, first: int, out: list) -> int:
        """Start (or resume) the mission at item ``first``."""
        if not self.armed:
            out.append(Status(R.MAV_SEVERITY_WARNING, "AUTO refused: vehicle is disarmed"))
            return R.MAV_RESULT_DENIED
        items = self.mission_items()
        if not items:
            out.append(Status(R.MAV_SEVERITY_WARNING, "AUTO refused: no mission"))
            return R.MAV_RESULT_DENIED
        if self.flying and first == self.executor.current_seq:
            return R.MAV_RESULT_ACCEPTED  # already flying it: a repeated AUTO changes nothing
        try:
            self.executor.start(items, self.home, self.vehicle_time(), self.pose(), first)
        except (ExecutionError, MissionError) as e:
            out.append(Status(R.MAV_SEVERITY_WARNING, f"AUTO refused: {e}"))
            if self.mode == AUTO and not self.executor.running:
                self.hold()  # a failed restart while flying: the vehicle holds
                self.mission_state = R.MISSION_STATE_PAUSED
            return R.MAV_RESULT_FAILED
        self.mode, self.fault = AUTO, None
        self.reached = []
        self.mission_state = R.MISSION_STATE_ACTIVE
        out += [Status(R.MAV_SEVERITY_INFO, note) for note in self.executor.notes]
        out.append(Status(R.MAV_SEVERITY_INFO, f"AUTO: mission started at item {self.executor.current_seq}"))
        out.append(Broadcast(self.mission_current()))
        return R.MAV_RESULT_ACCEPTED

    def _set_home(self, p, deny, out) -> int:
        if self.executor.running:
            return deny("home change refused while a mission runs")
        eta = self.pose()
        try:
            if p[0] == 1:  # here, at the surface (home is at the surface: depth is measured from it)
                lat, lon, _ = ned_to_geodetic(self.home, *eta[:3])
                new = Home(lat, lon, self.home.alt)
            elif p[4] == 0 and p[5] == 0:
                raise ValueError("latitude and longitude 0, 0 (send param1 = 1 for the current position)")
            else:
                new = Home(p[4], p[5], p[6])
        except ValueError as e:
            return deny(f"home refused: {e}")
        # home moves the frame, not the vehicle: the same vehicle at its position in the new frame
        self.shift_origin(np.array(geodetic_to_ned(new, *ned_to_geodetic(self.home, *eta[:3]))) - eta[:3])
        self.home = self.executor.home = new
        out += [PersistHome(), Status(R.MAV_SEVERITY_INFO, f"home set to {new.lat:.7f}, {new.lon:.7f}"),
                Broadcast(home_position(new, self.vehicle_time()))]
        return R.MAV_RESULT_ACCEPTED

    def _requested(self, msg_id: int):
        if msg_id == 148:
            cap = (mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                   | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
            ver = (VERSION[0] << 24) | (VERSION[1] << 16) | (VERSION[2] << 8)
            return mav.MAVLink_autopilot_version_message(cap, ver, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)
        if msg_id == 242:
            return home_position(self.home, self.vehicle_time())
        if msg_id == 42:
            return self.mission_current()
        return None

    # -- parameters (a read-only view of the configuration) -----------------------
    def param(self, msg, peer) -> list:
        plist = self.param_list()
        n = len(plist)

        def pv(i):
            name, v = plist[i]
            return Send(peer, mav.MAVLink_param_value_message(name.encode(), float(v), mav.MAV_PARAM_TYPE_REAL32, n, i))

        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            return [pv(i) for i in range(n)]
        raw = msg.param_id
        pid = (raw.decode(errors="replace") if isinstance(raw, bytes) else str(raw)).rstrip("\x00")
        idx = next((i for i, (k, _) in enumerate(plist) if k == pid), None)
        if kind == "PARAM_REQUEST_READ" and msg.param_index >= 0:
            idx = msg.param_index if msg.param_index < n else None
        if idx is None:
            what = f"index {msg.param_index}" if kind == "PARAM_REQUEST_READ" and msg.param_index >= 0 else repr(pid)
            return [Status(mav.MAV_SEVERITY_WARNING, f"no parameter {what} ({n} parameters, PARAM_REQUEST_LIST lists them)")]
        out = [pv(idx)]
        if kind == "PARAM_SET":
            out.append(Status(mav.MAV_SEVERITY_WARNING, f"{pid} is read-only: set it in the config file"))
        return out
