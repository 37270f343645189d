"""Options shared by `introspect train`, `evaluate` and `crossval`: loading trials and the
training settings."""
from __future__ import annotations

import argparse
import sys
import warnings
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import numpy as np

from introspection.commands.memory_check import check_memory
from introspection.commands.whole_number import at_least, seed
from introspection.datasets import load_trials
from introspection.datasets.split_bags import group_split_bags
from introspection.datasets.trial import not_nominal
from introspection.skills import TrainingSettings
from introspection.skills.config import SettingError


def add_min_skill_samples_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--min-skill-samples", type=at_least(0), default=2, metavar="N",
                        help="drop skills shorter than N samples from every trial (HIRO's one-sample "
                             "align from S-22 on; 0 keeps every skill); default 2")


def add_data_options(parser: argparse.ArgumentParser) -> None:
    add_min_skill_samples_option(parser)
    parser.add_argument("--skip-bad", action="store_true",
                        help="leave out trials that cannot be read (and nominal DATA that are not nominal: "
                             "failed, aborted or labelled anomalous), with a warning, instead of stopping")
    parser.add_argument("--skills", help="comma-separated skills to model (default: every skill of the "
                                         "training trials)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def add_training_options(parser: argparse.ArgumentParser, calibration_option: bool = False) -> None:
    """The training settings' options; `calibration_option`: the command also takes --calibration trials."""
    d = TrainingSettings()
    held_out = "on the held-out inner-fold trials, or on the --calibration trials" if calibration_option \
        else "on the held-out inner-fold trials"
    parser.add_argument("--sweeps", type=int, default=d.sweeps, help=f"Gibbs sweeps per model (default {d.sweeps})")
    parser.add_argument("--seed", type=seed, default=d.seed, help=f"seed (default {d.seed})")
    parser.add_argument("--inner-folds", type=int, default=d.folds, metavar="K",
                        help=f"inner k-fold giving the expected curves (default {d.folds})")
    parser.add_argument("--model-rate", type=float, default=d.model_rate_hz, metavar="HZ",
                        help=f"rate the features are averaged down to, 0 keeps the recorded rate "
                             f"(default {d.model_rate_hz:g})")
    parser.add_argument("--truncation", type=int, default=d.truncation,
                        help=f"states of the weak-limit sticky HDP (default {d.truncation})")
    parser.add_argument("--false-alarm-rate", type=float, metavar="A",
                        help=f"share of nominal trials the calibrated threshold may flag (split-conformal "
                             f"{held_out}; default {d.false_alarm_rate:g}"
                             + (", and when recalibrating a --library its own)" if calibration_option else ")"))
    parser.add_argument("--paper-threshold", action="store_true",
                        help="the paper's threshold mu - k sigma instead of the calibrated one")
    parser.add_argument("--k", type=float, default=d.k,
                        help=f"k of the paper's threshold mu - k sigma (default {d.k:g})")
    parser.add_argument("--consecutive", type=int, default=d.consecutive,
                        help="anomalous model frames in a row that raise an anomaly, the operating "
                             f"point the threshold is calibrated for (default {d.consecutive})")
    parser.add_argument("--noise-floor", type=float, default=d.noise_floor, metavar="F",
                        help="widen every state's covariance by F x the recordings' own noise "
                             f"(0: off; default {d.noise_floor:g})")
    parser.add_argument("--resolution", type=float, default=d.resolution, metavar="R",
                        help="every feature's floor is at least R of its training spread, so no model "
                             f"wins a frame by resolving finer (0: the noise floor alone; default {d.resolution:g})")
    parser.add_argument("--window", type=float, default=d.window_s, metavar="SECONDS",
                        help="also score the log-likelihood of the last SECONDS of frames against the "
                             f"held-out spread of such windows (0: the cumulative score alone; default {d.window_s:g})")
    parser.add_argument("--outlier-rate", type=float, default=d.outlier_rate, metavar="EPS",
                        help="share of frames scored as outliers, uniform over the feature range, "
                             f"so one odd frame costs a bounded number of nats (0: off; default {d.outlier_rate:g})")
    parser.add_argument("--outlier-tail", type=float, default=d.outlier_tail, metavar="SCALE",
                        help="outside the feature range the outlier density falls off with this scale "
                             "(standardised units), so a frame far outside costs more than one just outside "
                             f"(0: a bounded cost; default {d.outlier_tail:g})")
    parser.add_argument("--frame-evidence-cap", type=float, default=d.frame_evidence_cap, metavar="NATS",
                        help="identification counts at most NATS of one model frame against a model, "
                             f"behind that frame's best model (0: uncapped; default {d.frame_evidence_cap:g})")
    parser.add_argument("--dynamics-precision", type=float, default=d.dynamics_precision, metavar="K",
                        help="column precision K of the VAR models' prior on their dynamics, "
                             "A ~ MN(0, Sigma, K I): larger shrinks them harder towards zero "
                             f"(default {d.dynamics_precision:g}; the paper's: 10)")
    parser.add_argument("--robust-expected", action="store_true",
                        help="expected curves from the median and median absolute deviation of the "
                             "held-out curves, not their mean and standard deviation")
    parser.add_argument("--max-segment-seconds", type=float, default=d.max_segment_s, metavar="S",
                        help="model at most S seconds of each training segment, in chunks spread from "
                             "its start to its end; held-out curves and the threshold use the segments "
                             f"whole (0: all; default {d.max_segment_s:g})")
    parser.add_argument("--chunk-seconds", type=float, default=d.chunk_s, metavar="C",
                        help="length of those chunks, at least (C >= S: the first S seconds alone; "
                             f"default {d.chunk_s:g})")
    parser.add_argument("--jobs", type=at_least(1), default=1, help="parallel worker processes (default 1)")
    add_scheduler_option(parser)


def add_first_seconds_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--first-seconds", type=float, metavar="S",
                        help="score each evaluated trial over its first S seconds alone, as if its "
                             "recording ended there: for nominal and anomalous recordings of "
                             "different lengths, whose longer ones would otherwise have more frames "
                             "to reach a large score in (default: whole recordings)")


def check_first_seconds(args) -> None:
    if args.first_seconds is not None and not args.first_seconds > 0:
        raise ValueError(f"--first-seconds must be positive, got {args.first_seconds:g}")


def first_seconds(trials, args) -> list:
    """The trials cut to their first --first-seconds (all of them without the option)."""
    check_first_seconds(args)
    if args.first_seconds is None:
        return list(trials)
    return [t.first(args.first_seconds) for t in trials]


def length_mismatch(nominal, anomalous, first_seconds: float | None = None) -> str | None:
    """A note for the user when the nominal and anomalous recordings (as scored: cut to
    `first_seconds`) differ in median length by more than twice: a trial's statistic is a largest
    value over its frames, so the AUC then ranks partly by length (README, HIRO 2016)."""
    if not nominal or not anomalous:
        return None
    cap = first_seconds if first_seconds is not None else float("inf")
    n, a = ([min(len(t) / t.rate_hz, cap) for t in side] for side in (nominal, anomalous))
    ratio = float(np.median(n) / np.median(a))
    if 0.5 <= ratio <= 2.0:
        return None
    return (f"note: the nominal trials run {min(n):.3g} to {max(n):.3g} s, the anomalous {min(a):.3g} to "
            f"{max(a):.3g} s; a trial's statistic is its largest frame score, so the AUC ranks them "
            "partly by length: the length-matched AUC compares each pair over the same seconds, and "
            f"--first-seconds {min(n + a):.3g} scores every trial over the same first seconds")


def add_scheduler_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run the training jobs on the Dask scheduler at ADDRESS (tcp://HOST:PORT; "
                             "needs the cluster extra, workers with this project installed), not in "
                             "--jobs local processes; the same results")


# the option that sets each training setting, for errors that name what the user typed
SETTING_OPTIONS = {"sweeps": "--sweeps", "seed": "--seed", "folds": "--inner-folds", "model_rate_hz": "--model-rate",
                   "truncation": "--truncation", "k": "--k", "robust_expected": "--robust-expected",
                   "threshold": "--paper-threshold", "false_alarm_rate": "--false-alarm-rate",
                   "consecutive": "--consecutive", "noise_floor": "--noise-floor", "resolution": "--resolution",
                   "outlier_rate": "--outlier-rate", "outlier_tail": "--outlier-tail", "window_s": "--window",
                   "max_segment_s": "--max-segment-seconds", "chunk_s": "--chunk-seconds",
                   "frame_evidence_cap": "--frame-evidence-cap", "dynamics_precision": "--dynamics-precision"}


@contextmanager
def options_named():
    """A training setting refused inside is reported under its option (`SETTING_OPTIONS`)."""
    try:
        yield
    except SettingError as exc:
        if exc.name not in SETTING_OPTIONS:
            raise
        raise ValueError(f"{SETTING_OPTIONS[exc.name]} {exc.requirement}") from None


def settings_from(args) -> TrainingSettings:
    with options_named():
        return TrainingSettings(sweeps=args.sweeps, seed=args.seed, folds=args.inner_folds,
                                model_rate_hz=args.model_rate, truncation=args.truncation, k=args.k,
                                robust_expected=args.robust_expected,
                                threshold="paper" if args.paper_threshold else "conformal",
                                false_alarm_rate=(TrainingSettings.false_alarm_rate if args.false_alarm_rate is None
                                                  else args.false_alarm_rate), consecutive=args.consecutive,
                                noise_floor=args.noise_floor, resolution=args.resolution,
                                outlier_rate=args.outlier_rate, outlier_tail=args.outlier_tail,
                                window_s=args.window, max_segment_s=args.max_segment_seconds,
                                chunk_s=args.chunk_seconds, frame_evidence_cap=args.frame_evidence_cap,
                                dynamics_precision=args.dynamics_precision)


def skills_from(args) -> list[str] | None:
    if not args.skills:
        return None
    names = [s.strip() for s in args.skills.split(",") if s.strip()]
    if not names:
        raise ValueError(f"--skills {args.skills!r} names no skill")
    return names


def show_progress(args) -> bool | str:
    """A bar on a terminal, a line every few minutes in a log (`introspection.progress`), or
    nothing with --quiet."""
    if args.quiet:
        return False
    return True if sys.stderr.isatty() else "log"


@contextmanager
def warnings_on_stderr():
    """Warnings raised inside (unreadable trials, a calibration that cannot reach its rate) as
    one `warning: ...` line each on stderr, after the block, also when it stops with an error:
    they often say why (a kind met too few times in each skill)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            for w in caught:
                print(f"warning: {w.message}", file=sys.stderr)


def load_all(paths, args, what: str = "DATA", topics=None, nominal: bool = False) -> list:
    """The trials under every path, in the order given (a ROS bag read with `topics`, see
    `bag_options.topics_from`; the parts of a split ROS 1 recording as one trial); unreadable trials, and with `nominal` trials that are not nominal
    (`Trial.not_nominal`), stop the command or, with --skip-bad, are reported on stderr and left out.
    Trials too big for the memory available are refused before any is read (`memory_check`)."""
    trials = []
    with warnings_on_stderr():
        check_memory(paths, what)
        for path in group_split_bags(paths):
            trials += load_trials(path, skip_bad=args.skip_bad, min_skill_samples=args.min_skill_samples,
                                  topics=topics)
        if nominal:
            trials = nominal_only(trials, what, args.skip_bad)
    if not trials:
        raise ValueError(f"{what}: no trials")
    return unique_names(trials, what)


def unique_names(trials, what: str) -> list:
    """The trials, those that share a name (the 0000-nominal of two `simulate` folders) renamed
    with their parent folders, as many as tell them apart (`a/0000-nominal`): names key the
    results. The same folder or bag given twice is an error."""
    sources = [Path(t.source).resolve() if t.source is not None else None for t in trials]
    twice = sorted({str(s) for s in sources if s is not None and sources.count(s) > 1})
    if twice:
        raise ValueError(f"{what}: trial(s) given more than once: {', '.join(twice)}")
    names = [t.name for t in trials]
    for depth in range(1, max((len(s.parts) for s in sources if s is not None), default=0)):
        shared = {n for n in names if names.count(n) > 1}
        if not shared:
            break
        names = [n if n not in shared or s is None else "/".join(s.parent.parts[-depth:] + (t.name,))
                 for t, s, n in zip(trials, sources, names)]
    return [t if t.name == n else replace(t, name=n) for t, n in zip(trials, names)]


def nominal_only(trials, what: str, skip_bad: bool) -> list:
    """`trials` if all are nominal; otherwise an error naming the others or, with `skip_bad`, the
    nominal ones and a warning naming the others."""
    odd = not_nominal(trials)
    if not odd:
        return list(trials)
    if not skip_bad:
        raise ValueError(f"{what}: trial(s) {', '.join(odd)} are not nominal: train on nominal recordings "
                         "(successes without an anomaly label), or --skip-bad leaves these out with a warning")
    warnings.warn(f"{what}: left out trial(s) {', '.join(odd)}: not nominal", stacklevel=2)
    return [t for t in trials if not t.not_nominal]
