"""The ``[zenoh]`` section of the service configuration: defaults and validation.

Keys (``ZENOH_DEFAULTS``):

backend            "sitl" (in-process, Zenoh unused), "zenoh" (a vehicle's actuator interface:
                   ZenohActuatorBackend) or "zenoh-sim" (the simulator process in lockstep:
                   ZenohSimBackend)
telemetry_enabled  publish tel/* and serve srv/state (any backend)
prefix             "<fleet>/<vehicle>" (no leading slash)
mode               "peer" | "client" | "router" (on a vehicle: one router, every process a client)
listen, connect    this process's endpoints, comma-separated ("" = none)
sim_listen, sim_connect   the simulator process's endpoints (it listens by default)
multicast_scouting, gossip_scouting   off by default (loopback only, no UDP sockets)
user, password     usrpwd identity for a router with access control ("" = none)
root_ca            CA certificate for TLS links (tls/... endpoints; "" = none)
connect_retry_ms   reconnect period (a restarted peer is found within it)
express            hot-path publishers send at once (true); false batches (benchmark comparison only)
state_timeout      s without a valid nav_state (or without the actuators' liveliness token)
                   before the state is invalid: the service zeroes thrust (failsafe)
max_age            s: a nav_state older than this on arrival is rejected ("stale")
require_actuators  the actuator side's token alive/actuators must be present for a valid state
lockstep_timeout   s the lockstep client waits for the simulator's next step before it fails
sim_watchdog       s without a command before the simulator (as a thruster driver) zeroes thrust
sim_rt_step        s between real-time simulator steps
[zenoh.telemetry]  rate of each stream in Hz (0 = off): odom, wrench, controller, mission
"""

from __future__ import annotations

import copy
import math

from .keys import validate_prefix

__all__ = ["ZENOH_DEFAULTS", "validate", "merged", "endpoints"]

ZENOH_DEFAULTS: dict = {
    "backend": "sitl",
    "telemetry_enabled": False,
    "prefix": "fleet/auv1",
    "mode": "peer",
    "listen": "",
    "connect": "tcp/127.0.0.1:7447",
    "sim_listen": "tcp/127.0.0.1:7447",
    "sim_connect": "",
    "multicast_scouting": False,
    "gossip_scouting": False,
    "user": "",
    "password": "",
    "root_ca": "",
    "connect_retry_ms": 200,
    "express": True,
    "state_timeout": 0.5,
    "max_age": 0.25,
    "require_actuators": True,
    "lockstep_timeout": 2.0,
    "sim_watchdog": 0.3,
    "sim_rt_step": 0.01,
    "telemetry": {"odom": 10.0, "wrench": 10.0, "controller": 5.0, "mission": 1.0},
}

BACKENDS = ("sitl", "zenoh", "zenoh-sim")
MODES = ("peer", "client", "router")
_PROTOCOLS = ("tcp", "tls", "udp", "quic", "unixsock-stream", "ws")


def endpoints(text: str) -> list[str]:
    """'tcp/127.0.0.1:7447, tls/host:7448' -> the list ('' -> [])."""
    return [e.strip() for e in text.split(",") if e.strip()]


def merged(section: dict | None) -> dict:
    """ZENOH_DEFAULTS with ``section`` laid over it (unknown keys are errors), validated."""
    out = copy.deepcopy(ZENOH_DEFAULTS)
    for k, v in (section or {}).items():
        if k not in out:
            raise ValueError(f"unknown configuration key 'zenoh.{k}'")
        if k == "telemetry":
            if not isinstance(v, dict):
                raise ValueError("zenoh.telemetry must be a table")
            for tk in v:
                if tk not in out["telemetry"]:
                    raise ValueError(f"unknown configuration key 'zenoh.telemetry.{tk}'")
            out["telemetry"].update(v)
        else:
            out[k] = v
    validate(out)
    return out


def validate(section: dict) -> None:
    """Raise ValueError naming the key (``zenoh.<key>``) for the first bad value."""
    s = section

    def err(key, msg):
        raise ValueError(f"zenoh.{key} {msg}, got {s.get(key)!r}" if "." not in key else f"zenoh.{key} {msg}")

    for k, d in ZENOH_DEFAULTS.items():
        if k not in s:
            continue
        v = s[k]
        if isinstance(d, bool):
            if not isinstance(v, bool):
                err(k, "must be true or false")
        elif isinstance(d, (int, float)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                err(k, "must be a finite number")
        elif isinstance(d, str) and not isinstance(v, str):
            err(k, "must be a string")
    if s.get("backend", "sitl") not in BACKENDS:
        err("backend", f"must be one of {', '.join(BACKENDS)}")
    if s.get("mode", "peer") not in MODES:
        err("mode", f"must be one of {', '.join(MODES)}")
    if "prefix" in s:
        try:
            validate_prefix(s["prefix"])
        except ValueError as e:
            err("prefix", f"is invalid ({e})")
    for k in ("listen", "connect", "sim_listen", "sim_connect"):
        for e in endpoints(s.get(k, "")):
            proto, sep, addr = e.partition("/")
            if not sep or proto not in _PROTOCOLS or not addr:
                err(k, f"must be comma-separated endpoints like tcp/127.0.0.1:7447 (bad {e!r})")
    for k in ("state_timeout", "max_age", "lockstep_timeout", "sim_watchdog", "sim_rt_step"):
        if k in s and not s[k] > 0:
            err(k, "must be > 0")
    if "connect_retry_ms" in s and not (isinstance(s["connect_retry_ms"], int) and 10 <= s["connect_retry_ms"] <= 60000):
        err("connect_retry_ms", "must be an integer in 10..60000")
    if bool(s.get("user")) != bool(s.get("password")):
        err("user", "and zenoh.password must be given together")
    tel = s.get("telemetry", {})
    if not isinstance(tel, dict):
        raise ValueError("zenoh.telemetry must be a table")
    for k, v in tel.items():
        if k not in ZENOH_DEFAULTS["telemetry"]:
            raise ValueError(f"unknown configuration key 'zenoh.telemetry.{k}'")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (v >= 0 and math.isfinite(v)):
            raise ValueError(f"zenoh.telemetry.{k} must be a rate in Hz >= 0, got {v!r}")
