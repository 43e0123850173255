"""The mission-execution service: MAVLink link, mission store and executor, CLI."""
