"""Physical parameters of the simulated world, with units and defaults of a small plastic part.

`WorldParams` is a flat frozen dataclass (every field a float or a tuple of floats) so the numba
kernel can take it as one float array (`as_array`, indices in `INDEX`). `validate` raises a
ValueError naming the field and value at fault.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np


@dataclass(frozen=True)
class WorldParams:
    # male part and its four cantilever snaps
    width: float = 0.030             # m, front snap pair to back snap pair (tool -x)
    snap_y: float = 0.008            # m, half the distance between the two snaps of a pair
    beam_length: float = 0.008       # m, L
    beam_width: float = 0.004        # m, b
    beam_thickness: float = 0.0012   # m, h
    youngs_modulus: float = 2.3e9    # Pa, E (ABS)
    undercut: float = 0.0010         # m, hook depth = deflection at release
    undercut_scale: tuple = (1.0, 1.0, 1.0, 1.0)  # per snap (front +y, front -y, back +y, back -y)
    lead_angle: float = math.radians(30.0)       # rad, insertion ramp from the insertion axis
    retention_angle: float = math.radians(60.0)  # rad, back face of the hook
    friction: float = 0.30           # Coulomb coefficient, plastic on plastic
    beam_mass: float = 3e-4          # kg, effective mass of a beam tip (ringing)
    beam_damping: float = 0.03       # damping ratio of the beam ringing
    part_mass: float = 0.02          # kg
    # female part
    capture: float = 0.0008          # m, lateral clearance of a hook in its slot
    chamfer: float = 0.006           # m, 45 deg lead-in around each slot, rising outwards
    top_radius: float = 0.020        # m, extent of the female top around a slot
    engage_tilt: float = math.radians(3.0)  # rad, a hook enters its slot only this upright;
                                             # tilted more, it rests on the slot's edge (rim)
    seat_gap: float = 0.0004         # m, from release to the seat
    contact_stiffness: float = 2e5   # N/m per hook, penalty contact and slot walls
    contact_damping: float = 40.0    # N s/m per hook
    seat_stiffness: float = 2.5e4    # N/m per hook, the seated parts
    seat_damping: float = 15.0       # N s/m per hook (light: the seated parts ring)
    female_x: float = 0.0            # m, female pose error (part located off), base axes
    female_y: float = 0.0
    female_z: float = 0.0
    seat_friction: float = 0.30      # Coulomb coefficient of the seated part sideways on its seat
    # arm: Cartesian position servo, compliant tool mount
    servo_lag: float = 0.03          # s, first-order lag of the servo reference
    max_lin_vel: float = 0.20        # m/s
    max_ang_vel: float = 1.5         # rad/s
    max_lin_acc: float = 2.0         # m/s^2
    max_ang_acc: float = 10.0        # rad/s^2
    arm_stiffness: float = 2e4       # N/m, servo reference to TCP along base z
    arm_damping: float = 8.0         # N s/m, along base z (lightly damped: the snap rings)
    arm_lateral_stiffness: float = 1e5   # N/m, along base x and y
    arm_lateral_damping: float = 60.0    # N s/m
    arm_mass: float = 2.5            # kg, effective moving mass at the TCP
    # the arm's structure (mount and links): one lightly damped mode that carries the servo
    # reference along `mode_dir`, loaded by the tool's spring and shaken by a white force
    mode_freq: float = 1.4           # Hz, the mode with the tool free (in contact it rises)
    mode_damping: float = 0.025      # damping ratio
    mode_mass: float = 200.0         # kg, modal mass
    mode_dir: tuple = (math.sin(math.radians(7.5)), 0.0, math.cos(math.radians(7.5)))  # unit, base
    mode_excitation: float = 1.0     # N / sqrt(Hz), white force density on the mode
    tool_mass: float = 0.60          # kg, gripper below the sensor (the part adds part_mass)
    workspace_lo: tuple = (0.15, -0.45, 0.05, -math.pi, -math.pi / 2, -math.pi)
    workspace_hi: tuple = (0.65, 0.15, 0.55, math.pi, math.pi / 2, math.pi)
    # gripper
    grip_force: float = 200.0        # N, axial load before the part slips in the fingers
    slip_damping: float = 500.0      # N s/m, viscous slide once slipping
    max_slip: float = 0.015          # m, the part drops out beyond this slide
    part_present: float = 1.0        # 1 held, 0 missing
    # anomaly triggers (seconds are simulation time)
    active_from: float = 0.0         # s, the anomaly is armed from here (collision fires here)
    jam_depth: float = -1.0          # m below the rim where the insertion jams; < 0: never
    jam_stiffness: float = 4e4       # N/m per hook once jammed
    collision_force: float = 0.0     # N, peak of a half-sine impact on the tool; 0: none
    collision_duration: float = 0.1  # s
    collision_dir: tuple = (1.0, 0.0, 0.0)   # unit vector, base frame
    # JR3-like sensor
    sensor_hz: float = 8000.0        # internal sample rate
    filter_hz: float = 125.0         # first-order low-pass cut-off of the sensor's filter
    noise_force: float = 0.03        # N, white noise sd at the internal rate
    noise_torque: float = 0.0015     # N m
    physics_hz: float = 1000.0

    def validate(self) -> "WorldParams":
        for f in fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            for x in vals:
                if not isinstance(x, (int, float)) or not math.isfinite(x):
                    raise ValueError(f"WorldParams.{f.name}: expected finite numbers, got {v!r}")
        positive = ["width", "snap_y", "beam_length", "beam_width", "beam_thickness",
                    "youngs_modulus", "undercut", "beam_mass", "part_mass", "capture",
                    "top_radius", "engage_tilt", "seat_gap", "contact_stiffness", "seat_stiffness", "servo_lag",
                    "max_lin_vel", "max_ang_vel", "max_lin_acc", "max_ang_acc", "arm_stiffness", "arm_lateral_stiffness",
                    "arm_mass", "mode_freq", "mode_mass", "tool_mass", "grip_force", "slip_damping",
                    "max_slip",
                    "jam_stiffness", "collision_duration", "sensor_hz", "filter_hz", "physics_hz"]
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"WorldParams.{name} must be > 0, got {getattr(self, name)!r}")
        nonneg = ["friction", "beam_damping", "chamfer", "contact_damping", "seat_damping",
                  "arm_damping", "arm_lateral_damping", "seat_friction", "mode_damping",
                  "mode_excitation", "noise_force", "noise_torque", "collision_force", "active_from"]
        for name in nonneg:
            if getattr(self, name) < 0:
                raise ValueError(f"WorldParams.{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0 < self.lead_angle < math.pi / 2:
            raise ValueError(f"WorldParams.lead_angle must be in (0, pi/2) rad, got {self.lead_angle!r}")
        if not 0 < self.retention_angle < math.pi / 2:
            raise ValueError(
                f"WorldParams.retention_angle must be in (0, pi/2) rad, got {self.retention_angle!r}")
        if self.friction * math.tan(self.lead_angle) >= 1:
            raise ValueError(f"WorldParams.friction {self.friction} with lead_angle "
                             f"{self.lead_angle} self-locks the snaps (mu tan a >= 1)")
        if any(not 0.5 <= x <= 1.5 for x in self.undercut_scale):
            raise ValueError(f"WorldParams.undercut_scale must be within 0.5..1.5, got {self.undercut_scale!r}")
        if self.part_present not in (0.0, 1.0):
            raise ValueError(f"WorldParams.part_present must be 0 or 1, got {self.part_present!r}")
        for name, n in (("workspace_lo", 6), ("workspace_hi", 6), ("collision_dir", 3),
                        ("mode_dir", 3), ("undercut_scale", 4)):
            if len(getattr(self, name)) != n:
                raise ValueError(f"WorldParams.{name} needs {n} values, got {getattr(self, name)!r}")
        if any(lo >= hi for lo, hi in zip(self.workspace_lo, self.workspace_hi)):
            raise ValueError(f"WorldParams.workspace_lo {self.workspace_lo} must be below "
                             f"workspace_hi {self.workspace_hi}")
        for name in ("collision_dir", "mode_dir"):
            if abs(np.linalg.norm(getattr(self, name)) - 1.0) > 1e-6:
                raise ValueError(f"WorldParams.{name} must be a unit vector, got {getattr(self, name)!r}")
        if self.mode_damping >= 1:
            raise ValueError(f"WorldParams.mode_damping must be below 1 (a ringing mode), got {self.mode_damping!r}")
        ratio = self.sensor_hz / self.physics_hz
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"WorldParams.physics_hz {self.physics_hz} must divide sensor_hz "
                             f"{self.sensor_hz}")
        if self.filter_hz >= self.sensor_hz / 2:
            raise ValueError(f"WorldParams.filter_hz {self.filter_hz} must be below half of "
                             f"sensor_hz {self.sensor_hz}")
        return self

    def with_(self, **changes) -> "WorldParams":
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"WorldParams has no field(s) {sorted(unknown)}")
        return replace(self, **changes).validate()

    # derived quantities of the snap model
    @property
    def beam_stiffness(self) -> float:
        """Lateral tip stiffness of one snap, 3 E I / L^3 = b h^3 E / (4 L^3) [N/m]."""
        return self.beam_width * self.beam_thickness ** 3 * self.youngs_modulus / (4 * self.beam_length ** 3)

    @property
    def deflection_force(self) -> float:
        """P = b h^2 E eps / (6 L) at full deflection (eps = 3 h y / (2 L^2)) [N], one snap."""
        eps = 3 * self.beam_thickness * self.undercut / (2 * self.beam_length ** 2)
        return self.beam_width * self.beam_thickness ** 2 * self.youngs_modulus * eps / (6 * self.beam_length)

    @property
    def mating_force(self) -> float:
        """W = P (mu + tan a) / (1 - mu tan a) [N], peak insertion force of one snap."""
        ta = math.tan(self.lead_angle)
        return self.deflection_force * (self.friction + ta) / (1 - self.friction * ta)

    @property
    def release_depth(self) -> float:
        """Insertion depth below the rim at which a hook passes its undercut [m]."""
        return self.undercut / math.tan(self.lead_angle)

    def as_array(self) -> np.ndarray:
        out = []
        for v in asdict(self).values():
            out.extend(v if isinstance(v, (tuple, list)) else (v,))
        return np.asarray(out, dtype=np.float64)


def _index() -> dict:
    idx, k = {}, 0
    for f in fields(WorldParams):
        idx[f.name] = k
        k += len(f.default) if isinstance(f.default, tuple) else 1
    return idx


INDEX = _index()
