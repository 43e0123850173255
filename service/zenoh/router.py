"""A Zenoh router in a Python process, for hosts without ``zenohd`` (and for the ACL test).

``python -m auvmission.service.zenoh.router --config deploy/zenoh/vehicle-router.json5
[--set KEY=JSON5 ...]`` opens a session in router mode from the file (access control,
usrpwd authentication, TLS: whatever the file says; the same file works with ``zenohd -c``)
and runs until SIGTERM / SIGINT, then closes it. ``--set`` overrides keys, e.g.
``--set 'listen/endpoints=["tcp/127.0.0.1:17447"]'``. Prints ``ready`` when open.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading


def main(argv=None) -> int:
    import zenoh

    ap = argparse.ArgumentParser(prog="auvmission-zenoh-router", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", required=True, help="router configuration (JSON5, zenohd format)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=JSON5", help="override a key")
    args = ap.parse_args(argv)
    conf = zenoh.Config.from_file(args.config)
    for s in args.set:
        k, _, v = s.partition("=")
        conf.insert_json5(k.strip(), v)
    conf.insert_json5("mode", '"router"')
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    signal.signal(signal.SIGINT, lambda *a: stop.set())
    session = zenoh.open(conf)
    try:
        print("ready", flush=True)
        while not stop.wait(0.2):
            pass
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
