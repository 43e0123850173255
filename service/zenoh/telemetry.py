"""Telemetry for shore over Zenoh: standard ROS 2 messages where one fits, CDR via rosbags.

``TelemetryPublisher(session, section).publish(snapshot)`` once per control tick; each
stream is rate-limited on the snapshot's time ``t`` (vehicle clock) to its configured rate
(``[zenoh.telemetry]``, Hz, 0 = off):

=========  ===================================  ===============================================
stream     type                                 content
=========  ===================================  ===============================================
odom       nav_msgs/msg/Odometry                pose (NED position, NED->FRD quaternion), body
                                                twist; frame_id "<prefix>/ned", child
                                                "<prefix>/base_link_frd"; covariances 0 (unknown)
wrench     geometry_msgs/msg/WrenchStamped      commanded tau in the body (FRD) frame
controller auvmission_msgs/msg/ControllerState  d_e, gamma, speed_ref, tau, tau_hat, loop timing
mission    auvmission_msgs/msg/MissionState     mode, MAV_STATE, armed, failsafe, item, count, text
=========  ===================================  ===============================================

Frames: NED / FRD as the service uses them (not ROS REP-103 ENU / FLU; a consumer that wants
ENU rotates). Header stamps are the vehicle clock (simulation time in SITL).

``srv/state`` is a queryable answered from the loop (``poll``, called by ``publish``): the
last snapshot as JSON. Queries wait in a FIFO channel; nothing runs on Zenoh's threads.
Publishers use the default (batched) settings at priority DATA: telemetry must not delay
the actuator commands.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from .config import merged
from .keys import Keys
from .payloads import CONTROLLER_STATE_TYPE, MISSION_STATE_TYPE, SCHEMA_VERSION, encoding, typestore

__all__ = ["TelemetrySnapshot", "TelemetryPublisher", "euler_to_quaternion", "encode_odometry", "encode_wrench",
           "encode_controller", "encode_mission"]

ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"


@dataclass
class TelemetrySnapshot:
    t: float
    eta: np.ndarray
    nu: np.ndarray
    tau: np.ndarray = field(default_factory=lambda: np.zeros(6))
    step: int = 0
    mode: int = 0
    d_e: float = math.nan
    gamma: float = math.nan
    speed_ref: float = math.nan
    tau_hat: np.ndarray = field(default_factory=lambda: np.zeros(6))
    loop_time: float = math.nan
    loop_period: float = math.nan
    overruns: int = 0
    failsafe: bool = False
    armed: bool = False
    system_status: int = 0
    current: int = 0
    count: int = 0
    text: str = ""


def euler_to_quaternion(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """ZYX Euler angles -> (x, y, z, w), the rotation from NED to the body (FRD)."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def _header(ts, t: float, frame: str):
    T = ts.types
    sec = math.floor(t)
    ns = min(int(round((t - sec) * 1e9)), 999_999_999)
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=ns), frame_id=frame)


def encode_odometry(s: TelemetrySnapshot, frame: str = "ned", child: str = "base_link_frd") -> bytes:
    ts = typestore()
    T = ts.types
    eta, nu = np.asarray(s.eta, float), np.asarray(s.nu, float)
    qx, qy, qz, qw = euler_to_quaternion(*eta[3:6])
    V3, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=eta[0], y=eta[1], z=eta[2]),
                                      orientation=Q(x=qx, y=qy, z=qz, w=qw))
    twist = T["geometry_msgs/msg/Twist"](linear=V3(x=nu[0], y=nu[1], z=nu[2]), angular=V3(x=nu[3], y=nu[4], z=nu[5]))
    msg = T[ODOMETRY_TYPE](header=_header(ts, s.t, frame), child_frame_id=child,
                           pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                           twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)))
    return bytes(ts.serialize_cdr(msg, ODOMETRY_TYPE))


def encode_wrench(s: TelemetrySnapshot, frame: str = "base_link_frd") -> bytes:
    ts = typestore()
    T = ts.types
    tau = np.asarray(s.tau, float)
    V3 = T["geometry_msgs/msg/Vector3"]
    msg = T[WRENCH_TYPE](header=_header(ts, s.t, frame),
                         wrench=T["geometry_msgs/msg/Wrench"](force=V3(x=tau[0], y=tau[1], z=tau[2]),
                                                               torque=V3(x=tau[3], y=tau[4], z=tau[5])))
    return bytes(ts.serialize_cdr(msg, WRENCH_TYPE))


def encode_controller(s: TelemetrySnapshot, frame: str = "") -> bytes:
    ts = typestore()
    msg = ts.types[CONTROLLER_STATE_TYPE](
        header=_header(ts, s.t, frame), version=SCHEMA_VERSION, mode=int(s.mode), failsafe=bool(s.failsafe),
        step=int(s.step), d_e=float(s.d_e), gamma=float(s.gamma), speed_ref=float(s.speed_ref),
        tau=np.asarray(s.tau, float), tau_hat=np.asarray(s.tau_hat, float), loop_time=float(s.loop_time),
        loop_period=float(s.loop_period), overruns=int(s.overruns))
    return bytes(ts.serialize_cdr(msg, CONTROLLER_STATE_TYPE))


def encode_mission(s: TelemetrySnapshot, frame: str = "") -> bytes:
    ts = typestore()
    msg = ts.types[MISSION_STATE_TYPE](
        header=_header(ts, s.t, frame), version=SCHEMA_VERSION, mode=int(s.mode), system_status=int(s.system_status),
        armed=bool(s.armed), failsafe=bool(s.failsafe), current=int(s.current), count=int(s.count), text=str(s.text))
    return bytes(ts.serialize_cdr(msg, MISSION_STATE_TYPE))


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return [None if not math.isfinite(x) else x for x in v.tolist()]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


class TelemetryPublisher:
    """Rate-limited telemetry streams and the ``srv/state`` queryable on an open session
    (the backend's ``session`` can be shared; ``close`` undeclares but never closes it)."""

    def __init__(self, session, section: dict | None = None, queryable: bool = True):
        import zenoh

        c = merged(section)
        self.keys = k = Keys(c["prefix"])
        self.rates = dict(c["telemetry"])
        self.session = session
        frame_ned, frame_body = f"{k.prefix}/ned", f"{k.prefix}/base_link_frd"
        self._streams = []  # [name, key, encoder, period, next_t, publisher]
        enc = {"odom": (lambda s: encode_odometry(s, frame_ned, frame_body), ODOMETRY_TYPE, k.odom),
               "wrench": (lambda s: encode_wrench(s, frame_body), WRENCH_TYPE, k.wrench),
               "controller": (encode_controller, CONTROLLER_STATE_TYPE, k.controller),
               "mission": (encode_mission, MISSION_STATE_TYPE, k.mission)}
        self.sent = {n: 0 for n in enc}
        self.last: TelemetrySnapshot | None = None
        self._closed = False
        self._q = None
        try:
            for name, (fn, typ, key) in enc.items():
                hz = float(self.rates.get(name, 0.0))
                if hz > 0:
                    pub = session.declare_publisher(key, encoding=encoding(typ), priority=zenoh.Priority.DATA,
                                                    congestion_control=zenoh.CongestionControl.DROP)
                    self._streams.append([name, fn, 1.0 / hz, -math.inf, pub])
            if queryable:
                self._q = session.declare_queryable(k.state_query, zenoh.handlers.FifoChannel(16))
        except BaseException:
            self.close()
            raise

    def publish(self, snap: TelemetrySnapshot) -> None:
        """Call once per tick: publishes the streams that are due at ``snap.t``, answers queries."""
        if self._closed:
            return
        self.last = snap
        for st in self._streams:
            name, fn, per, nxt, pub = st
            if snap.t >= nxt - 1e-9:
                pub.put(fn(snap))
                self.sent[name] += 1
                # next due one period on; a late tick does not make the stream catch up in bursts
                st[3] = snap.t + per if nxt == -math.inf or snap.t - nxt > per else nxt + per
        self.poll()

    def poll(self) -> int:
        """Answer waiting ``srv/state`` queries (non-blocking); returns how many."""
        if self._q is None:
            return 0
        n = 0
        while True:
            q = self._q.try_recv()
            if q is None:
                return n
            body = {"prefix": self.keys.prefix, "state": None}
            if self.last is not None:
                body["state"] = {k: _jsonable(v) for k, v in asdict(self.last).items()}
            q.reply(self.keys.state_query, json.dumps(body), encoding="application/json")
            q.drop()
            n += 1

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for st in self._streams:
            try:
                st[4].undeclare()
            except Exception:
                pass
        if self._q is not None:
            try:
                self._q.undeclare()
            except Exception:
                pass
