"""Training one skill's model and its expected cumulative log-likelihood curve."""
from __future__ import annotations

import time
import warnings

import numpy as np

from introspection.evaluation.metrics import ExpectedCurve, expected_curve
from introspection.hmm import StickyHDPHMM
from introspection.skills.config import ModelConfig, TrainingSettings
from introspection.skills.scorer import SkillScorer


def fit_scorer(config: ModelConfig, settings: TrainingSettings, segments: list[np.ndarray],
               seed: int) -> tuple[SkillScorer, dict]:
    """Fit the configuration's model on standardised feature segments; returns scorer and facts."""
    usable = [y for y in segments if len(y) > config.lag]
    if not usable:
        raise ValueError(f"no segment longer than the model order {config.lag} to train on")
    start = time.perf_counter()
    if config.kind == "hmm":
        scorer, info = _fit_parametric(usable, settings, seed)
    else:
        model = StickyHDPHMM("ar" if config.kind == "ar" else "gaussian", order=max(config.order, 1),
                             truncation=settings.truncation, seed=seed, progress=False)
        model.fit(usable, sweeps=settings.sweeps)
        min_frames = max(2, int(np.ceil(settings.stray_frames_per_segment * len(usable))))
        scorer = SkillScorer.from_sticky(model, settings.scoring_samples, min_frames)
        info = {"states_used": float(np.median(model.trace_["n_states"][len(model.trace_["n_states"]) // 2:])),
                "concentrations": dict(zip(("gamma", "alpha_plus_kappa", "rho"),
                                           model.samples_.concentrations[-1].tolist()))}
    info.update(frames=int(sum(len(y) for y in usable)), segments=len(usable),
                seconds=round(time.perf_counter() - start, 3))
    return scorer, info


def _fit_parametric(segments, settings, seed):
    import logging

    from hmmlearn.hmm import GaussianHMM

    logging.getLogger("hmmlearn").setLevel(logging.ERROR)  # EM's convergence chatter
    X = np.vstack(segments)
    n = min(settings.hmm_states, len(X))
    # a weak Dirichlet prior on the initial and transition rows keeps EM from emptying a state's
    # row (hmmlearn then stops with "transmat_ rows must sum to 1")
    hmm = GaussianHMM(n_components=n, covariance_type="full", n_iter=100, random_state=seed,
                      min_covar=1e-3, startprob_prior=2.0, transmat_prior=2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # hmmlearn warns about convergence and degenerate rows
        hmm.fit(X, lengths=[len(y) for y in segments])
    return SkillScorer.from_gaussian_hmm(hmm), {"states_used": n, "log_likelihood": float(hmm.score(X))}


def fold_plan(n: int, folds: int, seed: int) -> list[np.ndarray]:
    """Held-out index sets of an inner k-fold over n segments (none when n < 2: nothing to hold
    out, and the expected curve is then in-sample)."""
    if n < 2:
        return []
    return np.array_split(np.random.default_rng(seed).permutation(n), min(folds, n))


def run_fold(config, settings, segments, held, seed):
    """Train on the segments not in `held`; return the scorer, its facts and the held-out curves."""
    held = set(int(i) for i in held)
    train = [y for i, y in enumerate(segments) if i not in held]
    scorer, info = fit_scorer(config, settings, train, seed)
    return scorer, info, {i: scorer.cumulative(segments[i]) for i in sorted(held)}


def expected_from(curves, settings, dim: int, lag: int) -> ExpectedCurve:
    """mu(t), sigma(t) of the held-out curves, with sigma no smaller than the spread that the
    frames' own noise gives a cumulative log-likelihood even under a perfect model: each modelled
    frame adds -chi2_d / 2 plus a constant, of variance d / 2, so t frames spread by sqrt(t d / 2).
    Few training curves otherwise make sigma(t) too small early in a skill (false alarms)."""
    exp = expected_curve(curves, sigma_floor=settings.sigma_floor, robust=settings.robust_expected)
    frames = np.maximum(np.arange(1, len(exp.mu) + 1) - lag, 0)
    exp.sigma = np.maximum(exp.sigma, np.sqrt(frames * dim / 2.0))
    return exp
