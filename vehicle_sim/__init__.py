"""6-DOF AUV model (dissertation chapter 3) for software-in-the-loop simulation.

eta = (x, y, z, phi, theta, psi): NED position and ZYX Euler angles;
nu = (u, v, w, p, q, r): body-frame linear and angular velocity;
tau = (X, Y, Z, K, M, N): body-frame forces and moments.
"""

from .actuators import Allocation, AllocationResult
from .environment import Disturbance, Term
from .params import Actuator, ParameterError, VehicleParams, load_preset, preset_names
from .simulator import BatchSimulator, SimulationError, Simulator

__all__ = ["Actuator", "Allocation", "AllocationResult", "BatchSimulator", "Disturbance", "ParameterError",
           "SimulationError", "Simulator", "Term", "VehicleParams", "load_preset", "preset_names"]
