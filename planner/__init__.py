"""On-line path planning (dissertation chapter 2): streaming sliding-window
planners that turn way-points into a C2 path p_d(sigma) and its derivatives."""

from .path import Path, Segment
from .primitives import arc, helix, line, spiral_7_1, table_7_1
from .timing import integrate_sigma, sigma_rate
from .window import PlannerError, StreamingPlanner, plan

__all__ = ["Path", "Segment", "StreamingPlanner", "PlannerError", "plan", "sigma_rate",
           "integrate_sigma", "line", "arc", "helix", "spiral_7_1", "table_7_1"]
