"""`introspect train`: train a skill library (one model per skill) on nominal trials and save it;
with `--anomalies`, learn the anomaly kinds of labelled anomalous trials too, and with
`--calibration`, calibrate the threshold on nominal trials held out of training (either also on
an existing `--library`)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from introspection.checkpoint import Checkpoint
from introspection.commands.bag_options import add_topic_options, topics_from
from introspection.commands.output_paths import check_folder
from introspection.commands.trial_options import (SETTING_OPTIONS, add_data_options, add_training_options,
                                                  load_all, settings_from, show_progress, skills_from,
                                                  warnings_on_stderr)
from introspection.skills import CONFIGS, SkillLibrary, TrainingSettings, get_config

USER_ERRORS = (ImportError,)   # rosbags missing for a bag: the message names the extra
DEFAULT_CONFIG = "shdp-var2-wrench-pose"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("data", nargs="*", type=Path, metavar="DATA",
                        help="nominal trials: dataset, group or trial folders (own format or HIRO), or "
                             "ROS bags (see the topic options)")
    parser.add_argument("--out", type=Path, help="library folder to write (default with --library: that one)")
    parser.add_argument("--force", action="store_true",
                        help="overwrite the library an existing --out holds (other than --library's own)")
    parser.add_argument("--anomalies", nargs="+", type=Path, default=[], metavar="DATA",
                        help="labelled anomalous trials (trial.json's anomaly kind and onset_s, see "
                             "`introspect label`): learn their kinds")
    parser.add_argument("--calibration", nargs="+", type=Path, default=[], metavar="DATA",
                        help="nominal trials that train nothing: calibrate the threshold on them, scored by "
                             "the deployed models (split-conformal at --false-alarm-rate), instead of on "
                             "the inner folds")
    parser.add_argument("--library", type=Path,
                        help="add the --anomalies kinds to this trained library, or recalibrate it on "
                             "--calibration trials, instead of training skills")
    parser.add_argument("--replace-kinds", action="store_true",
                        help="retrain kinds the library already has")
    parser.add_argument("--config", default=DEFAULT_CONFIG,
                        help=f"model configuration ({', '.join(CONFIGS)}); default {DEFAULT_CONFIG}")
    parser.add_argument("--checkpoint", type=Path, metavar="DIR",
                        help="keep each finished chain's result in DIR; a rerun with the same DIR and "
                             "inputs runs only the chains not finished (for long trainings)")
    add_training_options(parser, calibration_option=True)
    add_data_options(parser)
    add_topic_options(parser)


def run(args) -> int:
    if args.checkpoint and args.library is not None:
        raise ValueError("--checkpoint keeps the chains of a training: --library trains none")
    if args.library is not None:
        if args.data or not (args.anomalies or args.calibration):
            raise ValueError("--library adds anomaly kinds or recalibrates: give --anomalies DATA... or "
                             "--calibration DATA..., and no nominal DATA")
        ignored = options_not_applying(args)
        with warnings_on_stderr():
            lib = SkillLibrary.load(args.library)
        if ignored:
            print(f"warning: --library keeps its models and their settings: {', '.join(ignored)} "
                  "ignored (train anew for other settings)", file=sys.stderr)
        out = args.out or args.library
    else:
        if not args.data:
            raise ValueError("no nominal DATA to train on (or give --library LIBRARY to add --anomalies to)")
        if args.out is None:
            raise ValueError("--out LIBRARY is required")
        lib, out = None, args.out
    check_folder(out, "--out")
    if args.checkpoint:
        check_folder(args.checkpoint, "--checkpoint")
    refuse_overwrite(out, args)
    get_config(args.config)
    if args.calibration and args.paper_threshold:
        raise ValueError("--calibration calibrates a false-alarm rate; the paper's threshold (--paper-threshold) has none")
    topics = topics_from(args, args.data, args.anomalies, args.calibration)
    labelled = labelled_by_kind(load_all(args.anomalies, args, "--anomalies", topics)) if args.anomalies else {}
    held_out = load_all(args.calibration, args, "--calibration", topics) if args.calibration else []
    with warnings_on_stderr():
        if lib is None:
            trials = load_all(args.data, args, topics=topics, nominal=True)
            lib = SkillLibrary.train(trials, args.config, settings_from(args), skills=skills_from(args),
                                     n_jobs=args.jobs, progress=show_progress(args), scheduler=args.scheduler,
                                     calibrate=not held_out,
                                     checkpoint=Checkpoint(args.checkpoint) if args.checkpoint else None)
            seconds = sum(m.info.get("seconds", 0.0) for m in lib.skills.values())
            print(f"trained {args.config} on {len(trials)} trials: skills {', '.join(lib.skills)} "
                  f"({seconds:.1f} s of final-model fitting)")
            if not held_out:
                print(describe_operating_point(lib))
        if held_out:
            lib.calibrate_on(held_out, args.false_alarm_rate)
            print(describe_operating_point(lib))
        # a kind that cannot be learned (too few labelled trials where it strikes) costs neither
        # the skills just trained nor the other kinds: they are saved, and the command fails after
        failed = []
        for kind, trials in labelled.items():
            try:
                lib.add_anomaly_kind(kind, trials, n_jobs=args.jobs, replace=args.replace_kinds)
            except ValueError as exc:
                failed.append(str(exc))
                continue
            print(f"learned anomaly kind {kind} from {len(trials)} trials: " + ", ".join(
                f"{m.info['trials']} in {where}" for where, m in lib.kinds.models[kind].items()))
        if len(failed) < len(labelled):
            print(f"unknown: below each kind model's centre - {lib.kinds.z:.3g} x its scale, calibrated on "
                  "the held-out windows of all kinds: " + "; ".join(
                      f"{kind} in {skill} below {m.threshold:.3g} per frame"
                      for kind, per_skill in lib.kinds.models.items() for skill, m in per_skill.items()))
    changed = args.library is None or held_out or len(failed) < len(labelled)
    if changed:
        lib.save(out)
        print(f"saved to {out}")
    if failed:
        raise ValueError("; ".join(failed) + (f" (saved to {out} without it)" if changed else ""))
    return 0


def refuse_overwrite(out: Path, args) -> None:
    """A trained library in --out is not overwritten without --force, unless it is the --library
    being recalibrated or given kinds in place."""
    in_place = args.library is not None and out.resolve() == args.library.resolve()
    if (out / "library.json").exists() and not (in_place or args.force):
        raise ValueError(f"--out {out} holds a trained library: choose a new folder, or pass --force to "
                         "overwrite it")


def options_not_applying(args) -> list[str]:
    """The training options given with --library that it cannot honour: a trained library keeps
    its settings (--false-alarm-rate alone applies, to --calibration); a value no training could
    take is refused as its option."""
    given, default = settings_from(args), TrainingSettings()
    ignored = [option for name, option in SETTING_OPTIONS.items()
               if getattr(given, name) != getattr(default, name)
               and not (name == "false_alarm_rate" and args.calibration)]
    return ignored + (["--config"] if args.config != DEFAULT_CONFIG else []) + (["--skills"] if args.skills else [])


def labelled_by_kind(trials) -> dict[str, list]:
    """Anomalous trials grouped by their labelled kind; an unlabelled one is an error naming it."""
    out: dict[str, list] = {}
    for t in trials:
        kind = (t.anomaly or {}).get("kind")
        if kind is None or (t.anomaly or {}).get("onset_s") is None:
            raise ValueError(f"--anomalies: trial {t.name!r} has no anomaly kind and onset_s; "
                             "label it with `introspect label TRIAL --kind KIND --onset S`")
        out.setdefault(kind, []).append(t)
    return out


_SOURCES = {"inner folds": "training trials held out of inner folds",
            "held-out trials": "trials held out of training (--calibration), scored by the deployed models"}


def describe_operating_point(lib) -> str:
    cal = lib.calibration
    if cal.scheme == "paper":
        return f"threshold: the paper's mu - {cal.threshold:g} sigma, {cal.consecutive} frames in a row"
    above = (f"above {cal.threshold:.3g}" if not cal.groups else "above " + ", ".join(
        f"{cal.threshold_for(g[0]):.3g} in {'/'.join(g)}" for g in cal.groups))
    return (f"threshold: frame score {above} for {cal.consecutive} frames in a row, "
            f"calibrated on {cal.n_trials} {_SOURCES.get(cal.source, cal.source)}: at most {cal.bound:.3g} of nominal trials "
            f"flagged (asked {cal.false_alarm_rate:g}) on average over calibration sets; this library's "
            f"own rate below {cal.rate_at_confidence(0.9):.3g} with probability 0.9")
