#!/usr/bin/env python3
"""Write the vehicle router's Zenoh configuration (vehicle-router.json5) for a key prefix.

    python deploy/zenoh/make_router_config.py [--prefix fleet/auv1] [--sim] > vehicle-router.json5

One router on the vehicle; every local process is a client of it (peer links would bypass
its access control). Default permission deny; each identity (usrpwd user name) gets exactly
the message kinds it needs, per flow as the router sees them (ingress: from that client,
egress: to it):

  publisher of K   ingress put K,                 egress declare_subscriber K
  subscriber of K  ingress declare_subscriber K,  egress put K
  token holder     ingress liveliness_token K
  token watcher    ingress declare_liveliness_subscriber + liveliness_query K,
                   egress liveliness_token + reply K
  queryable        ingress declare_queryable + reply K, egress query K
  querier          ingress query K,  egress declare_queryable + reply K

--sim adds the "sim" identity (the simulator process stands in for the navigation system and
the thruster driver); a vehicle's router has no such identity.
"""

from __future__ import annotations

import argparse
import json

ROLES = {
    "publish": [("put", "ingress"), ("declare_subscriber", "egress")],
    "subscribe": [("declare_subscriber", "ingress"), ("put", "egress")],
    "token": [("liveliness_token", "ingress")],
    "watch": [("declare_liveliness_subscriber", "ingress"), ("liveliness_query", "ingress"),
              ("liveliness_token", "egress"), ("reply", "egress")],
    "serve": [("declare_queryable", "ingress"), ("reply", "ingress"), ("query", "egress")],
    "query": [("query", "ingress"), ("declare_queryable", "egress"), ("reply", "egress")],
}


def identities(sim: bool) -> dict:
    ids = {
        # the mission service: the only identity that may put actuator_cmd
        "mission": [("publish", "ctl/actuator_cmd"), ("subscribe", "ctl/nav_state"), ("subscribe", "sim/clock"),
                    ("publish", "tel/**"), ("serve", "srv/state"), ("token", "alive/mission"),
                    ("watch", "alive/**")],
        # the thruster / fin driver: the only identity that may subscribe to actuator_cmd
        "actuators": [("subscribe", "ctl/actuator_cmd"), ("token", "alive/actuators"), ("watch", "alive/mission")],
        # the navigation system (INS/DVL driver)
        "nav": [("publish", "ctl/nav_state")],
        # shore, through the TLS listener: telemetry, liveliness and the state query, nothing else
        "shore": [("subscribe", "tel/**"), ("watch", "alive/**"), ("query", "srv/state")],
    }
    if sim:
        ids["sim"] = [("subscribe", "ctl/actuator_cmd"), ("publish", "ctl/nav_state"), ("publish", "sim/clock"),
                      ("token", "alive/sim"), ("token", "alive/actuators"), ("watch", "alive/mission")]
    return ids


def access_control(prefix: str, sim: bool = False) -> dict:
    rules, subjects, policies = [], [], []
    for user, grants in identities(sim).items():
        subjects.append({"id": user, "usernames": [user]})
        ids = []
        for n, (role, key) in enumerate(grants):
            by_flow: dict = {}
            for msg, flow in ROLES[role]:
                by_flow.setdefault(flow, []).append(msg)
            for flow, msgs in sorted(by_flow.items()):
                rid = f"{user}-{role}-{n}-{flow}"
                rules.append({"id": rid, "permission": "allow", "flows": [flow], "messages": msgs,
                              "key_exprs": [f"{prefix}/{key}"]})
                ids.append(rid)
        policies.append({"id": f"{user}-policy", "subjects": [user], "rules": ids})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def router_config(prefix: str, sim: bool = False) -> dict:
    return {
        "mode": "router",
        # local processes on loopback (plain TCP), shore and other vehicles over TLS (see README.md here)
        "listen": {"endpoints": ["tcp/127.0.0.1:7447", "tls/0.0.0.0:7448"]},
        "connect": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {
            "auth": {"usrpwd": {"user": "router", "password": "CHANGE-ME",
                                "dictionary_file": "/etc/auvmission/zenoh/users.txt"}},
            "link": {"tls": {"listen_certificate": "/etc/auvmission/zenoh/router.crt",
                             "listen_private_key": "/etc/auvmission/zenoh/router.key",
                             "root_ca_certificate": "/etc/auvmission/zenoh/ca.crt",
                             "enable_mtls": True}},
        },
        "access_control": access_control(prefix, sim),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--prefix", default="fleet/auv1")
    ap.add_argument("--sim", action="store_true", help="add the simulator identity")
    a = ap.parse_args()
    print("// Generated by deploy/zenoh/make_router_config.py"
          f" --prefix {a.prefix}{' --sim' if a.sim else ''}; edit the generator, not this file.")
    print(json.dumps(router_config(a.prefix.rstrip("/"), a.sim), indent=2))


if __name__ == "__main__":
    main()
