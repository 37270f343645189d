"""The paper's evaluation protocol: skill identification and anomaly detection on trials.

- ``evaluate(library, nominal, anomalous)``: every skill segment of the nominal trials is scored by
  every skill model of the library and identified (accuracy and decision time per skill, overall
  accuracy); every trial, nominal or anomalous, gets the anomaly score of its segments against the
  expected curves of their own skills, and the nominal and anomalous scores give the ROC and AUC.
  A trial's score is the statistic the library's operating point flags (`skills.calibration`: the
  largest frame score held for `consecutive` frames in a row); `alarms` says whether the trial is
  flagged at that operating point (score above the library's threshold, or a skill that another
  followed running over `overtime` times its longest training segment: a trial's last segment
  ends with the recording, as HIRO's mates do, so its length is not judged).
  A segment too short to score (fewer feature frames than the model order plus two, the same rule
  as in training) or of a skill the library lacks is skipped and counted, and so is a segment of an
  anomalous trial without the pose a pose configuration needs (a nominal one raises); a trial
  with no scorable segment gets no score and is listed.
- ``crossval(trials, anomalous, folds, configs, settings)``: outer k-fold over the nominal trials
  (``folds == len(trials)`` is leave-one-out). Per configuration and fold, a library is trained on
  the other folds and scores the held-out trials, so every nominal result comes from a model that
  did not see the trial. The anomalous trials are dealt to the fold libraries round robin (the j-th
  anomalous trial, in name order, is scored by the library of fold j mod k), so each is scored once
  by a library of the same training size as the nominal trials'.

The chains of every (configuration, fold) library, then the scoring of every fold, run as
independent jobs (`introspection.parallel`: local processes or a Dask cluster); each chain's seed
is fixed by the settings' seed, the fold, the skill and the inner fold, so a parallel or cluster
run equals a serial one.
"""
from __future__ import annotations

import os
import sys
import time
import warnings
import zlib
from dataclasses import dataclass, field, replace
from typing import Iterable, Sequence

import numpy as np

from introspection.checkpoint import Checkpoint
from introspection.datasets.trial import RECOVERY_SEGMENT, checked_trials, refuse_implausible
from introspection.evaluation.metrics import (ExpectedCurve, Identification, anomaly_score_curve, auc_interval,
                                              identify, pairs_standard_error, summary, tied_at_end)
from introspection.parallel import SchedulerError, run_jobs
from introspection.skills.calibration import segment_statistic, streak_minimum
from introspection.skills.config import TrainingSettings, get_config
from introspection.skills.library import SkillLibrary
from introspection.skills.signals import pose_missing
from introspection.skills.training_skills import CASE_CLASH, training_skills


@dataclass
class Scored:
    """Everything one library said about a set of trials (kept in memory for plots)."""

    identifications: list[Identification] = field(default_factory=list)
    nominal_scores: dict[str, float] = field(default_factory=dict)      # trial name -> score
    anomalous_scores: dict[str, float] = field(default_factory=dict)
    nominal_alarms: dict[str, bool] = field(default_factory=dict)       # flagged at the library's
    anomalous_alarms: dict[str, bool] = field(default_factory=dict)     # operating point
    curves: dict[str, list[np.ndarray]] = field(default_factory=dict)   # own-model curves, nominal
    anomalous_curves: dict[str, list[np.ndarray]] = field(default_factory=dict)
    skipped_segments: int = 0   # too short to score, or of a skill the library lacks
    no_pose_segments: int = 0   # of anomalous trials (a nominal one without pose is an error)
    unscored_trials: dict[str, str] = field(default_factory=dict)   # trial name -> why not scored
    calibration: dict | None = None   # the operating point of the library that scored (crossval)
    identified: dict[str, dict[str, str]] = field(default_factory=dict)  # trial -> skill -> model
    # trial name -> (seconds, statistic): the trial's statistic over its frames up to each time,
    # and its scored length in seconds, for the length-matched AUC
    nominal_running: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    anomalous_lengths: dict[str, float] = field(default_factory=dict)


class NoPose(ValueError):
    """A segment without the pose that the library's configuration needs."""


def segment_curves(library: SkillLibrary, trial, seg):
    """Curves of one segment under every model, or None when it is too short to score."""
    if seg.name not in library.skills or len(seg) < library.q * (library.config.lag + 2):
        return None
    pose = trial.pose[seg.slice]
    if library.config.with_pose and pose_missing(pose):
        raise NoPose(f"trial {trial.name!r}: no pose recorded in skill {seg.name!r}, "
                     f"configuration {library.config.name} needs it")
    refuse_implausible(trial, seg, library.config.with_pose)
    curves = library.curves(trial.wrench[seg.slice], pose)
    if len(curves[seg.name]) < library.config.lag + 2:  # rows lost to missing samples
        return None
    return curves


def identify_segment(library: SkillLibrary, trial, seg, curves) -> Identification:
    """The identification of one nominal segment from its `curves` under every model."""
    # models that every frame eludes alike tie on the outlier floor: the uncontaminated
    # likelihood then says which is least wrong
    if tied_at_end(curves):
        curves = library.curves(trial.wrench[seg.slice], trial.pose[seg.slice], outliers=False)
    return identify(curves, seg.name, library.settings.frame_evidence_cap)


def score_trials(library: SkillLibrary, nominal: Iterable = (), anomalous: Iterable = (),
                 out: Scored | None = None) -> Scored:
    """Identify the nominal trials' segments and score every trial; adds to ``out`` if given."""
    out = out or Scored()
    lag, consecutive = library.config.lag, library.consecutive
    overtime = library.settings.overtime
    for trials, is_nominal in ((nominal, True), (anomalous, False)):
        for trial in trials:
            scores, alarm, running, no_pose = [], False, [], False
            for seg in trial.skills:
                try:
                    curves = segment_curves(library, trial, seg)
                except NoPose:
                    if is_nominal:
                        raise
                    out.no_pose_segments += 1
                    no_pose = True
                    continue
                if curves is None:
                    out.skipped_segments += 1
                    continue
                own = curves[seg.name]
                if is_nominal:
                    result = identify_segment(library, trial, seg, curves)
                    out.identifications.append(result)
                    out.identified.setdefault(trial.name, {})[seg.name] = result.identified
                (out.curves if is_nominal else out.anomalous_curves).setdefault(seg.name, []).append(own)
                expected = library.skills[seg.name].expected
                z = anomaly_score_curve(own, expected)
                scores.append(segment_statistic(z, lag, consecutive))
                if is_nominal:
                    running.append(_frame_statistics(trial, seg, z, lag, consecutive, library.q))
                alarm |= scores[-1] > library.threshold_for(seg.name)
                # the introspector's overtime rule: a skill far longer than any training one; a
                # trial's last segment ends with the recording, not with a skill's own end, so its
                # length says nothing about the skill
                last = seg is trial.skills[-1]
                alarm |= overtime > 0 and not last and len(own) > overtime * len(expected)
            if not scores:
                out.unscored_trials[trial.name] = _unscored_reason(library, trial, no_pose)
                continue
            (out.nominal_scores if is_nominal else out.anomalous_scores)[trial.name] = max(scores)
            if is_nominal:
                times, stats = (np.concatenate(x) for x in zip(*running))
                out.nominal_running[trial.name] = (times, np.maximum.accumulate(stats))
            else:
                out.anomalous_lengths[trial.name] = float(trial.t[-1] - trial.t[0]) if len(trial.t) else 0.0
            (out.nominal_alarms if is_nominal else out.anomalous_alarms)[trial.name] = bool(alarm)
    return out


def _unscored_reason(library: SkillLibrary, trial, no_pose: bool) -> str:
    """Why a trial got no score: no pose where the configuration needs it, no segment of the
    library's skills long enough, or samples missing (NaN, inf) where one is."""
    if no_pose:
        return f"no pose recorded, configuration {library.config.name} needs it"
    own = [seg.name for seg in trial.skills if seg.name != RECOVERY_SEGMENT]
    if own and not set(own) & set(library.skills):
        return (f"none of its skills ({', '.join(dict.fromkeys(own))}) is among the library's "
                f"({', '.join(library.skills)}): a trial of another task")
    need = library.q * (library.config.lag + 2)
    if any(seg.name in library.skills and len(seg) >= need for seg in trial.skills):
        return "samples missing (NaN or infinite) in every segment of the library's skills long enough to score"
    return "no segment of the library's skills long enough to score"


def _frame_statistics(trial, seg, z, order: int, consecutive: int, q: int) -> tuple[np.ndarray, np.ndarray]:
    """(seconds since the trial's first sample, statistic) of each run of `consecutive` frames of
    one segment (as in `segment_statistic`), timed at the last sample of the run's last frame."""
    runs = streak_minimum(np.asarray(z, float)[order:], consecutive)
    start = float(trial.t[seg.start] - trial.t[0])
    frames = order + consecutive + np.arange(len(runs))   # frames seen when each run completes
    return start + (frames * q - 1) / trial.rate_hz, runs


def length_matched_auc(nominal_running: dict, anomalous_scores: dict,
                       anomalous_lengths: dict) -> tuple[float, float] | None:
    """The share of (anomalous, nominal) pairs, ties one half, in which the anomalous trial's
    statistic exceeds the nominal one's over the nominal trial's first as many seconds as the
    anomalous recording lasted (its whole when it is shorter): each pair compared as an online
    detector would have seen both after the same time. With failures recorded shorter than
    successes (a robot stops on a failure) the whole-recording AUC pits a short recording's
    largest frame score against a long one's, and ranks partly by length. Returns (value,
    DeLong's standard error over the pairs), None without a pair."""
    if not anomalous_scores or not nominal_running:
        return None
    psi = np.empty((len(anomalous_scores), len(nominal_running)))
    for a, (name, x) in enumerate(anomalous_scores.items()):
        for j, (times, stats) in enumerate(nominal_running.values()):
            i = int(np.searchsorted(times, anomalous_lengths[name], side="right"))
            y = stats[i - 1] if i else -np.inf
            psi[a, j] = 0.5 if x == y else float(x > y)
    return float(psi.mean()), pairs_standard_error(psi)


def result_json(scored: Scored, skills: Sequence[str]) -> dict:
    """The evaluate JSON (docs/architecture.md, files on disk), with counts of what was skipped
    and the trial scores."""
    have = scored.nominal_scores and scored.anomalous_scores
    out = summary(scored.identifications,
                  list(scored.nominal_scores.values()) if have else None,
                  list(scored.anomalous_scores.values()) if have else None, skills)
    if have:
        value, se = length_matched_auc(scored.nominal_running, scored.anomalous_scores, scored.anomalous_lengths)
        out["anomaly"].update(auc_length_matched=value, auc_length_matched_ci95=auc_interval(value, se))
    out["skipped"] = {"segments_skipped": scored.skipped_segments,
                      "anomalous_segments_without_pose": scored.no_pose_segments,
                      "unscored_trials": sorted(scored.unscored_trials)}
    out["scores"] = {"nominal": _finite(scored.nominal_scores), "anomalous": _finite(scored.anomalous_scores)}
    out["identified"] = dict(sorted(scored.identified.items()))
    out["alarms"] = {"nominal": dict(sorted(scored.nominal_alarms.items())),
                     "anomalous": dict(sorted(scored.anomalous_alarms.items()))}
    return out


def _finite(scores: dict) -> dict:
    """Scores by trial name for JSON: a trial too short for a run of anomalous frames (-inf) is null."""
    return {k: (v if np.isfinite(v) else None) for k, v in sorted(scores.items())}


def evaluate(library: SkillLibrary, nominal_trials, anomalous_trials=()) -> dict:
    """The evaluate JSON for one trained library (the anomaly entry is None without anomalous
    trials or without a scorable trial on either side)."""
    nominal_trials = checked_trials(nominal_trials, "evaluate: nominal trials")
    anomalous_trials = checked_trials(anomalous_trials, "evaluate: anomalous trials")
    if not nominal_trials:
        raise ValueError("evaluate: no nominal trials")
    scored = score_trials(library, nominal_trials, anomalous_trials)
    if not scored.identifications:
        raise ValueError("evaluate: no nominal segment long enough to score, of the library's skills "
                         f"{list(library.skills)}")
    return result_json(scored, list(library.skills))


# -- cross-validation ---------------------------------------------------------------------------
def outer_folds(n: int, folds: int, seed: int) -> list[np.ndarray]:
    """Held-out trial indices of each outer fold (a seeded shuffle split into ``folds`` parts)."""
    if int(folds) != folds or not 2 <= folds <= n:
        raise ValueError(f"folds must be a whole number between 2 and the number of nominal trials "
                         f"({n}), got {folds!r}")
    order = np.random.default_rng(np.random.SeedSequence([seed, 0x0F01D])).permutation(n)
    return [np.sort(part) for part in np.array_split(order, int(folds))]


def fold_settings(settings: TrainingSettings, fold: int) -> TrainingSettings:
    """The training settings of one outer fold: its own seed, fixed by the base seed."""
    seed = np.random.SeedSequence([settings.seed, zlib.crc32(b"outer-fold"), fold]).generate_state(1)[0]
    return replace(settings, seed=int(seed))


def _scoring_round(jobs, n_jobs, scheduler, show, checkpoint: Checkpoint | None) -> list:
    """The scoring jobs' results; stopped (Ctrl-C, a lost scheduler), it says that a checkpoint
    keeps every chain, as the chains' round says how many it keeps."""
    try:
        return run_jobs(jobs, n_jobs, scheduler, show, "crossval scoring")
    except (KeyboardInterrupt, SchedulerError) as exc:
        if not checkpoint:
            raise
        kept = f"every chain's result is kept in {checkpoint.folder}, a rerun with it runs the scoring alone"
        if isinstance(exc, SchedulerError):
            raise SchedulerError(f"{exc}; {kept}") from None
        print(f"crossval scoring: {kept}", file=sys.stderr)
        raise


def _score_job(lib: SkillLibrary, held, anomalous):
    """The held-out trials' results under one fold's library, with its operating point and, per
    skill, its expected curve and threshold."""
    scored = score_trials(lib, held, anomalous)
    expected = {n: (m.expected, lib.threshold_for(n)) for n, m in lib.skills.items()}
    cal = lib.calibration
    scored.calibration = {"scheme": cal.scheme, "threshold": cal.threshold, "bound": cal.bound,
                          "n_trials": cal.n_trials, "thresholds": dict(cal.thresholds)}
    return scored, expected


@dataclass
class CrossvalRun:
    """The crossval JSON plus, per configuration, the scored results and the first fold's
    expected curves (for the Fig. 3 plots)."""

    result: dict
    scored: dict[str, Scored]
    first_fold_expected: dict[str, dict[str, tuple[ExpectedCurve, float]]]
    first_fold_scored: dict[str, Scored]
    frame_rate_hz: float


def crossval(trials, anomalous=(), folds: int = 5, configs: Sequence[str] = ("shdp-var2-wrench-pose",),
             settings: TrainingSettings | None = None, n_jobs: int = 1, progress: bool | None = None,
             skills: Sequence[str] | None = None, scheduler: str | None = None,
             checkpoint: Checkpoint | None = None, first_seconds: float | None = None) -> dict:
    """The crossval JSON: ``{"configs": {name: evaluate JSON}, "folds", "anomalous_folds",
    "settings", "first_seconds", "seconds" (per configuration, the chains' fitting time summed),
    "wall_seconds"}``; see the module docstring."""
    return run_crossval(trials, anomalous, folds, configs, settings, n_jobs, progress, skills,
                        scheduler, checkpoint, first_seconds).result


def run_crossval(trials, anomalous=(), folds: int = 5, configs: Sequence[str] = ("shdp-var2-wrench-pose",),
                 settings: TrainingSettings | None = None, n_jobs: int = 1, progress: bool | None = None,
                 skills: Sequence[str] | None = None, scheduler: str | None = None,
                 checkpoint: Checkpoint | None = None, first_seconds: float | None = None) -> CrossvalRun:
    """``crossval`` keeping the curves and the first fold's expected curves for plots.

    Two rounds of jobs, in `n_jobs` local processes or on the Dask scheduler at `scheduler`: every
    chain of every (configuration, fold) library, then the scoring of each fold's held-out trials.
    With a `checkpoint` every finished chain's result is kept there, and a rerun runs only the
    chains not in it (the scoring, a small share of the work, runs again). With `first_seconds`
    the held-out and anomalous trials are scored over that many seconds from their start alone
    (`Trial.first`); the libraries train on whole recordings."""
    trials = checked_trials(trials, "crossval: trials")
    anomalous = sorted(checked_trials(anomalous, "crossval: anomalous trials"), key=lambda t: t.name)
    if first_seconds is not None and not first_seconds > 0:
        raise ValueError(f"crossval: first_seconds must be positive, not {first_seconds!r}")
    settings = settings or TrainingSettings()
    configs = list(dict.fromkeys(configs))
    if not configs:
        raise ValueError("crossval: no configurations")
    for c in configs:
        get_config(c)
    plan = outer_folds(len(trials), folds, settings.seed)
    k = len(plan)
    names = training_skills(trials, skills)   # checked, and a case clash warned of, once for every fold
    folds_ = [(c, f, held) for c in configs for f, held in enumerate(plan)]
    show = os.isatty(2) if progress is None else progress
    start = time.perf_counter()
    libraries, chain_jobs, chain_costs = [], [], []
    for c, f, held in folds_:
        held_set = set(held.tolist())
        train = [t for i, t in enumerate(trials) if i not in held_set]
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=CASE_CLASH)
            lib, chains = SkillLibrary.plan_training(train, c, fold_settings(settings, f), skills=names)
        libraries.append((lib, chains, len(chain_jobs)))
        chain_jobs += chains.jobs
        chain_costs += chains.costs
    chain_results = run_jobs(chain_jobs, n_jobs, scheduler, show, "crossval chains", chain_costs, checkpoint)
    with warnings.catch_warnings():
        # a fold's calibration bound is reported in the JSON, not warned about fold by fold
        warnings.simplefilter("ignore")
        for lib, chains, first in libraries:
            lib.finish_training(chains, chain_results[first:first + len(chains.jobs)])

    def scored_part(group):
        return [t.first(first_seconds) for t in group] if first_seconds else list(group)

    score_jobs = [(_score_job, (lib, scored_part(trials[i] for i in held), scored_part(anomalous[f::k])))
                  for (lib, _, _), (_, f, held) in zip(libraries, folds_)]
    results = _scoring_round(score_jobs, n_jobs, scheduler, show, checkpoint)
    elapsed = time.perf_counter() - start
    fit_seconds = {c: 0.0 for c in configs}
    for (_, chains, first), (c, _, _) in zip(libraries, folds_):
        fit_seconds[c] += sum(r[1]["seconds"] for r in chain_results[first:first + len(chains.jobs)])
    out = {"configs": {}, "folds": [[trials[i].name for i in held] for held in plan],
           "anomalous_folds": [[t.name for t in anomalous[f::k]] for f in range(k)],
           "settings": settings.to_dict(), "first_seconds": first_seconds, "seconds": {}}
    scored_all, first_expected, first_scored, rate = {}, {}, {}, None
    for c in configs:
        total, calibrations = Scored(), []
        for (lib, _, _), (jc, f, _), (scored, expected) in zip(libraries, folds_, results):
            if jc != c:
                continue
            lib_skills, rate = list(lib.skills), lib.rate_hz / lib.q
            if f == 0:
                first_expected[c], first_scored[c] = expected, scored
            total.identifications += scored.identifications
            total.nominal_scores.update(scored.nominal_scores)
            total.anomalous_scores.update(scored.anomalous_scores)
            total.nominal_alarms.update(scored.nominal_alarms)
            total.identified.update(scored.identified)
            total.anomalous_alarms.update(scored.anomalous_alarms)
            total.nominal_running.update(scored.nominal_running)
            total.anomalous_lengths.update(scored.anomalous_lengths)
            calibrations.append(dict(scored.calibration, fold=f))
            for src, dst in ((scored.curves, total.curves), (scored.anomalous_curves, total.anomalous_curves)):
                for n, cs in src.items():
                    dst.setdefault(n, []).extend(cs)
            total.skipped_segments += scored.skipped_segments
            total.no_pose_segments += scored.no_pose_segments
            total.unscored_trials.update(scored.unscored_trials)
        scored_all[c] = total
        out["configs"][c] = result_json(total, lib_skills)
        out["configs"][c]["calibration"] = calibrations
        out["seconds"][c] = round(fit_seconds[c], 1)
    out["wall_seconds"] = round(elapsed, 1)
    return CrossvalRun(out, scored_all, first_expected, first_scored, rate)
