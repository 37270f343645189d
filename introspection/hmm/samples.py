"""The posterior samples a fitted model keeps for scoring."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class PosteriorSamples:
    """Posterior samples kept after burn-in; labels may differ between samples.

    W: (S, L, d, p) whitening matrices, lognorm: (S, L), log_pi0: (S, L), log_Pi: (S, L, L),
    beta: (S, L), concentrations: (S, 3) columns gamma, alpha + kappa, rho, occupancy: (S, L)
    frames assigned to each state in the sweep the sample was kept from.
    """

    W: np.ndarray
    lognorm: np.ndarray
    log_pi0: np.ndarray
    log_Pi: np.ndarray
    beta: np.ndarray
    concentrations: np.ndarray
    occupancy: np.ndarray

    def __len__(self) -> int:
        return self.W.shape[0]
