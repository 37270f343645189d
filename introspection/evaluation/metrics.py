"""Evaluation metrics on cumulative log-likelihood curves (docs/algorithm.md section 6), pure numpy.

- Skill identification: the skill's true model must have the strictly largest cumulative
  log-likelihood at the end of the segment, each frame's evidence against a model capped at
  `evidence_cap` nats behind that frame's best model (`capped_evidence`). Decision time: the
  earliest frame from which it stays strictly largest to the end, as a percentage of the
  segment's length (0 = from the first frame).
- Expected curve: mu(t), sigma(t) over a set of curves of different lengths. A curve shorter than
  the longest is extended past its end at its own recent slope (mean per-frame log-likelihood over
  its last quarter), so every t averages all curves and mu(t) does not jump when a short curve ends.
  Past the longest curve, mu continues at the mean of the curves' slopes and sigma grows with the
  frames and the spread of those slopes (`sigma_past_end`). sigma is floored (``sigma_floor``,
  default 1 nat) so the score (mu - c) / sigma stays finite where all curves agree (the first
  ``order`` frames of a VAR model are 0 for every curve).
- Anomaly score of a trial: the largest (mu(t) - c(t)) / sigma(t) over its frames (and skills).
- ROC over a score threshold, with tied scores taken as one step (a diagonal segment), and its AUC
  by the trapezoid rule, which equals the Mann-Whitney probability with ties counted one half;
  its standard error by DeLong's estimate and a 95% interval on the logit scale.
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


def _stack(curves: Mapping[str, np.ndarray], what: str) -> np.ndarray:
    names = list(curves)
    arrays = [_curve(curves[n], f"curve of model {n!r}") for n in names]
    if len({len(a) for a in arrays}) != 1:
        raise ValueError(f"{what}: curves have different lengths {[len(a) for a in arrays]} "
                         f"for models {names}")
    return np.vstack(arrays)


def capped_evidence(curves: Mapping[str, np.ndarray], cap: float) -> dict[str, np.ndarray]:
    """The cumulative log-likelihoods with each frame's increment under a model raised to at
    least the frame's best increment minus `cap` (0: the curves as they are).

    A censored log-likelihood ratio (Huber's robust test against contaminated hypotheses): one
    frame can count at most `cap` nats against a model, so a brief event that one model never
    saw and another happens to cover does not outweigh the frames the first explains best.
    """
    if not cap:
        return dict(curves)
    stack = _stack(curves, "capped_evidence")
    steps = np.diff(stack, axis=1, prepend=0.0)
    steps = np.maximum(steps, steps.max(axis=0) - cap)
    return dict(zip(curves, np.cumsum(steps, axis=1)))


def identify(curves: Mapping[str, np.ndarray], true_skill: str, evidence_cap: float = 0.0) -> Identification:
    """Identification of one segment from its curve under every skill model (same length), each
    frame's evidence capped at `evidence_cap` nats (`capped_evidence`; 0: uncapped)."""
    if true_skill not in curves:
        raise KeyError(f"identify: no curve for the true skill {true_skill!r} (have {list(curves)})")
    names = list(curves)
    stack = _stack(capped_evidence(curves, evidence_cap), "identify")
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


def tied_at_end(curves: Mapping[str, np.ndarray], rtol: float = 1e-9) -> bool:
    """Whether the two largest end values agree to within rounding (rtol x max(1, |largest|)): the
    case of a segment whose every frame falls to the outlier floor under every model, where the
    contaminated curves hold no evidence for one model over another."""
    ends = np.sort([float(np.asarray(c)[-1]) for c in curves.values()])
    return len(ends) > 1 and ends[-1] - ends[-2] <= rtol * max(1.0, abs(ends[-1]))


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
    """mu(t), sigma(t) of held-out cumulative curves and, with `window` W > 0, the mean and spread
    wmu(t), wsigma(t) of their last-W-frames increments c(t) - c(t - W): a brief event late in a
    long skill (a collision) barely moves c(t) against a sigma(t) grown over seconds, but stands
    out against the spread of W-frame increments."""

    mu: np.ndarray
    sigma: np.ndarray
    slope: float      # per-frame growth of mu past the stored length
    n_curves: int
    window: int = 0
    wmu: np.ndarray | None = None
    wsigma: np.ndarray | None = None
    slope_sd: float = 0.0  # spread of the curves' own slopes, for sigma past the stored length

    def __len__(self) -> int:
        return len(self.mu)

    def extended(self, length: int) -> tuple[np.ndarray, np.ndarray]:
        """(mu, sigma) over ``length`` frames, extrapolated past the stored length."""
        n = len(self.mu)
        if length <= n:
            return self.mu[:length], self.sigma[:length]
        extra = np.arange(1, length - n + 1)
        mu = np.concatenate([self.mu, self.mu[-1] + self.slope * extra])
        sigma = np.concatenate([self.sigma, sigma_past_end(self.sigma[-1], n, self.slope_sd, extra)])
        return mu, sigma

    def threshold(self, k: float, length: int | None = None) -> np.ndarray:
        """F(t) = mu(t) - k sigma(t)."""
        mu, sigma = self.extended(len(self.mu) if length is None else length)
        return mu - k * sigma

    def window_at(self, length: int) -> tuple[np.ndarray, np.ndarray]:
        """(wmu, wsigma) over ``length`` frames, the last stored values held past the stored length."""
        n = len(self.wmu)
        idx = np.minimum(np.arange(length), n - 1)
        return self.wmu[idx], self.wsigma[idx]

    def to_dict(self) -> dict:
        out = {"mu": self.mu.tolist(), "sigma": self.sigma.tolist(), "slope": self.slope,
               "slope_sd": self.slope_sd, "n_curves": self.n_curves, "window": self.window}
        if self.window:
            out.update(wmu=self.wmu.tolist(), wsigma=self.wsigma.tolist())
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "ExpectedCurve":
        try:
            mu, sigma = np.asarray(d["mu"], float), np.asarray(d["sigma"], float)
            slope, n = float(d["slope"]), int(d["n_curves"])
            slope_sd = float(d.get("slope_sd", 0.0))
            window = int(d.get("window", 0))
            wmu = np.asarray(d["wmu"], float) if window else None
            wsigma = np.asarray(d["wsigma"], float) if window else None
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"ExpectedCurve.from_dict: bad or missing field ({exc})") from None
        if mu.ndim != 1 or mu.shape != sigma.shape or not len(mu) or not (sigma > 0).all():
            raise ValueError("ExpectedCurve.from_dict: mu and sigma must be 1-D of one length, sigma > 0")
        if window and (wmu.shape != mu.shape or wsigma.shape != mu.shape or not (wsigma > 0).all()):
            raise ValueError("ExpectedCurve.from_dict: wmu and wsigma must match mu, wsigma > 0")
        if not slope_sd >= 0:
            raise ValueError(f"ExpectedCurve.from_dict: slope_sd must be >= 0, not {slope_sd!r}")
        return cls(mu, sigma, slope, n, window, wmu, wsigma, slope_sd)


def sigma_past_end(sigma_end, n: int, slope_sd: float, extra):
    """sigma(t) ``extra`` frames past a stored length n: the variance of a cumulative curve grows at
    least in proportion to its frames (independent frame terms), and curves that part at their
    own slopes part further by extra x their slopes' spread. Held constant instead, a skill that
    runs longer than every training one would score an ever larger z for ordinary drift."""
    return np.sqrt(sigma_end ** 2 * (n + extra) / n + (slope_sd * extra) ** 2)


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
        slope_sd = 1.4826 * float(np.median(np.abs(slopes - slope)))
    else:
        mu = grid.mean(axis=0)
        spread = grid.std(axis=0, ddof=1) if len(cs) > 1 else np.zeros(length)
        slope = float(slopes.mean())
        slope_sd = float(slopes.std(ddof=1)) if len(cs) > 1 else 0.0
    return ExpectedCurve(mu, np.maximum(spread, sigma_floor), slope, len(cs), slope_sd=slope_sd)


def window_increments(curve: np.ndarray, window: int) -> np.ndarray:
    """c(t) - c(t - W) at every frame (index i holds c after i + 1 frames; before W frames, c(t))."""
    c = np.asarray(curve, dtype=float)
    out = c.copy()
    out[window:] -= c[:-window]
    return out


def window_stats(curves, window: int, length: int, floor: np.ndarray, robust: bool = False):
    """Per frame, the mean and spread (sd, or median and scaled MAD) of the held-out curves'
    W-frame increments, over the curves long enough to have that frame (the last frame with two
    held when fewer remain), the spread floored at `floor` (length,). Frames are taken in runs
    held by the same curves (one run per distinct curve length), each run's statistics in one
    array operation: the cost is that of the increments, not a Python step per frame."""
    incs = [window_increments(c, window) for c in curves]
    wmu, wsigma = np.zeros(length), np.zeros(length)
    ends = sorted({min(len(x), length) for x in incs} | {0})
    held_to = 0                                # frames [0, held_to) hold two curves or more
    for start, end in zip(ends[:-1], ends[1:]):
        # (frames, curves) in the curves' own order, contiguous per frame: each frame's reduction
        # adds its values in the order a per-frame array would
        vals = np.stack([x[start:end] for x in incs if len(x) >= end], axis=1)
        if vals.shape[1] < 2:
            break
        if robust:
            wmu[start:end] = np.median(vals, axis=1)
            wsigma[start:end] = 1.4826 * np.median(np.abs(vals - wmu[start:end, None]), axis=1)
        else:
            wmu[start:end], wsigma[start:end] = vals.mean(axis=1), vals.std(axis=1, ddof=1)
        held_to = end
    if held_to:
        wmu[held_to:], wsigma[held_to:] = wmu[held_to - 1], wsigma[held_to - 1]
    elif held := [x for x in incs if len(x)]:  # one curve: its first increment, no spread
        wmu[:] = held[0][0]
    return wmu, np.maximum(wsigma, floor)


# -- anomaly scores ---------------------------------------------------------------------------
def anomaly_score_curve(curve, expected: ExpectedCurve) -> np.ndarray:
    """The frame score at every frame of ``curve``: (mu(t) - c(t)) / sigma(t), or, with a window,
    the larger of that and (wmu(t) - (c(t) - c(t - W))) / wsigma(t)."""
    c = _curve(curve)
    mu, sigma = expected.extended(len(c))
    z = (mu - c) / sigma
    if expected.window:
        wmu, wsigma = expected.window_at(len(c))
        z = np.maximum(z, (wmu - window_increments(c, expected.window)) / wsigma)
    return z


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


def auc_standard_error(nominal_scores, anomalous_scores) -> float:
    """DeLong's estimate of the AUC's standard error: with psi(x, y) = 1, 1/2, 0 as anomalous x
    scores above, level with or below nominal y, the AUC is the mean of psi over all pairs, and its
    variance var_i(mean_j psi(x_i, y_j)) / m + var_j(mean_i psi(x_i, y_j)) / n (m anomalous, n
    nominal). 0 when either side has one trial or the two sides do not overlap."""
    neg = np.asarray(nominal_scores, dtype=float).ravel()
    pos = np.asarray(anomalous_scores, dtype=float).ravel()
    return pairs_standard_error((pos[:, None] > neg[None, :]) + 0.5 * (pos[:, None] == neg[None, :]))


def pairs_standard_error(psi: np.ndarray) -> float:
    """DeLong's standard error of the mean of a (anomalous x nominal) matrix of pair outcomes
    psi: var of its row means / rows + var of its column means / columns (0 with one row or
    one column)."""
    psi = np.asarray(psi, dtype=float)
    m, n = psi.shape
    if m < 2 or n < 2:
        return 0.0
    return float(np.sqrt(psi.mean(axis=1).var(ddof=1) / m + psi.mean(axis=0).var(ddof=1) / n))


def auc_interval(value: float, standard_error: float, level: float = 0.95) -> list[float] | None:
    """A `level` confidence interval for an AUC of `value` with `standard_error`, normal on the
    logit scale (inside [0, 1], and closer to its level than the plain normal one with a handful
    of trials, where the AUC's distribution is skewed); None when the error is 0 (the sides do not
    overlap, or one trial on a side), where the normal approximation has no spread to offer."""
    from scipy.stats import norm
    if not 0 < level < 1:
        raise ValueError(f"auc_interval: level must be in (0, 1), not {level!r}")
    if not standard_error > 0 or not 0 < value < 1:
        return None
    half = norm.ppf(0.5 + level / 2) * standard_error / (value * (1 - value))
    logit = np.log(value / (1 - value))
    return [float(1 / (1 + np.exp(-(logit - half)))), float(1 / (1 + np.exp(-(logit + half))))]


def roc_auc(nominal_scores, anomalous_scores) -> dict:
    """``{"auc", "auc_se", "auc_ci95", "roc": [[fpr, tpr], ...], "n_nominal", "n_anomalous"}`` as
    in the evaluate JSON (``auc_se``, ``auc_ci95``: `auc_standard_error`, `auc_interval`)."""
    fpr, tpr, _ = roc_curve(nominal_scores, anomalous_scores)
    value = auc(fpr, tpr)
    se = auc_standard_error(nominal_scores, anomalous_scores)
    return {"auc": value, "auc_se": se, "auc_ci95": auc_interval(value, se),
            "roc": [[float(a), float(b)] for a, b in zip(fpr, tpr)],
            "n_nominal": int(np.size(nominal_scores)), "n_anomalous": int(np.size(anomalous_scores))}


def auc_text(anomaly: Mapping) -> str:
    """"0.476, 95% CI 0.210 to 0.757 (length-matched 0.603, 95% CI ...)" from an evaluate JSON's ``anomaly``
    (what of it a JSON holds: one written before the interval has the value alone)."""
    def with_interval(value, ci):
        return f"{value:.3f}" + (f", 95% CI {ci[0]:.3f} to {ci[1]:.3f}" if ci else "")
    matched = anomaly.get("auc_length_matched")
    return with_interval(anomaly["auc"], anomaly.get("auc_ci95")) + (
        f" (length-matched {with_interval(matched, anomaly.get('auc_length_matched_ci95'))})"
        if matched is not None else "")


def summary(identifications: Iterable[Identification], nominal_scores=None, anomalous_scores=None,
            skills: Iterable[str] | None = None) -> dict:
    """The evaluate JSON (docs/architecture.md): per-skill accuracy and decision time, overall accuracy and,
    when both score sets are given, the anomaly ROC and AUC (else ``"anomaly": None``)."""
    out = aggregate_identification(identifications, skills)
    have = nominal_scores is not None and anomalous_scores is not None
    out["anomaly"] = roc_auc(nominal_scores, anomalous_scores) if have else None
    return out
