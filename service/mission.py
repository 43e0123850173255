"""Mission items, their validation, and conversion to local NED way-points.

One validation serves every entry point (MAVLink upload, WPL/CSV files); a
refusal carries the MAV_MISSION_RESULT code the protocol answers with.

Depth convention (as ArduSub): the vehicle is a submarine, so a position's
altitude relative to home must be <= 0 (negative altitude = depth) and a
MAV_FRAME_LOCAL_NED z must be >= 0 (z down). Anything above the surface is
refused with MAV_MISSION_INVALID_PARAM7 at upload time, not skipped later.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav

from .geodesy import Home, geodetic_to_ned

__all__ = ["MissionItem", "MissionError", "validate_item", "Waypoint", "to_waypoints",
           "GLOBAL_FRAMES", "RELATIVE_FRAMES", "NAV_COMMANDS"]

GLOBAL_FRAMES = {mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
RELATIVE_FRAMES = {mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
POSITION_FRAMES = GLOBAL_FRAMES | {mav.MAV_FRAME_LOCAL_NED}
NAV_COMMANDS = {mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_TIME}
OTHER_COMMANDS = {mav.MAV_CMD_DO_CHANGE_SPEED, mav.MAV_CMD_NAV_DELAY}
MAX_SPEED = 5.0  # m/s, upper bound accepted by DO_CHANGE_SPEED


class MissionError(ValueError):
    """A mission item refused with a MAV_MISSION_RESULT ``code``."""

    def __init__(self, code: int, message: str, seq: int | None = None):
        super().__init__(message if seq is None else f"item {seq}: {message}")
        self.code = code
        self.seq = seq


@dataclass(frozen=True)
class MissionItem:
    """A mission item as MAVLink carries it; x/y in degrees (global) or metres (local)."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    current: int = 0
    autocontinue: int = 1

    @property
    def is_position(self) -> bool:
        return self.command in NAV_COMMANDS


def _finite(v: float) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def validate_item(item: MissionItem) -> MissionItem:
    """Return the item if it is executable, else raise MissionError with the protocol code."""
    s = item.seq
    if item.command not in NAV_COMMANDS | OTHER_COMMANDS:
        raise MissionError(mav.MAV_MISSION_UNSUPPORTED, f"command {item.command} is not supported", s)
    if item.command in NAV_COMMANDS:
        if item.frame not in POSITION_FRAMES:
            raise MissionError(mav.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {item.frame} is not supported", s)
        if item.frame in GLOBAL_FRAMES:
            if not (_finite(item.x) and -90.0 <= item.x <= 90.0):
                raise MissionError(mav.MAV_MISSION_INVALID_PARAM5_X, f"latitude {item.x} out of range", s)
            if not (_finite(item.y) and -180.0 <= item.y <= 180.0):
                raise MissionError(mav.MAV_MISSION_INVALID_PARAM6_Y, f"longitude {item.y} out of range", s)
        else:
            if not _finite(item.x):
                raise MissionError(mav.MAV_MISSION_INVALID_PARAM5_X, f"x {item.x} is not finite", s)
            if not _finite(item.y):
                raise MissionError(mav.MAV_MISSION_INVALID_PARAM6_Y, f"y {item.y} is not finite", s)
        if not _finite(item.z):
            raise MissionError(mav.MAV_MISSION_INVALID_PARAM7, f"altitude/z {item.z} is not finite", s)
        if item.frame in RELATIVE_FRAMES and item.z > 0:
            raise MissionError(mav.MAV_MISSION_INVALID_PARAM7,
                               f"altitude {item.z} m above the surface (submarine: depth is negative altitude)", s)
        if item.frame == mav.MAV_FRAME_LOCAL_NED and item.z < 0:
            raise MissionError(mav.MAV_MISSION_INVALID_PARAM7, f"z {item.z} m is above the surface (NED z is depth)", s)
        if not (_finite(item.param1) and item.param1 >= 0):
            raise MissionError(mav.MAV_MISSION_INVALID_PARAM1, f"hold/loiter time {item.param1} must be >= 0", s)
        if not (_finite(item.param2) and item.param2 >= 0):
            raise MissionError(mav.MAV_MISSION_INVALID_PARAM2, f"acceptance radius {item.param2} must be >= 0", s)
    elif item.command == mav.MAV_CMD_DO_CHANGE_SPEED:
        sp = item.param2
        if not (_finite(sp) and (sp in (-1.0, -2.0) or 0.0 < sp <= MAX_SPEED)):
            raise MissionError(mav.MAV_MISSION_INVALID_PARAM2, f"speed {sp} m/s outside (0, {MAX_SPEED}]", s)
    elif item.command == mav.MAV_CMD_NAV_DELAY:
        if not (_finite(item.param1) and item.param1 >= 0):
            raise MissionError(mav.MAV_MISSION_INVALID_PARAM1, f"delay {item.param1} s must be >= 0", s)
    return item


@dataclass(frozen=True)
class Waypoint:
    """A position way-point in local NED metres, with the mission item it came from."""

    x: float
    y: float
    z: float
    seq: int
    speed: float | None = None  # u0 in force from this way-point on (DO_CHANGE_SPEED)
    acceptance_radius: float = 0.0
    hold: float = 0.0

    @property
    def ned(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.z)


def to_waypoints(items, home: Home | None) -> list[Waypoint]:
    """Position items -> local NED way-points; speed changes attach to the next one.

    Global frames need ``home``; relative-altitude frames take depth = -alt,
    absolute (AMSL) frames depth = home.alt - alt.
    """
    out: list[Waypoint] = []
    speed: float | None = None
    for it in items:
        validate_item(it)
        if it.command == mav.MAV_CMD_DO_CHANGE_SPEED:
            speed = it.param2 if it.param2 > 0 else None
            continue
        if not it.is_position:
            continue
        if it.frame in GLOBAL_FRAMES:
            if home is None:
                raise MissionError(mav.MAV_MISSION_DENIED, "global-frame item needs a home origin", it.seq)
            amsl = it.z + home.alt if it.frame in RELATIVE_FRAMES else it.z
            x, y, z = geodetic_to_ned(home, it.x, it.y, amsl)
        else:
            x, y, z = it.x, it.y, it.z
        out.append(Waypoint(x, y, z, it.seq, speed, it.param2, it.param1))
        speed = None
    return out
