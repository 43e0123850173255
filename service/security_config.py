"""Configuration keys of signing, admission and telemetry logs (merged into service/config.py's DEFAULTS).

[mavlink]   signing ("off" | "accept" | "require"), signing_key (path of the 32-byte
            key: raw, base64 or hex; mode 0600 or the service refuses to start;
            $VARS expanded, e.g. "$CREDENTIALS_DIRECTORY/signing.key"),
            signing_state (path of the persisted timestamps, relative paths in the
            working directory), signing_link_id (0..255, the link id we sign with),
            signing_save_s (seconds between timestamp writes, 1..60),
            allow_unsigned_reads (with "require": serve reads - heartbeat
            registration, downloads, parameter reads - to unsigned stations),
            tlog_max_mb (start a new .tlog beyond this size; 0 = no limit),
            tlog_keep (rotated .tlog files kept; 0 = all)
[security]  allow_sysids (ground-station system ids that may write; [] = any but 0),
            allow_sources (CIDR networks that may write; [] = any), write_lock_s
            (one writing station at a time; the lock lapses this long after the
            holder's last packet; 0 = no lock), stop_bypasses_lock (any allowed
            station may HOLD/disarm/pause while another holds the lock),
            rate_limits.<kind> = [count, seconds] per source host for
            mission_download, param_list, request_message, statustext, deny_reply
"""

from __future__ import annotations

import ipaddress

__all__ = ["SECURITY_DEFAULTS", "VARIABLE_LISTS", "validate"]

SECURITY_DEFAULTS: dict = {
    "mavlink": {"signing": "off", "signing_key": "", "signing_state": "auvmission-signing.json", "signing_link_id": 0,
                "signing_save_s": 5.0, "allow_unsigned_reads": False, "tlog_max_mb": 0.0, "tlog_keep": 0},
    "security": {"allow_sysids": [], "allow_sources": [], "write_lock_s": 10.0, "stop_bypasses_lock": True,
                 "rate_limits": {"mission_download": [3, 10.0], "param_list": [2, 10.0], "request_message": [20, 10.0],
                                 "statustext": [10, 10.0], "deny_reply": [10, 1.0]}},
}

# lists whose length is free (service/config.py's _check compares list lengths with the default: skip these)
VARIABLE_LISTS = frozenset({"security.allow_sysids", "security.allow_sources"})


def validate(cfg: dict, error=ValueError) -> None:
    """Check the keys above in a merged configuration; raises ``error`` naming the key."""
    m, s = cfg["mavlink"], cfg["security"]
    if m["signing"] not in ("off", "accept", "require"):
        raise error(f"mavlink.signing must be \"off\", \"accept\" or \"require\", got {m['signing']!r}")
    if m["signing"] != "off" and not m["signing_key"]:
        raise error(f"mavlink.signing = {m['signing']!r} needs mavlink.signing_key (make one: auvmission keygen --out FILE)")
    if m["signing"] != "off" and not m["signing_state"]:
        raise error("mavlink.signing_state must name a file when signing is on (timestamps survive restarts)")
    if not (isinstance(m["signing_link_id"], int) and 0 <= m["signing_link_id"] <= 255):
        raise error("mavlink.signing_link_id must be 0..255")
    if not 1.0 <= m["signing_save_s"] <= 60.0:
        raise error("mavlink.signing_save_s must be 1..60 s (the spec asks for at least once a minute)")
    if m["tlog_max_mb"] < 0 or m["tlog_keep"] < 0:
        raise error("mavlink.tlog_max_mb and mavlink.tlog_keep must be >= 0")
    ids = s["allow_sysids"]
    if not isinstance(ids, list) or not all(isinstance(i, int) and not isinstance(i, bool) and 1 <= i <= 255
                                            for i in ids):
        raise error(f"security.allow_sysids must be a list of system ids 1..255, got {ids!r}")
    src = s["allow_sources"]
    if not isinstance(src, list) or not all(isinstance(x, str) for x in src):
        raise error(f"security.allow_sources must be a list of CIDR strings, got {src!r}")
    for x in src:
        try:
            ipaddress.ip_network(x, strict=False)
        except ValueError as e:
            raise error(f"security.allow_sources: {x!r} is not an address or CIDR network ({e})") from None
    if s["write_lock_s"] < 0:
        raise error("security.write_lock_s must be >= 0 (0 = no write lock)")
    for k, v in s["rate_limits"].items():
        if not (isinstance(v, list) and len(v) == 2 and v[0] >= 0 and v[1] > 0):
            raise error(f"security.rate_limits.{k} must be [count >= 0, seconds > 0], got {v!r}")
