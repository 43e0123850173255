"""Mission persistence: one JSON file, written atomically (temp file, fsync, rename).

A crash at any point leaves either the old or the new file, never a mix. A file
that cannot be read is moved aside (``.corrupt-<time>``) and reported; the
service starts with no mission rather than refusing to start.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, fields
from pathlib import Path

from .geodesy import Home
from .mission import MissionItem, validate_item

__all__ = ["MissionStore", "StoreError"]

_FIELDS = [f.name for f in fields(MissionItem)]


class StoreError(RuntimeError):
    pass


class MissionStore:
    def __init__(self, path: str | os.PathLike | None):
        self.path = Path(path) if path else None

    def load(self) -> tuple[tuple[MissionItem, ...], Home | None, str | None]:
        """(items, home, problem): problem names why a present file was discarded."""
        if self.path is None or not self.path.exists():
            return (), None, None
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            if data.get("version") != 1:
                raise ValueError(f"unknown store version {data.get('version')!r}")
            items = tuple(validate_item(MissionItem(**{k: d[k] for k in _FIELDS})) for d in data["items"])
            if [i.seq for i in items] != list(range(len(items))):
                raise ValueError("item sequence numbers are not 0..n-1")
            h = data.get("home")
            home = Home(h["lat"], h["lon"], h["alt"]) if h else None
            return items, home, None
        except (OSError, ValueError, KeyError, TypeError) as e:
            aside = self.path.with_name(self.path.name + f".corrupt-{int(time.time())}")
            try:
                os.replace(self.path, aside)
            except OSError:
                pass
            return (), None, f"stored mission {self.path} unreadable ({e}); moved to {aside.name}"

    def save(self, items, home: Home | None) -> None:
        if self.path is None:
            return
        data = {"version": 1, "home": None if home is None else {"lat": home.lat, "lon": home.lon, "alt": home.alt},
                "items": [asdict(i) for i in items]}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        try:
            with open(tmp, "w", encoding="utf-8") as f:
                json.dump(data, f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
            dfd = os.open(self.path.parent, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
        except OSError as e:
            try:
                tmp.unlink()
            except OSError:
                pass
            raise StoreError(f"could not store the mission in {self.path}: {e}") from e
