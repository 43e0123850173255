"""Telemetry: which streams are due, and their MAVLink encoders.

Every encoder reads one ``Snapshot`` of the vehicle taken once per telemetry
burst, so the streams of a burst agree with each other. Rates are per stream
(``[telemetry]`` in Hz); SET_MESSAGE_INTERVAL changes them with MAVLink's
semantics (-1 off, 0 default, an interval in us), never HEARTBEAT's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mav

from ..control.kinematics import rotation
from .mission.geodesy import Home, ned_to_geodetic

__all__ = ["Snapshot", "Telemetry", "STREAM_BY_ID", "heartbeat", "mission_current", "home_position",
           "global_position", "MIN_INTERVAL_US", "MAX_INTERVAL_US"]

STREAM_BY_ID = {0: "heartbeat", 1: "sys_status", 30: "attitude", 32: "local_position_ned", 33: "global_position_int",
                74: "vfr_hud", 62: "nav_controller_output", 42: "mission_current", 36: "servo_output_raw",
                251: "named_value_float"}
MIN_INTERVAL_US, MAX_INTERVAL_US = 2e4, 6e7  # 50 Hz .. once a minute


@dataclass
class Snapshot:
    """The vehicle as telemetry reports it at one instant."""

    t: float  # vehicle time (s)
    eta: np.ndarray
    nu: np.ndarray
    home: Home
    armed: bool = False
    mode: int = 0
    mode_flags: int = 0  # base_mode bits beyond CUSTOM_MODE_ENABLED / SAFETY_ARMED
    critical: bool = False
    mission_seq: int = 0
    mission_total: int = 0
    mission_state: int = 0
    auto: bool = False
    diag: object = None  # the controller's latest Diagnostics while a mission runs
    sigma: float = math.nan
    theta21: float = math.nan
    target: tuple | None = None  # NED of the next leg's point
    normalised: np.ndarray = field(default_factory=lambda: np.zeros(0))
    jitter: dict = field(default_factory=dict)
    load: int = 0  # 0..1000
    link_bad: int = 0
    reacquired: int = 0
    saturated: int = 0  # control ticks with tau clipped at the actuator limits

    @property
    def ms(self) -> int:
        return int(self.t * 1000) & 0xFFFFFFFF

    @property
    def ground_velocity(self) -> np.ndarray:
        return np.reshape(rotation(*self.eta[3:6]), (3, 3)) @ self.nu[:3]


def heartbeat(s: Snapshot):
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | s.mode_flags
    if s.armed:
        base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
    state = mav.MAV_STATE_CRITICAL if s.critical else (mav.MAV_STATE_ACTIVE if s.armed else mav.MAV_STATE_STANDBY)
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_SUBMARINE, mav.MAV_AUTOPILOT_GENERIC, base, s.mode, state, 3)


def mission_current(s: Snapshot):
    seq = min(s.mission_seq, max(s.mission_total - 1, 0))
    return mav.MAVLink_mission_current_message(seq, s.mission_total, s.mission_state, 1 if s.auto else 0)


def home_position(home: Home, t: float):
    return mav.MAVLink_home_position_message(round(home.lat * 1e7), round(home.lon * 1e7), round(home.alt * 1000),
                                             0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(t * 1e6))


def global_position(s: Snapshot, v=None):
    eta = s.eta
    lat, lon, alt = ned_to_geodetic(s.home, *eta[:3])
    v = s.ground_velocity if v is None else v
    hdg = round(math.degrees(eta[5]) % 360.0 * 100) % 36000
    return mav.MAVLink_global_position_int_message(s.ms, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                                                   round(-eta[2] * 1000), round(v[0] * 100), round(v[1] * 100),
                                                   round(v[2] * 100), hdg)


def _finite(v) -> float:
    return float(v) if v is not None and math.isfinite(v) else 0.0


def _sys_status(s: Snapshot):
    sensors = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
               | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
    health = sensors if not s.critical else sensors & ~mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    return mav.MAVLink_sys_status_message(sensors, sensors, health, s.load, 0, -1, -1, 0, s.link_bad & 0xFFFF,
                                          0, 0, 0, 0, 0, 0, 0)


def _vfr_hud(s: Snapshot, v):
    thr = int(round(100 * float(s.normalised[0]))) if len(s.normalised) else 0
    return mav.MAVLink_vfr_hud_message(float(s.nu[0]), float(math.hypot(v[0], v[1])), int(math.degrees(s.eta[5]) % 360),
                                       max(0, min(100, thr)), float(s.home.alt - s.eta[2]), float(-v[2]))


def _nav_output(s: Snapshot):
    if s.target is not None:
        dx = np.asarray(s.target) - s.eta[:3]
        bearing, dist, alt_err = math.degrees(math.atan2(dx[1], dx[0])), float(np.linalg.norm(dx)), float(dx[2])
    else:
        bearing = dist = alt_err = 0.0
    d = s.diag
    de, ut = (_finite(d.d_e), _finite(d.u_tilde)) if d is not None else (0.0, 0.0)
    b = int(round(bearing)) % 360
    return mav.MAVLink_nav_controller_output_message(0.0, 0.0, b, b, min(65535, int(dist)), alt_err, ut, de)


def _servo(s: Snapshot):
    pwm = [int(1500 + 400 * max(-1.0, min(1.0, float(v)))) for v in s.normalised][:16]
    pwm += [0] * (16 - len(pwm))
    return mav.MAVLink_servo_output_raw_message(int(s.t * 1e6) & 0xFFFFFFFF, 0, *pwm)


def _named(s: Snapshot):
    j = s.jitter
    vals = {"jit_p99_ms": j.get("p99_ms", 0.0), "overruns": float(j.get("overruns", 0)),
            "reacquired": float(s.reacquired), "saturated": float(s.saturated)}
    d = s.diag
    if d is not None:
        vals |= {"d_e": d.d_e, "gamma1": d.eta_gamma[1], "gamma2": d.eta_gamma[2], "u_tilde": d.u_tilde,
                 "sigma": s.sigma, "theta21": s.theta21}
    return [mav.MAVLink_named_value_float_message(s.ms, k[:10].encode(), _finite(v)) for k, v in vals.items()]


class Telemetry:
    """Stream rates and the due-time of each stream."""

    def __init__(self, rates: dict):
        self.defaults = dict(rates)
        self.rates = dict(rates)
        self._next: dict = {}

    def due(self, now: float) -> list[str]:
        out = []
        for key, rate in self.rates.items():
            nxt = self._next.get(key, 0.0)
            if rate > 0 and now + 1e-9 >= nxt:
                self._next[key] = max(nxt + 1.0 / rate, now) if nxt else now + 1.0 / rate
                out.append(key)
        return out

    def set_interval(self, msg_id: float, us: float) -> str | None:
        """SET_MESSAGE_INTERVAL; None if applied, else the reason it is refused."""
        key = STREAM_BY_ID.get(int(msg_id)) if math.isfinite(msg_id) and 0 <= msg_id < 1 << 24 else None
        if key is None:
            return f"message id {msg_id:g} is not a stream of this vehicle"
        if key == "heartbeat":
            return "HEARTBEAT is always 1 Hz"
        if not (us in (-1.0, 0.0) or MIN_INTERVAL_US <= us <= MAX_INTERVAL_US):
            return f"interval {us:g} us (-1 off, 0 default, {MIN_INTERVAL_US:g}..{MAX_INTERVAL_US:g} us)"
        self.rates[key] = 0.0 if us < 0 else (self.defaults[key] if us == 0 else 1e6 / us)
        self._next.pop(key, None)  # the new interval starts now
        return None

    @staticmethod
    def encode(keys, s: Snapshot) -> list:
        v = s.ground_velocity  # once for the three streams that report it
        out = []
        for key in keys:
            if key == "heartbeat":
                out.append(heartbeat(s))
            elif key == "sys_status":
                out.append(_sys_status(s))
            elif key == "attitude":
                out.append(mav.MAVLink_attitude_message(s.ms, *s.eta[3:6], *s.nu[3:6]))
            elif key == "local_position_ned":
                out.append(mav.MAVLink_local_position_ned_message(s.ms, *s.eta[:3], *v))
            elif key == "global_position_int":
                out.append(global_position(s, v))
            elif key == "vfr_hud":
                out.append(_vfr_hud(s, v))
            elif key == "nav_controller_output":
                out.append(_nav_output(s))
            elif key == "mission_current":
                out.append(mission_current(s))
            elif key == "servo_output_raw":
                out.append(_servo(s))
            elif key == "named_value_float":
                out += _named(s)
        return out
