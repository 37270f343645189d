"""`introspect crossval`: the paper's Table I and Fig. 4 by outer k-fold cross-validation.

Every nominal trial is scored by a library trained without it; anomalous trials are dealt to the
fold libraries round robin (see `introspection.evaluation.protocol`)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from introspection.checkpoint import Checkpoint
from introspection.commands.bag_options import add_topic_options, topics_from
from introspection.commands.evaluation_output import (curve_panels, curves_title, flagged_line, skills_line,
                                                       unmodelled_skills_notes, unscored_lines, write_json,
                                                       write_plots)
from introspection.commands.output_paths import check_file, check_folder
from introspection.commands.trial_options import (add_data_options, add_first_seconds_option,
                                                  add_training_options, check_first_seconds, length_mismatch,
                                                  load_all, settings_from, show_progress, skills_from)
from introspection.commands.whole_number import at_least
from introspection.evaluation.metrics import auc_text
from introspection.evaluation.protocol import run_crossval
from introspection.skills import CONFIGS, get_config
from introspection.skills.training_skills import skill_names

USER_ERRORS = (ImportError,)   # rosbags missing for a bag: the message names the extra


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("data", nargs="+", type=Path, metavar="DATA",
                        help="nominal trials: dataset, group or trial folders (own format or HIRO), or "
                             "ROS bags (see the topic options)")
    parser.add_argument("--anomalous", nargs="+", type=Path, default=[], metavar="DATA",
                        help="anomalous trials, for the ROC and AUC")
    parser.add_argument("--folds", type=at_least(2), required=True,
                        help="outer folds (the number of nominal trials: leave-one-out)")
    parser.add_argument("--configs", required=True,
                        help=f"comma-separated configurations, or 'all' ({', '.join(CONFIGS)})")
    parser.add_argument("--json", type=Path, required=True, help="write the results here")
    parser.add_argument("--checkpoint", type=Path, metavar="DIR",
                        help="keep each finished chain's result in DIR; a rerun with the same DIR and "
                             "inputs runs only the chains not finished (for long protocols)")
    parser.add_argument("--plots", type=Path, help="folder for the Fig. 3 curves (first fold), the ROC and table.md")
    add_training_options(parser)
    add_first_seconds_option(parser)
    add_data_options(parser)
    add_topic_options(parser)


def run(args) -> int:
    check_file(args.json, "--json")
    if args.plots:
        check_folder(args.plots, "--plots")
    if args.checkpoint:
        check_folder(args.checkpoint, "--checkpoint")
    configs = list(CONFIGS) if args.configs.strip() == "all" else [c.strip() for c in args.configs.split(",") if c.strip()]
    if not configs:
        raise ValueError(f"--configs {args.configs!r} names no configuration")
    for c in configs:
        get_config(c)
    check_first_seconds(args)
    settings = settings_from(args)
    topics = topics_from(args, args.data, args.anomalous)
    nominal = load_all(args.data, args, topics=topics, nominal=True)
    anomalous = load_all(args.anomalous, args, "--anomalous", topics) if args.anomalous else []
    if args.folds > len(nominal):
        raise ValueError(f"--folds {args.folds}: more outer folds than the {len(nominal)} nominal trials")
    modelled = skills_from(args) or skill_names(nominal)
    for note in [length_mismatch(nominal, anomalous, args.first_seconds),
                 *unmodelled_skills_notes(modelled, anomalous, "each fold library")]:
        if note:
            print(note, file=sys.stderr)
    run_ = run_crossval(nominal, anomalous, args.folds, configs, settings, n_jobs=args.jobs,
                        progress=show_progress(args), skills=skills_from(args), scheduler=args.scheduler,
                        checkpoint=Checkpoint(args.checkpoint) if args.checkpoint else None,
                        first_seconds=args.first_seconds)
    write_json(args.json, run_.result)
    if args.plots:
        panels = {c: curve_panels(run_.first_fold_scored[c], run_.first_fold_expected[c]) for c in configs}
        whose = f"fold 1 of {len(run_.result['folds'])}, held out: "
        titles = {c: curves_title(c, run_.first_fold_scored[c], whose) for c in configs}
        write_plots(args.plots, run_.result, panels, run_.frame_rate_hz, titles)
    anomalous_names = {t.name for t in anomalous}
    for c, r in run_.result["configs"].items():
        an = r["anomaly"]
        print(f"{c}: overall accuracy {100 * r['overall_accuracy']:.2f} %"
              + (f", AUC {auc_text(an)}" if an else ""))
        # what evaluate says too: each skill's figures, the verdicts, the trials missing from them
        for line in [skills_line(r), flagged_line(r["alarms"], "each fold library's operating point"),
                     *unscored_lines(run_.scored[c].unscored_trials, anomalous_names)]:
            print(f"  {line}")
    print(f"written to {args.json}")
    return 0
