"""Service configuration: one TOML file, documented defaults, every key overridable.

Sections and keys (defaults in ``DEFAULTS``):

[mavlink]   listen ("udpin" address the vehicle binds, default 0.0.0.0:14550 for
            serve, 127.0.0.1:14550 for sitl), sysid, compid, max_items,
            local_int_scale (x/y scale of MAV_FRAME_LOCAL_NED in MISSION_ITEM_INT),
            tlog (path of a telemetry log, "" = none), home_item ("auto": item 0 in
            MAV_FRAME_GLOBAL in front of relative-frame items is ArduPilot's home item,
            stored but never flown; "yes" / "no" force it), max_peers (ground stations
            served telemetry at once; the stalest is dropped for a new one)
[telemetry] rate of each stream in Hz (0 = off)
[control]   rate_hz (default: the sampled-data check's admissible default, 50),
            window (way-points per planning window), planner ("bspline"|"quintic"),
            speed (the surge speed held, m/s; u0* = speed exp(u3* delta); "auto": the
            preset's cruise_speed, else the dissertation's 0.6344), delta (m; "auto": 0.22
            x speed / 0.6344, the dissertation's look-ahead time), k1, c_u, k2 (the section 7.1.2 set by default),
            k3 ("auto": the dissertation's 580 on every axis, lowered where the
            sampled-data check requires it at rate_hz; or 3 explicit gains, which
            the service refuses to run if the check rejects them),
            disturbance_bound (N, N m per DOF, for the projection)
[mission]   turn_radius ("auto": derived from the preset at control.speed and sized for
            design_current (m/s, the strongest current expected), or metres),
            max_climb_deg (flight-path angle limit), spacing (m between shaped samples),
            acceptance_radius (m, for items with param2 = 0), max_first_distance (m; a
            mission whose first way-point is farther is refused at start), reacquire_max
            (path re-acquisitions per way-point before a fault holds the vehicle)
[navigation] profile (SITL: what the simulated navigation system delivers: "ideal" = the
            exact state every tick, "dvl-ins", "surface-gnss", "degraded"; see
            vehicle_sim/navigation.py), seed, estimator ("auto": "exact" for ideal, else
            "predictor"; or "exact" | "hold" | "predictor")
[vehicle]   preset (vehicle_sim preset name or TOML path)
[home]      lat, lon, alt (origin of the local NED frame)
[sitl]      speedup (1 = real time, N, or 0 = as fast as possible), integrator,
            plant_step, seed (reserved: the SITL has no random component yet, so a
            run is deterministic as it is), disturbance ("none" | "u-on"),
            current (NED m/s), start (x, y, z, psi of the vehicle in local NED)
[store]     path of the persisted mission ("" = keep in memory only)
[mavlink] signing keys and [security] (who may command, rate limits): security_config.py
[zenoh]     backend ("sitl" | "zenoh" | "zenoh-sim"), session and key space: zenoh/config.py
[log]       level

A key given on the command line as ``--set section.key=value`` (TOML value
syntax) overrides the file. Unknown keys and wrong types are errors that name
the key.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

from .security_config import SECURITY_DEFAULTS, VARIABLE_LISTS
from .security_config import validate as validate_security
from .zenoh.config import ZENOH_DEFAULTS
from .zenoh.config import validate as validate_zenoh

__all__ = ["DEFAULTS", "ConfigError", "load_config", "parse_override"]

DEFAULTS: dict = {
    "mavlink": {"listen": "0.0.0.0:14550", "sysid": 1, "compid": 1, "max_items": 1000, "local_int_scale": 1e4,
                "tlog": "", "home_item": "auto", "max_peers": 16},
    "telemetry": {"heartbeat": 1.0, "sys_status": 1.0, "attitude": 10.0, "local_position_ned": 5.0,
                  "global_position_int": 5.0, "vfr_hud": 2.0, "nav_controller_output": 2.0, "mission_current": 1.0,
                  "servo_output_raw": 5.0, "named_value_float": 2.0},
    "control": {"rate_hz": 50.0, "window": 7, "planner": "bspline", "speed": "auto", "delta": "auto", "k1": 0.1,
                "c_u": 1.0, "k2": [0.1, 0.1, 0.1], "k3": "auto",
                "disturbance_bound": [1.0, 1.0, 2.0, 0.0, 0.0, 1.0]},
    "mission": {"turn_radius": "auto", "design_current": 0.3, "max_climb_deg": 25.0, "spacing": 3.0, "acceptance_radius": 2.0,
                "max_first_distance": 1000.0, "reacquire_max": 3},
    "navigation": {"profile": "ideal", "seed": 0, "estimator": "auto"},
    "vehicle": {"preset": "torpedo-2.3m"},
    "home": {"lat": 47.3977, "lon": 8.5456, "alt": 0.0},
    "sitl": {"speedup": 1.0, "integrator": "rk4", "plant_step": 0.005, "seed": 0, "disturbance": "none",
             "current": [0.0, 0.0, 0.0], "start": [-2.0, 50.0, 0.4, 0.0]},
    "store": {"path": "auvmission-mission.json"},
    "log": {"level": "info"},
}


for _sec, _keys in SECURITY_DEFAULTS.items():  # signing, admission and tlog keys (security_config.py)
    DEFAULTS.setdefault(_sec, {}).update(copy.deepcopy(_keys))
DEFAULTS["zenoh"] = copy.deepcopy(ZENOH_DEFAULTS)  # backends over Zenoh (zenoh/config.py)


class ConfigError(ValueError):
    pass


def _check(base: dict, new: dict, where: str) -> None:
    for k, v in new.items():
        key = f"{where}.{k}" if where else k
        if key in VARIABLE_LISTS:
            if k not in base:
                raise ConfigError(f"unknown configuration key {key!r}")
            continue  # free-length lists: validated by security_config.validate
        if k not in base:
            raise ConfigError(f"unknown configuration key {key!r}")
        b = base[k]
        if key == "control.k3":
            if not (v == "auto" or (isinstance(v, list) and len(v) == 3 and all(isinstance(x, (int, float)) and x > 0
                                                                               for x in v))):
                raise ConfigError(f"{key} must be \"auto\" or a list of 3 positive numbers, got {v!r}")
            continue
        if key in ("control.speed", "control.delta"):
            if not (v == "auto" or (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0)):
                raise ConfigError(f"{key} must be \"auto\" or a positive number, got {v!r}")
            continue
        if key == "mission.turn_radius":
            if not (v == "auto" or (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0)):
                raise ConfigError(f"{key} must be \"auto\" or a positive number of metres, got {v!r}")
            continue
        if isinstance(b, dict):
            if not isinstance(v, dict):
                raise ConfigError(f"{key} must be a table")
            _check(b, v, key)
        elif isinstance(b, bool) or isinstance(v, bool):
            if type(b) is not type(v):
                raise ConfigError(f"{key} must be {type(b).__name__}, got {v!r}")
        elif isinstance(b, (int, float)) and not isinstance(b, bool):
            if not isinstance(v, (int, float)):
                raise ConfigError(f"{key} must be a number, got {v!r}")
            if isinstance(b, int) and not isinstance(b, bool) and isinstance(v, float):
                if not v.is_integer():
                    raise ConfigError(f"{key} must be an integer, got {v!r}")
                new[k] = int(v)  # 7.0 -> 7: the key is an integer
        elif isinstance(b, list):
            if not isinstance(v, list) or len(v) != len(b) or not all(isinstance(x, (int, float)) for x in v):
                raise ConfigError(f"{key} must be a list of {len(b)} numbers, got {v!r}")
        elif isinstance(b, str) and not isinstance(v, str):
            raise ConfigError(f"{key} must be a string, got {v!r}")


def _merge(base: dict, new: dict) -> None:
    for k, v in new.items():
        if isinstance(v, dict):
            _merge(base[k], v)
        else:
            base[k] = v


def parse_override(text: str) -> dict:
    """'section.key=value' (TOML value) -> nested dict."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise ConfigError(f"override must look like section.key=value, got {text!r}")
    path, value = text.split("=", 1)
    try:
        v = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        v = value  # bare strings
    out: dict = {}
    cur = out
    parts = path.strip().split(".")
    for p in parts[:-1]:
        cur = cur.setdefault(p, {})
    cur[parts[-1]] = v
    return out


def load_config(path: str | None = None, overrides=(), base: dict | None = None) -> dict:
    cfg = copy.deepcopy(base or DEFAULTS)
    if path:
        try:
            data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except OSError as e:
            raise ConfigError(f"cannot read config {path}: {e}") from None
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"config {path}: invalid TOML: {e}") from None
        _check(DEFAULTS, data, "")
        _merge(cfg, data)
    for o in overrides:
        d = parse_override(o) if isinstance(o, str) else o
        _check(DEFAULTS, d, "")
        _merge(cfg, d)
    _validate(cfg)
    return cfg


def _validate(c: dict) -> None:
    def pos(key, v):
        if not v > 0:
            raise ConfigError(f"{key} must be > 0, got {v}")

    pos("control.rate_hz", c["control"]["rate_hz"])
    pos("sitl.plant_step", c["sitl"]["plant_step"])
    if c["control"]["window"] < 4:
        raise ConfigError(f"control.window must be >= 4, got {c['control']['window']}")
    if c["control"]["planner"] not in ("bspline", "quintic"):
        raise ConfigError("control.planner must be 'bspline' or 'quintic'")
    m = c["mission"]
    if not 0 < m["max_climb_deg"] < 90:
        raise ConfigError(f"mission.max_climb_deg must be in (0, 90), got {m['max_climb_deg']}")
    for key in ("spacing", "max_first_distance"):
        pos(f"mission.{key}", m[key])
    if not (m["acceptance_radius"] >= 0 and m["reacquire_max"] >= 0 and 0 <= m["design_current"] < 5):
        raise ConfigError("mission.acceptance_radius, reacquire_max must be >= 0, design_current in [0, 5) m/s")
    from ..vehicle_sim.navigation import profile_names

    nv = c["navigation"]
    if nv["profile"] not in profile_names():
        raise ConfigError(f"navigation.profile must be one of {', '.join(profile_names())}, got {nv['profile']!r}")
    if nv["estimator"] not in ("auto", "exact", "hold", "predictor"):
        raise ConfigError("navigation.estimator must be 'auto', 'exact', 'hold' or 'predictor'")
    if nv["estimator"] == "exact" and nv["profile"] != "ideal":
        raise ConfigError("navigation.estimator 'exact' needs navigation.profile 'ideal' (a sample every tick)")
    if c["mavlink"]["home_item"] not in ("auto", "yes", "no"):
        raise ConfigError("mavlink.home_item must be 'auto', 'yes' or 'no'")
    if c["sitl"]["speedup"] < 0:
        raise ConfigError("sitl.speedup must be >= 0 (0 = as fast as possible)")
    if c["sitl"]["disturbance"] not in ("none", "u-on"):
        raise ConfigError("sitl.disturbance must be 'none' or 'u-on'")
    for k, v in c["telemetry"].items():
        if v < 0:
            raise ConfigError(f"telemetry.{k} must be >= 0")
    mv = c["mavlink"]
    if not 0 <= mv["compid"] <= 255:
        raise ConfigError("mavlink.compid must be 0..255")
    if not mv["local_int_scale"] > 0:
        raise ConfigError(f"mavlink.local_int_scale must be > 0, got {mv['local_int_scale']}")
    if not 1 <= mv["max_items"] <= 65535:
        raise ConfigError("mavlink.max_items must be 1..65535")
    h = c["home"]
    if not (-90.0 <= h["lat"] <= 90.0 and -180.0 <= h["lon"] <= 180.0):
        raise ConfigError(f"home.lat / home.lon out of range: {h['lat']}, {h['lon']}")
    for key in ("k1", "c_u"):
        if not c["control"][key] >= 0:
            raise ConfigError(f"control.{key} must be >= 0, got {c['control'][key]}")
    if not all(k >= 0 for k in c["control"]["k2"]) or not all(b >= 0 for b in c["control"]["disturbance_bound"]):
        raise ConfigError("control.k2 and control.disturbance_bound must be >= 0")
    if not 1 <= c["mavlink"]["max_peers"] <= 1024:
        raise ConfigError("mavlink.max_peers must be 1..1024")
    if not 1 <= c["mavlink"]["sysid"] <= 255:
        raise ConfigError("mavlink.sysid must be 1..255")
    host, _, port = c["mavlink"]["listen"].rpartition(":")
    if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ConfigError(f"mavlink.listen must be HOST:PORT, got {c['mavlink']['listen']!r}")
    validate_security(c, ConfigError)
    try:
        validate_zenoh(c["zenoh"])
    except ValueError as e:
        raise ConfigError(str(e)) from None
