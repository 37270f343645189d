"""A skill model's scorer: posterior samples in a compact form for offline and per-tick scoring."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp

from introspection.hmm.scoring import mixture_cumulative, sample_cumulative

_FIELDS = ("W", "lognorm", "log_pi0", "log_Pi")
# half-width, in standardised units, of the box over which outlier frames are uniform
OUTLIER_BOX = 10.0


def outlier_excess(y: np.ndarray, tail: float) -> np.ndarray:
    """Per frame (rows of y, standardised), the nats the outlier density's exponential tails of
    scale `tail` take off its value in the box: the summed distance outside the box / tail (0
    everywhere for tail 0, no tails)."""
    y = np.asarray(y, dtype=float)
    if not tail:
        return np.zeros(y.shape[:-1])
    return np.maximum(np.abs(y) - OUTLIER_BOX, 0.0).sum(axis=-1) / tail


def _evenly(n: int, k: int) -> np.ndarray:
    """Up to k of the indices 0..n-1, evenly spaced from the first (the last is among them only
    when k >= 2)."""
    return np.unique(np.linspace(0, n - 1, min(k, n)).round().astype(int))


@dataclass
class SkillScorer:
    """S parameter samples of an HMM over one regression design (see `introspection.hmm`).

    Each sample keeps only its occupied states, padded to a common count with states that cannot
    be entered (log-probability -inf), so both the offline and the per-tick forward pass do work
    in proportion to the states the data actually use. With `outlier_rate` eps > 0 every state's
    emission is scored as (1 - eps) p(y | k) + eps u(y), u uniform over the box of +-OUTLIER_BOX
    standardised units: a frame no state explains costs at most -log(eps u) nats instead of
    thousands, so a brief event no training segment had (a snap releasing a little late) moves
    the curve by a bounded step while a sustained anomaly still sinks it frame after frame. With
    `outlier_tail` s > 0, u falls off exponentially outside the box, by exp(-distance outside / s)
    in each feature (normalised over all of R^d): a frame far outside every training range (a
    15 N collision where the skill never exceeded 2 N) costs more than a moderate one, so the
    anomaly score still ranks deviations by size; within the box nothing changes but the density's
    normaliser (2 B + 2 s per feature in place of 2 B).
    """

    order: int
    W: np.ndarray        # (S, L, d, p)
    lognorm: np.ndarray  # (S, L)
    log_pi0: np.ndarray  # (S, L)
    log_Pi: np.ndarray   # (S, L, L)
    outlier_rate: float = 0.0
    outlier_tail: float = 0.0

    @property
    def dim(self) -> int:
        return self.W.shape[2]

    @property
    def contamination(self) -> tuple[float, float]:
        """(log(1 - eps), log(eps u)) for the forward recursion, u's value in the box (a frame
        outside it: less `outlier_excess`); (0, -inf) without outliers."""
        eps = float(self.outlier_rate)
        if eps <= 0:
            return 0.0, -np.inf
        width = 2 * OUTLIER_BOX + 2 * float(self.outlier_tail)
        return float(np.log1p(-eps)), float(np.log(eps) - self.dim * np.log(width))

    def outlier_log_density(self, y: np.ndarray) -> np.ndarray:
        """log(eps u(y)) of each frame (row) of standardised features y (-inf without outliers)."""
        log_out = self.contamination[1]
        if not np.isfinite(log_out):
            return np.full(len(y), log_out)
        return log_out - outlier_excess(y, self.outlier_tail)

    def __len__(self) -> int:
        return self.W.shape[0]

    def cumulative(self, y: np.ndarray) -> np.ndarray:
        """Posterior predictive prefix log-likelihoods of a segment's features: (T,)."""
        y = np.asarray(y, dtype=np.float64)
        if len(y) <= self.order:
            return np.zeros(len(y))
        per_sample = sample_cumulative(self.W, self.lognorm, self.log_pi0, self.log_Pi, self.order, y,
                                       self.contamination[0], self.outlier_log_density(y[self.order:]))
        return mixture_cumulative(per_sample, self.order)

    @classmethod
    def from_sticky(cls, model, max_samples: int, min_frames: int = 1) -> "SkillScorer":
        """From a fitted StickyHDPHMM: up to `max_samples` of its kept samples, evenly spaced. Each
        sample keeps the states that held at least `min_frames` training frames in its sweep (and
        always its most occupied one), with its probabilities renormalised over them."""
        s = model.samples_
        samples = []
        for i in _evenly(len(s), max_samples):
            occ = s.occupancy[i]
            k = np.flatnonzero((occ >= max(min_frames, 1)) | (occ == occ.max()))
            sub = s.log_Pi[i][np.ix_(k, k)]
            samples.append((s.W[i, k], s.lognorm[i, k], s.log_pi0[i, k] - logsumexp(s.log_pi0[i, k]),
                            sub - logsumexp(sub, axis=1, keepdims=True)))
        return cls._stack(model.lag, samples)

    def with_noise_floor(self, floor: np.ndarray) -> "SkillScorer":
        """The same samples with every state's residual covariance S widened to S + diag(floor^2),
        so that a difference smaller than the sensor's own noise and resolution (quantisation, a
        filter, driver timing) cannot be an outlier of a state that learned a near-exact relation.
        Residuals are whitened as W [psi; y] = Wy (y - A psi), with S^-1 = Wy' Wy."""
        floor = np.asarray(floor, dtype=float)
        d = self.dim
        if floor.shape != (d,) or not np.isfinite(floor).all() or (floor < 0).any():
            raise ValueError(f"noise floor must be {d} finite values >= 0, got shape {floor.shape}")
        W, lognorm = self.W.copy(), self.lognorm.copy()
        F = np.diag(floor ** 2)
        for s in range(W.shape[0]):
            for k in range(W.shape[1]):
                Wy, Wpsi = W[s, k, :, -d:], W[s, k, :, :-d]
                S = np.linalg.inv(Wy.T @ Wy) + F
                L = np.linalg.cholesky((S + S.T) / 2)
                Wy_new = np.linalg.inv(L)
                W[s, k, :, :-d] = Wy_new @ np.linalg.solve(Wy, Wpsi)
                W[s, k, :, -d:] = Wy_new
                lognorm[s, k] = -np.log(np.diag(L)).sum() - 0.5 * d * np.log(2 * np.pi)
        return SkillScorer(self.order, W, lognorm, self.log_pi0.copy(), self.log_Pi.copy(), self.outlier_rate,
                           self.outlier_tail)

    @classmethod
    def _stack(cls, order: int, samples) -> "SkillScorer":
        """Samples (W, lognorm, log_pi0, log_Pi) with their own state counts, padded to a common
        count with states that cannot be entered (log-probability -inf, identity whitening)."""
        width = max(len(lognorm) for _, lognorm, _, _ in samples)
        d, p = samples[0][0].shape[1:]
        S = len(samples)
        W = np.zeros((S, width, d, p))
        W[:, :, :, -d:] = np.eye(d)
        lognorm = np.zeros((S, width))
        log_pi0 = np.full((S, width), -np.inf)
        log_Pi = np.full((S, width, width), -np.inf)
        for row, (w, ln, lp0, lP) in enumerate(samples):
            n = len(ln)
            W[row, :n], lognorm[row, :n], log_pi0[row, :n], log_Pi[row, :n, :n] = w, ln, lp0, lP
        return cls(order, W, lognorm, log_pi0, log_Pi)

    @classmethod
    def from_gaussian_hmm(cls, hmm) -> "SkillScorer":
        """From an hmmlearn GaussianHMM with full covariances: one sample, no uncertainty."""
        means, covars = hmm.means_, hmm.covars_
        L, d = means.shape
        W = np.empty((1, L, d, d + 1))
        lognorm = np.empty((1, L))
        for k in range(L):
            # EM can leave a near-singular covariance on a state with few frames: clip its spectrum
            vals, vecs = np.linalg.eigh((covars[k] + covars[k].T) / 2)
            vals = np.maximum(vals, 1e-6 * max(vals.max(), 1e-12))
            C = np.linalg.cholesky((vecs * vals) @ vecs.T)
            Cinv = np.linalg.inv(C)
            W[0, k, :, 0] = -Cinv @ means[k]
            W[0, k, :, 1:] = Cinv
            lognorm[0, k] = -np.log(np.diag(C)).sum() - 0.5 * d * np.log(2 * np.pi)
        with np.errstate(divide="ignore"):
            return cls(0, W, lognorm, np.log(hmm.startprob_)[None], np.log(hmm.transmat_)[None])

    def to_arrays(self) -> dict:
        return {**{name: getattr(self, name) for name in _FIELDS},
                "outlier_rate": np.asarray(self.outlier_rate, dtype=float),
                "outlier_tail": np.asarray(self.outlier_tail, dtype=float)}

    @classmethod
    def from_arrays(cls, order: int, arrays: dict, where: str) -> "SkillScorer":
        try:
            W, lognorm, log_pi0, log_Pi = (np.asarray(arrays[name], dtype=np.float64) for name in _FIELDS)
        except KeyError as exc:
            raise ValueError(f"{where}: missing array {exc.args[0]}") from None
        if W.ndim != 4:
            raise ValueError(f"{where}: W must have 4 dimensions, has shape {W.shape}")
        S, L, d, p = W.shape
        for name, arr, shape in (("lognorm", lognorm, (S, L)), ("log_pi0", log_pi0, (S, L)),
                                 ("log_Pi", log_Pi, (S, L, L))):
            if arr.shape != shape:
                raise ValueError(f"{where}: {name} has shape {arr.shape}, expected {shape}")
        if p != d * order + d and not (order == 0 and p == d + 1):
            raise ValueError(f"{where}: W has {p} columns, which fits no VAR({order}) of dimension {d}")
        outlier = float(np.asarray(arrays.get("outlier_rate", 0.0)))
        if not 0 <= outlier < 1:
            raise ValueError(f"{where}: outlier_rate {outlier} must lie in [0, 1)")
        # a library saved before the tails: the box's density everywhere, as it was scored
        tail = float(np.asarray(arrays.get("outlier_tail", 0.0)))
        if not tail >= 0:
            raise ValueError(f"{where}: outlier_tail {tail} must be >= 0")
        return cls(order, W, lognorm, log_pi0, log_Pi, outlier, tail)
