"""Anomaly kinds learned from labelled anomalous recordings: which kind of anomaly an alarm is.

One model per kind, skill and alarm cause (the library's configuration: a sticky HDP VAR HMM over
the library's standardised features) is trained on the windows of model frames around the alarms
that the library's own detector raises in the labelled trials of that kind: `lead_s` before the
alarm frame up to `hold_s` after it. Per skill, since a kind met in several skills (a collision)
looks different on each skill's own signals, and one model over all of them explains too much to
call anything else unknown. Per cause (`alarm_key`: the skill's frame score, or its overtime),
since what raised the alarm is evidence the window does not hold: a missing part's overtime
alarm comes while the arm stands still with nothing in contact, a window the quiet frames before
and after a collision's impact explain as well as a missing part's own model does. A kind met
fewer than MIN_WINDOWS times in a skill and cause is not learned there (an alarm there is then
never of that kind), and an alarm is classified by the models of its skill and cause. Online the
introspector keeps the same window and decides the kind `hold_s` after the alarm (earlier if the
skill ends), so a kind model sees what it was trained on. Where the detector raised nothing at or
after the labelled onset, the window is taken at the onset as if the alarm had come `consecutive`
frames after it. Kind models score with no outlier density (the skills' `outlier_rate`): with
one, a window that no kind fits well scores every kind at the same floor per frame, so the best
kind is a tie broken by order, and a threshold below the floor calls nothing unknown.

"unknown": a window whose best kind model scores it below that model's threshold on the
per-frame log-likelihood is no known kind. The thresholds are calibrated on windows held out of
leave-one-out models, as the skill threshold is (`skills.calibration`): each model's held-out
values give it a robust centre and scale (median; 1.4826 x the median absolute deviation, no
smaller than the spread sqrt(d / 2n) that the frames' own noise gives a per-frame average of n
frames of d features under a perfect model); each held-out value gets a score z against the
centre and scale of its model's other held-out values (it is kept out of its own normaliser, as a
new window is, and only where at least `POOLED_FROM` others make that normaliser: with two, one
close pair makes any third value a wild score); the scores of every kind model are pooled, and their split-conformal
threshold z* at `false_unknown_rate` (the largest score where there are too few), but never
below the normal quantile of that rate (the least a window's own frame noise calls for; that
quantile alone where no model has windows enough), makes each
model's threshold centre - z* scale. Pooled, since one kind in one skill has a handful of windows,
too few for a quantile of its own, and the left tails are heavy (a window a model fits badly can
score thousands of nats per frame below the rest): a mean and standard deviation follow such a
window, a plain median and deviation ignore the tail. Adding a kind recalibrates all.
The posterior over the known kinds plus "unknown" is the softmax of the kinds' window
log-likelihoods and, for "unknown", the window's scored frame count times the best kind's
threshold (the density at which a window stops being explained), under a uniform prior.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import warnings
import zlib
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import norm

from introspection.evaluation.metrics import anomaly_score_curve
from introspection.parallel import run_jobs
from introspection.skills.calibration import conformal_threshold
from introspection.skills.training import fold_plan, run_fold

UNKNOWN = "unknown"


# labelled windows of a kind in a skill to learn it there: leave-one-out then gives at least two
# held-out values, each from a model of two windows or more
MIN_WINDOWS = 3
# held-out values of a model needed beside each one for its score to join the pooled calibration
POOLED_FROM = 4
# the VAR kind models' prior precision on their dynamics: the paper's K, not the skills' weaker
# `dynamics_precision`. A kind has a handful of windows of tens of frames; with the skills' K =
# 0.1 its models overfit them, their held-out windows score lower, the thresholds fall with them,
# and a kind never trained (the tests' "buzz") passes for a known one
KIND_DYNAMICS_PRECISION = 10.0


@dataclass
class KindModel:
    """A kind's scorer in one skill and alarm cause, its per-frame log-likelihood threshold and facts about its
    training (trials, windows taken at the onset for want of an alarm, held-out per-frame values)."""

    scorer: object
    threshold: float
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class KindDecision:
    kind: str                 # a known kind or UNKNOWN
    posterior: dict           # over the known kinds and UNKNOWN
    per_frame: dict           # the skill's kind models' log-likelihood of the window per scored frame
    frames: int               # window frames


class AnomalyKinds:
    """The kind models of a library and the window they read (see the module docstring)."""

    def __init__(self, frame_rate_hz: float, lead_s: float = 0.05, hold_s: float = 0.15,
                 false_unknown_rate: float = 0.05, models: dict | None = None):
        if not (lead_s >= 0 and hold_s >= 0 and math.isfinite(lead_s + hold_s)):
            raise ValueError(f"kind window: lead_s and hold_s must be finite and >= 0, got {lead_s!r}, {hold_s!r}")
        if not 0 < false_unknown_rate < 1:
            raise ValueError(f"false_unknown_rate must lie in (0, 1), got {false_unknown_rate!r}")
        self.frame_rate_hz = float(frame_rate_hz)
        self.lead_s, self.hold_s = float(lead_s), float(hold_s)
        self.false_unknown_rate = float(false_unknown_rate)
        self.z = math.inf       # the pooled calibration's score threshold (see the module docstring)
        self.bound = None       # the false-unknown rate it guarantees
        self.lead = max(1, int(round(lead_s * self.frame_rate_hz)))  # the alarm frame included
        self.hold = int(round(hold_s * self.frame_rate_hz))
        # kind -> alarm key (skill and cause, `alarm_key`) -> model
        self.models: dict[str, dict[str, KindModel]] = {n: dict(m) for n, m in (models or {}).items()}

    def window(self, rows: np.ndarray, alarm: int) -> np.ndarray:
        """The window of a segment's feature rows for an alarm at frame index `alarm`."""
        return rows[max(0, alarm + 1 - self.lead): alarm + 1 + self.hold]

    def classify(self, window: np.ndarray, where: str) -> KindDecision:
        """The kind of an alarm from its window of standardised feature rows; `where`: the
        alarm's skill and cause (`alarm_key`)."""
        if not self.models:
            raise ValueError("no anomaly kind has been learned: add one with SkillLibrary.add_anomaly_kind")
        window = np.asarray(window, dtype=float)
        mine = {name: per_key[where] for name, per_key in self.models.items() if where in per_key}
        lls, per_frame = {}, {}
        # one BLAS thread: the products are small, and in a control loop more threads only
        # contend (a decision took 100 to 200 ms with two on a busy 2-core machine, 1.4 ms with one)
        with _blas().limit(limits=1):
            for name, m in mine.items():
                scored = len(window) - m.scorer.order
                if scored > 0:
                    lls[name] = float(m.scorer.cumulative(window)[-1])
                    per_frame[name] = lls[name] / scored
        posterior = dict.fromkeys(self.models, 0.0)
        if not lls:   # no kind known for this skill and cause, or no frame to judge by
            return KindDecision(UNKNOWN, {**posterior, UNKNOWN: 1.0}, per_frame, len(window))
        best = max(lls, key=lls.get)
        lls[UNKNOWN] = (len(window) - mine[best].scorer.order) * mine[best].threshold
        top = max(lls.values())
        weights = {n: math.exp(v - top) for n, v in lls.items()}
        total = sum(weights.values())
        posterior.update({n: w / total for n, w in weights.items()})
        kind = best if per_frame[best] >= mine[best].threshold else UNKNOWN
        return KindDecision(kind, posterior, per_frame, len(window))

    # ------------------------------------------------------------------ training
    def train_kind(self, library, name: str, trials, n_jobs: int = 1) -> dict[str, KindModel]:
        """Learn kind `name` from labelled anomalous trials of that kind (see the module
        docstring): its model in each skill and alarm cause (`alarm_key`) where it was met at
        least MIN_WINDOWS times."""
        if not name or name == UNKNOWN:
            raise ValueError(f"anomaly kind name {name!r}: give a non-empty name other than {UNKNOWN!r}")
        by_key: dict[str, list] = {}
        for trial in trials:
            label = trial.anomaly or {}
            if label.get("kind") != name:
                raise ValueError(f"trial {trial.name!r}: labelled {label.get('kind')!r}, not {name!r} "
                                 "(label it with `introspect label`)")
            if label.get("onset_s") is None:
                raise ValueError(f"trial {trial.name!r}: anomaly {name!r} has no onset_s "
                                 "(label its onset with `introspect label`)")
            if not (math.isfinite(label["onset_s"]) and label["onset_s"] >= 0):
                raise ValueError(f"trial {trial.name!r}: anomaly {name!r} has onset_s {label['onset_s']!r}, not "
                                 "seconds from the trial's first sample (label it with `introspect label`)")
            window, alarmed, where = alarm_window(library, self, trial)
            if window is None or len(window) <= library.config.lag + 1:
                warnings.warn(f"trial {trial.name!r}: no skill segment with frames to read runs at "
                              f"its onset {label['onset_s']:g} s; left out of kind {name!r}")
                continue
            by_key.setdefault(where, []).append((window, alarmed))
        learned = {where: pairs for where, pairs in by_key.items() if len(pairs) >= MIN_WINDOWS}
        for where, pairs in by_key.items():
            if where not in learned:
                warnings.warn(f"anomaly kind {name!r} met {len(pairs)} time(s) in {where!r}, "
                              f"fewer than {MIN_WINDOWS}: not learned there")
        if not learned:
            raise ValueError(f"anomaly kind {name!r}: no skill and alarm cause with {MIN_WINDOWS} or more "
                             "usable labelled windows; record and label more trials of it")
        self.models[name] = {where: self._fit(library, name, where, pairs, n_jobs)
                             for where, pairs in learned.items()}
        self.calibrate()
        return self.models[name]

    def _fit(self, library, name: str, where: str, pairs, n_jobs: int) -> KindModel:
        """The final model on every window, inner-fold models for the held-out per-frame values,
        and the conformal threshold on them. Scored with no outlier density: a frame no state
        explains would otherwise cost every kind the same bounded amount, so that a window that
        no kind fits well ties them all at that floor, and a threshold below it calls nothing
        unknown."""
        windows = [w for w, _ in pairs]
        settings = dataclasses.replace(library.settings, outlier_rate=0.0, dynamics_precision=KIND_DYNAMICS_PRECISION)
        lag = library.config.lag
        seed = int(np.random.SeedSequence([settings.seed, 0x6B696E64, zlib.crc32(name.encode()),
                                           zlib.crc32(where.encode())]).generate_state(1)[0])
        floor = None if library.noise_floor is None or settings.noise_floor == 0 else library.noise_floor
        # leave-one-out: the held-out models are as close to the final one as they can be (a kind
        # has few windows, and short ones: each fit is cheap)
        folds = [held for held in fold_plan(len(windows), len(windows), seed) if 0 < len(held) < len(windows)]
        # run_jobs: one BLAS thread in every fold, so the held-out values (and the thresholds)
        # do not depend on the machine's thread settings or on n_jobs
        results = run_jobs([(run_fold, (library.config, settings, windows, held, seed + f, floor))
                            for f, held in enumerate([()] + folds)], n_jobs)
        held = [float(c[-1]) / (len(windows[i]) - lag) for _, _, curves in results[1:] for i, c in curves.items()]
        noise = math.sqrt(windows[0].shape[1] / (2.0 * min(len(w) - lag for w in windows)))
        centre, scale = robust_centre_scale(held, noise)
        return KindModel(results[0][0], -math.inf, {
            "trials": len(windows), "windows_at_onset": sum(not a for _, a in pairs),
            "held_out_per_frame": held, "noise": noise, "centre": centre, "scale": scale, **results[0][1]})

    def calibrate(self) -> None:
        """Pool the held-out scores of every kind model, set z* and each model's threshold."""
        scores = []
        for per_key in self.models.values():
            for m in per_key.values():
                held = m.info["held_out_per_frame"]
                if len(held) <= POOLED_FROM:
                    continue
                for i, v in enumerate(held):
                    centre, scale = robust_centre_scale(held[:i] + held[i + 1:], m.info["noise"])
                    scores.append((centre - v) / scale)
        floor = float(norm.ppf(1.0 - self.false_unknown_rate))
        if scores:
            z, self.bound = conformal_threshold(scores, self.false_unknown_rate)
            self.z = max(z, floor)
        else:   # no model with windows enough to calibrate on: the noise's quantile alone
            self.z, self.bound = floor, None
        for per_key in self.models.values():
            for m in per_key.values():
                m.threshold = m.info["centre"] - self.z * m.info["scale"]

    # ------------------------------------------------------------------ persistence
    def to_dict(self, files: dict[tuple[str, str], str]) -> dict:
        """The JSON entry; files[(kind, key)] names each model's arrays file."""
        return {"lead_s": self.lead_s, "hold_s": self.hold_s, "false_unknown_rate": self.false_unknown_rate,
                "z": self.z, "bound": self.bound,
                "kinds": {n: {key: {"file": files[(n, key)], "threshold": m.threshold, "info": m.info}
                              for key, m in per_key.items()}
                          for n, per_key in self.models.items()}}

    @classmethod
    def from_dict(cls, d: dict, frame_rate_hz: float, load_scorer) -> "AnomalyKinds":
        kinds = cls(frame_rate_hz, d["lead_s"], d["hold_s"], d["false_unknown_rate"])
        kinds.z, kinds.bound = float(d["z"]), d["bound"]
        for name, per_key in d["kinds"].items():
            kinds.models[name] = {key: KindModel(load_scorer(e["file"]), float(e["threshold"]), e.get("info", {}))
                                  for key, e in per_key.items()}
        return kinds


@functools.cache
def _blas():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()   # made once: it inspects the loaded libraries


def robust_centre_scale(values, noise: float) -> tuple[float, float]:
    """Median and 1.4826 x the median absolute deviation of `values`, the scale at least `noise`."""
    v = np.asarray(values, dtype=float)
    centre = float(np.median(v))
    return centre, max(1.4826 * float(np.median(np.abs(v - centre))), noise)


def alarm_key(skill: str, overtime: bool) -> str:
    """Where kind models are learned and consulted: the alarm's skill and its cause, the skill's
    overtime (a guarded move that met nothing) or its signals."""
    return f"{skill} (overtime)" if overtime else skill


def overtime_frames(library, skill: str) -> float:
    """The model frames after which `skill` is over its overtime (inf: no overtime)."""
    factor = library.settings.overtime
    return factor * len(library.skills[skill].expected.mu) if factor > 0 else math.inf


def alarm_frame(library, rows: np.ndarray, skill: str, first: int) -> int | None:
    """The frame index of a segment's feature `rows` of `skill` at which the library's detector
    raises an alarm at or after frame `first`: `consecutive` anomalous frames in a row (frame
    score above the threshold, or the skill over its overtime), as the plugin counts them."""
    model = library.skills.get(skill)
    if model is None or len(rows) <= library.config.lag:
        return None
    z = anomaly_score_curve(model.scorer.cumulative(rows), model.expected)
    t = np.arange(1, len(rows) + 1)
    flagged = ((t > library.config.lag) & (z > library.threshold_for(skill))) | (t > overtime_frames(library, skill))
    run = 0
    for i, bad in enumerate(flagged):
        run = run + 1 if bad else 0
        if run >= library.consecutive and i >= first:
            return i
    return None


def alarm_window(library, kinds: AnomalyKinds, trial):
    """(window, alarmed, where) of a labelled trial: the window at the first alarm at or after
    its onset (in the onset's skill segment or a later one), else at its onset (alarmed False),
    and the alarm's `alarm_key`; window None when no skill runs at the onset."""
    onset_tick = int(round(trial.anomaly["onset_s"] * trial.rate_hz))
    segments = [s for s in trial.skills if s.name in library.skills and s.end > onset_tick]
    if not segments or segments[0].start > onset_tick + trial.rate_hz:
        return None, False, None
    rows = []
    for j, seg in enumerate(segments):
        sl = slice(seg.start, seg.end)
        rows.append(library.segment_features(trial.wrench[sl],
                                             trial.pose[sl] if library.config.with_pose else None))
        first = max(0, (onset_tick - seg.start) // library.q) if j == 0 else 0
        alarm = alarm_frame(library, rows[-1], seg.name, first)
        if alarm is not None:
            return (kinds.window(rows[-1], alarm), True,
                    alarm_key(seg.name, alarm + 1 > overtime_frames(library, seg.name)))
    alarm = max(0, (onset_tick - segments[0].start) // library.q) + library.consecutive - 1
    return (kinds.window(rows[0], alarm), False,
            alarm_key(segments[0].name, alarm + 1 > overtime_frames(library, segments[0].name)))
