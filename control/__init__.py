"""Controllers (dissertation chapters 4-6): robust adaptive backstepping path
following for the underactuated AUV, computed-torque PD with GESO for a fully
actuated one, an ILOS baseline, and the sampled-data gain check."""

from .backstepping import AdaptiveState, BacksteppingController, Diagnostics, UnderactuatedGains
from .reference import PlannedPath, SpeedProfile, SpiralPath

__all__ = ["AdaptiveState", "BacksteppingController", "Diagnostics", "UnderactuatedGains", "PlannedPath",
           "SpeedProfile", "SpiralPath"]
