"""`introspect demo`: the whole system on the simulated snap assembly.

1. record nominal trials by running the executor on the simulated world;
2. train a skill library on them (one sticky HDP VAR(2) HMM per skill); record further nominal
   trials that train nothing (`--calibration-trials`, 80 by default, with --quick too) and
   calibrate the threshold on them, scored by the deployed models (`SkillLibrary.calibrate_on`);
   record labelled anomalous trials of each kind (seeds apart from the test trials') and learn
   the kinds from them (`demo_kinds`; `--holdout-kind` leaves one out);
3. run nominal and anomalous trials with live introspection as the only anomaly detector: an
   anomaly's kind comes from the learned kind models (`--kinds-from guard`: from the task's rules)
   and the chart runs the recovery for it (back off and retry, re-localise, or fail safe; an
   unknown kind stops safe);
4. print a summary, write plots and, with --json, the figures below.

JSON: {"nominal": {"trials", "completed", "false_alarms"}, "anomalous": {"trials", "detected",
"recovered", "by_kind": {KIND: {"trials", "detected", "recovered"}}}, "skill_accuracy",
"tick_us": {"p50", "p99"}, ...}; with kinds, per kind `anomalous.by_kind[KIND].classified` (called
kind or "unknown" -> trials), `anomalous.kind_accuracy`, `anomalous.kind_decision_median_s` (from the
onset to the kind decision), `anomalous.holdout` and `settings.kinds_from`. An anomalous trial counts as detected when the introspector
raised an anomaly at or after the true onset, and as recovered when, after that, the assembly
succeeded; a nominal trial with any introspection anomaly is a false alarm. Skill accuracy is the
share of nominal skill segments whose own model leads the cumulative log-likelihoods at the
segment's end (the paper's measure), with the decision time beside it.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from atomic_io import write_text
from fsm import IntrospectionPlugin
from introspection import Introspector, SkillLibrary, TrainingSettings
from introspection.commands import demo_kinds
from introspection.commands.output_paths import check_file, check_folder
from introspection.commands.sim_trials import run_sim_trial
from introspection.commands.telemetry_options import (add_telemetry_options, check_telemetry_options,
                                                     open_telemetry, with_telemetry)
from introspection.commands.trial_options import add_scheduler_option, options_named, warnings_on_stderr
from introspection.commands.whole_number import at_least, seed
from introspection.datasets import load_trials, read_trial
from introspection.evaluation.metrics import identify
from introspection.skills import get_config
from introspection.telemetry import TelemetryError
from sim_drivers.scenario import ANOMALY_KINDS, RECOVERABLE

USER_ERRORS = (ImportError, TelemetryError)   # --mcap / --live: a missing extra, a port in use

SKILLS = ("approach", "align", "insert", "mate")
RATE_HZ = 200.0
ONSET_TOLERANCE_S = 0.02   # the sensor's filter and the block averaging delay a reaction a little


@dataclass(frozen=True)
class Plan:
    train: int
    nominal: int
    per_kind: int
    sweeps: int
    folds: int
    # labelled training trials of each kind (but of collisions, which strike in any skill): with
    # 10 of each, one kind's windows in one skill and alarm cause were too few to span its
    # variation (a held-out wedged window scored 1e5 nats per frame below the others)
    kind_train: int = 20
    collisions: int = 40
    # further nominal trials that train nothing and calibrate the threshold, scored by the
    # deployed models (0: on the training trials' inner folds)
    calibration: int = 80
    # identification's frame evidence cap (TrainingSettings.frame_evidence_cap)
    evidence_cap: float = TrainingSettings.frame_evidence_cap


# 80 calibration trials at a 5% false-alarm rate: floor(81 x 0.05) = 4 skill groups, one per skill,
# each at 1.25% on its largest statistic (on 40 training trials' inner folds: 2 groups, approach and
# align, insert and mate). --quick calibrates on 80 too: on its 20 training trials' inner folds (one
# threshold, the largest statistic of models that saw 13 trials for 60 sweeps) it called 79 of 100
# kinds right against 89 (seeds 0 to 9, README), for a median 30 s more a run. --quick keeps
# identification uncapped: its mate models (20 trials, 60 sweeps) explain some mates' ordinary
# frames worse than the align model does and lead on the mates' ringing alone, which the cap
# discounts (25 of its 3,200 calibration segments misidentified at 10 nats against 14 uncapped)
PLANS = {"default": Plan(train=40, nominal=20, per_kind=4, sweeps=300, folds=4),
         "quick": Plan(train=20, nominal=4, per_kind=2, sweeps=60, folds=3, kind_train=10, collisions=20,
                       evidence_cap=0.0)}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="fewer trials and sweeps (about two minutes: 20 training trials, 60 "
                             "sweeps, the threshold still calibrated on 80 further trials)")
    parser.add_argument("--out", type=Path,
                        help="a new folder for recordings, the library and plots "
                             "(default demo-output/run-DATE-TIME)")
    parser.add_argument("--json", type=Path, metavar="OUT", help="write the summary as JSON")
    parser.add_argument("--config", default="shdp-var2-wrench-pose", help="model configuration")
    parser.add_argument("--seed", type=seed, default=0,
                        help="seeds the chains and the worlds: each seed draws its own training, labelled "
                             "and test trials, disjoint from every other seed's (default 0)")
    parser.add_argument("--consecutive", type=int, default=3,
                        help="anomalous model frames in a row that raise an anomaly (default 3)")
    parser.add_argument("--false-alarm-rate", type=float, default=0.05, metavar="A",
                        help="share of nominal trials the calibrated threshold may flag (default 0.05)")
    parser.add_argument("--calibration-trials", type=int, metavar="N",
                        help="record N further nominal trials that train nothing and calibrate the "
                             "threshold on them, scored by the deployed models (0: on the training "
                             f"trials' inner folds; default {PLANS['default'].calibration}, with --quick "
                             f"{PLANS['quick'].calibration})")
    parser.add_argument("--resolution", type=float, default=TrainingSettings.resolution, metavar="R",
                        help="every feature's scoring floor is at least R of its training spread "
                             f"(0: the noise floor alone; default {TrainingSettings.resolution:g})")
    parser.add_argument("--kinds-from", choices=demo_kinds.CHOICES, default="learned",
                        help="who names an anomaly's kind: the learned kind models (default) or "
                             "the task's rule-based guard")
    parser.add_argument("--holdout-kind", choices=ANOMALY_KINDS, metavar="KIND",
                        help="leave this kind out of training: its trials should be called unknown "
                             "and stop safe")
    parser.add_argument("--jobs", type=at_least(1), default=2, help="parallel training jobs (default 2)")
    add_scheduler_option(parser)
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bars or step messages (the summary is printed)")
    add_telemetry_options(parser, "also write trial.mcap into each test run's recording folder")


def _progress(args) -> bool:
    return not args.quiet and sys.stderr.isatty()


def _say(args, text: str) -> None:
    if not args.quiet:
        print(text, flush=True)


CALIBRATION_SEED_OFFSET = 60_000
SEED_BLOCK = 100_000   # world seeds per demo seed


def world_seeds(seed: int) -> int:
    """The first world seed of a demo seed's trials: training trials from it on, test trials from
    it + 10,000, labelled anomalies from it + 20,000 (`demo_kinds`), calibration trials from it +
    60,000. Demo seeds lie SEED_BLOCK world seeds apart, so two demo seeds never share a trial."""
    return seed * SEED_BLOCK


def record_nominal(out: Path, n: int, seed: int, progress: bool, what: str = "training") -> list:
    for i in tqdm(range(n), desc=f"recording nominal {what} trials", disable=not progress, leave=False):
        result, _ = run_sim_trial(None, seed + i, RATE_HZ, out=out / f"{i:04d}-nominal", detect=False)
        if result.outcome != "success":
            raise RuntimeError(f"nominal {what} trial {i} (seed {seed + i}) failed: {result.reason}")
    return load_trials(out)


def segment_identification(history, evidence_cap: float) -> list:
    """Per skill segment of a trial (first run of each skill), the identification result from
    the verdicts: the cumulative log-likelihoods at each model frame, each frame's evidence
    capped at `evidence_cap` nats as the introspector caps it."""
    out, seen = [], set()
    runs: list[tuple[str, list]] = []
    last_t = 0
    for _, skill, v in history:
        if not runs or runs[-1][0] != skill or v.t < last_t:
            runs.append((skill, []))
        last_t = v.t
        if v.fresh:
            runs[-1][1].append(v)
    for skill, verdicts in runs:
        if skill in seen or not verdicts:
            continue
        seen.add(skill)
        curves = {n: np.array([v.loglik[n] for v in verdicts]) for n in verdicts[0].loglik}
        out.append((identify(curves, skill, evidence_cap), curves))
    return out


def run_tests(args, plan: Plan, library_path: Path, out: Path, task_s: float, telemetry=None):
    """The test trials; `task_s`: the shortest nominal task, within which collisions strike;
    `telemetry`: a Telemetry for --mcap / --live, or None."""
    library = SkillLibrary.load(library_path)
    kinds = [None] * plan.nominal + [k for k in ANOMALY_KINDS for _ in range(plan.per_kind)]
    rows, ticks, segments = [], [], []
    for i, kind in enumerate(tqdm(kinds, desc="running trials with introspection",
                                  disable=not _progress(args), leave=False)):
        plugin = IntrospectionPlugin(Introspector(library, rate_hz=RATE_HZ), skills=SKILLS,
                                     keep_history=True, watch_retries=False,
                                     learned_kinds=args.kinds_from == "learned")
        folder = out / f"{i:04d}-{kind or 'nominal'}"
        seed = world_seeds(args.seed) + 10_000 + i
        # a collision strikes at a random time while the task runs
        onset = demo_kinds.collision_onset(seed, task_s) if kind == "collision" else None
        plugins, _ = with_telemetry(telemetry, [plugin], plugin, folder, args.mcap)
        result, truth = run_sim_trial(kind, seed, RATE_HZ, out=folder, plugins=plugins, detect=False,
                                      onset_s=onset)
        alarms = [a for a, _, _ in plugin.alarms]
        onset = truth["anomaly"][1] if truth["anomaly"] else None
        if kind is None:
            segments.extend(segment_identification(plugin.history, library.settings.frame_evidence_cap))
        call = demo_kinds.first_call(plugin, result, onset, ONSET_TOLERANCE_S, args.kinds_from) if kind else None
        detected = call is not None
        rows.append({"trial": folder.name, "seed": seed, "kind": kind, "outcome": result.outcome,
                     "reason": result.reason, "alarms_s": alarms, "onset_s": onset,
                     "detected": detected, "recovered": bool(detected and result.outcome == "success"),
                     "recoveries": result.recoveries, "called_kind": call[2] if call else None,
                     "kind_decided_s": call[1] if call else None})
        ticks.append(result.tick_us)
    return library, rows, np.concatenate(ticks), segments


def summarise(rows, ticks, segments, holdout: str | None = None) -> dict:
    nominal = [r for r in rows if r["kind"] is None]
    anomalous = [r for r in rows if r["kind"] is not None]
    by_kind = {}
    for kind in ANOMALY_KINDS:
        mine = [r for r in anomalous if r["kind"] == kind]
        by_kind[kind] = {"trials": len(mine), "detected": sum(r["detected"] for r in mine),
                         "recovered": sum(r["recovered"] for r in mine),
                         "recoverable": kind in RECOVERABLE}
    kinds = demo_kinds.kind_figures(rows, ANOMALY_KINDS, holdout)
    for kind in ANOMALY_KINDS:
        by_kind[kind]["classified"] = kinds["classified"][kind]
        by_kind[kind]["kind_decision_median_s"] = kinds["kind_decision_median_s_by_kind"][kind]
    recoverable = [r for r in anomalous if r["kind"] in RECOVERABLE]
    per_skill = {}
    for skill in SKILLS:
        mine = [ident for ident, _ in segments if ident.skill == skill]
        times = [i.decision_time_pct for i in mine if i.correct]
        per_skill[skill] = {"accuracy": float(np.mean([i.correct for i in mine])) if mine else None,
                            "decision_time_pct": float(np.mean(times)) if times else None, "n": len(mine)}
    return {
        "nominal": {"trials": len(nominal), "completed": sum(r["outcome"] == "success" for r in nominal),
                    "false_alarms": sum(bool(r["alarms_s"]) for r in nominal)},
        "anomalous": {"trials": len(anomalous), "detected": sum(r["detected"] for r in anomalous),
                      "recovered": sum(r["recovered"] for r in anomalous),
                      "recoverable_trials": len(recoverable),
                      "recovered_recoverable": sum(r["recovered"] for r in recoverable),
                      "unrecoverable_failed_safe": sum(r["outcome"] == "failure" for r in anomalous
                                                       if r["kind"] not in RECOVERABLE),
                      "by_kind": by_kind, "kind_accuracy": kinds["kind_accuracy"],
                      "kind_decision_median_s": kinds["kind_decision_median_s"],
                      **({"holdout": kinds["holdout"]} if holdout else {})},
        "skill_accuracy": float(np.mean([i.correct for i, _ in segments])) if segments else None,
        "skills": per_skill,
        "tick_us": {"p50": float(np.percentile(ticks, 50)), "p99": float(np.percentile(ticks, 99))},
        "trials": rows,
    }


def write_plots(out: Path, library, rows, segments, runs: Path) -> list[Path]:
    from introspection.evaluation.metrics import anomaly_score_curve
    from introspection.plots import plot_loglik_curves, plot_trial

    out.mkdir(parents=True, exist_ok=True)
    written = []
    shown = set()
    for r in rows:
        key = r["kind"] or "nominal"
        if key in shown:
            continue
        shown.add(key)
        trial = read_trial(runs / r["trial"])
        written.append(plot_trial(out / f"trial-{key}.png", trial, alarms_s=r["alarms_s"],
                                  title=f"{r['trial']}: {r['outcome']}"))
    panels = {}
    for skill in SKILLS:
        exp = library.skills[skill].expected
        curves = [c[skill] for ident, c in segments if ident.skill == skill]
        if curves:
            panels[skill] = {"curves": curves, "mu": exp.mu, "sigma": exp.sigma,
                             "threshold": library.threshold_for(skill),
                             "scores": [anomaly_score_curve(c, exp) for c in curves]}
    classified = demo_kinds.confusion_counts(rows, ANOMALY_KINDS)
    if classified:
        written.append(demo_kinds.plot_confusion(out / "kind-confusion.png", classified,
                                                 "anomaly kinds of the test trials"))
    if panels:
        written.append(plot_loglik_curves(out / "loglik.png", panels, rate_hz=library.rate_hz / library.q,
                                          title="nominal test trials against the expected curves"))
    return written


def print_summary(summary: dict) -> None:
    n, a = summary["nominal"], summary["anomalous"]
    print(f"nominal trials: {n['completed']}/{n['trials']} completed, {n['false_alarms']} false alarms")
    print(f"anomalous trials: {a['detected']}/{a['trials']} detected; recoverable kinds recovered "
          f"{a['recovered_recoverable']}/{a['recoverable_trials']}; unrecoverable ended failed and safe "
          f"{a['unrecoverable_failed_safe']}/{a['trials'] - a['recoverable_trials']}")
    print(f"  {'kind':14s} trials detected recovered")
    for kind, k in a["by_kind"].items():
        rec = str(k["recovered"]) if k["recoverable"] else "-"
        print(f"  {kind:14s} {k['trials']:6d} {k['detected']:8d} {rec:>9s}")
    if a["kind_accuracy"] is not None:
        delay = a["kind_decision_median_s"]
        print(f"anomaly kinds ({summary['settings']['kinds_from']}): {100 * a['kind_accuracy']:.0f}% called right"
              + ("" if delay is None else f", decided a median {1e3 * delay:.0f} ms after the onset"))
        for kind, k in a["by_kind"].items():
            delay = k["kind_decision_median_s"]
            calls = sorted(k["classified"].items(), key=lambda cn: (cn[0] != kind, -cn[1], cn[0]))
            print(f"  {kind:14s} called " + ", ".join(f"{c} {n}" for c, n in calls)
                  + ("" if delay is None else f"; decided {1e3 * delay:.0f} ms after the onset (median)"))
    if "holdout" in a:
        h = a["holdout"]
        print(f"held-out kind {h['kind']}: {h['unknown']}/{h['trials']} called unknown, "
              f"{h['unknown_stopped_safe']} of them stopped safe")
    acc = summary["skill_accuracy"]
    print("skill identification on nominal trials: "
          + ("n/a" if acc is None else f"{100 * acc:.1f}%") + "  ("
          + ", ".join(f"{s} {100 * v['accuracy']:.0f}% decided after {v['decision_time_pct']:.1f}% of it"
                      for s, v in summary["skills"].items()
                      if v["accuracy"] is not None and v["decision_time_pct"] is not None) + ")")
    print(f"tick time: p50 {summary['tick_us']['p50']:.0f} us, p99 {summary['tick_us']['p99']:.0f} us "
          f"(period {1e6 / RATE_HZ:.0f} us; the world runs in virtual time, so a slow tick changes no figure)")


def run(args) -> int:
    plan = PLANS["quick" if args.quick else "default"]
    if args.consecutive < 1 or args.jobs < 1:
        raise ValueError("--consecutive and --jobs must be at least 1")
    calibration = plan.calibration if args.calibration_trials is None else args.calibration_trials
    most = SEED_BLOCK - CALIBRATION_SEED_OFFSET
    if not 0 <= calibration <= most:
        raise ValueError(f"--calibration-trials must be 0 to {most} (more would reach the next seed's "
                         f"world seeds), got {calibration}")
    get_config(args.config)  # an unknown name fails now, not after the recording
    check_telemetry_options(args)
    out = args.out or Path("demo-output") / time.strftime("run-%Y%m%d-%H%M%S")
    check_folder(out, "--out")
    if out.exists() and any(out.iterdir()):
        raise ValueError(f"--out {out} exists and is not empty: choose a new folder")
    if args.json:
        check_file(args.json, "--json")
    # bad settings are refused before any trial is recorded
    with options_named():
        settings = TrainingSettings(sweeps=plan.sweeps, folds=plan.folds, seed=args.seed, relative_pose=True,
                                    consecutive=args.consecutive, false_alarm_rate=args.false_alarm_rate,
                                    resolution=args.resolution, frame_evidence_cap=plan.evidence_cap)
    # the live server's port is taken now: one in use fails before minutes of recording and training
    telemetry = open_telemetry(args)
    try:
        return _record_train_and_test(args, plan, out, settings, calibration, telemetry)
    finally:
        if telemetry is not None:
            telemetry.close()


def _record_train_and_test(args, plan: Plan, out: Path, settings: TrainingSettings, calibration: int,
                           telemetry) -> int:
    start = time.perf_counter()
    _say(args, f"recording {plan.train} nominal trials on the simulated world ...")
    trials = record_nominal(out / "train", plan.train, world_seeds(args.seed), _progress(args))
    _say(args, f"training {args.config} ({plan.sweeps} sweeps, {plan.folds}-fold expected curves) ...")
    with warnings_on_stderr():
        library = SkillLibrary.train(trials, args.config, settings, skills=list(SKILLS), n_jobs=args.jobs,
                                     progress=_progress(args), scheduler=args.scheduler,
                                     calibrate=not calibration)
    if calibration:
        _say(args, f"recording {calibration} nominal calibration trials and calibrating on them ...")
        held_out = record_nominal(out / "calibration", calibration,
                                  world_seeds(args.seed) + CALIBRATION_SEED_OFFSET, _progress(args), "calibration")
        with warnings_on_stderr():
            library.calibrate_on(held_out)
    kinds = [k for k in ANOMALY_KINDS if k != args.holdout_kind]
    _say(args, f"recording labelled anomalous trials of {', '.join(kinds)} and learning the kinds ...")
    task_s = min(len(t.t) for t in trials) / RATE_HZ
    labelled = demo_kinds.record_kind_training(out / "kinds", kinds, plan.kind_train, plan.collisions,
                                               world_seeds(args.seed), demo_kinds.skill_spans(trials),
                                               task_s, RATE_HZ, _progress(args))
    with warnings_on_stderr():
        for kind in kinds:
            try:
                library.add_anomaly_kind(kind, labelled[kind], n_jobs=args.jobs)
            except ValueError as exc:   # too few windows of it: its alarms will be of no known kind
                warnings.warn(f"{exc}: not learned")
    library.save(out / "library")
    _say(args, f"running {plan.nominal} nominal and {plan.per_kind * len(ANOMALY_KINDS)} anomalous trials "
               "with live introspection and recovery ...")
    library, rows, ticks, segments = run_tests(args, plan, out / "library", out / "runs", task_s, telemetry)
    summary = summarise(rows, ticks, segments, args.holdout_kind)
    summary["seconds"] = round(time.perf_counter() - start, 1)
    cal = library.calibration
    summary["settings"] = {"config": args.config, "consecutive": cal.consecutive,
                           "threshold": cal.scheme, "false_alarm_rate": cal.false_alarm_rate,
                           "false_alarm_bound": cal.bound, "false_alarm_rate_90": cal.rate_at_confidence(0.9),
                           "threshold_z": cal.threshold,
                           "thresholds_z": {s: cal.threshold_for(s) for s in library.skills},
                           "calibration_trials": cal.n_trials, "calibration_source": cal.source,
                           "kinds_from": args.kinds_from,
                           "holdout_kind": args.holdout_kind, "seed": args.seed,
                           "resolution": args.resolution, **plan.__dict__, "calibration": calibration}
    plots = write_plots(out / "plots", library, rows, segments, out / "runs")
    print_summary(summary)
    print(f"recordings, library and plots in {out} ({len(plots)} plots); {summary['seconds']:.0f} s")
    if args.json:
        write_text(args.json, json.dumps(summary, indent=1, default=float) + "\n", mkdir=True)
    return 0
