"""Seeded synthetic switching VAR(r) and Gaussian data with known modes, for tests and benchmarks."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class SwitchingData:
    sequences: list[np.ndarray]
    states: list[np.ndarray]
    A: np.ndarray | None      # (K, d, d r) for VAR data
    Sigma: np.ndarray         # (K, d, d)
    means: np.ndarray | None  # (K, d) for Gaussian data


def _sticky_states(rng, T, n_modes, mean_dwell):
    stay = 1.0 - 1.0 / mean_dwell
    z = np.empty(T, dtype=np.int64)
    z[0] = rng.integers(n_modes)
    for t in range(1, T):
        if rng.random() < stay:
            z[t] = z[t - 1]
        else:
            z[t] = (z[t - 1] + rng.integers(1, n_modes)) % n_modes
    return z


def _stable_var(rng, d, order, radius):
    """A random VAR(order) coefficient matrix (d, d order) whose companion has spectral radius `radius`.

    Scaling lag l by c^l scales every companion eigenvalue by c, so a few rescalings converge.
    """
    A = rng.standard_normal((d, d * order)) / np.sqrt(d * order)
    companion = np.zeros((d * order, d * order))
    companion[d:, :-d] = np.eye(d * (order - 1))
    for _ in range(50):
        companion[:d] = A
        rad = np.abs(np.linalg.eigvals(companion)).max()
        if abs(rad - radius) < 1e-9:
            break
        c = radius / rad
        A = np.hstack([A[:, l * d:(l + 1) * d] * c ** (l + 1) for l in range(order)])
    return A


def switching_var(seed=0, d=12, order=2, n_modes=4, n_sequences=10, length=400, mean_dwell=60,
                  radius=0.9, noise=0.5) -> SwitchingData:
    """Sequences from a sticky switching VAR(order) with `n_modes` random stable modes."""
    rng = np.random.default_rng(seed)
    A = np.stack([_stable_var(rng, d, order, radius) for _ in range(n_modes)])
    Sigma = np.empty((n_modes, d, d))
    for k in range(n_modes):
        B = rng.standard_normal((d, d)) / np.sqrt(d)
        Sigma[k] = noise ** 2 * (B @ B.T + 0.5 * np.eye(d))
    chol = np.linalg.cholesky(Sigma)
    sequences, states = [], []
    for _ in range(n_sequences):
        z = _sticky_states(rng, length, n_modes, mean_dwell)
        y = np.zeros((length, d))
        y[:order] = rng.standard_normal((order, d)) * noise
        for t in range(order, length):
            psi = y[t - order:t][::-1].reshape(-1)
            y[t] = A[z[t]] @ psi + chol[z[t]] @ rng.standard_normal(d)
        sequences.append(y)
        states.append(z)
    return SwitchingData(sequences, states, A, Sigma, None)


def switching_gaussian(seed=0, d=3, n_modes=3, n_sequences=5, length=300, mean_dwell=40,
                       separation=6.0) -> SwitchingData:
    """Sequences from a sticky HMM with well separated Gaussian modes (means `separation` apart)."""
    rng = np.random.default_rng(seed)
    means = rng.standard_normal((n_modes, d))
    means *= separation / np.linalg.norm(means[:, None] - means[None], axis=-1)[np.triu_indices(n_modes, 1)].min()
    Sigma = np.stack([np.diag(rng.uniform(0.5, 1.5, d)) for _ in range(n_modes)])
    sequences, states = [], []
    for _ in range(n_sequences):
        z = _sticky_states(rng, length, n_modes, mean_dwell)
        y = means[z] + np.einsum("tij,tj->ti", np.sqrt(Sigma[z]), rng.standard_normal((length, d)))
        sequences.append(y)
        states.append(z)
    return SwitchingData(sequences, states, None, Sigma, means)
