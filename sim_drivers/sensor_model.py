"""The JR3-like read-out: bias and its slow drift, quantisation to counts, saturation, tare.

The kernel (`physics.advance`) delivers the 8 kHz low-pass filtered wrench (noise included);
`physics.period` then adds the drifting bias, quantises to counts of the full scales (16384 counts
per full scale, as a JR3), clips and flags saturation, and subtracts the tare offset. This class
holds that read-out state. Full scales default to those of a mid-size JR3 (200 N, 200 N, 400 N,
15 N m x3).
"""
from __future__ import annotations

import numpy as np

from sim_drivers import physics as ph

FULL_SCALES = np.array([200.0, 200.0, 400.0, 15.0, 15.0, 15.0])


class JR3Model:
    def __init__(self, rng: np.random.Generator, full_scales=FULL_SCALES, bias_sd=(1.0, 0.03),
                 drift_sd=(0.004, 1e-4)):
        fs = np.asarray(full_scales, float)
        if fs.shape != (6,) or not np.all(np.isfinite(fs)) or np.any(fs <= 0):
            raise ValueError(f"JR3Model.full_scales must be 6 positive numbers, got {full_scales!r}")
        self.sens = np.zeros(ph.R_N)
        self.sens[ph.R_BIAS:ph.R_BIAS + 6] = rng.normal(size=6) * np.repeat(bias_sd, 3)
        self.sens[ph.R_DRIFT:ph.R_DRIFT + 6] = np.repeat(np.asarray(drift_sd, float), 3)
        self.sens[ph.R_FS:ph.R_FS + 6] = fs

    @property
    def full_scales(self) -> np.ndarray:
        return self.sens[ph.R_FS:ph.R_FS + 6].copy()

    @property
    def saturated(self) -> int:
        return int(self.sens[ph.R_SAT])

    def tare(self) -> None:
        """Make the last reading the zero (in counts, as the JR3's offsets)."""
        self.sens[ph.R_OFFSET:ph.R_OFFSET + 6] = self.sens[ph.R_LAST:ph.R_LAST + 6]
