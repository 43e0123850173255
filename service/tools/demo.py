"""``sitl --demo``: the service's own ground station flies the chapter-7 spiral.

A thread with a pymavlink client uploads Table 7.1 (76 way-points, global
relative-altitude frame around home), arms, starts the mission and reports
progress - way-point k of N, d_e, simulated time - until MISSION_CURRENT says
the mission is complete (exit 0) or paused by the vehicle (a fault or failsafe: it
holds; exit 1 with the vehicle's reason); then it stops the service.
"""

from __future__ import annotations

import logging
import threading

from pymavlink.dialects.v20 import common as mav

from ...planner import table_7_1
from .. import logs
from .gcs import GroundStation, UploadFailed, items_from_ned

__all__ = ["DemoClient"]


class DemoClient(threading.Thread):
    def __init__(self, service, address: str):
        super().__init__(name="demo-gcs", daemon=True)
        self.service, self.address = service, address
        self.ok = False

    def run(self) -> None:
        try:
            self._fly()
        except Exception as e:  # report, then stop the service
            logs.event("demo_failed", logging.ERROR, error=repr(e))
        finally:
            self.service.running = False

    def _fly(self) -> None:
        gs = GroundStation(self.address)
        try:
            if gs.wait_heartbeat(10.0) is None:
                raise RuntimeError("no heartbeat from the vehicle")
            items = items_from_ned(table_7_1(), self.service.home)
            try:
                gs.upload(items)
            except UploadFailed as e:
                raise RuntimeError(f"upload failed: {e}") from e
            logs.event("demo_uploaded", items=len(items))
            if gs.arm() != mav.MAV_RESULT_ACCEPTED or gs.mission_start() != mav.MAV_RESULT_ACCEPTED:
                raise RuntimeError("vehicle refused to arm or start")
            n, de, t, pending, said = len(items), None, 0.0, None, ""
            while True:
                m = gs.recv(["MISSION_ITEM_REACHED", "NAMED_VALUE_FLOAT", "MISSION_CURRENT", "STATUSTEXT",
                             "GLOBAL_POSITION_INT"], 30.0)
                if m is None:
                    raise RuntimeError("vehicle went silent")
                kind = m.get_type()
                if kind == "NAMED_VALUE_FLOAT" and m.name == "d_e":
                    de = m.value  # the latest sample; shown once, with the next reached item
                elif kind == "MISSION_ITEM_REACHED":
                    pending = m.seq
                elif kind == "GLOBAL_POSITION_INT" and pending is not None:
                    # sent in the tick the item was reached: its vehicle time is that of the reach
                    t = m.time_boot_ms / 1000.0
                    extra = {} if de is None else {"d_e": round(de, 4)}
                    logs.event("demo_progress", waypoint=f"{pending + 1}/{n}", t_s=round(t, 1), **extra)
                    pending, de = None, None
                elif kind == "STATUSTEXT" and m.severity <= mav.MAV_SEVERITY_WARNING:
                    logs.event("demo_vehicle_says", text=m.text)
                    said = m.text
                elif kind == "MISSION_CURRENT" and m.mission_state == mav.MISSION_STATE_COMPLETE:
                    logs.event("demo_complete", items=n, t_s=round(t, 1))
                    self.ok = True
                    return
                elif kind == "MISSION_CURRENT" and m.mission_state == mav.MISSION_STATE_PAUSED:
                    raise RuntimeError(f"the vehicle stopped the mission and holds ({said or 'no reason given'})")
        finally:
            gs.close()
