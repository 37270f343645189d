"""The evaluation protocol (evaluate, crossval) on small synthetic trials."""
import warnings
from dataclasses import replace

import numpy as np
import pytest

from introspection import SkillLibrary, TrainingSettings
from introspection.datasets import Segment
from introspection.evaluation.metrics import capped_evidence, tied_at_end
from introspection.evaluation.protocol import (crossval, evaluate, fold_settings, length_matched_auc, outer_folds,
                                              result_json, score_trials)

from skill_trials import SKILLS, make_trial

SETTINGS = TrainingSettings(sweeps=25, folds=2, truncation=6, scoring_samples=2, model_rate_hz=50.0,
                            hmm_states=3)


@pytest.fixture(scope="module")
def trials():
    return [make_trial(seed, length=200) for seed in range(5)]


@pytest.fixture(scope="module")
def anomalous():
    return [make_trial(100 + s, length=200, gain=3.0, name=f"anomalous-{s}") for s in range(3)]


@pytest.fixture(scope="module")
def library(trials):
    return SkillLibrary.train(trials[:3], "shdp-var1-wrench", SETTINGS, progress=False)


def test_evaluate_json_schema_and_counts(library, trials, anomalous):
    res = evaluate(library, trials[3:], anomalous)
    assert list(res["skills"]) == list(SKILLS)
    # the skills share level and spread and differ in dynamics only: a VAR(1) library trained on
    # three trials identifies every held-out segment, soon after it starts
    for skill, r in res["skills"].items():
        assert r["n"] == 2 and r["accuracy"] == 1.0, skill
        assert 0 <= r["decision_time_pct"] < 50, skill
    assert res["overall_accuracy"] == 1.0
    an = res["anomaly"]
    assert an["n_nominal"] == 2 and an["n_anomalous"] == 3
    assert an["roc"][0] == [0.0, 0.0] and an["roc"][-1] == [1.0, 1.0]
    # the anomalous insert fluctuates three times as much: every anomalous trial scores above
    # every held-out nominal one
    assert min(res["scores"]["anomalous"].values()) > max(res["scores"]["nominal"].values())
    assert an["auc"] == 1.0
    assert res["skipped"] == {"segments_skipped": 0, "anomalous_segments_without_pose": 0,
                              "unscored_trials": []}


def test_evaluate_without_anomalous_trials_has_no_roc(library, trials):
    res = evaluate(library, trials[3:])
    assert res["anomaly"] is None and len(res["scores"]["nominal"]) == 2


def test_short_segments_and_unlabelled_trials_are_skipped_and_counted(library, trials):
    short = replace(trials[3], name="short", skills=[Segment("approach", 0, 3)] + trials[3].skills[1:])
    unknown = replace(trials[4], name="screws", skills=[Segment("screw", 0, 200)])
    no_skills = replace(trials[4], name="unlabelled", skills=[])
    res = evaluate(library, [short], [unknown, no_skills, trials[4]])
    assert res["skills"]["approach"]["n"] == 0 and res["skills"]["approach"]["accuracy"] is None
    assert res["skills"]["align"]["n"] == 1
    assert res["skipped"]["segments_skipped"] == 2  # the short approach and the unknown skill
    assert res["skipped"]["unscored_trials"] == ["screws", "unlabelled"]
    assert res["anomaly"]["n_anomalous"] == 1


def test_evaluate_input_errors(library, trials):
    with pytest.raises(ValueError, match="no nominal trials"):
        evaluate(library, [])
    lib = SkillLibrary.train(trials[:2], "shdp-hmm-wrench-pose", SETTINGS, progress=False)
    no_pose = replace(trials[3], name="blind", pose=np.full_like(trials[3].pose, np.nan))
    with pytest.raises(ValueError, match="'blind'.*needs it"):
        evaluate(lib, [no_pose])
    # an anomalous trial without pose cannot be scored by a pose configuration: counted, not fatal
    res = evaluate(lib, [trials[3]], [no_pose, trials[4]])
    assert res["skipped"]["anomalous_segments_without_pose"] == 4
    assert res["skipped"]["unscored_trials"] == ["blind"] and res["anomaly"]["n_anomalous"] == 1
    with pytest.raises(ValueError, match="no nominal segment"):
        evaluate(library, [replace(trials[3], skills=[])])


def test_outer_folds_partition_the_trials():
    plan = outer_folds(7, 3, seed=0)
    assert sorted(np.concatenate(plan).tolist()) == list(range(7))
    assert sorted(len(p) for p in plan) == [2, 2, 3]
    assert all(len(p) == 1 for p in outer_folds(5, 5, seed=0))
    assert [p.tolist() for p in outer_folds(7, 3, 0)] == [p.tolist() for p in outer_folds(7, 3, 0)]
    for bad in (1, 8, 2.5):
        with pytest.raises(ValueError, match="folds must be"):
            outer_folds(7, bad, seed=0)
    assert fold_settings(SETTINGS, 0).seed != fold_settings(SETTINGS, 1).seed


def test_crossval_parallel_equals_serial_and_holds_every_trial_out(trials, anomalous):
    trials = trials[:4]
    kw = dict(folds=2, configs=["shdp-var1-wrench", "hmm-wrench"], settings=SETTINGS, progress=False)
    serial = crossval(trials, anomalous, n_jobs=1, **kw)
    parallel = crossval(trials, anomalous, n_jobs=2, **kw)
    for timing in ("seconds", "wall_seconds"):
        serial.pop(timing), parallel.pop(timing)
    assert serial == parallel
    assert sorted(n for f in serial["folds"] for n in f) == sorted(t.name for t in trials)
    # anomalous trials dealt round robin, each scored once
    assert all(len(f) == 2 for f in serial["folds"])
    assert serial["anomalous_folds"] == [["anomalous-0", "anomalous-2"], ["anomalous-1"]]
    for res in serial["configs"].values():
        assert sorted(res["scores"]["nominal"]) == sorted(t.name for t in trials)
        assert sorted(res["scores"]["anomalous"]) == [a.name for a in anomalous]
        assert all(r["n"] == len(trials) for r in res["skills"].values())
    # identification with libraries of two trials each: all but one of the 16 held-out segments
    assert serial["configs"]["shdp-var1-wrench"]["overall_accuracy"] >= 15 / 16


def test_crossval_scores_each_trial_with_a_library_that_did_not_see_it(trials):
    trials = trials[:3]
    res = crossval(trials, [], folds=len(trials), configs=["shdp-var1-wrench"], settings=SETTINGS,
                   progress=False)
    fold = next(i for i, f in enumerate(res["folds"]) if f == [trials[0].name])
    train = [t for t in trials if t.name != trials[0].name]
    lib = SkillLibrary.train(train, "shdp-var1-wrench", fold_settings(SETTINGS, fold), progress=False)
    expected = evaluate(lib, [trials[0]])["scores"]["nominal"][trials[0].name]
    assert res["configs"]["shdp-var1-wrench"]["scores"]["nominal"][trials[0].name] == expected
    assert res["configs"]["shdp-var1-wrench"]["anomaly"] is None
    # scored over the first seconds alone: as evaluate scores the cut trial, with the same libraries
    seconds = 0.1 * trials[0].t[-1]          # within the approach, before its largest score
    cut = crossval(trials, [], folds=len(trials), configs=["shdp-var1-wrench"], settings=SETTINGS,
                   progress=False, first_seconds=seconds)
    shorter = evaluate(lib, [trials[0].first(seconds)])["scores"]["nominal"][trials[0].name]
    assert shorter != expected and cut["first_seconds"] == seconds
    assert cut["configs"]["shdp-var1-wrench"]["scores"]["nominal"][trials[0].name] == shorter


def test_crossval_input_errors(trials):
    with pytest.raises(ValueError, match="unknown configuration 'var9'"):
        crossval(trials, folds=2, configs=["var9"], settings=SETTINGS)
    with pytest.raises(ValueError, match="folds must be"):
        crossval(trials, folds=6, configs=["hmm-wrench"], settings=SETTINGS)
    with pytest.raises(ValueError, match="first_seconds must be positive"):
        crossval(trials, folds=2, configs=["hmm-wrench"], settings=SETTINGS, first_seconds=0.0)


def test_a_segment_every_model_misses_alike_is_identified_by_the_clean_likelihood(library, trials):
    """Wrench far outside the training range: under every model every frame falls to the outlier
    floor, the contaminated curves tie, and the uncontaminated likelihood (each frame's evidence
    capped as ever) names the skill (here a scaled copy of a held-out trial, whose shape each
    skill model still tells)."""
    trial = trials[4]
    far = replace(trial, wrench=trial.wrench * 1e4, name="far")
    ties = 0
    for seg in far.skills:
        curves = library.curves(far.wrench[seg.slice], far.pose[seg.slice])
        ties += tied_at_end(curves)
    assert ties == len(far.skills)
    out = evaluate(library, [far])
    clean = {}
    for seg in far.skills:
        c = capped_evidence(library.curves(far.wrench[seg.slice], far.pose[seg.slice], outliers=False),
                            library.settings.frame_evidence_cap)
        clean[seg.name] = max(c, key=lambda n: c[n][-1])
    assert out["identified"]["far"] == clean
    assert len(set(clean.values())) > 1          # the clean likelihood tells the segments apart


def test_length_matched_auc_compares_each_pair_over_the_same_seconds(library, trials, anomalous):
    # nominal trials whose mate ends in a burst far larger than the anomalous inserts', against
    # anomalous recordings that stop 5 s in, before any mate: over whole recordings every nominal
    # trial scores higher; over the anomalous recordings' 5 s none does
    def late_burst(trial):
        wrench = trial.wrench.copy()
        wrench[-40:] *= 30.0
        return replace(trial, wrench=wrench)
    nominal = [late_burst(t) for t in trials[3:]]
    short = [t.first(5.0) for t in anomalous]
    scored = score_trials(library, nominal, short)
    res = result_json(scored, list(library.skills))
    assert res["anomaly"]["auc"] == 0.0 and res["anomaly"]["auc_length_matched"] == 1.0
    assert res["anomaly"]["auc_length_matched_ci95"] is None    # no pair goes the other way
    for name, (times, stats) in scored.nominal_running.items():
        assert stats[-1] == scored.nominal_scores[name] and (np.diff(stats) >= 0).all()
        assert times[-1] == pytest.approx(nominal[0].t[-1] - nominal[0].t[0])


def test_length_matched_auc_by_hand():
    running = {"n1": (np.array([1.0, 2.0, 3.0, 4.0]), np.array([0.0, 0.0, 5.0, 5.0])),   # a late event
               "n2": (np.array([1.0, 2.0]), np.array([1.0, 1.0]))}
    # a1 (2 over 2.5 s) beats n1's 0 and n2's 1 by then; a2 (0.5 over 10 s) neither's 5 or 1;
    # a3 (1 over 2.5 s) ties n2 and beats n1; a4 ends before either's first run (-inf) and ties
    scores = {"a1": 2.0, "a2": 0.5, "a3": 1.0, "a4": -np.inf}
    lengths = {"a1": 2.5, "a2": 10.0, "a3": 2.5, "a4": 0.5}
    value, se = length_matched_auc(running, scores, lengths)
    assert value == pytest.approx((1 + 1 + 0 + 0 + 1 + 0.5 + 0.5 + 0.5) / 8)
    # row means 1, 0, 3/4, 1/2 (variance 35/192), column means 5/8 and 1/2 (variance 1/128)
    assert se == pytest.approx(np.sqrt(35 / 192 / 4 + 1 / 128 / 2))
    assert length_matched_auc(running, {}, {}) is None


def test_crossval_checks_the_skill_names_once_for_every_fold(trials):
    with pytest.raises(TypeError, match="skills='approach' is a string"):
        crossval(trials, folds=2, configs=["hmm-wrench"], settings=SETTINGS, skills="approach")
    relabelled = [replace(t, skills=[replace(s, name="Align") if s.name == "align" else s for s in t.skills])
                  for t in trials[:2]]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        crossval([*relabelled, *trials[2:4]], folds=2, configs=["hmm-wrench"], settings=SETTINGS, progress=False)
    clashes = [w for w in caught if "differ only by case" in str(w.message)]
    assert len(clashes) == 1, [str(w.message) for w in clashes]
