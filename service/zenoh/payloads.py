"""Payloads: ROS 2 CDR (XCDR1, little-endian), so ROS 2 tools and rosbags decode them.

Hot-path messages (``NavState``, ``ActuatorCmd``, ``SimClock``) have only fixed-size
fields and are packed with ``struct``: the 4-byte encapsulation header ``00 01 00 00``
followed by the fields in declaration order with natural alignment counted from the end of
the header (the field order below needs no padding). tests/test_zenoh_payloads.py checks
that every packed message equals what rosbags serialises for the ``.msg`` text below.
Telemetry (``nav_msgs/Odometry``, ``geometry_msgs/WrenchStamped``, ``ControllerState``,
``MissionState``) goes through rosbags (variable-size strings, standard types).

Zenoh encoding: ``APPLICATION_CDR`` with the ROS type name as schema
(``application/cdr;auvmission_msgs/msg/NavState``).

Schema versions: every auvmission message carries ``version`` (= its ``VERSION`` constant).
CDR has no schema evolution: a changed field list is a new version and the receiver rejects
any other version (counted as ``version``).

Validation on receipt (``decode_*`` raise ``PayloadError(reason)``): ``size`` (wrong
length), ``header`` (not CDR little-endian), ``version``, ``nan`` (a non-finite number),
``range`` (a field outside its domain). Stamp checks (``old``, ``stale``, ``future``) need
the receiver's history and live in the backends.
"""

from __future__ import annotations

import math
import struct

import numpy as np
from typing import NamedTuple


__all__ = ["CDR_LE_HEADER", "PayloadError", "NavStateMsg", "ActuatorCmdMsg", "SimClockMsg", "MSG_DEFINITIONS",
           "HOT_PATH_TYPES", "TELEMETRY_TYPES", "NAV_STATE_TYPE", "ACTUATOR_CMD_TYPE", "SIM_CLOCK_TYPE",
           "CONTROLLER_STATE_TYPE", "MISSION_STATE_TYPE", "encode_nav_state", "decode_nav_state",
           "encode_actuator_cmd", "decode_actuator_cmd", "encode_sim_clock", "decode_sim_clock", "encoding",
           "typestore", "schema_hash", "MAX_ACTUATORS", "SCHEMA_VERSION", "REJECT_REASONS"]

CDR_LE_HEADER = b"\x00\x01\x00\x00"  # CDR_LE representation identifier, options 0
SCHEMA_VERSION = 1
MAX_ACTUATORS = 8
REJECT_REASONS = ("size", "header", "version", "nan", "range", "old", "stale", "future")

NAV_STATE_TYPE = "auvmission_msgs/msg/NavState"
ACTUATOR_CMD_TYPE = "auvmission_msgs/msg/ActuatorCmd"
SIM_CLOCK_TYPE = "auvmission_msgs/msg/SimClock"
CONTROLLER_STATE_TYPE = "auvmission_msgs/msg/ControllerState"
MISSION_STATE_TYPE = "auvmission_msgs/msg/MissionState"

MSG_DEFINITIONS: dict[str, str] = {
    NAV_STATE_TYPE: """\
# Vehicle state from the navigation system or the simulator (hot path, fixed size: 124 B).
uint16 VERSION=1
uint8 SOURCE_SIM=0
uint8 SOURCE_NAV=1
uint16 version       # = VERSION
uint8 valid          # 1: the source has a usable state
uint8 source         # SOURCE_SIM or SOURCE_NAV
uint32 flags         # bit 0: a position fix changed the position error at this sample
uint64 step          # simulator step (lockstep) or sample counter
float64 stamp        # time the state refers to (s, vehicle clock; simulation time in SITL)
float64[6] eta       # x y z (m, local NED about home), phi theta psi (rad, ZYX Euler)
float64[6] nu        # u v w (m/s), p q r (rad/s): body frame, over ground
""",
    ACTUATOR_CMD_TYPE: """\
# One control tick's actuator command (hot path, fixed size: 212 B).
uint16 VERSION=1
uint8 MAX_ACTUATORS=8
uint16 version       # = VERSION
uint8 mode           # vehicle custom mode of the service
uint8 n_actuators    # entries in use in normalised and command (<= MAX_ACTUATORS)
uint32 saturated     # bit i: actuator i at its limit
uint64 step          # control tick counter; lockstep: the sim/clock step it answers
float64 stamp        # vehicle time of the tick (s)
float64 dt           # lockstep: the step the simulator must take (s); 0 in real time
float64[6] tau       # generalised force the allocation achieves: X Y Z (N), K M N (N m)
float64[8] normalised  # per actuator in [-1, 1] (as PX4 actuator_motors / actuator_servos); unused 0
float64[8] command   # per actuator in its own unit (N, rad, rpm); unused 0
""",
    SIM_CLOCK_TYPE: """\
# Simulator clock for lockstep (hot path, fixed size: 44 B): the frame-count handshake.
uint16 VERSION=1
uint16 version       # = VERSION
uint8 lockstep       # 1: the simulator waits for the actuator_cmd carrying step
uint8 nav            # 1: a nav_state carrying step was published just before this clock
uint32 rejected      # commands ignored so far (wrong step or malformed)
uint64 step          # the step the simulator is at
float64 time         # simulation time at step (s)
float64 dt           # the step just taken (s); 0 before the first
uint64 nav_step      # step of the latest nav_state published
""",
    CONTROLLER_STATE_TYPE: """\
# The path-following controller's figures, once per telemetry period.
uint16 VERSION=1
std_msgs/Header header
uint16 version
uint8 mode           # vehicle custom mode
bool failsafe
uint64 step          # control tick
float64 d_e          # cross-track distance to the path (m)
float64 gamma        # path variable (m along the path)
float64 speed_ref    # surge speed reference (m/s)
float64[6] tau       # commanded generalised force (N, N m)
float64[6] tau_hat   # disturbance / model-error estimates (N, N m)
float64 loop_time    # computation time of the tick (s)
float64 loop_period  # measured tick period (s)
uint32 overruns      # ticks that missed their deadline so far
""",
    MISSION_STATE_TYPE: """\
# Mission progress, once per telemetry period.
uint16 VERSION=1
std_msgs/Header header
uint16 version
uint8 mode           # vehicle custom mode
uint8 system_status  # MAV_STATE
bool armed
bool failsafe
uint16 current       # mission item being flown
uint16 count         # mission items
string text          # last status text
""",
}
HOT_PATH_TYPES = (NAV_STATE_TYPE, ACTUATOR_CMD_TYPE, SIM_CLOCK_TYPE)
TELEMETRY_TYPES = ("nav_msgs/msg/Odometry", "geometry_msgs/msg/WrenchStamped", CONTROLLER_STATE_TYPE,
                   MISSION_STATE_TYPE)


class PayloadError(ValueError):
    """A payload that must not be applied; ``reason`` is one of REJECT_REASONS."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


def _check_frame(data, st: struct.Struct) -> tuple:
    if len(data) != st.size:
        raise PayloadError("size", f"{len(data)} B, expected {st.size}")
    if data[:4] != CDR_LE_HEADER:
        raise PayloadError("header", f"encapsulation {bytes(data[:4]).hex()}, expected 00010000 (CDR_LE)")
    f = st.unpack(data)
    if f[1] != SCHEMA_VERSION:
        raise PayloadError("version", f"schema version {f[1]}, expected {SCHEMA_VERSION}")
    return f


def _finite(vals, what: str) -> None:
    # one C-level sum: NaN or inf anywhere makes it non-finite (so does an overflow beyond 1e308,
    # which no field can legitimately reach)
    if not math.isfinite(sum(vals)):
        raise PayloadError("nan", f"non-finite {what}")


def _floats(v):
    return v.tolist() if isinstance(v, np.ndarray) else v


# -- NavState -------------------------------------------------------------------------------
_NAV = struct.Struct("<4sHBBIQd6d6d")
assert _NAV.size == 124


class NavStateMsg(NamedTuple):
    step: int
    stamp: float
    eta: tuple
    nu: tuple
    valid: bool = True
    source: int = 0
    flags: int = 0


_PI = math.pi + 1e-9


def encode_nav_state(step: int, stamp: float, eta, nu, valid: bool = True, source: int = 0, flags: int = 0) -> bytes:
    return _NAV.pack(CDR_LE_HEADER, SCHEMA_VERSION, 1 if valid else 0, source, flags, step, stamp, *_floats(eta),
                     *_floats(nu))


def decode_nav_state(data) -> NavStateMsg:
    f = _check_frame(data, _NAV)
    _finite(f[6:], "stamp/eta/nu")
    valid, source = f[2], f[3]
    if valid > 1 or source > 1:
        raise PayloadError("range", f"valid {valid}, source {source}")
    eta, nu = f[7:13], f[13:19]
    if not (abs(eta[3]) <= _PI and abs(eta[4]) <= math.pi / 2 and abs(eta[5]) <= _PI):
        raise PayloadError("range", "attitude outside phi, psi in [-pi, pi], theta in [-pi/2, pi/2]")
    return NavStateMsg(f[5], f[6], eta, nu, bool(valid), source, f[4])


# -- ActuatorCmd ----------------------------------------------------------------------------
_ACT = struct.Struct("<4sHBBIQdd6d8d8d")
assert _ACT.size == 212


class ActuatorCmdMsg(NamedTuple):
    step: int
    stamp: float
    dt: float
    tau: tuple
    normalised: tuple  # n_actuators entries
    command: tuple  # n_actuators entries
    mode: int = 0
    saturated: int = 0  # bit mask


def _pad(v, n: int) -> list:
    v = v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]
    if len(v) > n:
        raise ValueError(f"at most {n} actuators, got {len(v)}")
    return v + [0.0] * (n - len(v))


def encode_actuator_cmd(step: int, stamp: float, tau, normalised, command, mode: int = 0, saturated=0,
                        dt: float = 0.0) -> bytes:
    """saturated: a bit mask or a sequence of bools per actuator."""
    n = len(normalised)
    if not isinstance(saturated, int):
        saturated = sum(1 << i for i, s in enumerate(saturated) if s)
    return _ACT.pack(CDR_LE_HEADER, SCHEMA_VERSION, mode, n, saturated, step, stamp, dt, *_floats(tau),
                     *_pad(normalised, MAX_ACTUATORS), *_pad(command, MAX_ACTUATORS))


def decode_actuator_cmd(data) -> ActuatorCmdMsg:
    f = _check_frame(data, _ACT)
    _finite(f[6:], "stamp/dt/tau/normalised/command")
    n = f[3]
    if n > MAX_ACTUATORS:
        raise PayloadError("range", f"n_actuators {n} > {MAX_ACTUATORS}")
    norm, cmd = f[14:22], f[22:30]
    if any(abs(x) > 1.0 + 1e-9 for x in norm):
        raise PayloadError("range", "normalised command outside [-1, 1]")
    if any(norm[n:]) or any(cmd[n:]) or f[4] >> n:
        raise PayloadError("range", "entries beyond n_actuators must be zero")
    if not f[7] >= 0:
        raise PayloadError("range", f"dt {f[7]} < 0")
    return ActuatorCmdMsg(f[5], f[6], f[7], f[8:14], norm[:n], cmd[:n], f[2], f[4])


# -- SimClock -------------------------------------------------------------------------------
_CLK = struct.Struct("<4sHBBIQddQ")
assert _CLK.size == 44


class SimClockMsg(NamedTuple):
    step: int
    time: float
    dt: float
    lockstep: bool = True
    nav: bool = False
    nav_step: int = 0
    rejected: int = 0


def encode_sim_clock(step: int, time: float, dt: float, lockstep: bool = True, nav: bool = False,
                     nav_step: int = 0, rejected: int = 0) -> bytes:
    return _CLK.pack(CDR_LE_HEADER, SCHEMA_VERSION, 1 if lockstep else 0, 1 if nav else 0, rejected, step, time,
                     dt, nav_step)


def decode_sim_clock(data) -> SimClockMsg:
    f = _check_frame(data, _CLK)
    _finite(f[6:8], "time/dt")
    if f[2] > 1 or f[3] > 1 or not f[7] >= 0:
        raise PayloadError("range", "lockstep/nav flags or dt")
    return SimClockMsg(f[5], f[6], f[7], bool(f[2]), bool(f[3]), f[8], f[4])


# -- Zenoh encodings and the rosbags type store ---------------------------------------------
_ENCODINGS: dict = {}


def encoding(type_name: str):
    """``zenoh.Encoding.APPLICATION_CDR`` with the ROS type name as schema (cached)."""
    e = _ENCODINGS.get(type_name)
    if e is None:
        import zenoh

        e = _ENCODINGS[type_name] = zenoh.Encoding.APPLICATION_CDR.with_schema(type_name)
    return e


_TYPESTORE = None


def typestore():
    """A rosbags type store (ROS 2 Humble standard types) with the auvmission messages registered."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        ts = get_typestore(Stores.ROS2_HUMBLE)
        types: dict = {}
        for name, text in MSG_DEFINITIONS.items():
            types.update(get_types_from_msg(text, name))
        ts.register(types)
        _TYPESTORE = ts
    return _TYPESTORE


def schema_hash(type_name: str) -> str:
    """The RIHS01 type hash (what rmw_zenoh puts in its keys), via rosbags."""
    return typestore().hash_rihs01(type_name)
