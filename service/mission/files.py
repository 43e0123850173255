"""Mission files: QGC WPL 110 text (MAVProxy/QGroundControl), QGroundControl .plan JSON,
and CSV of local NED metres.

WPL: header ``QGC WPL 110``, then one TAB-separated line per item:
``seq current frame command p1 p2 p3 p4 x y z autocontinue``. Item 0 in
MAV_FRAME_GLOBAL is the home row (the ArduPilot convention, which MAVProxy
and QGroundControl follow when they write WPL files): it becomes the origin
unless a home is given, and it is not a way-point.

CSV: ``x,y,z[,speed]`` per line in local NED metres (z = depth >= 0); an
optional header row and ``#`` comments are allowed.

Every malformed line raises MissionFileError naming the line and the problem:
``<file>:<line>: <what>``. WPL problems name the item by the file's seq column
(``item 3`` is the row whose first field is 3, also when a home row makes the
stored item 2); .plan problems name the JSON line where the item (or section)
begins, the item (``mission item <k>``, k counted from 0 in ``mission.items``)
and the missing or bad field. ``Mission.waypoints()`` refuses a way-point that
repeats the previous one (closer than 1e-6 m, a zero-length segment for the
planner) naming the file and both lines.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from pathlib import Path as FsPath

from pymavlink.dialects.v20 import common as mav

from .geodesy import Home
from .items import MissionError, MissionItem, Waypoint, to_waypoints, validate_item

__all__ = ["MissionFileError", "Mission", "read_wpl", "read_csv", "read_plan", "read_mission", "write_wpl", "write_plan"]


class MissionFileError(ValueError):
    def __init__(self, path, line: int, message: str):
        super().__init__(f"{path}:{line}: {message}")
        self.line = line


MIN_SPACING = 1e-6  # m: consecutive way-points closer than this make a zero-length segment (the planner's default)


@dataclass
class Mission:
    """Items and home of a mission file; ``source`` and ``origin`` (per item: line, label) say where each
    item came from, so that problems found later (a duplicate way-point) name the file and line."""

    items: list[MissionItem]
    home: Home | None
    source: object = None
    origin: list | None = None

    def waypoints(self) -> list[Waypoint]:
        """Local NED way-points; MissionFileError (file, line) for a way-point that repeats the previous one."""
        wps = to_waypoints(self.items, self.home)
        if self.origin is None:
            return wps
        where = {it.seq: o for it, o in zip(self.items, self.origin)}
        for i in range(1, len(wps)):
            if math.dist(wps[i].ned, wps[i - 1].ned) < MIN_SPACING:
                line, label = where.get(wps[i].seq, (0, ""))
                prev_line = where.get(wps[i - 1].seq, (0, ""))[0]
                raise MissionFileError(self.source, line, f"{label + ': ' if label else ''}way-point {i}: duplicates "
                                       f"way-point {i - 1} of line {prev_line} (zero-length segment)")
        return wps


def _number(tok: str, what: str, path, ln: int) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise MissionFileError(path, ln, f"{what} {tok!r} is not a number") from None
    return v


def read_wpl(path, home: Home | None = None) -> Mission:
    text = FsPath(path).read_text(encoding="utf-8", errors="replace").splitlines()
    if not text or not text[0].strip().startswith("QGC WPL 110"):
        raise MissionFileError(path, 1, "missing 'QGC WPL 110' header")
    items: list[MissionItem] = []
    origin: list = []
    file_home = None
    for ln, line in enumerate(text[1:], start=2):
        if not line.strip():
            continue
        tok = line.strip().split("\t") if "\t" in line else line.split()
        if len(tok) != 12:
            raise MissionFileError(path, ln, f"expected 12 fields, got {len(tok)}")
        try:
            seq, cur, frame, cmd = (int(t) for t in tok[:4])
        except ValueError:
            raise MissionFileError(path, ln, "seq/current/frame/command must be integers") from None
        p = [_number(t, f"field {i + 5}", path, ln) for i, t in enumerate(tok[4:11])]
        auto = _number(tok[11], "autocontinue", path, ln)
        expect = len(items) + (file_home is not None)
        if seq != expect:
            raise MissionFileError(path, ln, f"sequence number {seq}, expected {expect}")
        if seq == 0 and frame == mav.MAV_FRAME_GLOBAL and cmd == mav.MAV_CMD_NAV_WAYPOINT:
            if not all(math.isfinite(v) for v in p[4:7]):
                raise MissionFileError(path, ln, "home row has non-finite coordinates")
            try:
                file_home = Home(p[4], p[5], p[6])
            except ValueError as e:
                raise MissionFileError(path, ln, f"home row: {e}") from None
            continue
        # validated under the file's seq column (what the user sees), stored renumbered without the home row
        item = MissionItem(seq, frame, cmd, *p, current=cur, autocontinue=int(auto))
        try:
            validate_item(item)
        except MissionError as e:
            raise MissionFileError(path, ln, str(e)) from None
        items.append(replace(item, seq=seq - (file_home is not None)))
        origin.append((ln, f"item {seq}"))
    return Mission(items, home or file_home, path, origin)


def read_csv(path) -> Mission:
    items: list[MissionItem] = []
    origin: list = []
    for ln, raw in enumerate(FsPath(path).read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tok = [t.strip() for t in line.split(",")]
        if not items and tok[0].lower() in ("x", "north", "x_m"):
            continue  # header
        if len(tok) not in (3, 4):
            raise MissionFileError(path, ln, f"expected x,y,z[,speed], got {len(tok)} fields")
        x, y, z = (_number(t, n, path, ln) for t, n in zip(tok, "xyz"))
        new = []
        if len(tok) == 4:
            sp = _number(tok[3], "speed", path, ln)
            new.append(MissionItem(len(items), mav.MAV_FRAME_MISSION, mav.MAV_CMD_DO_CHANGE_SPEED, 0, sp))
        new.append(MissionItem(len(items) + len(new), mav.MAV_FRAME_LOCAL_NED, mav.MAV_CMD_NAV_WAYPOINT, x=x, y=y, z=z))
        try:
            for it in new:
                validate_item(it)
        except MissionError as e:
            raise MissionFileError(path, ln, str(e)) from None
        items += new
        origin += [(ln, "")] * len(new)
    if not items:
        raise MissionFileError(path, 1, "no way-points")
    return Mission(items, None, path, origin)


_PARAM_NAMES = ("param1", "param2", "param3", "param4", "x / latitude", "y / longitude", "z / altitude")


def _json_pos(text: str, keys) -> int:
    """Offset of the value at ``keys`` (object keys / array indices) in JSON ``text``; as deep as it exists.
    Only used to name the line of a problem, so it never raises."""
    dec = json.JSONDecoder()

    def ws(i):
        while i < len(text) and text[i] in " \t\r\n":
            i += 1
        return i

    pos = ws(0)
    try:
        for key in keys:
            if text[pos] == "{" and isinstance(key, str):
                i = ws(pos + 1)
                while text[i] != "}":
                    name, i = dec.raw_decode(text, i)
                    i = ws(ws(i) + 1)  # past ':'
                    if name == key:
                        break
                    i = ws(dec.raw_decode(text, i)[1])
                    i = ws(i + 1) if text[i] == "," else i
                else:
                    return pos
                pos = i
            elif text[pos] == "[" and isinstance(key, int):
                i = ws(pos + 1)
                for _ in range(key):
                    i = ws(dec.raw_decode(text, i)[1])
                    if text[i] != ",":
                        return pos
                    i = ws(i + 1)
                pos = i
            else:
                return pos
    except (ValueError, IndexError):
        pass
    return pos


def _kind(v) -> str:
    return {dict: "an object", list: "a list", str: "a string", type(None): "null", bool: "a boolean"}.get(
        type(v), "a number")


def _plan_item(it, k: int, seq: int) -> MissionItem:
    """One .plan SimpleItem -> MissionItem; ValueError naming the field."""
    if not isinstance(it, dict):
        raise ValueError(f"expected an object (a SimpleItem), got {it!r}")
    if it.get("type") != "SimpleItem":
        raise ValueError(f"only SimpleItem is supported, got {it.get('type')!r} (QGroundControl expands complex "
                         "items on upload: upload the plan, then download it)")
    for f in ("command", "frame", "params"):
        if f not in it:
            raise ValueError(f"missing field {f!r}")

    def integer(f):
        v = it[f]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not float(v).is_integer():
            raise ValueError(f"field {f!r} is {v!r}, not an integer")
        return int(v)

    command, frame = integer("command"), integer("frame")
    params = it["params"]
    if not isinstance(params, list):
        raise ValueError(f"field 'params' is {params!r}, not a list of 7 numbers")
    if len(params) != 7:
        raise ValueError(f"field 'params' has {len(params)} values, expected 7")
    vals = []
    for i, v in enumerate(params):
        if v is None:
            vals.append(float("nan"))  # QGroundControl writes NaN ("default") as null
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"params[{i}] ({_PARAM_NAMES[i]}) is {v!r}, not a number")
        else:
            vals.append(float(v))
    auto = it.get("autoContinue", True)
    if auto not in (True, False, 0, 1):
        raise ValueError(f"field 'autoContinue' is {auto!r}, not true/false")
    return MissionItem(seq, frame, command, *vals, autocontinue=int(bool(auto)))


def read_plan(path, home: Home | None = None) -> Mission:
    """QGroundControl ``.plan`` JSON: mission.items (SimpleItem: command, frame, params[7],
    autoContinue) and mission.plannedHomePosition [lat, lon, alt] as the origin.
    Complex items (surveys, structure scans) are refused: QGC expands them on upload.
    Every problem names the line where the item (or section) begins, the item and the field."""
    try:
        text = FsPath(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise MissionFileError(path, 1, f"invalid plan file: not UTF-8 text ({e.reason} at byte {e.start})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise MissionFileError(path, e.lineno, f"invalid plan file: invalid JSON, {e.msg} at column {e.colno}") from None
    except ValueError as e:  # e.g. nesting too deep
        raise MissionFileError(path, 1, f"invalid plan file: {e}") from None
    except RecursionError:
        raise MissionFileError(path, 1, "invalid plan file: nested too deeply") from None

    def line(*keys) -> int:
        return text.count("\n", 0, _json_pos(text, keys)) + 1

    if not isinstance(data, dict) or data.get("fileType") != "Plan":
        raise MissionFileError(path, 1, "not a QGroundControl plan (expected an object with \"fileType\": \"Plan\")")
    if "mission" not in data:
        raise MissionFileError(path, 1, "no 'mission' section")
    m = data["mission"]
    if not isinstance(m, dict):
        raise MissionFileError(path, line("mission"), f"'mission' is {_kind(m)}, not an object")
    raw = m.get("items", [])
    if not isinstance(raw, list):
        raise MissionFileError(path, line("mission", "items"), f"'mission.items' is {_kind(raw)}, not a list")
    items, origin = [], []
    for k, it in enumerate(raw):
        where = f"mission item {k}"
        ln = line("mission", "items", k)
        try:
            item = _plan_item(it, k, len(items))
        except ValueError as e:
            raise MissionFileError(path, ln, f"{where}: {e}") from None
        try:
            validate_item(item)
        except MissionError as e:
            msg = str(e)
            prefix = f"item {item.seq}: "
            raise MissionFileError(path, ln, f"{where}: {msg[len(prefix):] if msg.startswith(prefix) else msg}") from None
        items.append(item)
        origin.append((ln, where))
    ph = m.get("plannedHomePosition")
    file_home = None
    if ph:
        try:
            if not isinstance(ph, list) or len(ph) != 3 or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in ph):
                raise ValueError(f"expected [latitude, longitude, altitude], got {ph!r}")
            file_home = Home(float(ph[0]), float(ph[1]), float(ph[2]))
        except ValueError as e:
            raise MissionFileError(path, line("mission", "plannedHomePosition"), f"plannedHomePosition: {e}") from None
    return Mission(items, home or file_home, path, origin)


def write_plan(path, mission: Mission) -> None:
    """Write a QGroundControl .plan file (version 1 mission, no geofence or rally points)."""

    def num(v):
        return None if isinstance(v, float) and math.isnan(v) else v

    h = mission.home
    plan = {"fileType": "Plan", "version": 1, "groundStation": "auvmission",
            "geoFence": {"circles": [], "polygons": [], "version": 2}, "rallyPoints": {"points": [], "version": 2},
            "mission": {"version": 2, "firmwareType": 0, "vehicleType": 12, "cruiseSpeed": 1, "hoverSpeed": 1,
                        "plannedHomePosition": [h.lat, h.lon, h.alt] if h else [0, 0, 0],
                        "items": [{"type": "SimpleItem", "doJumpId": k + 1, "command": it.command, "frame": it.frame,
                                   "autoContinue": bool(it.autocontinue),
                                   "params": [num(v) for v in (it.param1, it.param2, it.param3, it.param4,
                                                               it.x, it.y, it.z)]}
                                  for k, it in enumerate(mission.items)]}}
    FsPath(path).write_text(json.dumps(plan, indent=2) + "\n", encoding="utf-8")


def read_mission(path, home: Home | None = None) -> Mission:
    """Read a WPL, QGC .plan or CSV mission, chosen by content, then extension."""
    p = FsPath(path)
    with p.open("rb") as f:
        head = f.read(16)
    if head.startswith(b"QGC WPL"):
        return read_wpl(p, home)
    if p.suffix.lower() == ".plan" or head.lstrip().startswith(b"{"):
        return read_plan(p, home)
    if p.suffix.lower() in (".csv", ".txt"):
        return read_csv(p)
    raise MissionFileError(path, 1, "unknown mission format (expected 'QGC WPL 110', .plan or .csv)")


def write_wpl(path, mission: Mission) -> None:
    """Write a WPL 110 file (home row first when a home is known)."""
    lines = ["QGC WPL 110"]
    off = 0
    if mission.home is not None:
        h = mission.home
        lines.append(f"0\t1\t0\t16\t0\t0\t0\t0\t{h.lat:.8f}\t{h.lon:.8f}\t{h.alt:.3f}\t1")
        off = 1
    for it in mission.items:
        lines.append("\t".join(str(v) for v in (it.seq + off, it.current, it.frame, it.command)) + "\t"
                     + "\t".join(repr(float(v)) for v in (it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z))
                     + f"\t{it.autocontinue}")
    FsPath(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
