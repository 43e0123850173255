"""The MAVLink link: a UDP socket, one parser per remote address, optional .tlog.

Thin I/O layer around the sans-I/O protocol: ``receive()`` returns every
message that arrived (garbage and truncated frames are counted and skipped:
the parser is robust and per peer), ``send(msg, peer)`` packs with the
vehicle's system/component id. The telemetry log uses the standard .tlog
format (each packet prefixed by its 64-bit big-endian microsecond UNIX time),
which MAVProxy, QGroundControl and pymavlink's mavlogdump read.
"""

from __future__ import annotations

import socket
import struct
import time
from collections import OrderedDict

from pymavlink.dialects.v20 import common as mav

__all__ = ["UdpLink", "TlogWriter"]

MAX_PEERS = 64


class TlogWriter:
    def __init__(self, path):
        self.f = open(path, "ab", buffering=0)

    def write(self, data: bytes) -> None:
        self.f.write(struct.pack(">Q", int(time.time() * 1e6)) + data)

    def close(self) -> None:
        self.f.close()


class UdpLink:
    def __init__(self, listen: str, sysid: int, compid: int, tlog: str | None = None):
        host, _, port = listen.rpartition(":")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, int(port)))
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._parsers: OrderedDict = OrderedDict()
        self.tlog = TlogWriter(tlog) if tlog else None
        self.rx = self.tx = self.bad = 0

    def fileno(self) -> int:
        return self.sock.fileno()

    def _parser(self, peer):
        p = self._parsers.get(peer)
        if p is None:
            p = mav.MAVLink(None)
            p.robust_parsing = True
            self._parsers[peer] = p
            if len(self._parsers) > MAX_PEERS:
                self._parsers.popitem(last=False)
        else:
            self._parsers.move_to_end(peer)
        return p

    def receive(self, limit: int = 256) -> list:
        out = []
        for _ in range(limit):
            try:
                data, peer = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.bad += 1
                break
            if self.tlog:
                self.tlog.write(data)
            try:
                msgs = self._parser(peer).parse_buffer(data) or []
            except Exception:  # pymavlink raises on some malformed frames even when robust
                self.bad += 1
                self._parsers.pop(peer, None)
                continue
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    self.bad += 1
                else:
                    self.rx += 1
                    out.append((m, peer))
        return out

    def send(self, msg, peer) -> None:
        data = msg.pack(self.enc)
        try:
            self.sock.sendto(data, peer)
            self.tx += 1
        except OSError:
            self.bad += 1
        if self.tlog:
            self.tlog.write(data)

    def send_many(self, msg, peers) -> None:
        """One message to several stations, packed once."""
        data = msg.pack(self.enc)
        for peer in peers:
            try:
                self.sock.sendto(data, peer)
                self.tx += 1
            except OSError:
                self.bad += 1
        if self.tlog:
            self.tlog.write(data)

    def close(self) -> None:
        self.sock.close()
        if self.tlog:
            self.tlog.close()
