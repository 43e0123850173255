"""Structured logs: one line per event, ``time level event key=value ...``."""

from __future__ import annotations

import logging
import sys

__all__ = ["setup", "event"]

_log = logging.getLogger("auvmission")


class _Formatter(logging.Formatter):
    def format(self, record):
        fields = getattr(record, "fields", {})
        kv = " ".join(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in fields.items())
        return f"{self.formatTime(record, '%Y-%m-%dT%H:%M:%S')} {record.levelname.lower()} {record.getMessage()} {kv}".rstrip()


def setup(level: str = "info", stream=None) -> None:
    h = logging.StreamHandler(stream or sys.stderr)
    h.setFormatter(_Formatter())
    _log.handlers[:] = [h]
    _log.setLevel(level.upper())
    _log.propagate = False


def event(name: str, level: int = logging.INFO, **fields) -> None:
    _log.log(level, name, extra={"fields": fields})
