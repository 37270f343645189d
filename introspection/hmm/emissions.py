"""Emission models as Bayesian linear regressions with a matrix-normal inverse-Wishart prior
(docs/algorithm.md sections 1 and 3).

Both emissions share one code path. The VAR(r) emission regresses y_t on the lag vector
psi_t = [y_{t-1}; ...; y_{t-r}] (m = d r). The Gaussian emission is the same regression on the
constant psi_t = [1] (m = 1): the MNIW prior with M = mu_0 and K = kappa_0 is the normal
inverse-Wishart prior mu | Sigma ~ N(mu_0, Sigma / kappa_0).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RegressionPrior:
    """MNIW prior: Sigma ~ IW(nu0, S0), A | Sigma ~ MN(M, Sigma, K) with K a column precision."""

    M: np.ndarray   # (d, m)
    K: np.ndarray   # (m, m) precision
    nu0: float
    S0: np.ndarray  # (d, d)

    @property
    def d(self) -> int:
        return self.M.shape[0]

    @property
    def m(self) -> int:
        return self.M.shape[1]

    def block(self) -> np.ndarray:
        """[[K, K M^T], [M K, M K M^T + S0]]: what the prior adds to the scatter of [psi; y]."""
        MK = self.M @ self.K
        return np.block([[self.K, MK.T], [MK, MK @ self.M.T + self.S0]])

    def validate(self) -> None:
        d, m = self.d, self.m
        if self.K.shape != (m, m) or self.S0.shape != (d, d):
            raise ValueError(f"prior shapes disagree: M {self.M.shape}, K {self.K.shape}, S0 {self.S0.shape}")
        if not self.nu0 > d - 1:
            raise ValueError(f"nu0 = {self.nu0} must exceed d - 1 = {d - 1}")
        for name, mat in (("K", self.K), ("S0", self.S0)):
            if not np.all(np.isfinite(mat)) or np.any(np.linalg.eigvalsh((mat + mat.T) / 2) <= 0):
                raise ValueError(f"prior {name} must be finite and positive definite")


def design(y: np.ndarray, order: int) -> np.ndarray:
    """Rows x_t = [psi_t; y_t] of one sequence: (T - r, d r + d) for VAR(r), (T, 1 + d) for r = 0."""
    T, d = y.shape
    if order == 0:
        return np.hstack([np.ones((T, 1)), y])
    cols = [y[order - lag:T - lag] for lag in range(1, order + 1)]
    cols.append(y[order:])
    return np.hstack(cols)


def empirical_scale(sequences, source: str) -> np.ndarray:
    """Covariance of the pooled data (source "data") or of their first differences ("differences"),
    with its diagonal floored so that a constant channel still gives a positive definite S0."""
    if source == "data":
        pooled = np.vstack(sequences)
    elif source == "differences":
        pooled = np.vstack([np.diff(y, axis=0) for y in sequences if len(y) > 1])
    else:
        raise ValueError(f"S0 source must be 'data' or 'differences', not {source!r}")
    cov = np.atleast_2d(np.cov(pooled, rowvar=False))
    diag = np.diag(cov)
    floor = max(1e-6 * float(diag.mean()) if diag.mean() > 0 else 0.0, 1e-10)
    return cov + np.diag(np.maximum(floor - diag, 0.0)) + floor * 1e-3 * np.eye(len(cov))


def whitening_to_parameters(W: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Recover (A, Sigma) of one state from its whitening matrix W = F^{-1} [-A, I]."""
    F = np.linalg.inv(W[:, m:])
    return -F @ W[:, :m], F @ F.T
