"""A tiny sd_notify client (no dependency): READY=1, WATCHDOG=1, STOPPING=1, STATUS=...

systemd passes ``NOTIFY_SOCKET`` (a filesystem path, or ``@name`` for the
abstract namespace) and, with ``WatchdogSec=``, ``WATCHDOG_USEC`` (and
``WATCHDOG_PID``). Call ``ping()`` from the control loop on every tick: it sends
WATCHDOG=1 at most every half watchdog period, so a stalled loop stops
notifying and systemd restarts the service. Without ``NOTIFY_SOCKET`` (not under
systemd) every call does nothing.
"""

from __future__ import annotations

import os
import socket
import time

__all__ = ["Watchdog"]


class Watchdog:
    def __init__(self, env=None, clock=time.monotonic):
        env = os.environ if env is None else env
        self.clock = clock
        addr = env.get("NOTIFY_SOCKET", "")
        self.address = "\0" + addr[1:] if addr.startswith("@") else addr
        usec = env.get("WATCHDOG_USEC", "")
        pid = env.get("WATCHDOG_PID", "")
        self.interval = None
        if usec.isdigit() and int(usec) > 0 and (not pid or pid == str(os.getpid())):
            self.interval = int(usec) / 2e6  # notify at twice the rate systemd requires
        self.sock = None
        if self.address:
            self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
            self.sock.setblocking(False)
        self._last = None
        self.sent = 0

    @property
    def enabled(self) -> bool:
        return self.sock is not None

    def notify(self, *lines: str) -> bool:
        if self.sock is None:
            return False
        try:
            self.sock.sendto("\n".join(lines).encode(), self.address)
        except OSError:
            return False
        self.sent += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        return self.notify("READY=1", *([f"STATUS={status}"] if status else []))

    def ping(self) -> bool:
        """WATCHDOG=1 if half a watchdog period has passed since the last one (call it every control tick)."""
        if self.sock is None or self.interval is None:
            return False
        now = self.clock()
        if self._last is not None and now - self._last < self.interval:
            return False
        self._last = now
        return self.notify("WATCHDOG=1")

    def status(self, text: str) -> bool:
        return self.notify(f"STATUS={text}")

    def stopping(self) -> bool:
        return self.notify("STOPPING=1")

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None
