"""Telemetry of a running trial: the wrench, pose, skill, the introspector's verdict and events as
Foxglove-readable channels (JSON messages with JSON Schema), recorded to MCAP and served live over
the Foxglove WebSocket protocol. The control loop only writes numbers into a shared ring; a worker
process encodes, records and serves them, so the tick pays neither the encoding nor the GIL."""
from .channels import CHANNELS, TOPICS
from .publisher import Telemetry, TelemetryError

__all__ = ["CHANNELS", "TOPICS", "Telemetry", "TelemetryError"]
