"""Driver interfaces and real hardware drivers (JR3 over CAN, JR3 over UDP)."""
from drivers.interfaces import (
    Arm,
    ArmState,
    DriverError,
    ForceTorqueSensor,
    SensorFault,
    SensorTimeout,
    WrenchSample,
)

__all__ = [
    "Arm",
    "ArmState",
    "DriverError",
    "ForceTorqueSensor",
    "SensorFault",
    "SensorTimeout",
    "WrenchSample",
]
