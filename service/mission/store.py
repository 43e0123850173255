"""Mission persistence: one JSON file, written atomically.

Write: a uniquely named temp file in the same directory, fsync, rename over the
store, fsync of the directory. A crash at any point leaves either the old or the
new file, never a mix; a temp file left by a killed writer is removed at the next
start (``load``), and one of a failed write at once. Every failure of ``save`` is
a ``StoreError`` naming the path and the reason (an unwritable directory, a
parent path that is a regular file, a full disk, ...), never another exception.

Read: anything but a version-1 object with a list of valid items (``[]``,
``null``, a number, a wrong-shaped object, bad JSON, an invalid item) is moved
aside to ``<name>.corrupt-<unix time>[-n]`` (never overwriting an earlier copy)
and reported; the service starts with no mission rather than refusing to start.
If the move fails the report says so.

The file is strict JSON: NaN parameters (MAVLink's "default", e.g. yaw) are
written as ``null`` and infinities as the strings ``"inf"`` / ``"-inf"``; files
with bare ``NaN`` (written by earlier versions) are still read.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from dataclasses import fields
from pathlib import Path

from .geodesy import Home
from .items import MissionItem, validate_item

__all__ = ["MissionStore", "StoreError"]

_FIELDS = [f.name for f in fields(MissionItem)]
_INT_FIELDS = {"seq": 65535, "frame": 255, "command": 65535, "current": 255, "autocontinue": 255}  # MAVLink widths
_NONFINITE = {"inf": math.inf, "-inf": -math.inf}


class StoreError(RuntimeError):
    pass


def _encode(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


def _number(v, what: str) -> float:
    if v is None:
        return math.nan
    if isinstance(v, str) and v in _NONFINITE:
        return _NONFINITE[v]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{what} is {v!r}, not a number")
    return float(v)


def _item(d, k: int) -> MissionItem:
    if not isinstance(d, dict):
        raise ValueError(f"item {k} is {type(d).__name__}, not an object")
    missing = [f for f in _FIELDS if f not in d]
    if missing:
        raise ValueError(f"item {k} lacks {', '.join(missing)}")
    vals = {}
    for f in _FIELDS:
        v = d[f]
        if f in _INT_FIELDS:
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= _INT_FIELDS[f]:
                raise ValueError(f"item {k}: {f} is {v!r}, not an integer in 0..{_INT_FIELDS[f]}")
            vals[f] = v
        else:
            vals[f] = _number(v, f"item {k}: {f}")
    return validate_item(MissionItem(**vals))


def _parse(text: str) -> tuple[tuple[MissionItem, ...], Home | None]:
    data = json.loads(text)
    if not isinstance(data, dict):
        raise ValueError(f"top level is {type(data).__name__}, not an object")
    if data.get("version") != 1:
        raise ValueError(f"unknown store version {data.get('version')!r}")
    raw = data.get("items")
    if not isinstance(raw, list):
        raise ValueError(f"'items' is {type(raw).__name__}, not a list")
    items = tuple(_item(d, k) for k, d in enumerate(raw))
    if [i.seq for i in items] != list(range(len(items))):
        raise ValueError("item sequence numbers are not 0..n-1")
    h = data.get("home")
    if h is None:
        return items, None
    if not isinstance(h, dict) or not all(k in h for k in ("lat", "lon", "alt")):
        raise ValueError(f"'home' is {h!r}, not an object with lat, lon, alt")
    return items, Home(*(_number(h[k], f"home {k}") for k in ("lat", "lon", "alt")))


class MissionStore:
    def __init__(self, path: str | os.PathLike | None):
        self.path = Path(path) if path else None

    @property
    def _tmp_prefix(self) -> str:
        return f".{self.path.name}.tmp-"

    def _remove_stale_temp_files(self) -> None:
        try:
            for p in self.path.parent.glob(self._tmp_prefix + "*"):
                try:
                    p.unlink()
                except OSError:
                    pass
        except OSError:
            pass

    def _move_aside(self) -> tuple[Path | None, str]:
        """Move the store file to a fresh ``.corrupt-<t>[-n]`` name; (new path, "") or (None, reason)."""
        stamp = int(time.time())
        err = "no free name"
        for n in range(1000):
            aside = self.path.with_name(f"{self.path.name}.corrupt-{stamp}" + (f"-{n}" if n else ""))
            try:
                os.link(self.path, aside)  # fails if the name exists: never overwrites an earlier copy
            except FileExistsError:
                continue
            except OSError as e:  # no hard links here (e.g. FAT): fall back to check-then-rename
                if aside.exists():
                    continue
                try:
                    os.replace(self.path, aside)
                    return aside, ""
                except OSError as e2:
                    return None, f"{e}; {e2}"
            try:
                os.unlink(self.path)
            except OSError as e:
                try:
                    os.unlink(aside)
                except OSError:
                    pass
                return None, str(e)
            return aside, ""
        return None, err

    def load(self) -> tuple[tuple[MissionItem, ...], Home | None, str | None]:
        """(items, home, problem): problem names why a present file was discarded."""
        if self.path is None:
            return (), None, None
        self._remove_stale_temp_files()
        try:
            if not self.path.exists():
                return (), None, None
            raw = self.path.read_bytes()
        except OSError as e:
            return (), None, f"stored mission {self.path} unreadable ({e}); starting with no mission"
        try:
            items, home = _parse(raw.decode("utf-8"))
            return items, home, None
        except (ValueError, TypeError, KeyError, RecursionError) as e:  # MissionError is a ValueError
            why = str(e) or type(e).__name__
        aside, err = self._move_aside()
        if aside is None:
            return (), None, (f"stored mission {self.path} unreadable ({why}); it could not be moved aside ({err}) "
                              "and will be replaced by the next upload")
        return (), None, f"stored mission {self.path} unreadable ({why}); moved to {aside.name}"

    def save(self, items, home: Home | None) -> None:
        """Write atomically; raise StoreError (and leave no temp file) on any failure."""
        if self.path is None:
            return
        tmp = None
        try:
            data = {"version": 1,
                    "home": None if home is None else {"lat": home.lat, "lon": home.lon, "alt": home.alt},
                    "items": [{f: _encode(getattr(i, f)) for f in _FIELDS} for i in items]}
            text = json.dumps(data, allow_nan=False)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=self._tmp_prefix, dir=self.path.parent)
            with open(fd, "w", encoding="utf-8") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
            tmp = None
            dfd = os.open(self.path.parent, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
        except Exception as e:  # OSError, and TypeError/ValueError from items that cannot be written
            raise StoreError(f"could not store the mission in {self.path}: {e}") from e
        finally:
            if tmp is not None:
                try:
                    os.unlink(tmp)
                except OSError:
                    pass
