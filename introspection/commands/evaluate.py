"""`introspect evaluate`: score nominal (and anomalous) trials with a trained skill library."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from introspection.commands.bag_options import add_topic_options, topics_from
from introspection.commands.evaluation_output import (curve_panels, curves_title, flagged_line, skills_line,
                                                       unmodelled_skills_notes, unscored_lines, write_json,
                                                       write_plots)
from introspection.commands.output_paths import check_file, check_folder
from introspection.commands.trial_options import (add_first_seconds_option, add_min_skill_samples_option, first_seconds,
                                                  length_mismatch, load_all, show_progress, warnings_on_stderr)
from introspection.evaluation.metrics import auc_text
from introspection.evaluation.protocol import result_json, score_trials
from introspection.datasets.trial import not_nominal
from introspection.progress import JobProgress
from introspection.skills import SkillLibrary
from introspection.skills.library import trial_digest

USER_ERRORS = (ImportError,)   # rosbags missing for a bag: the message names the extra


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--library", type=Path, required=True, help="skill library folder (introspect train)")
    parser.add_argument("--nominal", nargs="+", type=Path, required=True, metavar="DATA",
                        help="nominal trials (not used in training, for an honest result)")
    parser.add_argument("--anomalous", nargs="+", type=Path, default=[], metavar="DATA",
                        help="anomalous trials, for the ROC and AUC")
    parser.add_argument("--json", type=Path, required=True, help="write the results here")
    parser.add_argument("--plots", type=Path, help="folder for the Fig. 3 curves, the ROC and table.md")
    add_min_skill_samples_option(parser)
    parser.add_argument("--skip-bad", action="store_true", help="leave out unreadable trials with a warning")
    add_first_seconds_option(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_topic_options(parser)


def run(args) -> int:
    check_file(args.json, "--json")
    if args.plots:
        check_folder(args.plots, "--plots")
    topics = topics_from(args, args.nominal, args.anomalous)
    with warnings_on_stderr():
        lib = SkillLibrary.load(args.library)
    nominal = load_all(args.nominal, args, "--nominal", topics)
    seen = set(lib.trained_on)
    trained = [t.name for t in nominal if trial_digest(t) in seen]
    if trained:
        print(f"note: --nominal trial(s) {', '.join(trained)} trained this library: their scores are "
              "not held-out figures", file=sys.stderr)
    nominal = first_seconds(nominal, args)
    anomalous = first_seconds(load_all(args.anomalous, args, "--anomalous", topics) if args.anomalous else [], args)
    for note in [length_mismatch(nominal, anomalous), *side_notes(nominal, anomalous),
                 *path_notes(lib, nominal + anomalous), *unmodelled_skills_notes(lib.skills, nominal + anomalous)]:
        if note:
            print(note, file=sys.stderr)
    scored = scored_with_progress(lib, nominal, anomalous, show_progress(args))
    if not scored.identifications:
        raise ValueError(f"--nominal: no segment of the library's skills {list(lib.skills)} long enough to score")
    result = result_json(scored, list(lib.skills))
    result["config"] = lib.config.name
    result["first_seconds"] = args.first_seconds
    result["calibration"] = {k: v for k, v in lib.calibration.to_dict().items() if k != "scores"}
    write_json(args.json, result)
    if args.plots:
        expected = {n: (m.expected, lib.threshold_for(n)) for n, m in lib.skills.items()}
        write_plots(args.plots, {"configs": {lib.config.name: result}},
                    {lib.config.name: curve_panels(scored, expected)}, lib.rate_hz / lib.q,
                    {lib.config.name: curves_title(lib.config.name, scored)})
    an = result["anomaly"]
    print(f"{lib.config.name}: overall accuracy {100 * result['overall_accuracy']:.2f} % over "
          f"{len(scored.identifications)} segments"
          + (f", AUC {auc_text(an)} ({an['n_nominal']} nominal, {an['n_anomalous']} anomalous)" if an else "")
          + f"; written to {args.json}")
    print(skills_line(result))
    print(flagged_line(result["alarms"], "the library's operating point"))
    for line in unscored_lines(scored.unscored_trials, {t.name for t in anomalous}):
        print(line)
    return 0


def scored_with_progress(lib, nominal, anomalous, mode):
    """`score_trials`, showing how far it is (a bar, or a line every few minutes in a log), weighed
    by the trials' lengths: hours of recordings take minutes to score."""
    shown = JobProgress([len(t) for t in [*nominal, *anomalous]], "scoring trials", mode)

    def reported(trials, first: int):
        for j, trial in enumerate(trials):
            yield trial
            shown.finished(first + j)
    try:
        return score_trials(lib, reported(nominal, 0), reported(anomalous, len(nominal)))
    finally:
        shown.close()


def side_notes(nominal, anomalous) -> list[str]:
    """Notes on trials whose recording says they belong to the other side: a --nominal trial that
    failed, was aborted or is labelled anomalous, an --anomalous one that succeeded unlabelled."""
    odd = not_nominal(nominal)
    plain = [t.name for t in anomalous if not t.not_nominal]
    return ([f"note: --nominal trial(s) {', '.join(odd)} are not nominal recordings"] if odd else []) + \
        ([f"note: --anomalous trial(s) {', '.join(plain)} succeeded and carry no anomaly label"] if plain else [])


def path_notes(lib, trials) -> list[str]:
    """A note per way some trials were recorded otherwise than the library's training trials (rate,
    sensor or arm driver): scoring them measures the library off its signal path, which `run`
    refuses to deploy it on."""
    by_difference: dict[str, list[str]] = {}
    for t in trials:
        differences = lib.path_differences(t)
        if differences:
            by_difference.setdefault("; ".join(differences), []).append(t.name)
    return [f"note: {len(names)} trial(s) recorded through another signal path than the library's "
            f"training trials ({', '.join(names[:4])}{', ...' if len(names) > 4 else ''}): {what}"
            for what, names in by_difference.items()]
