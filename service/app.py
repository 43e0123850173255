"""The mission-execution service: link, protocol, store, executor, modes, telemetry,
and the fixed-rate control loop.

Three rooms as in ArduPilot: the mission *protocol* (``protocol.py``, sans-I/O),
mission *storage and execution* (``store.py``, ``executor.py``) and the *link*
(``link.py``). This module wires them and owns the vehicle state: armed, mode,
home. Modes carry ArduSub's custom_mode numbers (MAVProxy and QGroundControl name
a SUBMARINE's modes with ArduSub's table): AUTO 3, MANUAL 19, and HOLD as
POSHOLD 16 - for a torpedo "hold" means thrust off with roll/pitch/yaw rates
damped, since it cannot keep station; HEARTBEAT.autopilot stays GENERIC (the
service does not claim to be ArduPilot).

Timing: the control law runs every 1/rate_hz on a monotonic clock; between
ticks the loop waits on the socket, so protocol traffic is handled in the gaps
and never delays a tick by more than one message's handling. Lateness of each
tick (jitter) and overruns are measured and published. In SITL the plant is
advanced by one period per tick; ``speedup`` N runs N times faster than real
time, 0 as fast as possible (lockstep): vehicle time then advances only while a
mission executes, so a run is deterministic whatever the ground station's timing;
faster than real time, telemetry keeps its wall-clock rates. Events (MISSION_ITEM_REACHED, MISSION_CURRENT changes,
STATUSTEXT) are sent when they happen.
"""

from __future__ import annotations

import logging
import math
import select
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np
from pymavlink.dialects.v20 import common as mav

from ..control import UnderactuatedGains
from ..control.sampled import admissible_gains, check
from ..vehicle_sim.model import J1
from . import logs
from .executor import (Completed, ExecutionError, Executor, Fault, ItemReached, MissionLimits, Reacquired,
                       u0_for_speed)
from .vehicle import max_speed, turn_radius
from .geodesy import Home, geodetic_to_ned, ned_to_geodetic
from .mission import MissionError
from .protocol import MissionCommitted, MissionProtocol, Send, SetCurrent, Status
from .store import MissionStore, StoreError

__all__ = ["Service", "MANUAL", "HOLD", "AUTO", "MODE_NAMES", "build_gains", "GainError"]

MANUAL, HOLD, AUTO = 19, 16, 3  # ArduSub's MANUAL, POSHOLD, AUTO
MODE_NAMES = {MANUAL: "MANUAL", HOLD: "HOLD", AUTO: "AUTO"}
MODE_HELP = "3 AUTO, 16 HOLD (ArduSub POSHOLD), 19 MANUAL"
PEER_TIMEOUT = 30.0
MIN_INTERVAL_US, MAX_INTERVAL_US = 2e4, 6e7  # 50 Hz .. once a minute
VERSION = (0, 1, 0)


class GainError(ValueError):
    pass


def build_gains(cfg: dict, lumped: dict) -> tuple[UnderactuatedGains, str]:
    """The control gains for the configured rate.

    k3 = "auto": the dissertation's 580 on every axis, lowered by the sampled-data
    check only where the rate requires it. Explicit k3 (and every other gain) are
    checked as given; an inadmissible set raises GainError with the report.
    """
    c = cfg["control"]
    base = UnderactuatedGains.u_on()
    auto = c["k3"] == "auto"
    g = replace(base, delta=c["delta"], k1=c["k1"], c_u=c["c_u"], K2=tuple(c["k2"]),
                K3=base.K3 if auto else tuple(float(k) for k in c["k3"]))
    g = replace(g, speed=replace(base.speed, u0=u0_for_speed(c["speed"], g)))
    rep = check(g, lumped, c["rate_hz"], c["disturbance_bound"])
    if rep.admissible:
        return g, rep.explain()
    if not auto:
        raise GainError("the configured gains are not admissible at the control rate "
                        "(set control.k3 = \"auto\" or lower them):\n" + rep.explain())
    try:
        g2, rep2 = admissible_gains(g, lumped, c["rate_hz"], c["disturbance_bound"])
    except ValueError as e:
        raise GainError(f"control rate {c['rate_hz']:g} Hz: {e}") from None
    return g2, "k3 = auto: gains lowered for the control rate:\n" + rep.explain() + "\nnow:\n" + rep2.explain()


def statustext_chunks(severity: int, text: str, text_id: int) -> list:
    """STATUSTEXT messages for ``text``: one if it fits in 50 bytes, else MAVLink 2 chunks sharing
    a nonzero ``id`` with ``chunk_seq`` 0, 1, ... (the last chunk shorter than 50 bytes, an empty
    one if the text fills its chunks exactly), as the MAVLink STATUSTEXT definition describes."""
    raw = text.encode("utf-8", errors="replace")
    if len(raw) <= 50:
        return [mav.MAVLink_statustext_message(severity, raw, 0, 0)]
    parts = [raw[i:i + 50] for i in range(0, len(raw), 50)]
    if len(parts[-1]) == 50:
        parts.append(b"")
    return [mav.MAVLink_statustext_message(severity, part, text_id, k) for k, part in enumerate(parts)]


class _Jitter:
    def __init__(self, n: int = 3000):
        self.samples = deque(maxlen=n)
        self.overruns = 0
        self.ticks = 0
        self.worst_at = 0.0

    def add(self, lateness: float, busy: float, period: float, t: float = 0.0) -> None:
        if not self.samples or lateness > max(self.samples):
            self.worst_at = t
        self.samples.append(lateness)
        self.ticks += 1
        if busy > period:
            self.overruns += 1

    def stats(self) -> dict:
        if not self.samples:
            return {"median_ms": 0.0, "p99_ms": 0.0, "max_ms": 0.0, "overruns": self.overruns, "ticks": self.ticks}
        a = np.array(self.samples) * 1e3
        return {"median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max()),
                "overruns": self.overruns, "ticks": self.ticks}


class Service:
    def __init__(self, cfg: dict, backend, link, store: MissionStore | None = None, realtime: bool = True,
                 speedup: float = 1.0, clock=time.monotonic):
        self.cfg, self.backend, self.link = cfg, backend, link
        self.store = store or MissionStore(None)
        self.clock = clock
        self.realtime, self.speedup = realtime, speedup
        m = cfg["mavlink"]
        self.sysid, self.compid = m["sysid"], m["compid"]
        items, home, problem = self.store.load()
        if problem:
            logs.event("store_problem", logging.ERROR, detail=problem)
        h = cfg["home"]
        self.home = home or Home(h["lat"], h["lon"], h["alt"])
        self.protocol = MissionProtocol(self.sysid, self.compid, items, m["max_items"], m["local_int_scale"],
                                        clear_guard=self._clear_guard)
        lumped = backend.params.lumped()
        self.gains, gain_report = build_gains(cfg, lumped)
        for line in gain_report.splitlines():
            logs.event("gains", detail=line.strip())
        self.period = 1.0 / cfg["control"]["rate_hz"]
        ms = cfg["mission"]
        self.max_speed = max_speed(backend.params)
        if cfg["control"]["speed"] > self.max_speed:
            raise GainError(f"control.speed {cfg['control']['speed']:g} m/s is above what {backend.params.name} can "
                            f"hold ({self.max_speed:.2f} m/s at 80 % of its thrust)")
        r_min = (turn_radius(backend.params, cfg["control"]["speed"], ms["design_current"])
                 if ms["turn_radius"] == "auto" else ms["turn_radius"])
        self.limits = MissionLimits(turn_radius=r_min, max_climb_deg=ms["max_climb_deg"], spacing=ms["spacing"],
                                    acceptance=ms["acceptance_radius"], max_first_distance=ms["max_first_distance"],
                                    reacquire_max=ms["reacquire_max"], home_rule=cfg["mavlink"]["home_item"],
                                    max_speed=self.max_speed)
        logs.event("mission_limits", turn_radius_m=round(r_min, 2), max_climb_deg=ms["max_climb_deg"],
                   spacing_m=ms["spacing"], max_speed=round(self.max_speed, 2))
        self.executor = Executor(lumped, self.gains, cfg["control"]["disturbance_bound"], cfg["control"]["window"],
                                 cfg["control"]["planner"], self.limits, cfg["control"]["speed"])
        self.executor.items, self.executor.home = items, self.home
        self.armed, self.mode = False, HOLD
        self.mission_state = mav.MISSION_STATE_NOT_STARTED if items else mav.MISSION_STATE_NO_MISSION
        self.peers: dict = {}
        self.max_peers = m["max_peers"]
        self.t = 0.0  # vehicle (sim) time
        self.boot = clock()
        self.jitter = _Jitter()
        self.tau = np.zeros(6)
        self.fault: str | None = None
        self._backend_failed = False
        self._text_id = 0
        self.running = True
        self._next_tm: dict = {}
        self.rates = dict(cfg["telemetry"])
        self.reached: list[int] = []
        self._tm_errors: set = set()
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="store")
        self._saves: list = []
        logs.event("service_start", sysid=self.sysid, listen=f"{link.address[0]}:{link.address[1]}",
                   rate_hz=cfg["control"]["rate_hz"], mission_items=len(items), home=f"{self.home.lat},{self.home.lon}")

    # -- outputs ------------------------------------------------------------------
    def _peers(self):
        return list(self.peers)

    def broadcast(self, msg) -> None:
        if self.peers:
            self.link.send_many(msg, self._peers())  # packed once for every station

    def status(self, severity: int, text: str) -> None:
        logs.event("statustext", logging.WARNING if severity <= mav.MAV_SEVERITY_WARNING else logging.INFO, text=text)
        for m in statustext_chunks(severity, text, self._next_text_id()):
            self.broadcast(m)

    def _next_text_id(self) -> int:
        self._text_id = self._text_id % 65535 + 1
        return self._text_id

    def _apply(self, actions, peer) -> None:
        committed = any(isinstance(a, MissionCommitted) for a in actions)
        for a in actions:
            if isinstance(a, Send):
                if committed and a.msg.get_type() == "MISSION_ACK":
                    continue  # sent by _mission_committed once the mission is on disk
                self.link.send(a.msg, a.peer)
            elif isinstance(a, Status):
                self.status(a.severity, a.text)
            elif isinstance(a, MissionCommitted):
                acks = [x for x in actions if isinstance(x, Send) and x.msg.get_type() == "MISSION_ACK"]
                self._mission_committed(a, acks)
            elif isinstance(a, SetCurrent):
                self._set_current(a.seq)

    def _mission_committed(self, a: MissionCommitted, acks=()) -> None:
        # The file is written (and fsync'ed) on the store thread so the control loop never
        # waits for the disk; the MISSION_ACK goes out once the write is done, so an
        # ACCEPTED mission is always on disk.
        self._saves.append((self._writer.submit(self.store.save, a.items, self.home), list(acks)))
        eta, _ = self.backend.read_state()
        try:
            text = self.executor.update_mission(a.items, self.home, self.t, eta)
        except (ExecutionError, MissionError) as e:
            text = f"mission change stopped execution: {e}"
            self._hold()
        if text:
            self.status(mav.MAV_SEVERITY_NOTICE, text)
        if not self.executor.running:
            self.mission_state = mav.MISSION_STATE_NOT_STARTED if a.items else mav.MISSION_STATE_NO_MISSION
            if not a.items:
                self.executor.current_seq = 0
        self._send_mission_current()

    def _finish_saves(self, wait: bool = False) -> None:
        while self._saves and (wait or self._saves[0][0].done()):
            fut, acks = self._saves.pop(0)
            try:
                fut.result()
            except StoreError as e:
                self.status(mav.MAV_SEVERITY_ERROR, "mission NOT persisted (see log)")
                logs.event("store_error", logging.ERROR, detail=str(e))
            for a in acks:
                self.link.send(a.msg, a.peer)

    def _set_current(self, seq: int) -> None:
        eta, _ = self.backend.read_state()
        err = self.executor.set_current(seq, self.t, eta)
        if err:
            self.status(mav.MAV_SEVERITY_WARNING, f"MISSION_SET_CURRENT {seq}: {err}")
        self._send_mission_current()

    def _clear_guard(self):
        return "mission running in AUTO (switch to HOLD first)" if self.executor.running and self.mode == AUTO else None

    # -- input ---------------------------------------------------------------------
    def handle(self, msg, peer, now: float) -> None:
        name = msg.get_type()
        if name == "HEARTBEAT":
            if msg.type != mav.MAV_TYPE_SUBMARINE or msg.get_srcSystem() != self.sysid:
                if peer not in self.peers and len(self.peers) >= self.max_peers:
                    del self.peers[min(self.peers, key=self.peers.get)]  # evict the stalest station
                self.peers[peer] = now
            return
        if name.startswith("MISSION_"):
            self._apply(self.protocol.receive(msg, peer, now), peer)
        elif name in ("COMMAND_LONG", "COMMAND_INT"):
            if msg.target_system in (0, self.sysid) and msg.target_component in (0, self.compid):
                try:
                    self._command(msg, peer)
                except Exception as e:  # every command gets an answer, whatever its parameters
                    logs.event("command_error", logging.ERROR, command=msg.command, error=repr(e))
                    self.status(mav.MAV_SEVERITY_WARNING, f"command {msg.command} failed: {e}")
                    self._ack(peer, msg, mav.MAV_RESULT_FAILED)
        elif name in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            if msg.target_system in (0, self.sysid):
                self._params(msg, peer)

    def _ack(self, peer, msg, result: int) -> None:
        self.link.send(mav.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                       msg.get_srcComponent()), peer)

    def _command(self, msg, peer) -> None:
        c = msg.command
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_INT":
            p += [msg.x * 1e-7, msg.y * 1e-7, msg.z]
        else:
            p += [msg.param5, msg.param6, msg.param7]
        R = mav
        if c == R.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                self.status(R.MAV_SEVERITY_WARNING, f"arm/disarm refused: param1 {p[0]:g} (1 arms, 0 disarms)")
                return self._ack(peer, msg, R.MAV_RESULT_DENIED)
            if p[0] == 0 and self.mode == AUTO and self.executor.running and p[1] != 21196:
                self.status(R.MAV_SEVERITY_WARNING, "disarm refused while a mission runs (HOLD first, "
                            "or param2 = 21196 to force)")
                return self._ack(peer, msg, R.MAV_RESULT_DENIED)
            if p[0] == 1:
                self.armed = True
                self.status(R.MAV_SEVERITY_INFO, "armed")
            else:
                self.armed = False
                if self.mode == AUTO:
                    self._hold()
                self.status(R.MAV_SEVERITY_INFO, "disarmed")
            return self._ack(peer, msg, R.MAV_RESULT_ACCEPTED)
        if any(v != v for v in p[:2]) and c != R.MAV_CMD_DO_CHANGE_SPEED:  # NaN where a number is needed
            self.status(R.MAV_SEVERITY_WARNING, f"command {c} refused: NaN parameter")
            return self._ack(peer, msg, R.MAV_RESULT_DENIED)
        if c == R.MAV_CMD_MISSION_START:
            if not (math.isfinite(p[0]) and 0 <= p[0] < 65536):
                return self._ack(peer, msg, R.MAV_RESULT_DENIED)
            first = int(p[0])
            return self._ack(peer, msg, self._auto(first))
        if c == R.MAV_CMD_DO_SET_MODE:
            if not (math.isfinite(p[0]) and math.isfinite(p[1])) or not int(p[0]) & R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED \
                    or p[1] not in MODE_NAMES:
                self.status(R.MAV_SEVERITY_WARNING, f"mode refused: custom mode {p[1]:g} unknown ({MODE_HELP})")
                return self._ack(peer, msg, R.MAV_RESULT_DENIED)
            mode = int(p[1])
            if mode == AUTO:
                return self._ack(peer, msg, self._auto(self.executor.current_seq if self.mission_state !=
                                                        R.MISSION_STATE_COMPLETE else 0))
            self.executor.stop()
            self.mode = mode
            if self.mission_state == R.MISSION_STATE_ACTIVE:
                self.mission_state = R.MISSION_STATE_PAUSED
            self.status(R.MAV_SEVERITY_INFO, f"mode {MODE_NAMES[mode]}")
            return self._ack(peer, msg, R.MAV_RESULT_ACCEPTED)
        if c in (R.MAV_CMD_REQUEST_MESSAGE, R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, R.MAV_CMD_GET_HOME_POSITION):
            want = {R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: 148, R.MAV_CMD_GET_HOME_POSITION: 242}.get(c)
            if want is None:
                if not (math.isfinite(p[0]) and 0 <= p[0] < 1 << 24):
                    return self._ack(peer, msg, R.MAV_RESULT_DENIED)
                want = int(p[0])
            m = self._requested(want)
            if m is None:
                return self._ack(peer, msg, R.MAV_RESULT_DENIED)
            self._ack(peer, msg, R.MAV_RESULT_ACCEPTED)
            return self.link.send(m, peer)
        if c == R.MAV_CMD_DO_SET_HOME:
            if self.executor.running:
                self.status(R.MAV_SEVERITY_WARNING, "home change refused while a mission runs")
                return self._ack(peer, msg, R.MAV_RESULT_DENIED)
            try:
                eta, _ = self.backend.read_state()
                if p[0] == 1:
                    new = Home(*ned_to_geodetic(self.home, *eta[:3]))
                elif p[4] == 0 and p[5] == 0:
                    raise ValueError("latitude and longitude 0, 0 (send param1 = 1 for the current position)")
                else:
                    new = Home(p[4], p[5], p[6])
                # home moves the frame, not the vehicle: its position in the new frame
                shift = np.array(geodetic_to_ned(new, *ned_to_geodetic(self.home, *eta[:3]))) - eta[:3]
                self.backend.shift_origin(shift)
                self.home = new
            except ValueError as e:
                self.status(R.MAV_SEVERITY_WARNING, f"home refused: {e}")
                return self._ack(peer, msg, R.MAV_RESULT_DENIED)
            self.executor.home = self.home
            self._saves.append((self._writer.submit(self.store.save, self.protocol.items, self.home), []))
            self.status(R.MAV_SEVERITY_INFO, f"home set to {self.home.lat:.7f}, {self.home.lon:.7f}")
            self.broadcast(self._home_position())
            return self._ack(peer, msg, R.MAV_RESULT_ACCEPTED)
        if c == R.MAV_CMD_DO_CHANGE_SPEED:
            sp = p[1]
            if sp == -1.0:
                return self._ack(peer, msg, R.MAV_RESULT_ACCEPTED)  # "no change"
            if sp == -2.0:
                sp = self.executor.default_speed
            if not (math.isfinite(sp) and 0 < sp <= self.max_speed):
                self.status(R.MAV_SEVERITY_WARNING, f"speed {sp:g} m/s refused: the vehicle holds at most "
                            f"{self.max_speed:.2f} m/s")
                return self._ack(peer, msg, R.MAV_RESULT_DENIED)
            self.executor.set_speed(float(sp))
            return self._ack(peer, msg, R.MAV_RESULT_ACCEPTED)
        if c == R.MAV_CMD_SET_MESSAGE_INTERVAL:
            key = _STREAM_BY_ID.get(int(p[0])) if math.isfinite(p[0]) and 0 <= p[0] < 1 << 24 else None
            us = p[1]
            # MAVLink: -1 disables, 0 restores the default, else the interval in us; HEARTBEAT is not negotiable
            if key is None or key == "heartbeat" or not (us in (-1.0, 0.0) or MIN_INTERVAL_US <= us <= MAX_INTERVAL_US):
                self.status(R.MAV_SEVERITY_WARNING, f"message interval refused: id {p[0]:g}, {us:g} us "
                            f"(-1 off, 0 default, {MIN_INTERVAL_US:g}..{MAX_INTERVAL_US:g} us; not HEARTBEAT)")
                return self._ack(peer, msg, R.MAV_RESULT_DENIED)
            self.rates[key] = 0.0 if us < 0 else (self.cfg["telemetry"][key] if us == 0 else 1e6 / us)
            self._next_tm.pop(key, None)  # the new interval starts now
            return self._ack(peer, msg, R.MAV_RESULT_ACCEPTED)
        return self._ack(peer, msg, R.MAV_RESULT_UNSUPPORTED)

    def _auto(self, first: int) -> int:
        R = mav
        if not self.armed:
            self.status(R.MAV_SEVERITY_WARNING, "AUTO refused: vehicle is disarmed")
            return R.MAV_RESULT_DENIED
        if not self.protocol.items:
            self.status(R.MAV_SEVERITY_WARNING, "AUTO refused: no mission")
            return R.MAV_RESULT_DENIED
        if self.mode == AUTO and self.executor.running and first == self.executor.current_seq:
            return R.MAV_RESULT_ACCEPTED  # already flying it: a repeated AUTO changes nothing
        eta, _ = self.backend.read_state()
        try:
            self.executor.start(self.protocol.items, self.home, self.t, eta, first)
        except (ExecutionError, MissionError) as e:
            self.status(R.MAV_SEVERITY_WARNING, f"AUTO refused: {e}")
            return R.MAV_RESULT_FAILED
        self.mode, self.fault = AUTO, None
        self.reached = []
        self.mission_state = R.MISSION_STATE_ACTIVE
        for note in self.executor.notes:
            self.status(R.MAV_SEVERITY_INFO, note)
        self.status(R.MAV_SEVERITY_INFO, f"AUTO: mission started at item {self.executor.current_seq}")
        self._send_mission_current()
        return R.MAV_RESULT_ACCEPTED

    def _hold(self) -> None:
        self.executor.stop()
        self.mode = HOLD

    # -- parameters (read-only view of the configuration) ---------------------------
    def _param_list(self):
        c = self.cfg["control"]
        return [("CTRL_RATE_HZ", c["rate_hz"]), ("CTRL_U0", self.gains.speed.u0), ("CTRL_DELTA", self.gains.delta),
                ("CTRL_K1", self.gains.k1), ("CTRL_K31", self.gains.K3[0]), ("PLAN_WINDOW", c["window"]),
                ("MIS_MAX_ITEMS", self.cfg["mavlink"]["max_items"])]

    def _params(self, msg, peer) -> None:
        plist = self._param_list()
        n = len(plist)

        def pv(i):
            name, v = plist[i]
            return mav.MAVLink_param_value_message(name.encode(), float(v), mav.MAV_PARAM_TYPE_REAL32, n, i)

        name = msg.get_type()
        if name == "PARAM_REQUEST_LIST":
            for i in range(n):
                self.link.send(pv(i), peer)
            return
        pid = msg.param_id.decode(errors="replace").rstrip("\x00") if isinstance(msg.param_id, bytes) else str(msg.param_id).rstrip("\x00")
        idx = next((i for i, (k, _) in enumerate(plist) if k == pid), None)
        if name == "PARAM_REQUEST_READ" and msg.param_index >= 0:
            idx = msg.param_index if msg.param_index < n else None
        if idx is None:
            return
        if name == "PARAM_SET":
            self.status(mav.MAV_SEVERITY_WARNING, f"{pid} is read-only: set it in the config file")
        self.link.send(pv(idx), peer)

    # -- messages on request ---------------------------------------------------------
    def _home_position(self):
        return mav.MAVLink_home_position_message(round(self.home.lat * 1e7), round(self.home.lon * 1e7),
                                                 round(self.home.alt * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                                 0.0, 0.0, 0.0, int(self.t * 1e6))

    def _requested(self, msg_id: int):
        if msg_id == 148:
            cap = (mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                   | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
            ver = (VERSION[0] << 24) | (VERSION[1] << 16) | (VERSION[2] << 8)
            return mav.MAVLink_autopilot_version_message(cap, ver, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)
        if msg_id == 242:
            return self._home_position()
        if msg_id == 42:
            return self._mission_current()
        return None

    # -- telemetry ----------------------------------------------------------------------
    def _heartbeat(self):
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        if self.mode == MANUAL:
            base |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        else:
            base |= mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode == AUTO:
            base |= mav.MAV_MODE_FLAG_AUTO_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED
        state = mav.MAV_STATE_CRITICAL if self.fault else (mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY)
        return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_SUBMARINE, mav.MAV_AUTOPILOT_GENERIC, base, self.mode, state, 3)

    def _mission_current(self):
        total = len(self.protocol.items)
        seq = min(self.executor.current_seq, max(total - 1, 0))
        return mav.MAVLink_mission_current_message(seq, total, self.mission_state, 1 if self.mode == AUTO else 0)

    def _send_mission_current(self) -> None:
        self.broadcast(self._mission_current())

    def telemetry(self, now: float) -> None:
        """Send every stream whose period has elapsed (to every registered ground station)."""
        if not self.peers:
            return
        due = []
        for key, rate in self.rates.items():
            nxt = self._next_tm.get(key, 0.0)
            if rate > 0 and now + 1e-9 >= nxt:
                self._next_tm[key] = max(nxt + 1.0 / rate, now) if nxt else now + 1.0 / rate
                due.append(key)
        if not due:
            return
        eta, nu = self.backend.read_state()
        ms = int(self.t * 1000) & 0xFFFFFFFF
        v = self._ground_vel(eta, nu)  # once for the three streams that report it
        gen = {
            "heartbeat": lambda: [self._heartbeat()],
            "sys_status": lambda: [self._sys_status()],
            "attitude": lambda: [mav.MAVLink_attitude_message(ms, *eta[3:6], *nu[3:6])],
            "local_position_ned": lambda: [mav.MAVLink_local_position_ned_message(ms, *eta[:3], *v)],
            "global_position_int": lambda: [self._global_position(ms, eta, nu, v)],
            "vfr_hud": lambda: [self._vfr_hud(eta, nu, v)],
            "nav_controller_output": lambda: [self._nav_output(eta)],
            "mission_current": lambda: [self._mission_current()],
            "servo_output_raw": lambda: [self._servo()],
            "named_value_float": lambda: self._named(ms),
        }
        for key in due:
            try:
                for m in gen[key]():
                    self.broadcast(m)
            except Exception as e:  # a telemetry bug must not stop the control loop
                if key not in self._tm_errors:
                    self._tm_errors.add(key)
                    logs.event("telemetry_error", logging.ERROR, stream=key, error=repr(e))

    @staticmethod
    def _ground_vel(eta, nu):
        return J1(eta[3:6]) @ nu[:3]

    def _sys_status(self):
        sensors = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
        health = sensors if not self.fault else sensors & ~mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        j = self.jitter.stats()
        load = min(1000, int(1000 * j["median_ms"] / 1e3 / self.period)) if self.realtime else 0
        return mav.MAVLink_sys_status_message(sensors, sensors, health, load, 0, -1, -1, 0, self.link.bad & 0xFFFF,
                                              0, 0, 0, 0, 0, 0, 0)

    def _global_position(self, ms, eta, nu, v=None):
        lat, lon, alt = ned_to_geodetic(self.home, *eta[:3])
        v = self._ground_vel(eta, nu) if v is None else v
        hdg = round(math.degrees(eta[5]) % 360.0 * 100) % 36000
        return mav.MAVLink_global_position_int_message(ms, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                                                       round(-eta[2] * 1000), round(v[0] * 100), round(v[1] * 100),
                                                       round(v[2] * 100), hdg)

    def _vfr_hud(self, eta, nu, v):
        thr = int(round(100 * float(self.backend.last.normalised[0]))) if len(self.backend.last.normalised) else 0
        return mav.MAVLink_vfr_hud_message(float(nu[0]), float(math.hypot(v[0], v[1])),
                                           int(math.degrees(eta[5]) % 360), max(0, min(100, thr)),
                                           float(self.home.alt - eta[2]), float(-v[2]))

    def _nav_output(self, eta):
        ex = self.executor
        d = ex.last if ex.running else None
        if ex.running and ex.next_leg < len(ex.legs):
            w = np.array(ex.legs[ex.next_leg].ned)
            dx = w - eta[:3]
            bearing, dist, alt_err = math.degrees(math.atan2(dx[1], dx[0])), float(np.linalg.norm(dx)), float(dx[2])
        else:
            bearing = dist = alt_err = 0.0
        de = float(d.d_e) if d is not None and math.isfinite(d.d_e) else 0.0
        ut = float(d.u_tilde) if d is not None and math.isfinite(d.u_tilde) else 0.0
        return mav.MAVLink_nav_controller_output_message(0.0, 0.0, int(round(bearing)) % 360, int(round(bearing)) % 360,
                                                         min(65535, int(dist)), alt_err, ut, de)

    def _servo(self):
        n = self.backend.last.normalised
        pwm = [int(1500 + 400 * max(-1.0, min(1.0, float(v)))) for v in n][:16]
        pwm += [0] * (16 - len(pwm))
        return mav.MAVLink_servo_output_raw_message(int(self.t * 1e6) & 0xFFFFFFFF, 0, *pwm)

    def _named(self, ms):
        d = self.executor.last if self.executor.running else None
        j = self.jitter.stats()
        vals = {"jit_p99_ms": j["p99_ms"], "overruns": float(j["overruns"]),
                "reacquired": float(self.executor.reacquisitions)}
        if d is not None:
            vals |= {"d_e": d.d_e, "gamma1": d.eta_gamma[1], "gamma2": d.eta_gamma[2], "u_tilde": d.u_tilde,
                     "sigma": self.executor.state.sigma, "theta21": float(self.executor.state.scalars[0])}
        return [mav.MAVLink_named_value_float_message(ms, k[:10].encode(), float(v) if math.isfinite(v) else 0.0)
                for k, v in vals.items()]

    # -- control -----------------------------------------------------------------------
    def control_tick(self) -> None:
        eta, nu = self.backend.read_state()
        tau = np.zeros(6)
        if self.mode == AUTO and self.armed and self.executor.running:
            try:
                tau, events = self.executor.step(self.t, eta, nu, self.period)
            except Exception as e:  # nothing thrown inside a tick may end the process: safe state, report
                logs.event("tick_error", logging.ERROR, error=repr(e))
                tau, events = np.zeros(6), [Fault(f"internal error in the control step: {type(e).__name__}: {e}")]
            for e in events:
                if isinstance(e, ItemReached):
                    self.reached.append(e.seq)
                    self.broadcast(mav.MAVLink_mission_item_reached_message(e.seq))
                    # where it was reached (telemetry alone may be seconds of vehicle time old in lockstep)
                    self.broadcast(self._global_position(int(self.t * 1000) & 0xFFFFFFFF, eta, nu))
                    self._send_mission_current()
                    logs.event("item_reached", seq=e.seq, t_s=round(self.t, 2), distance_m=round(e.distance, 2),
                               d_e=self.executor.last.d_e)
                elif isinstance(e, Reacquired):
                    self.status(mav.MAV_SEVERITY_WARNING, f"path re-acquired towards item {e.seq} "
                                f"({e.count} of {self.limits.reacquire_max}): {e.reason}")
                elif isinstance(e, Fault):
                    if self.fault != e.reason:
                        self.status(mav.MAV_SEVERITY_CRITICAL, f"controller fault: {e.reason}; holding")
                    self.fault = e.reason
                    self._hold()
                    self.mission_state = mav.MISSION_STATE_PAUSED
                    self._send_mission_current()
                    tau = np.zeros(6)
                elif isinstance(e, Completed):
                    self.mission_state = mav.MISSION_STATE_COMPLETE
                    self._hold()
                    ex = self.executor
                    self.status(mav.MAV_SEVERITY_INFO, f"mission complete: {len(self.reached)} items, {ex.flown:.0f} m "
                                f"in {self.t - ex.t_start:.0f} s, {ex.reacquisitions} re-acquisitions; holding")
                    self._send_mission_current()
                    logs.event("mission_summary", items_reached=len(self.reached), flown_m=round(ex.flown, 1),
                               duration_s=round(self.t - ex.t_start, 1), reacquisitions=ex.reacquisitions,
                               jitter_p99_ms=self.jitter.stats()["p99_ms"])
            if not np.all(np.isfinite(tau)):
                tau = np.zeros(6)
        elif self.mode == HOLD and self.armed:
            # an underactuated torpedo cannot keep station: no thrust, level the vehicle
            k = self.executor.base_gains.fallback_rate_gain
            tau = np.array([0.0, 0.0, 0.0, -k * nu[3], -k * nu[4], -k * nu[5]])
        self.tau = tau
        try:
            self.backend.apply(tau)
        except Exception as e:
            logs.event("backend_error", logging.ERROR, error=repr(e))
            if self.mode == AUTO:
                self.fault = f"backend: {e}"
                self._hold()

    # -- main loop -----------------------------------------------------------------------
    def poll(self, timeout: float) -> None:
        r, _, _ = select.select([self.link], [], [], max(0.0, timeout))
        if r:
            now = self.clock()
            for msg, peer in self.link.receive():
                try:
                    self.handle(msg, peer, now)
                except Exception as e:  # a bad message must never stop the vehicle
                    logs.event("handler_error", logging.ERROR, msg=msg.get_type(), error=repr(e))
        for a in self.protocol.tick(self.clock()):
            self._apply([a], None)
        self._finish_saves()
        stale = [p for p, t in self.peers.items() if self.clock() - t > PEER_TIMEOUT]
        for p in stale:
            del self.peers[p]

    def run(self, until=None, max_sim_time: float | None = None) -> None:
        """Run until ``until()`` is true, a stop was requested, or max_sim_time is reached."""
        wall_next = self.clock()
        last_log = 0.0
        while self.running and not (until and until()):
            if max_sim_time is not None and self.t >= max_sim_time:
                break
            if self.realtime and self.speedup > 0:
                self.poll(wall_next - self.clock())
                now = self.clock()
                if now < wall_next:
                    continue
                lateness = now - wall_next
            else:
                if not (self.mode == AUTO and self.executor.running):
                    # lockstep: vehicle time stands still unless a mission executes, so a run does
                    # not depend on when the ground station's commands arrive
                    self.poll(0.02)
                    self.telemetry(self.clock() - self.boot)
                    continue
                self.poll(0.0)
                now, lateness = self.clock(), 0.0
            t0 = self.clock()
            self.control_tick()
            if hasattr(self.backend, "advance") and not self._backend_failed:
                try:
                    self.backend.advance(self.period)
                except Exception as e:  # e.g. SimulationError: the plant left its valid range
                    logs.event("backend_error", logging.ERROR, error=repr(e))
                    self.status(mav.MAV_SEVERITY_CRITICAL, f"vehicle model stopped: {e}; holding")
                    self.fault, self._backend_failed = f"backend: {e}", True
                    self._hold()
            self.t += self.period
            # telemetry at its configured rates in vehicle time when running in real time; faster
            # than real time it follows the wall clock, so a ground station is never flooded
            self.telemetry(self.t if (self.realtime and self.speedup == 1.0) else self.clock() - self.boot)
            busy = self.clock() - t0
            if self.realtime and self.speedup > 0:
                step = self.period / self.speedup
                self.jitter.add(lateness, busy, step, self.t)
                wall_next += step
                if self.clock() - wall_next > 5 * step:  # fell far behind: resynchronise, count it
                    wall_next = self.clock()
            if self.t - last_log >= 10.0:
                last_log = self.t
                j = self.jitter.stats()
                logs.event("loop", logging.DEBUG, t_s=round(self.t, 1), mode=MODE_NAMES[self.mode],
                           jitter_p99_ms=j["p99_ms"], overruns=j["overruns"], rx=self.link.rx, bad=self.link.bad)

    def shutdown(self) -> None:
        """Stop thrust, persist, close the link."""
        self.running = False
        self.executor.stop()
        try:
            self.backend.apply(np.zeros(6))
        except Exception:
            pass
        self._finish_saves(wait=True)
        self._writer.shutdown(wait=True)
        try:
            self.store.save(self.protocol.items, self.home)
        except StoreError as e:
            logs.event("store_error", logging.ERROR, detail=str(e))
        j = self.jitter.stats()
        logs.event("service_stop", t_s=round(self.t, 2), jitter_median_ms=j["median_ms"], jitter_p99_ms=j["p99_ms"],
                   jitter_max_ms=j["max_ms"], jitter_worst_at_s=round(self.jitter.worst_at, 2),
                   overruns=j["overruns"], rx=self.link.rx, tx=self.link.tx, bad=self.link.bad)
        self.link.close()


_STREAM_BY_ID = {0: "heartbeat", 1: "sys_status", 30: "attitude", 32: "local_position_ned", 33: "global_position_int",
                 74: "vfr_hud", 62: "nav_controller_output", 42: "mission_current", 36: "servo_output_raw",
                 251: "named_value_float"}
