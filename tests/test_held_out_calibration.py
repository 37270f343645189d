"""Calibration on nominal trials held out of training (`SkillLibrary.calibrate_on`, `train
--calibration`): statistics from the deployed models, the conformal order statistic of them, its
rate on exchangeable trials, what it refuses, and the command."""
import copy
import json
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import binom

from introspection import SkillLibrary, TrainingSettings
from introspection.cli import main
from introspection.evaluation.metrics import anomaly_score_curve
from introspection.evaluation.protocol import score_trials
from introspection.skills.calibration import segment_statistic

from skill_trials import make_trial
from test_cli_evaluation import write

SETTINGS = TrainingSettings(sweeps=30, folds=3, truncation=6, scoring_samples=2, model_rate_hz=50.0,
                            false_alarm_rate=0.2, consecutive=2)


@pytest.fixture(scope="module")
def library():
    return SkillLibrary.train([make_trial(s, length=240) for s in range(6)], "shdp-var1-wrench", SETTINGS,
                              progress=False)


def recalibrated(library, trials, rate=None):
    out = copy.deepcopy(library)
    out.calibrate_on(trials, rate)
    return out


def test_statistics_are_the_deployed_models_and_the_threshold_their_order_statistic(library, tmp_path):
    held = [make_trial(100 + s, length=240) for s in range(8)]
    lib = recalibrated(library, held)
    cal = lib.calibration
    assert cal.source == "held-out trials" and cal.n_trials == 8 and cal.false_alarm_rate == 0.2
    for trial in held:
        for seg in trial.skills:   # the final chain's curve, as evaluate and the plugin score it
            curve = library.curves(trial.wrench[seg.slice], trial.pose[seg.slice])[seg.name]
            z = anomaly_score_curve(curve, library.skills[seg.name].expected)
            assert cal.scores[seg.name][trial.name] == pytest.approx(
                segment_statistic(z, library.config.lag, library.consecutive))
    # 8 trials at 20%: G = floor(9 x 0.2) = 1 group, the ceil(9 x 0.8) = 8th smallest statistic
    assert cal.groups == [] and cal.threshold == max(cal.trial_statistics().values())
    assert not any(score_trials(lib, held).nominal_alarms.values())
    assert cal.threshold != library.calibration.threshold   # not the inner folds' threshold
    # a new trial is flagged by evaluate exactly when a skill's deployed statistic passes it
    fresh = [make_trial(300 + s, length=240) for s in range(30)]
    expected = {t.name for t in fresh if max(lib.deployed_statistics(t).values()) > cal.threshold}
    flagged = {name for name, alarm in score_trials(lib, fresh).nominal_alarms.items() if alarm}
    assert flagged == expected and 0 < len(flagged) < len(fresh)
    lib.save(tmp_path / "lib")
    back = SkillLibrary.load(tmp_path / "lib")
    assert back.calibration == cal and back.trained_on == library.trained_on


def test_realised_rate_on_exchangeable_held_out_trials_lies_in_its_binomial_band(library):
    # 9 calibration trials at 10%: the threshold is their largest statistic, and a tenth
    # exchangeable trial passes it with probability 1/10 exactly
    groups, n = 150, 9
    flagged = 0
    for g in range(groups):
        trials = [make_trial(10_000 + g * (n + 1) + i, length=240) for i in range(n + 1)]
        lib = recalibrated(library, trials[:n], 0.1)
        flagged += score_trials(lib, trials[n:]).nominal_alarms[trials[n].name]
    lo, hi = binom.ppf(5e-5, groups, 0.1), binom.isf(5e-5, groups, 0.1)
    assert lo <= flagged <= hi, (flagged, lo, hi)


def test_training_trials_and_anomalous_ones_are_refused(library):
    training = make_trial(3, length=240)
    with pytest.raises(ValueError, match="synthetic-3 trained this library"):
        library.calibrate_on([make_trial(200, length=240), training])
    renamed = replace(training, name="new-session-7")   # the same recording under another name
    with pytest.raises(ValueError, match="new-session-7 trained this library"):
        library.calibrate_on([renamed])
    anomalous = replace(make_trial(201, length=240), anomaly={"kind": "jam", "onset_s": 1.0})
    with pytest.raises(ValueError, match=r"synthetic-201 \(labelled anomalous: jam\) are not nominal"):
        library.calibrate_on([anomalous])
    for outcome in ("failure", "aborted"):
        with pytest.raises(ValueError, match=rf"synthetic-205 \(outcome {outcome}\) are not nominal"):
            library.calibrate_on([replace(make_trial(205, length=240), outcome=outcome)])
    other_rate = replace(make_trial(202, length=240), rate_hz=200.0)
    with pytest.raises(ValueError, match="rate 200.0 Hz, the library's is 100.0 Hz"):
        library.calibrate_on([other_rate])
    jr3_can = copy.deepcopy(library)
    jr3_can.conditions = {"rate_hz": 100.0, "drivers": ["jr3-can"], "arms": ["sim"]}
    udp = replace(make_trial(203, length=240), meta={"driver": "jr3-udp", "arm": "sim"})
    with pytest.raises(ValueError, match="driver jr3-udp, the library's is jr3-can: calibrate on recordings"):
        jr3_can.calibrate_on([udp])
    other_arm = replace(make_trial(204, length=240), meta={"driver": "jr3-can", "arm": "ur-rtde"})
    with pytest.raises(ValueError, match="arm ur-rtde, the library's is sim"):
        jr3_can.calibrate_on([other_arm])
    with pytest.raises(ValueError, match="no nominal trials"):
        library.calibrate_on([])
    for rate in (1.5, 1.0, 0.0):      # the training's own check: a share of trials
        with pytest.raises(ValueError, match=rf"false_alarm_rate must lie in \(0, 1\), not {rate}"):
            library.calibrate_on([make_trial(220 + s, length=240) for s in range(8)], rate)
    assert library.calibration.source == "inner folds"   # nothing changed by the refusals
    # a skill added later would have inner-fold statistics beside held-out ones of other trials
    held = recalibrated(library, [make_trial(210 + s, length=240) for s in range(4)])
    with pytest.raises(ValueError, match="add skills before calibrating on held-out trials"):
        held.add_skill("insert", [make_trial(s, length=240) for s in range(4)], replace=True)


FAST = ["--sweeps", "20", "--inner-folds", "2", "--truncation", "5", "--model-rate", "50", "--quiet",
        "--config", "shdp-var1-wrench"]


def test_train_with_calibration_and_recalibrating_a_library(tmp_path, capsys):
    for s in range(3):
        write(make_trial(s, length=150), tmp_path / "train" / f"t{s}")
    for s in range(4):
        write(make_trial(50 + s, length=150), tmp_path / "held" / f"h{s}")
        write(make_trial(70 + s, length=150), tmp_path / "later" / f"l{s}")
    lib = tmp_path / "lib"
    assert main(["train", str(tmp_path / "train"), "--calibration", str(tmp_path / "held"), "--out", str(lib),
                 "--false-alarm-rate", "0.2", *FAST]) == 0
    printed = capsys.readouterr()
    assert "calibrated on 4 trials held out of training" in printed.out
    # the 3 training trials' inner folds could not bound 0.2, the 4 held-out trials can: no warning
    assert "cannot bound" not in printed.err, printed.err
    cal = json.loads((lib / "library.json").read_text())["calibration"]
    assert cal["source"] == "held-out trials" and sorted(cal["scores"]["approach"]) == [f"h{s}" for s in range(4)]
    assert len(json.loads((lib / "library.json").read_text())["trained_on"]) == 3

    again = tmp_path / "again"
    assert main(["train", "--library", str(lib), "--calibration", str(tmp_path / "later"), "--out", str(again),
                 "--false-alarm-rate", "0.2"]) == 0
    capsys.readouterr()
    cal = json.loads((again / "library.json").read_text())["calibration"]
    assert sorted(cal["scores"]["approach"]) == [f"l{s}" for s in range(4)]
    before = {k: np.load(lib / "skill-0.npz")[k] for k in np.load(lib / "skill-0.npz").files}
    for k, v in np.load(again / "skill-0.npz").items():    # the models are untouched
        np.testing.assert_array_equal(v, before[k])

    # without --false-alarm-rate the library is recalibrated at its own rate, not the option's default
    assert main(["train", "--library", str(lib), "--calibration", str(tmp_path / "later"), "--out",
                 str(tmp_path / "own-rate")]) == 0
    capsys.readouterr()
    assert json.loads((tmp_path / "own-rate" / "library.json").read_text())["calibration"]["false_alarm_rate"] == 0.2

    # training options cannot change a trained library: named, and not applied
    assert main(["train", "--library", str(lib), "--calibration", str(tmp_path / "later"), "--out",
                 str(tmp_path / "ignored"), "--false-alarm-rate", "0.2", "--sweeps", "5", "--consecutive", "4"]) == 0
    assert ("warning: --library keeps its models and their settings: --sweeps, --consecutive ignored"
            in capsys.readouterr().err)
    assert json.loads((tmp_path / "ignored" / "library.json").read_text())["calibration"]["consecutive"] == 3   # the library's

    for argv, words in ((["train", "--library", str(lib), "--calibration", str(tmp_path / "train")],
                         "t0, t1, t2 trained this library"),
                        (["train", "--library", str(lib), "--calibration", str(tmp_path / "later"),
                          "--false-alarm-rate", "1.5", "--out", str(tmp_path / "x")],
                         "--false-alarm-rate must lie in (0, 1), not 1.5"),
                        (["train", "--library", str(lib), "--calibration", str(tmp_path / "later"),
                          "--consecutive", "0", "--out", str(tmp_path / "x")],
                         "--consecutive must be a whole number >= 1, not 0"),
                        (["train", str(tmp_path / "train"), "--calibration", str(tmp_path / "held"),
                          "--paper-threshold", "--out", str(tmp_path / "x"), *FAST], "--paper-threshold")):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err, err
    assert not (tmp_path / "x").exists()
