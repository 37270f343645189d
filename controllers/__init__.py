"""Hybrid pose-force control, limits, watchdogs, bias and gravity compensation."""
from controllers.compensation import Compensator, ToolLoad
from controllers.frames import matrix_to_rpy, rotation_matrix, rotation_vector, rpy_to_matrix
from controllers.hybrid import Command, Gains, HybridController, Setpoint
from controllers.limits import ForceLimitExceeded, ForceWatchdog, Limits

__all__ = [
    "Command", "Compensator", "ForceLimitExceeded", "ForceWatchdog", "Gains", "HybridController",
    "Limits", "Setpoint", "ToolLoad", "matrix_to_rpy", "rotation_matrix", "rotation_vector",
    "rpy_to_matrix",
]
