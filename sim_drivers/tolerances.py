"""The tolerance model: how much one nominal trial's world differs from the next.

`Tolerances().draw(rng, base)` returns the `WorldParams` changes of one trial, drawn from `rng` in
a fixed order (the same seed gives the same world; every scenario kind shares the nominal draw).
`base` (the defaults of `WorldParams`) is the centre of every tolerance, so `Scenario(vary=False)`
is the centre world. Relative tolerances are +- fractions of the centre value, drawn uniformly;
ranges are absolute and uniform; the female part's position error is normal, clipped.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Tolerances:
    """Stated tolerances of the simulated world (units in the field comments).

    Part dimensions and material: youngs_modulus, undercut, beam_thickness (relative, +-), the
    per-snap undercut spread (relative, +-, so the snaps release one after another), friction
    (range). The female part's pose: position error sd and clip in x, y (below the 0.8 mm
    capture) and z. The arm's compliance: its axial and lateral stiffness (relative, +-); its
    structure's mode: frequency (Hz, tool free), damping ratio, direction (tilt from vertical,
    any azimuth) and excitation (N / sqrt(Hz)). The sensor: white noise scale (of the centre
    level), bias sd of forces and torques (drawn by the sensor model; its drift is a random
    walk of `sensor_model.JR3Model`).
    """

    youngs_modulus: float = 0.10          # relative
    undercut: float = 0.10                # relative
    undercut_per_snap: float = 0.05       # relative, each snap apart
    beam_thickness: float = 0.03          # relative
    friction: tuple = (0.25, 0.35)        # Coulomb coefficient, snaps on their ramps
    seat_friction: tuple = (0.2, 0.4)     # Coulomb coefficient, the seated part sideways
    female_xy_sd: float = 2.5e-4          # m, normal, each of x and y
    female_xy_max: float = 6.0e-4         # m, clip
    female_z_sd: float = 1.0e-4           # m
    female_z_max: float = 3.0e-4          # m
    arm_stiffness: float = 0.15           # relative, axial and lateral apart
    mode_freq: tuple = (1.0, 1.8)         # Hz
    mode_damping: tuple = (0.01, 0.04)    # ratio
    mode_tilt_deg: tuple = (3.0, 12.0)   # deg from vertical
    mode_excitation: tuple = (0.6, 1.4)   # N / sqrt(Hz)
    sensor_noise: tuple = (0.8, 1.2)      # scale of the centre noise level
    sensor_bias_sd: tuple = (1.0, 0.03)   # N, N m

    def __post_init__(self):
        for name in ("youngs_modulus", "undercut", "undercut_per_snap", "beam_thickness",
                     "arm_stiffness"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 <= v < 0.5):
                raise ValueError(f"Tolerances.{name}: a relative tolerance in [0, 0.5), got {v!r}")
        for name in ("friction", "seat_friction", "mode_freq", "mode_damping", "mode_tilt_deg",
                     "mode_excitation", "sensor_noise"):
            v = getattr(self, name)
            if len(v) != 2 or not all(math.isfinite(x) and x >= 0 for x in v) or v[0] > v[1]:
                raise ValueError(f"Tolerances.{name}: a range (lo, hi) with 0 <= lo <= hi, got {v!r}")
        for name in ("female_xy_sd", "female_xy_max", "female_z_sd", "female_z_max"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"Tolerances.{name}: a length >= 0 in m, got {v!r}")

    def draw(self, rng: np.random.Generator, base) -> dict:
        """One trial's changes to `base` (a WorldParams)."""
        u = rng.uniform(-1.0, 1.0, size=8)
        r = rng.uniform(size=9)
        ex, ey, ez = rng.normal(size=3)
        spread = rng.uniform(-1.0, 1.0, size=4)

        def within(rng_pair, x):
            return rng_pair[0] + (rng_pair[1] - rng_pair[0]) * x

        tilt, azimuth = math.radians(within(self.mode_tilt_deg, r[4])), 2 * math.pi * r[5]
        noise = within(self.sensor_noise, r[7])
        return dict(
            youngs_modulus=base.youngs_modulus * (1 + self.youngs_modulus * u[0]),
            undercut=base.undercut * (1 + self.undercut * u[1]),
            beam_thickness=base.beam_thickness * (1 + self.beam_thickness * u[2]),
            undercut_scale=tuple(float(x) for x in 1.0 + self.undercut_per_snap * spread),
            friction=within(self.friction, r[0]),
            seat_friction=within(self.seat_friction, r[1]),
            female_x=float(np.clip(self.female_xy_sd * ex, -self.female_xy_max, self.female_xy_max)),
            female_y=float(np.clip(self.female_xy_sd * ey, -self.female_xy_max, self.female_xy_max)),
            female_z=float(np.clip(self.female_z_sd * ez, -self.female_z_max, self.female_z_max)),
            arm_stiffness=base.arm_stiffness * (1 + self.arm_stiffness * u[3]),
            arm_lateral_stiffness=base.arm_lateral_stiffness * (1 + self.arm_stiffness * u[4]),
            mode_freq=within(self.mode_freq, r[2]),
            mode_damping=within(self.mode_damping, r[3]),
            mode_dir=(math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth),
                      math.cos(tilt)),
            mode_excitation=within(self.mode_excitation, r[6]),
            noise_force=base.noise_force * noise,
            noise_torque=base.noise_torque * noise,
        )
