"""Open a Zenoh session from the ``[zenoh]`` configuration section.

Loopback by default: the simulator listens on ``tcp/127.0.0.1:7447``, the service connects
to it, multicast and gossip scouting off (no UDP sockets, nothing leaves the machine).
On a vehicle: ``mode = "client"``, ``connect`` = the vehicle router, and a ``user`` /
``password`` identity the router's access-control list knows (deploy/zenoh/).

Lifecycle: close every session explicitly (``session.close()`` or ``with``): a live
callback subscriber otherwise keeps the interpreter from exiting. Never fork after
``zenoh.open`` (the child hangs): start other processes with the spawn method.
"""

from __future__ import annotations

import json

from .config import endpoints, merged

__all__ = ["zenoh_config", "open_session", "release"]


def zenoh_config(section: dict | None = None, role: str = "service"):
    """A ``zenoh.Config`` for this process. role "service" uses listen/connect, "sim" uses
    sim_listen/sim_connect."""
    import zenoh

    s = merged(section)
    listen = endpoints(s["sim_listen" if role == "sim" else "listen"])
    connect = endpoints(s["sim_connect" if role == "sim" else "connect"])
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(s["mode"]))
    c.insert_json5("scouting/multicast/enabled", json.dumps(bool(s["multicast_scouting"])))
    c.insert_json5("scouting/gossip/enabled", json.dumps(bool(s["gossip_scouting"])))
    c.insert_json5("listen/endpoints", json.dumps(listen))
    c.insert_json5("connect/endpoints", json.dumps(connect))
    r = int(s["connect_retry_ms"])
    c.insert_json5("connect/retry", json.dumps({"period_init_ms": r, "period_max_ms": r, "period_increase_factor": 1.0}))
    if s["mode"] == "client":
        c.insert_json5("connect/timeout_ms", json.dumps(max(1000, 5 * r)))
    else:
        # a peer opens at once whether its peer is up or not and keeps retrying in the background
        # (connect/timeout_ms = 0 would stop the retries: measured on 1.10.2)
        c.insert_json5("connect/exit_on_failure", "false")
        c.insert_json5("scouting/delay", "0")  # open returns at once (else ~0.5 s when the peer is absent)
    if s["user"]:
        c.insert_json5("transport/auth/usrpwd/user", json.dumps(s["user"]))
        c.insert_json5("transport/auth/usrpwd/password", json.dumps(s["password"]))
    if s["root_ca"]:
        c.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(s["root_ca"]))
    return c


def open_session(section: dict | None = None, role: str = "service"):
    """``zenoh.open`` with ``zenoh_config(section, role)``; the caller closes it."""
    import zenoh

    return zenoh.open(zenoh_config(section, role))


def release(owner, names, session=None) -> None:
    """Undeclare ``owner``'s Zenoh entities named in ``names`` (those it has), then close ``session`` if
    given (the owner opened it). Never raises: used on the way out."""
    for name in names:
        obj = getattr(owner, name, None)
        if obj is not None:
            try:
                obj.undeclare()
            except Exception:
                pass
    if session is not None:
        session.close()
