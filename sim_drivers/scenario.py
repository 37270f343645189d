"""Scenarios: nominal or one anomaly kind, with trial-to-trial variation drawn from a seed.

`Scenario(anomaly=None | "misaligned" | "wedged" | "missing_part" | "collision" | "slip",
onset_s=None, vary=True, tolerances=Tolerances(), protocol=1, overrides={})`;
`scenario.world_params(rng)` draws the trial, `scenario.start_pose` is where the tool starts
(protocol 1 or 2, `sim_drivers.geometry.start_pose`).

Variation (every trial with `vary`, the default): the world is drawn from the stated tolerances
(`sim_drivers.tolerances.Tolerances`: part dimensions and friction, the female part's pose, the
arm's compliance and structural mode, sensor noise and bias); `vary=False` gives the centre world
(the `WorldParams` defaults, no sensor bias), for tests that need it.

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

from sim_drivers.geometry import PROTOCOLS, start_pose
from sim_drivers.params import WorldParams
from sim_drivers.tolerances import Tolerances

ANOMALY_KINDS = ("misaligned", "wedged", "missing_part", "collision", "slip")
RECOVERABLE = ("misaligned", "wedged", "collision")


@dataclass(frozen=True)
class Scenario:
    anomaly: str | None = None
    onset_s: float | None = None
    vary: bool = True
    tolerances: Tolerances = field(default_factory=Tolerances)
    protocol: int = 1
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
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"Scenario.protocol {self.protocol!r}: expected one of {sorted(PROTOCOLS)}")
        if not isinstance(self.tolerances, Tolerances):
            raise ValueError(f"Scenario.tolerances must be a Tolerances, got {type(self.tolerances).__name__}")
        WorldParams().with_(**self.overrides)  # fail early on unknown fields or bad values

    @property
    def start_pose(self) -> np.ndarray:
        return start_pose(self.protocol)

    @property
    def recoverable(self) -> bool:
        return self.anomaly is None or self.anomaly in RECOVERABLE

    def world_params(self, rng: np.random.Generator) -> WorldParams:
        """The trial's parameters: defaults, seeded variation, the anomaly, then `overrides`."""
        base = WorldParams()
        ch = {}
        # draw everything in a fixed order whatever the kind, so kinds share the nominal variation
        drawn = self.tolerances.draw(rng, base)
        if self.vary:
            ch.update(drawn)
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
