"""Mission items, their validation, the home-item rule and conversion to local NED.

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

__all__ = ["MissionItem", "MissionError", "validate_item", "Waypoint", "to_waypoints", "item_ned", "has_home_item",
           "GLOBAL_FRAMES", "RELATIVE_FRAMES", "NAV_COMMANDS", "POSITION_COMMANDS", "HOME_ITEM_RULES"]

GLOBAL_FRAMES = {mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
RELATIVE_FRAMES = {mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
POSITION_FRAMES = GLOBAL_FRAMES | {mav.MAV_FRAME_LOCAL_NED}
C = mav
# navigation commands that carry a position (x, y, z)
POSITION_COMMANDS = {C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_SPLINE_WAYPOINT, C.MAV_CMD_NAV_LOITER_UNLIM,
                     C.MAV_CMD_NAV_LOITER_TURNS, C.MAV_CMD_NAV_LOITER_TIME, C.MAV_CMD_NAV_LOITER_TO_ALT,
                     C.MAV_CMD_NAV_LAND}
NAV_COMMANDS = POSITION_COMMANDS | {C.MAV_CMD_NAV_RETURN_TO_LAUNCH, C.MAV_CMD_NAV_DELAY}
OTHER_COMMANDS = {C.MAV_CMD_DO_CHANGE_SPEED, C.MAV_CMD_DO_JUMP, C.MAV_CMD_CONDITION_DELAY,
                  C.MAV_CMD_CONDITION_DISTANCE}
SUPPORTED_COMMANDS = NAV_COMMANDS | OTHER_COMMANDS
MAX_SPEED = 5.0  # m/s, upper bound accepted by DO_CHANGE_SPEED before the vehicle's own limit is known
MAX_JUMP_REPEAT = 1000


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
        return self.command in POSITION_COMMANDS


def _finite(v: float) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _need(ok: bool, code: int, text: str, seq: int) -> None:
    if not ok:
        raise MissionError(code, text, seq)


def _validate_position(item: MissionItem) -> None:
    s = item.seq
    if item.command == C.MAV_CMD_NAV_LAND and item.x == 0 and item.y == 0:
        return  # "land" (surface) where the vehicle is: no position to check
    _need(item.frame in POSITION_FRAMES, C.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {item.frame} is not supported", s)
    if item.frame in GLOBAL_FRAMES:
        _need(_finite(item.x) and -90.0 <= item.x <= 90.0, C.MAV_MISSION_INVALID_PARAM5_X,
              f"latitude {item.x} out of range", s)
        _need(_finite(item.y) and -180.0 <= item.y <= 180.0, C.MAV_MISSION_INVALID_PARAM6_Y,
              f"longitude {item.y} out of range", s)
    else:
        _need(_finite(item.x), C.MAV_MISSION_INVALID_PARAM5_X, f"x {item.x} is not finite", s)
        _need(_finite(item.y), C.MAV_MISSION_INVALID_PARAM6_Y, f"y {item.y} is not finite", s)
    _need(_finite(item.z), C.MAV_MISSION_INVALID_PARAM7, f"altitude/z {item.z} is not finite", s)
    _need(not (item.frame in RELATIVE_FRAMES and item.z > 0), C.MAV_MISSION_INVALID_PARAM7,
          f"altitude {item.z} m above the surface (submarine: depth is negative altitude)", s)
    _need(not (item.frame == C.MAV_FRAME_LOCAL_NED and item.z < 0), C.MAV_MISSION_INVALID_PARAM7,
          f"z {item.z} m is above the surface (NED z is depth)", s)


def validate_item(item: MissionItem) -> MissionItem:
    """Return the item if it is executable, else raise MissionError with the protocol code.

    Parameters as MAVLink defines them (common.xml); the checks name the parameter.
    """
    s, c = item.seq, item.command
    p1, p2, p3 = item.param1, item.param2, item.param3
    _need(c in SUPPORTED_COMMANDS, C.MAV_MISSION_UNSUPPORTED, f"command {c} is not supported", s)
    if c in POSITION_COMMANDS:
        _validate_position(item)
    if c in (C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_SPLINE_WAYPOINT):
        _need(_finite(p1) and p1 >= 0, C.MAV_MISSION_INVALID_PARAM1, f"hold time {p1} s must be >= 0", s)
    if c == C.MAV_CMD_NAV_WAYPOINT:
        _need(_finite(p2) and p2 >= 0, C.MAV_MISSION_INVALID_PARAM2, f"acceptance radius {p2} must be >= 0", s)
        _need(_finite(p3), C.MAV_MISSION_INVALID_PARAM3, f"pass radius {p3} is not finite", s)
    elif c == C.MAV_CMD_NAV_LOITER_TURNS:
        _need(_finite(p1) and 0 < p1 <= 1000, C.MAV_MISSION_INVALID_PARAM1, f"turns {p1} must be in (0, 1000]", s)
        _need(_finite(p3), C.MAV_MISSION_INVALID_PARAM3, f"radius {p3} is not finite", s)
    elif c == C.MAV_CMD_NAV_LOITER_TIME:
        _need(_finite(p1) and 0 <= p1 <= 86400, C.MAV_MISSION_INVALID_PARAM1, f"loiter time {p1} s must be in [0, 86400]", s)
        _need(_finite(p3), C.MAV_MISSION_INVALID_PARAM3, f"radius {p3} is not finite", s)
    elif c == C.MAV_CMD_NAV_LOITER_UNLIM:
        _need(_finite(p3), C.MAV_MISSION_INVALID_PARAM3, f"radius {p3} is not finite", s)
    elif c == C.MAV_CMD_NAV_LOITER_TO_ALT:
        _need(_finite(p2), C.MAV_MISSION_INVALID_PARAM2, f"radius {p2} is not finite", s)
    elif c == C.MAV_CMD_DO_CHANGE_SPEED:
        _need(_finite(p2) and (p2 in (-1.0, -2.0) or 0.0 < p2 <= MAX_SPEED), C.MAV_MISSION_INVALID_PARAM2,
              f"speed {p2} m/s outside (0, {MAX_SPEED}] (-1 no change, -2 default)", s)
    elif c in (C.MAV_CMD_NAV_DELAY, C.MAV_CMD_CONDITION_DELAY):
        _need(_finite(p1) and 0 <= p1 <= 86400, C.MAV_MISSION_INVALID_PARAM1, f"delay {p1} s must be in [0, 86400]", s)
    elif c == C.MAV_CMD_CONDITION_DISTANCE:
        _need(_finite(p1) and p1 >= 0, C.MAV_MISSION_INVALID_PARAM1, f"distance {p1} m must be >= 0", s)
    elif c == C.MAV_CMD_DO_JUMP:
        _need(_finite(p1) and p1 >= 0 and float(p1).is_integer(), C.MAV_MISSION_INVALID_PARAM1,
              f"jump target {p1} must be an item number", s)
        _need(_finite(p2) and float(p2).is_integer() and 0 <= p2 <= MAX_JUMP_REPEAT, C.MAV_MISSION_INVALID_PARAM2,
              f"repeat count {p2} must be an integer in [0, {MAX_JUMP_REPEAT}] (unbounded jumps are refused)", s)
    return item


HOME_ITEM_RULES = ("auto", "yes", "no")


def has_home_item(items, rule: str = "auto") -> bool:
    """Is item 0 the ArduPilot home item (stored and downloaded unchanged, never flown)?

    Ground stations that talk to ArduPilot-like vehicles (MAVProxy always,
    QGroundControl for ArduPilot) send the home position as item 0. Rule "auto":
    item 0 is a NAV_WAYPOINT in MAV_FRAME_GLOBAL(_INT) (absolute altitude) and the
    next position item is in a relative-altitude or local frame - the shape every
    such ground station produces, and one a mission of our own convention (all
    items relative to home) never has. "yes" / "no" force it either way
    (``mavlink.home_item``).
    """
    if rule not in HOME_ITEM_RULES:
        raise ValueError(f"home item rule must be one of {HOME_ITEM_RULES}, got {rule!r}")
    if rule != "auto" or not items:
        return rule == "yes" and bool(items)
    first = items[0]
    if first.command != mav.MAV_CMD_NAV_WAYPOINT or first.frame not in (mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT):
        return False
    nxt = next((it for it in items[1:] if it.is_position), None)
    return nxt is not None and nxt.frame in RELATIVE_FRAMES | {mav.MAV_FRAME_LOCAL_NED}


def item_ned(item: MissionItem, home: Home | None) -> tuple[float, float, float]:
    """Local NED of a position item. Global frames need ``home``; relative-altitude frames
    take depth = -alt, absolute (AMSL) frames depth = home.alt - alt."""
    if item.frame in GLOBAL_FRAMES:
        if home is None:
            raise MissionError(mav.MAV_MISSION_DENIED, "global-frame item needs a home origin", item.seq)
        amsl = item.z + home.alt if item.frame in RELATIVE_FRAMES else item.z
        return geodetic_to_ned(home, item.x, item.y, amsl)
    return (float(item.x), float(item.y), float(item.z))


@dataclass(frozen=True)
class Waypoint:
    """A position way-point in local NED metres, with the mission item it came from."""

    x: float
    y: float
    z: float
    seq: int
    acceptance_radius: float = 0.0

    @property
    def ned(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.z)


def to_waypoints(items, home: Home | None, home_rule: str = "auto") -> list[Waypoint]:
    """The positions of a mission's position items in local NED (the home item skipped)."""
    skip = has_home_item(items, home_rule)
    out = []
    for k, it in enumerate(items):
        validate_item(it)
        if it.is_position and not (k == 0 and skip) and not (it.command == mav.MAV_CMD_NAV_LAND and it.x == it.y == 0):
            out.append(Waypoint(*item_ned(it, home), it.seq, it.param2 if it.command == mav.MAV_CMD_NAV_WAYPOINT else 0.0))
    return out
