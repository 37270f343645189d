"""Scenarios: nominal or one anomaly kind, with trial-to-trial variation drawn from a seed.

`Scenario(anomaly=None | "misaligned" | "wedged" | "missing_part" | "collision" | "slip",
onset_s=None, variation=True, overrides={})`; `scenario.world_params(rng)` draws the trial.

Variation (every trial): friction 0.25..0.35, Young's modulus +-10 %, undercut 0.9..1.1 mm and
+-5 % from snap to snap (the snaps release one after another), beam thickness +-3 %, female pose error (sd 0.25 mm in x and y, clipped to 0.6 mm, below the 0.8 mm
capture; sd 0.1 mm in z), sensor noise x0.8..1.2 (bias and drift are drawn by the sensor model).

Anomaly kinds, what they do and when they manifest (the world records that time as the
ground-truth onset, `World.onset_s`); `onset_s` is when the anomaly becomes armed (default 0;
for a collision, when it fires, drawn in 1..9 s if not given, within the nominal task of about
9.7 s; not accepted for misaligned and missing_part, which are there from the start):
- misaligned (recoverable): the female part is 3.0 to 5.5 mm off in a random horizontal
  direction, so the front snaps land on the 45 deg lead-in instead of in their slots: contact
  2 to 5 mm higher than nominal, a lateral force about as large as the normal force and a torque.
  Onset: first contact.
- wedged (recoverable): once all four hooks are 50 to 75 % of the way down their ramps (deeper
  than a 10 N alignment force pushes them) the insertion jams: no release, the axial force keeps rising (4e4 N/m per hook). Onset: the jam.
- missing_part (unrecoverable): nothing in the gripper; no contact ever. Onset: when the TCP
  passes the rim height where contact was expected.
- collision (recoverable): a half-sine impact of 25 to 50 N for 60 to 150 ms on the tool,
  mostly horizontal, in any skill. Onset: onset_s.
- slip (unrecoverable): the grip holds only 14 to 20 N axially: more than approach and align
  need (keep them below 12 N), less than the insertion (about 33 N), so the part slides in the
  fingers during the insertion and drops out after 15 mm. Onset: the first slide.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim_drivers.params import WorldParams

ANOMALY_KINDS = ("misaligned", "wedged", "missing_part", "collision", "slip")
RECOVERABLE = ("misaligned", "wedged", "collision")


@dataclass(frozen=True)
class Scenario:
    anomaly: str | None = None
    onset_s: float | None = None
    variation: bool = True
    overrides: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.anomaly is not None and self.anomaly not in ANOMALY_KINDS:
            raise ValueError(f"Scenario.anomaly: unknown kind {self.anomaly!r}; "
                             f"expected None or one of {ANOMALY_KINDS}")
        if self.onset_s is not None:
            if self.anomaly is None:
                raise ValueError("Scenario.onset_s given for a nominal scenario (anomaly=None)")
            if not math.isfinite(self.onset_s) or self.onset_s < 0:
                raise ValueError(f"Scenario.onset_s must be a finite time >= 0, got {self.onset_s!r}")
            if self.anomaly in ("misaligned", "missing_part"):
                raise ValueError(f"Scenario.onset_s does not apply to {self.anomaly!r}: it is there "
                                 "from the start and manifests at the (expected) contact")
        WorldParams().with_(**self.overrides)  # fail early on unknown fields or bad values

    @property
    def recoverable(self) -> bool:
        return self.anomaly is None or self.anomaly in RECOVERABLE

    def world_params(self, rng: np.random.Generator) -> WorldParams:
        """The trial's parameters: defaults, seeded variation, the anomaly, then `overrides`."""
        base = WorldParams()
        ch = {}
        # draw everything in a fixed order whatever the kind, so kinds share the nominal variation
        u = rng.uniform(size=8)
        ex, ey, ez = rng.normal(size=3)
        if self.variation:
            ch.update(friction=0.25 + 0.10 * u[0], youngs_modulus=base.youngs_modulus * (0.9 + 0.2 * u[1]),
                      undercut=base.undercut * (0.9 + 0.2 * u[2]),
                      beam_thickness=base.beam_thickness * (0.97 + 0.06 * u[3]),
                      female_x=float(np.clip(2.5e-4 * ex, -6e-4, 6e-4)),
                      female_y=float(np.clip(2.5e-4 * ey, -6e-4, 6e-4)),
                      female_z=float(np.clip(1e-4 * ez, -3e-4, 3e-4)),
                      noise_force=base.noise_force * (0.8 + 0.4 * u[4]),
                      noise_torque=base.noise_torque * (0.8 + 0.4 * u[4]))
        spread = rng.uniform(-1.0, 1.0, size=4)
        if self.variation:
            ch["undercut_scale"] = tuple(float(x) for x in 1.0 + 0.05 * spread)
        a = rng.uniform(size=4)
        kind = self.anomaly
        if kind is not None:
            ch["active_from"] = 0.0 if self.onset_s is None else float(self.onset_s)
        if kind == "misaligned":
            off, phi = 3.0e-3 + 2.5e-3 * a[0], 2 * math.pi * a[1]
            ch["female_x"] = ch.get("female_x", 0.0) + off * math.cos(phi)
            ch["female_y"] = ch.get("female_y", 0.0) + off * math.sin(phi)
        elif kind == "wedged":
            undercut = ch.get("undercut", base.undercut)
            ch["jam_depth"] = (0.5 + 0.25 * a[0]) * undercut / math.tan(base.lead_angle)
        elif kind == "missing_part":
            ch["part_present"] = 0.0
        elif kind == "collision":
            if self.onset_s is None:
                ch["active_from"] = 1.0 + 8.0 * a[3]
            phi, elev = 2 * math.pi * a[1], math.radians(-20 + 40 * a[2])
            ch.update(collision_force=25.0 + 25.0 * a[0], collision_duration=0.06 + 0.09 * a[2],
                      collision_dir=(math.cos(elev) * math.cos(phi), math.cos(elev) * math.sin(phi),
                                     math.sin(elev)))
        elif kind == "slip":
            ch["grip_force"] = 14.0 + 6.0 * a[0]
        ch.update(self.overrides)
        return base.with_(**ch)
