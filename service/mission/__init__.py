"""The mission room: items and their validation (``items``), the flight plan the executor
flies (``flightplan``), mission files (``files``: WPL, .plan, CSV), geodesy and the store."""

from .items import (GLOBAL_FRAMES, HOME_ITEM_RULES, NAV_COMMANDS, POSITION_COMMANDS, RELATIVE_FRAMES, MissionError,
                    MissionItem, Waypoint, has_home_item, item_ned, to_waypoints, validate_item)

__all__ = ["MissionItem", "MissionError", "validate_item", "Waypoint", "to_waypoints", "item_ned", "has_home_item",
           "GLOBAL_FRAMES", "RELATIVE_FRAMES", "NAV_COMMANDS", "POSITION_COMMANDS", "HOME_ITEM_RULES"]
