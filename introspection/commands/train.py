"""`introspect train`: train a skill library (one model per skill) on nominal trials and save it."""
from __future__ import annotations

import argparse
from pathlib import Path

from introspection.commands.trial_options import (add_data_options, add_training_options, load_all,
                                                  settings_from, show_progress, skills_from,
                                                  warnings_on_stderr)
from introspection.skills import CONFIGS, SkillLibrary, get_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("data", nargs="+", type=Path, metavar="DATA",
                        help="nominal trials: dataset, group or trial folders (own format or HIRO)")
    parser.add_argument("--out", type=Path, required=True, help="library folder to write")
    parser.add_argument("--config", default="shdp-var2-wrench-pose",
                        help=f"model configuration ({', '.join(CONFIGS)}); default shdp-var2-wrench-pose")
    add_training_options(parser)
    add_data_options(parser)


def run(args) -> int:
    get_config(args.config)
    settings = settings_from(args)
    trials = load_all(args.data, args)
    with warnings_on_stderr():
        lib = SkillLibrary.train(trials, args.config, settings, skills=skills_from(args), n_jobs=args.jobs,
                                 progress=show_progress(args), scheduler=args.scheduler)
    lib.save(args.out)
    seconds = sum(m.info.get("seconds", 0.0) for m in lib.skills.values())
    print(f"trained {args.config} on {len(trials)} trials: skills {', '.join(lib.skills)} "
          f"({seconds:.1f} s of final-model fitting); saved to {args.out}")
    print(describe_operating_point(lib))
    return 0


def describe_operating_point(lib) -> str:
    cal = lib.calibration
    if cal.scheme == "paper":
        return f"threshold: the paper's mu - {cal.threshold:g} sigma, {cal.consecutive} frames in a row"
    return (f"threshold: frame score above {cal.threshold:.3g} for {cal.consecutive} frames in a row, "
            f"calibrated on {cal.n_trials} held-out trials: at most {cal.bound:.3g} of nominal trials "
            f"flagged (asked {cal.false_alarm_rate:g})")
