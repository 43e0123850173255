"""The Zenoh key space of one vehicle.

Every key lives under ``<prefix>/`` with prefix ``<fleet>/<vehicle>`` (ROS-topic-like: no
leading slash, so zenoh-bridge-ros2dds maps ``fleet/auv1/ctl/nav_state`` to the ROS 2 topic
``/fleet/auv1/ctl/nav_state`` one to one).

=====================  ===========  ==========================================  =================
key (after prefix)     kind         payload (CDR type)                          publisher
=====================  ===========  ==========================================  =================
ctl/actuator_cmd       put          auvmission_msgs/msg/ActuatorCmd             mission service
ctl/nav_state          put          auvmission_msgs/msg/NavState                navigation / sim
sim/clock              put          auvmission_msgs/msg/SimClock                simulator
tel/odom               put          nav_msgs/msg/Odometry                       mission service
tel/wrench             put          geometry_msgs/msg/WrenchStamped             mission service
tel/controller         put          auvmission_msgs/msg/ControllerState         mission service
tel/mission            put          auvmission_msgs/msg/MissionState            mission service
srv/state              queryable    JSON (last snapshot and mission state)      mission service
alive/mission          liveliness   -                                           mission service
alive/sim              liveliness   -                                           simulator
alive/actuators        liveliness   -                                           actuator driver
=====================  ===========  ==========================================  =================
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["Keys", "validate_prefix", "ROLES"]

ROLES = ("mission", "sim", "actuators")
_CHUNK = re.compile(r"^[A-Za-z0-9_\-]+$")


def validate_prefix(prefix: str) -> str:
    """``fleet/vehicle`` (one or more chunks of letters, digits, ``_``, ``-``); a trailing
    slash is dropped; wildcards, ``@`` chunks, empty chunks and a leading slash are errors."""
    if not isinstance(prefix, str):
        raise ValueError(f"zenoh prefix must be a string, got {prefix!r}")
    p = prefix[:-1] if prefix.endswith("/") else prefix
    if not p or p.startswith("/"):
        raise ValueError(f"zenoh prefix must be like 'fleet/auv1' (no leading slash), got {prefix!r}")
    for chunk in p.split("/"):
        if not _CHUNK.match(chunk):
            raise ValueError(f"zenoh prefix chunk {chunk!r} of {prefix!r}: letters, digits, '_' and '-' only")
    return p


@dataclass(frozen=True)
class Keys:
    prefix: str = "fleet/auv1"

    def __post_init__(self):
        object.__setattr__(self, "prefix", validate_prefix(self.prefix))

    def key(self, name: str) -> str:
        return f"{self.prefix}/{name}"

    @property
    def actuator_cmd(self) -> str:
        return self.key("ctl/actuator_cmd")

    @property
    def nav_state(self) -> str:
        return self.key("ctl/nav_state")

    @property
    def clock(self) -> str:
        return self.key("sim/clock")

    @property
    def odom(self) -> str:
        return self.key("tel/odom")

    @property
    def wrench(self) -> str:
        return self.key("tel/wrench")

    @property
    def controller(self) -> str:
        return self.key("tel/controller")

    @property
    def mission(self) -> str:
        return self.key("tel/mission")

    @property
    def state_query(self) -> str:
        return self.key("srv/state")

    @property
    def telemetry(self) -> str:
        """All telemetry streams (a shore subscriber's key expression)."""
        return self.key("tel/*")

    def alive(self, role: str) -> str:
        if role not in ROLES:
            raise ValueError(f"liveliness role must be one of {ROLES}, got {role!r}")
        return self.key(f"alive/{role}")
