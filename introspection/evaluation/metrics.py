"""Evaluation metrics on cumulative log-likelihood curves (docs/algorithm.md section 6), pure numpy.

- Skill identification: the skill's true model must have the strictly largest cumulative
  log-likelihood at the end of the segment. Decision time: the earliest frame from which it stays
  strictly largest to the end, as a percentage of the segment's length (0 = from the first frame).
- Expected curve: mu(t), sigma(t) over a set of curves of different lengths. A curve shorter than
  the longest is extended past its end at its own recent slope (mean per-frame log-likelihood over
  its last quarter), so every t averages all curves and mu(t) does not jump when a short curve ends.
  Past the longest curve, mu continues at the mean of the curves' slopes and sigma stays at its last
  value. sigma is floored (``sigma_floor``, default 1 nat) so the score (mu - c) / sigma stays finite
  where all curves agree (the first ``order`` frames of a VAR model are 0 for every curve).
- Anomaly score of a trial: the largest (mu(t) - c(t)) / sigma(t) over its frames (and skills).
- ROC over a score threshold, with tied scores taken as one step (a diagonal segment), and its AUC
  by the trapezoid rule, which equals the Mann-Whitney probability with ties counted one half.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np


def _curve(c, what="curve") -> np.ndarray:
    c = np.asarray(c, dtype=float)
    if c.ndim != 1 or not len(c):
        raise ValueError(f"{what} must be a non-empty 1-D array, got shape {c.shape}")
    if not np.isfinite(c).all():
        raise ValueError(f"{what} holds non-finite values")
    return c


# -- skill identification ---------------------------------------------------------------------
@dataclass(frozen=True)
class Identification:
    skill: str                  # the true skill
    identified: str             # the model with the largest value at the end (or "" on a tie)
    correct: bool
    decision_index: int | None  # first frame from which the true model stays strictly largest
    decision_time_pct: float | None
    length: int


def identify(curves: Mapping[str, np.ndarray], true_skill: str) -> Identification:
    """Identification of one segment from its curve under every skill model (same length)."""
    if true_skill not in curves:
        raise KeyError(f"identify: no curve for the true skill {true_skill!r} (have {list(curves)})")
    names = list(curves)
    arrays = [_curve(curves[n], f"curve of model {n!r}") for n in names]
    if len({len(a) for a in arrays}) != 1:
        raise ValueError(f"identify: curves have different lengths {[len(a) for a in arrays]} "
                         f"for models {names}")
    stack = np.vstack(arrays)
    k = names.index(true_skill)
    T = stack.shape[1]
    if len(names) == 1:
        return Identification(true_skill, true_skill, True, 0, 0.0, T)
    others = np.delete(stack, k, axis=0).max(axis=0)
    leads = stack[k] > others
    end = stack[:, -1]
    best = int(np.argmax(end))
    identified = names[best] if (end == end[best]).sum() == 1 else ""
    if not leads[-1]:
        return Identification(true_skill, identified, False, None, None, T)
    losing = np.flatnonzero(~leads)
    idx = int(losing[-1]) + 1 if losing.size else 0
    return Identification(true_skill, true_skill, True, idx, 100.0 * idx / T, T)


def aggregate_identification(results: Iterable[Identification], skills: Iterable[str] | None = None) -> dict:
    """``{"skills": {name: {"accuracy", "decision_time_pct", "n"}}, "overall_accuracy"}``.

    Decision time is the mean over the correctly identified segments (None if there are none);
    overall accuracy pools every segment (the mean of the per-skill accuracies when each skill has
    the same number of segments, as in the paper's Table I).
    """
    results = list(results)
    order = list(skills) if skills is not None else list(dict.fromkeys(r.skill for r in results))
    out = {}
    for name in order:
        rs = [r for r in results if r.skill == name]
        dts = [r.decision_time_pct for r in rs if r.correct]
        out[name] = {"accuracy": (sum(r.correct for r in rs) / len(rs)) if rs else None,
                     "decision_time_pct": float(np.mean(dts)) if dts else None,
                     "n": len(rs)}
    pooled = [r for r in results if r.skill in out]
    overall = sum(r.correct for r in pooled) / len(pooled) if pooled else None
    return {"skills": out, "overall_accuracy": overall}


# -- expected curves --------------------------------------------------------------------------
def _slope(c: np.ndarray) -> float:
    if len(c) < 2:
        return 0.0
    w = max(1, (len(c) - 1) // 4)
    return float(c[-1] - c[-1 - w]) / w


@dataclass
class ExpectedCurve:
    mu: np.ndarray
    sigma: np.ndarray
    slope: float      # per-frame growth of mu past the stored length
    n_curves: int

    def __len__(self) -> int:
        return len(self.mu)

    def extended(self, length: int) -> tuple[np.ndarray, np.ndarray]:
        """(mu, sigma) over ``length`` frames, extrapolated past the stored length."""
        n = len(self.mu)
        if length <= n:
            return self.mu[:length], self.sigma[:length]
        extra = np.arange(1, length - n + 1)
        mu = np.concatenate([self.mu, self.mu[-1] + self.slope * extra])
        sigma = np.concatenate([self.sigma, np.full(length - n, self.sigma[-1])])
        return mu, sigma

    def threshold(self, k: float, length: int | None = None) -> np.ndarray:
        """F(t) = mu(t) - k sigma(t)."""
        mu, sigma = self.extended(len(self.mu) if length is None else length)
        return mu - k * sigma

    def to_dict(self) -> dict:
        return {"mu": self.mu.tolist(), "sigma": self.sigma.tolist(), "slope": self.slope,
                "n_curves": self.n_curves}

    @classmethod
    def from_dict(cls, d: dict) -> "ExpectedCurve":
        try:
            mu, sigma = np.asarray(d["mu"], float), np.asarray(d["sigma"], float)
            slope, n = float(d["slope"]), int(d["n_curves"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"ExpectedCurve.from_dict: bad or missing field ({exc})") from None
        if mu.ndim != 1 or mu.shape != sigma.shape or not len(mu) or not (sigma > 0).all():
            raise ValueError("ExpectedCurve.from_dict: mu and sigma must be 1-D of one length, sigma > 0")
        return cls(mu, sigma, slope, n)


def expected_curve(curves: Iterable, length: int | None = None, sigma_floor: float = 1.0,
                   robust: bool = False) -> ExpectedCurve:
    """mu(t), sigma(t) of cumulative log-likelihood curves of possibly different lengths; with
    `robust`, the median and 1.4826 times the median absolute deviation (the standard deviation
    for normal curves), which one outlying curve among a handful cannot drag."""
    cs = [_curve(c, f"curve {i}") for i, c in enumerate(curves)]
    if not cs:
        raise ValueError("expected_curve: no curves")
    if not sigma_floor > 0:
        raise ValueError(f"expected_curve: sigma_floor must be positive, got {sigma_floor!r}")
    length = max(len(c) for c in cs) if length is None else int(length)
    slopes = np.array([_slope(c) for c in cs])
    grid = np.empty((len(cs), length))
    for i, c in enumerate(cs):
        m = min(len(c), length)
        grid[i, :m] = c[:m]
        if m < length:
            grid[i, m:] = c[-1] + slopes[i] * np.arange(1, length - m + 1)
    if robust:
        mu = np.median(grid, axis=0)
        spread = 1.4826 * np.median(np.abs(grid - mu), axis=0)
        slope = float(np.median(slopes))
    else:
        mu = grid.mean(axis=0)
        spread = grid.std(axis=0, ddof=1) if len(cs) > 1 else np.zeros(length)
        slope = float(slopes.mean())
    return ExpectedCurve(mu, np.maximum(spread, sigma_floor), slope, len(cs))


# -- anomaly scores ---------------------------------------------------------------------------
def anomaly_score_curve(curve, expected: ExpectedCurve) -> np.ndarray:
    """(mu(t) - c(t)) / sigma(t) at every frame of ``curve``."""
    c = _curve(curve)
    mu, sigma = expected.extended(len(c))
    return (mu - c) / sigma


def anomaly_score(curves_and_expected: Iterable[tuple[np.ndarray, ExpectedCurve]]) -> float:
    """A trial's score: the largest (mu - c) / sigma over the frames of all its skill segments."""
    scores = [float(anomaly_score_curve(c, e).max()) for c, e in curves_and_expected]
    if not scores:
        raise ValueError("anomaly_score: no segments")
    return max(scores)


def first_alarm(curve, expected: ExpectedCurve, k: float) -> int | None:
    """First frame where the curve falls below mu - k sigma, or None."""
    below = np.flatnonzero(anomaly_score_curve(curve, expected) > k)
    return int(below[0]) if below.size else None


# -- ROC --------------------------------------------------------------------------------------
def roc_curve(nominal_scores, anomalous_scores) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(fpr, tpr, thresholds): a trial is flagged when its score >= threshold.

    Starts at (0, 0) (threshold +inf) and ends at (1, 1); one point per distinct score.
    """
    neg = np.asarray(nominal_scores, dtype=float).ravel()
    pos = np.asarray(anomalous_scores, dtype=float).ravel()
    if not len(neg) or not len(pos):
        raise ValueError(f"roc_curve: need nominal and anomalous scores, got {len(neg)} and {len(pos)}")
    if np.isnan(neg).any() or np.isnan(pos).any():
        raise ValueError("roc_curve: scores hold NaN")
    thresholds = np.unique(np.concatenate([neg, pos]))[::-1]
    # counts of scores >= each threshold, by sorted search
    neg_sorted, pos_sorted = np.sort(neg), np.sort(pos)
    fp = len(neg) - np.searchsorted(neg_sorted, thresholds, side="left")
    tp = len(pos) - np.searchsorted(pos_sorted, thresholds, side="left")
    fpr = np.concatenate([[0.0], fp / len(neg)])
    tpr = np.concatenate([[0.0], tp / len(pos)])
    return fpr, tpr, np.concatenate([[np.inf], thresholds])


def auc(fpr, tpr) -> float:
    fpr, tpr = np.asarray(fpr, float), np.asarray(tpr, float)
    return float(np.sum(np.diff(fpr) * (tpr[1:] + tpr[:-1]) / 2.0))


def roc_auc(nominal_scores, anomalous_scores) -> dict:
    """``{"auc", "roc": [[fpr, tpr], ...], "n_nominal", "n_anomalous"}`` as in the evaluate JSON."""
    fpr, tpr, _ = roc_curve(nominal_scores, anomalous_scores)
    return {"auc": auc(fpr, tpr), "roc": [[float(a), float(b)] for a, b in zip(fpr, tpr)],
            "n_nominal": int(np.size(nominal_scores)), "n_anomalous": int(np.size(anomalous_scores))}


def summary(identifications: Iterable[Identification], nominal_scores=None, anomalous_scores=None,
            skills: Iterable[str] | None = None) -> dict:
    """The evaluate JSON (docs/architecture.md): per-skill accuracy and decision time, overall accuracy and,
    when both score sets are given, the anomaly ROC and AUC (else ``"anomaly": None``)."""
    out = aggregate_identification(identifications, skills)
    have = nominal_scores is not None and anomalous_scores is not None
    out["anomaly"] = roc_auc(nominal_scores, anomalous_scores) if have else None
    return out
