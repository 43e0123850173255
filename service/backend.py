"""What the control loop drives: the backend interface.

The service owns the vehicle parameters and the allocation (tau -> actuator
commands); a backend only carries state in and commands out. The loop reads
the state exactly once per tick (``read``), applies one command per tick
(``apply``) and, in lockstep, advances the plant (``advance``). Backends: the
in-process SITL (``sitl.SitlBackend``), and over Zenoh the actuator interface
of a real vehicle and the simulator as its own process.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["NavState", "ActuatorCommand", "Backend"]


@dataclass(frozen=True)
class NavState:
    """The vehicle's state as its navigation system (or the simulator) reports it.

    t: the time the state refers to (s, vehicle clock); eta = (x, y, z, phi,
    theta, psi) in local NED about home; nu = (u, v, w, p, q, r) body velocity
    over ground; age: seconds between t and the moment it was read; valid: False
    when the source has no usable state (e.g. no sample within its timeout); fix:
    the position jumped at this sample because the navigation system took a fix.
    """

    t: float
    eta: np.ndarray
    nu: np.ndarray
    age: float = 0.0
    valid: bool = True
    fix: bool = False  # a position fix (reset) moved the position at this sample (cf. ODOMETRY reset_counter)


@dataclass(frozen=True)
class ActuatorCommand:
    """One control tick's output: what the actuators must do.

    tau: the generalised force the allocation achieves (6,); command: per
    actuator in its own unit (N, N m, rad, rpm); normalised: per actuator in
    [-1, 1] (as PX4's actuator_motors / actuator_servos); saturated: per actuator;
    step: the control tick counter; t: vehicle time of the tick; mode: the
    vehicle's custom mode.
    """

    tau: np.ndarray
    command: np.ndarray
    normalised: np.ndarray
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    step: int = 0
    t: float = 0.0
    mode: int = 0


@runtime_checkable
class Backend(Protocol):
    def read(self) -> NavState:
        """The latest state; never blocks on I/O."""

    def apply(self, command: ActuatorCommand) -> None:
        """Send (or, in SITL, hold) the tick's command; never blocks on I/O."""

    def advance(self, dt: float) -> None:
        """Lockstep only: integrate the plant by dt (a real vehicle's time just passes)."""

    def close(self) -> None:
        """Zero the actuators and release every resource (sessions, sockets)."""
