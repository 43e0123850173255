"""Eclipse Zenoh interface of the vehicle: key space, CDR payloads, sessions, backends, telemetry.

``keys``       the key space under ``<fleet>/<vehicle>/``
``payloads``   ROS 2 CDR (XCDR1 LE) messages; hot-path ones packed with ``struct``
``session``    open a session from the ``[zenoh]`` configuration section
``config``     ``ZENOH_DEFAULTS`` and ``validate``
``actuator_backend``  ``ZenohActuatorBackend``: the service drives a vehicle's actuators
``sim_process``       the simulator as its own process and ``ZenohSimBackend`` (lockstep client)
``telemetry``         ``TelemetryPublisher``: odometry, wrench, controller figures, mission state

Modules import ``zenoh`` lazily where they can, so that ``payloads`` and ``keys``
work without a Zenoh session (and without the wheel).
"""
