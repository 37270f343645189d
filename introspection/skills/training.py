"""Training one skill's model and its expected cumulative log-likelihood curve."""
from __future__ import annotations

import time
import warnings

import numpy as np

from introspection.evaluation.metrics import ExpectedCurve, anomaly_score_curve, expected_curve, window_stats
from introspection.hmm import StickyHDPHMM
from introspection.skills.calibration import segment_statistic
from introspection.skills.config import ModelConfig, TrainingSettings
from introspection.skills.scorer import SkillScorer
from introspection.skills.segment_budget import spread_chunks


def fit_scorer(config: ModelConfig, settings: TrainingSettings, segments: list[np.ndarray],
               seed: int, noise_floor: np.ndarray | None = None) -> tuple[SkillScorer, dict]:
    """Fit the configuration's model on standardised feature segments; returns scorer and facts.
    noise_floor: per feature, the sd added to every state's residual covariance (see
    `SkillScorer.with_noise_floor`)."""
    usable = [y for y in segments if len(y) > config.lag]
    if not usable:
        raise ValueError(f"no segment longer than the model order {config.lag} to train on")
    start = time.perf_counter()
    if config.kind == "hmm":
        scorer, info = _fit_parametric(usable, settings, seed)
    else:
        model = StickyHDPHMM("ar" if config.kind == "ar" else "gaussian", order=max(config.order, 1),
                             truncation=settings.truncation, seed=seed, progress=False,
                             K=settings.dynamics_precision)
        model.fit(usable, sweeps=settings.sweeps)
        min_frames = max(2, int(np.ceil(settings.stray_frames_per_segment * len(usable))))
        scorer = SkillScorer.from_sticky(model, settings.scoring_samples, min_frames)
        info = {"states_used": float(np.median(model.trace_["n_states"][len(model.trace_["n_states"]) // 2:])),
                "concentrations": dict(zip(("gamma", "alpha_plus_kappa", "rho"),
                                           model.samples_.concentrations[-1].tolist()))}
    if noise_floor is not None:
        scorer = scorer.with_noise_floor(noise_floor)
    scorer.outlier_rate = settings.outlier_rate
    scorer.outlier_tail = settings.outlier_tail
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
    """Held-out index sets of an inner k-fold over n trials (none when n < 2: nothing to hold
    out, and the expected curve is then in-sample)."""
    if n < 2:
        return []
    return np.array_split(np.random.default_rng(seed).permutation(n), min(folds, n))


def run_fold(config, settings, segments, held, seed, noise_floor=None, budget=None):
    """Train on the segments not in `held`, of each at most `budget` = (frames, chunk frames) in
    chunks spread over it (`spread_chunks`; None: all); return the scorer, its facts (with the
    job's CPU time) and the curves of the whole held-out segments."""
    cpu = time.process_time()
    held = set(int(i) for i in held)
    train = [y for i, y in enumerate(segments) if i not in held]
    if budget is not None:
        train = [c for y in train for c in spread_chunks(y, *budget)]
    scorer, info = fit_scorer(config, settings, train, seed, noise_floor)
    curves = {i: scorer.cumulative(segments[i]) for i in sorted(held)}
    return scorer, dict(info, segments=len(segments) - len(held), sequences=info["segments"], cpu_seconds=round(time.process_time() - cpu, 3)), curves


def feature_noise(raw_segments: list[np.ndarray]) -> np.ndarray:
    """Per feature, the sensor's noise and resolution as the recordings show them, in raw units:
    the larger of a robust noise sd (1.4826 x the median absolute first difference over all
    frames, / sqrt 2: white noise doubles its variance in a difference, and the task's steps and
    ramps are a minority of the frames) and the quantisation noise step / sqrt 12 (the step: the
    smallest non-zero difference, where a channel's noise stays below one count)."""
    diffs = np.abs(np.vstack([np.diff(y, axis=0) for y in raw_segments if len(y) > 1]))
    noise = 1.4826 * np.median(diffs, axis=0) / np.sqrt(2.0)
    step = np.array([d[d > 0].min() if (d > 0).any() else 0.0 for d in diffs.T])
    return np.maximum(noise, step / np.sqrt(12.0))


def calibration_scores(curves: dict[int, np.ndarray], owners: list[str], settings, dim: int,
                       lag: int, window: int = 0) -> dict[str, float]:
    """Each held-out trial's statistic for one skill: the largest segment statistic of its
    segments, their scores taken against the expected curve of the other trials' curves (the
    trial was held out of the model and is kept out of its own normaliser, as a new trial is)."""
    out: dict[str, float] = {}
    by_trial: dict[str, list[int]] = {}
    for i in curves:
        by_trial.setdefault(owners[i], []).append(i)
    if len(by_trial) < 2:
        return out
    for name, mine in by_trial.items():
        others = [curves[i] for i in sorted(curves) if owners[i] != name]
        expected = expected_from(others, settings, dim, lag, window)
        out[name] = max(segment_statistic(anomaly_score_curve(curves[i], expected), lag,
                                          settings.consecutive) for i in mine)
    return out


def expected_from(curves, settings, dim: int, lag: int, window: int = 0) -> ExpectedCurve:
    """mu(t), sigma(t) of the held-out curves, with sigma no smaller than the spread that the
    frames' own noise gives a cumulative log-likelihood even under a perfect model: each modelled
    frame adds -chi2_d / 2 plus a constant, of variance d / 2, so t frames spread by sqrt(t d / 2).
    Few training curves otherwise make sigma(t) too small early in a skill (false alarms). With a
    window of W frames, the same for the W-frame increments (floored at sqrt(min(t, W) d / 2))."""
    exp = expected_curve(curves, sigma_floor=settings.sigma_floor, robust=settings.robust_expected)
    frames = np.maximum(np.arange(1, len(exp.mu) + 1) - lag, 0)
    exp.sigma = np.maximum(exp.sigma, np.sqrt(frames * dim / 2.0))
    if window:
        floor = np.maximum(settings.sigma_floor, np.sqrt(np.minimum(frames, window) * dim / 2.0))
        exp.window = int(window)
        exp.wmu, exp.wsigma = window_stats(curves, window, len(exp.mu), floor, settings.robust_expected)
    return exp
