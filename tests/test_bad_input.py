"""Defective recordings on their way from training to evaluation and the online introspector:
missing samples, dead and constant channels, quantised and implausible values, short and lone
skill segments. Each is either refused naming the trial, skill and channel, or handled as the
README says while the library still scores sensibly."""
import dataclasses
import re
import warnings

import numpy as np
import pytest

from fsm import IntrospectionPlugin, run_trial
from introspection import Introspector, SkillLibrary, TrainingSettings
from introspection.datasets import Segment, trial_recorder
from introspection.datasets.trial import TrialError
from introspection.evaluation.metrics import identify
from introspection.evaluation.protocol import crossval, evaluate, score_trials

from fake_world import fake_rig
from fsm_helpers import floor_task
from skill_trials import SKILLS, make_trial

SETTINGS = TrainingSettings(sweeps=10, folds=2, truncation=6, scoring_samples=2, model_rate_hz=50.0)
LENGTH = 120   # samples per skill: approach 0-120, align 120-240, insert 240-360, mate 360-480


@pytest.fixture(scope="module")
def trials():
    return [make_trial(seed, length=LENGTH) for seed in range(3)]


@pytest.fixture(scope="module")
def held_out():
    return make_trial(9, length=LENGTH)


def edited(trial, signal, where, value, name=None):
    """A copy of `trial` with `signal` ("wrench" or "pose") set to `value` at index `where`."""
    out = dataclasses.replace(trial, wrench=trial.wrench.copy(), pose=trial.pose.copy(), name=name or trial.name)
    getattr(out, signal)[where] = value
    return out


def train(trials, config="shdp-var1-wrench"):
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "3 held-out trials cannot bound")
        return SkillLibrary.train(trials, config, SETTINGS, progress=False)


def assert_finite(lib):
    for name, model in lib.skills.items():
        for key, value in model.scorer.to_arrays().items():
            value = np.asarray(value)
            if value.dtype.kind == "f":
                assert not np.isnan(value).any(), (name, key)
        assert np.isfinite(model.expected.mu).all() and np.isfinite(model.expected.sigma).all(), name
    assert np.isfinite(lib.standardizer.mean).all() and np.isfinite(lib.standardizer.std).all()
    assert all(np.isfinite(lib.threshold_for(n)) for n in lib.skills)


def identified(lib, trial):
    return sum(identify(lib.curves(trial.wrench[trial.segment(s)], trial.pose[trial.segment(s)]), s).correct
               for s in SKILLS)


# ---------------------------------------------------------------------------------------- training
@pytest.mark.parametrize("where, value", [((130, 2), np.nan), ((slice(130, 150), 2), np.nan),
                                          ((130, 2), np.inf), (130, np.nan)],
                         ids=["one NaN", "a run of 20 NaN", "one inf", "a NaN row"])
def test_missing_wrench_samples_are_left_out_of_training(trials, held_out, where, value):
    lib = train([edited(trials[0], "wrench", where, value), *trials[1:]])
    assert_finite(lib)
    assert identified(lib, held_out) == len(SKILLS)
    assert max(lib.deployed_statistics(held_out).values()) < lib.threshold


@pytest.mark.parametrize("pose_too", [False, True], ids=["pose alone", "the whole row"])
def test_a_dropped_pose_sample_is_a_missing_sample_for_a_pose_configuration(trials, pose_too):
    """It was refused as "no pose recorded"; the online features leave such a tick out, and
    training and evaluation now do too (a pose recorded nowhere in a segment is still refused)."""
    block = slice(130, 132)   # one model frame of 2 ticks
    dropped = edited(trials[0], "pose", block, np.nan)
    if pose_too:
        dropped.wrench[block] = np.nan
    row = edited(edited(trials[0], "pose", block, np.nan), "wrench", block, np.nan)
    lib, plan = SkillLibrary.plan_training([dropped, *trials[1:]], "shdp-var1-wrench-pose", SETTINGS)
    _, reference = SkillLibrary.plan_training([row, *trials[1:]], "shdp-var1-wrench-pose", SETTINGS)
    for skill in SKILLS:
        for ours, theirs in zip(plan.segments[skill], reference.segments[skill]):
            np.testing.assert_array_equal(ours, theirs)
    assert len(plan.segments["align"][0]) == LENGTH // lib.q - 1
    with pytest.raises(ValueError, match=r"trial 'synthetic-0': no pose recorded in skill 'approach', "
                                         "configuration shdp-var1-wrench-pose needs it"):
        SkillLibrary.plan_training([edited(trials[0], "pose", slice(0, LENGTH), np.nan), *trials[1:]],
                                   "shdp-var1-wrench-pose", SETTINGS)


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_a_channel_missing_throughout_is_named(trials, value):
    dead = edited(trials[1], "wrench", (slice(None), 2), value)
    with pytest.raises(ValueError, match=r"^trial 'synthetic-1': skill 'approach' \(samples 0 to 120\) has 0 "
                                         r"model frames with a finite wrench, a model needs 3: fz is NaN or "
                                         r"infinite in every sample; leave the trial out$"):
        SkillLibrary.plan_training([trials[0], dead], "shdp-var1-wrench", SETTINGS)


def test_a_constant_channel_trains_and_scores(trials, held_out):
    """A disconnected torque axis reading exactly 0, in training and after: unscaled by the
    standardisation, widened to the resolution floor, it neither breaks the models nor alarms;
    training warns of it."""
    with pytest.warns(UserWarning, match=r"^wrench channel\(s\) mz \(always 0\) read one value in every "
                                         "training frame: a disconnected channel"):
        lib = train([edited(t, "wrench", (slice(None), 5), 0.0) for t in trials])
    assert_finite(lib)
    assert lib.standardizer.std[5] == 1.0 and lib.standardizer.std[11] == 1.0
    quiet = edited(held_out, "wrench", (slice(None), 5), 0.0)
    assert identified(lib, quiet) == len(SKILLS)
    assert max(lib.deployed_statistics(quiet).values()) < lib.threshold


def scale_warnings(trials, config="shdp-var1-wrench"):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        SkillLibrary.plan_training(trials, config, SETTINGS)
    return [str(w.message) for w in caught if "farthest from its median" in str(w.message)]


def test_a_few_samples_that_set_a_channels_scale_are_warned_of_naming_the_farthest(trials):
    """A finite but corrupted sample (200 where the channel spreads by 1) would set the
    standardisation's scale; a tail of the task's own (6 sd) does not."""
    assert scale_warnings(trials) == [] and scale_warnings(trials, "shdp-var1-wrench-pose") == []
    assert scale_warnings([edited(trials[0], "wrench", (130, 2), 6.0), *trials[1:]]) == []
    found = scale_warnings([edited(trials[0], "wrench", (130, 2), 200.0), *trials[1:]])
    assert len(found) == 1
    assert re.fullmatch(r"channel fz: its 2 training samples farthest from its median widen its standard deviation "
                        r"from 0\.\d+ to 5\.\d+; the farthest, fz = 200 at sample 130 of trial 'synthetic-0' "
                        r"\(skill 'align'\): a corrupted sample\? Correct it or mark it missing with NaN: the "
                        r"standardisation would squeeze the rest of the channel \d\.\d+-fold", found[0]), found[0]
    moved = edited(trials[1], "pose", (400, 0), 50.0)
    assert scale_warnings([trials[0], moved, trials[2]]) == []
    assert [w.split(":")[0] for w in scale_warnings([trials[0], moved, trials[2]], "shdp-var1-wrench-pose")] == ["channel x"]


def test_quantised_channels_train_and_score(trials, held_out):
    def quantised(t):
        return dataclasses.replace(t, wrench=np.round(t.wrench * 2) / 2)

    lib = train([quantised(t) for t in trials])
    assert_finite(lib)
    assert identified(lib, quantised(held_out)) == len(SKILLS)
    assert max(lib.deployed_statistics(quantised(held_out)).values()) < lib.threshold


@pytest.mark.parametrize("value", [1e30, -1e200])
def test_an_implausible_value_is_refused_naming_the_trial_skill_channel_and_sample(trials, value):
    """One such sample in one trial raised the threshold from 5.2 to 13.9 and lost a skill's
    identification (1e30), or failed in the standardisation naming nothing (1e200)."""
    broken = edited(trials[0], "wrench", (130, 2), value)
    with pytest.raises(ValueError, match=rf"^trial 'synthetic-0': skill 'align': fz = {re.escape(f'{value:g}')} at sample 130: "
                                         r"no measurement \(a corrupted sample\?\); correct it, or mark it "
                                         "missing with NaN$"):
        SkillLibrary.plan_training([broken, *trials[1:]], "shdp-var1-wrench", SETTINGS)
    with pytest.raises(TrialError, match=rf"^trial 'synthetic-0': wrench fz = {re.escape(f'{value:g}')} at sample 130: no "
                                         "measurement"):
        broken.validate()
    library = train(trials[1:])
    with pytest.raises(ValueError, match=r"^trial 'synthetic-0': skill 'align': fz = "):
        library.calibrate_on([broken])
    offset = edited(trials[0], "pose", (slice(None), 0), 2e12)
    with pytest.raises(TrialError, match=r"pose x = 2e\+12 at sample 0 \(480 samples hold such values\)"):
        offset.validate()


@pytest.mark.parametrize("samples", [1, 2, 4, 5])   # 4: lag + 1 frames of 2 ticks; 5: one short of lag + 2
def test_segments_too_short_to_model_are_refused_in_every_trial_and_left_out_in_one(trials, samples):
    def short_align(t):
        return dataclasses.replace(t, skills=[Segment("approach", 0, 120), Segment("align", 120, 120 + samples),
                                              Segment("insert", 240, 360), Segment("mate", 360, 480)])

    with pytest.raises(ValueError, match=rf"no usable segment of skill\(s\) align in the training trials: a "
                                         rf"segment needs 6 samples, the longest has {samples}"):
        SkillLibrary.plan_training([short_align(t) for t in trials], "shdp-var1-wrench", SETTINGS)
    _, plan = SkillLibrary.plan_training([short_align(trials[0]), *trials[1:]], "shdp-var1-wrench", SETTINGS)
    assert plan.owners["align"] == [1, 2] and plan.owners["approach"] == [0, 1, 2]


def test_a_repeated_time_stamp_is_refused_by_the_loader_and_ignored_by_training_in_memory(trials):
    """Training reads the rate, never the time stamps; a recording read from disk is checked."""
    repeated = dataclasses.replace(trials[0], t=trials[0].t.copy())
    repeated.t[50] = repeated.t[49]
    with pytest.raises(TrialError, match=r"t is not increasing at sample 50"):
        repeated.validate()
    _, plan = SkillLibrary.plan_training([repeated, *trials[1:]], "shdp-var1-wrench", SETTINGS)
    _, reference = SkillLibrary.plan_training(trials, "shdp-var1-wrench", SETTINGS)
    np.testing.assert_array_equal(plan.segments["approach"][0], reference.segments["approach"][0])


def test_a_skill_in_one_training_trial_only_is_warned_of(trials, held_out):
    """Its expected curve is in-sample and no held-out statistic calibrates it: a new nominal
    trial's mate scored 15.9 against a threshold of 4.2."""
    without_mate = [dataclasses.replace(t, skills=[s for s in t.skills if s.name != "mate"]) for t in trials[1:]]
    with pytest.warns(UserWarning, match=r"skill 'mate' is in one training trial only \(synthetic-0\): its "
                                         "expected curve is that trial's own and no held-out trial calibrates it"):
        lib = SkillLibrary.train([trials[0], *without_mate], "shdp-var1-wrench", SETTINGS, progress=False)
    assert lib.skills["mate"].info["in_sample"] and not lib.skills["insert"].info["in_sample"]
    assert "mate" not in lib.calibration.scores or not lib.calibration.scores["mate"]


# ------------------------------------------------------------------------------- evaluation
@pytest.fixture(scope="module")
def library(trials):
    return train(trials)


@pytest.fixture(scope="module")
def pose_library(trials):
    return train(trials, "shdp-var1-wrench-pose")


def anomalous(n=3):
    return [make_trial(20 + s, length=LENGTH, gain=3.0, name=f"anomalous-{s}") for s in range(n)]


def nominal(n=3):
    return [make_trial(10 + s, length=LENGTH) for s in range(n)]


def test_evaluation_leaves_out_missing_samples_and_unscorable_trials_with_a_note(library):
    noms, anos = nominal(), anomalous()
    noms[0] = edited(noms[0], "wrench", (130, 2), np.inf)
    noms[1] = edited(noms[1], "wrench", (slice(None), 1), np.nan)      # fy dead: nothing to score
    anos[0] = edited(anos[0], "wrench", slice(None), np.nan)
    res = evaluate(library, noms, anos)
    assert res["skipped"]["unscored_trials"] == ["anomalous-0", "synthetic-11"]
    scored = score_trials(library, noms, anos)
    assert scored.unscored_trials["synthetic-11"] == ("samples missing (NaN or infinite) in every segment of "
                                                      "the library's skills long enough to score")
    assert res["skipped"]["segments_skipped"] == 8
    assert sorted(res["scores"]["nominal"]) == ["synthetic-10", "synthetic-12"]
    assert np.isfinite(res["anomaly"]["auc"]) and np.isfinite(res["anomaly"]["auc_length_matched"])
    assert all(np.isfinite(v) for side in res["scores"].values() for v in side.values())
    every = evaluate(library, nominal(), [edited(a, "wrench", slice(None), np.nan) for a in anomalous()])
    assert every["anomaly"] is None and len(every["skipped"]["unscored_trials"]) == 3


def test_evaluation_scores_a_pose_configuration_past_a_dropped_pose_sample(pose_library):
    noms = nominal()
    noms[0] = edited(noms[0], "pose", 130, np.nan)
    anos = anomalous()
    anos[0] = edited(anos[0], "pose", 130, np.nan)
    res = evaluate(pose_library, noms, anos)
    assert sorted(res["scores"]["nominal"]) == [t.name for t in noms]
    assert sorted(res["scores"]["anomalous"]) == [t.name for t in anos]
    assert res["skipped"]["anomalous_segments_without_pose"] == 0


def test_evaluation_refuses_an_implausible_value_naming_it(library):
    noms = nominal()
    noms[2] = edited(noms[2], "wrench", (300, 4), 1e200)
    with pytest.raises(ValueError, match=r"^trial 'synthetic-12': skill 'insert': my = 1e\+200 at sample 300"):
        evaluate(library, noms, anomalous())


def test_evaluation_and_training_refuse_what_is_no_list_of_trials_saying_what_to_pass(library, trials, tmp_path):
    one = nominal(1)[0]
    for call in (lambda arg: evaluate(library, arg), lambda arg: SkillLibrary.train(arg, "hmm-wrench", SETTINGS)):
        with pytest.raises(TypeError, match=r"a list of Trial is needed, got the path '.*': read it with "
                                            r"introspection.datasets.load_trials\(folder\)$"):
            call(str(tmp_path))
        with pytest.raises(TypeError, match=r"a list of Trial is needed, got one Trial \('synthetic-10'\): pass \[trial\]$"):
            call(one)
        with pytest.raises(TypeError, match=r"\[1\] is dict \{'name': 'x'\}, not a Trial \(introspection.datasets.Trial\)$"):
            call([one, {"name": "x"}])
    with pytest.raises(TypeError, match=r"^evaluate: anomalous trials: a list of Trial is needed, got one Trial"):
        evaluate(library, [one], one)


def test_evaluation_and_training_refuse_signals_of_another_shape_or_of_text_naming_them(library, trials):
    narrow = dataclasses.replace(nominal(1)[0], wrench=nominal(1)[0].wrench[:, :3])
    with pytest.raises(TrialError, match=r"^trial 'synthetic-10': wrench has shape \(480, 3\), expected \(480, 6\)"):
        evaluate(library, [narrow])
    text = dataclasses.replace(trials[0], wrench=trials[0].wrench.astype(str))
    with pytest.raises(TrialError, match=r"^trial 'synthetic-0': wrench must hold numbers, got dtype <U32"):
        SkillLibrary.train([text, *trials[1:]], "shdp-var1-wrench", SETTINGS)


def test_crossval_on_trials_with_missing_samples_gives_finite_aucs():
    noms = nominal(4)
    noms[0] = edited(noms[0], "wrench", (slice(130, 150), 0), np.nan)
    anos = anomalous(2)
    anos[1] = edited(anos[1], "wrench", slice(None), np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = crossval(noms, anos, folds=2, configs=["shdp-var1-wrench"], settings=SETTINGS, progress=False)
    out = res["configs"]["shdp-var1-wrench"]
    assert out["skipped"]["unscored_trials"] == ["anomalous-1"]
    assert np.isfinite(out["anomaly"]["auc"])


# ---------------------------------------------------------------------------------- online
def test_the_online_introspector_skips_a_dropped_pose_tick_as_offline(pose_library, held_out):
    intro = Introspector(pose_library)
    sl = held_out.segment("align")
    pose = held_out.pose.copy()
    pose[sl.start + 10] = np.nan
    intro.reset("align")
    fresh = []
    for i in range(sl.start, sl.stop):
        v = intro.update(np.r_[held_out.wrench[i], pose[i]], skill="align")
        if v.fresh:
            fresh.append([v.loglik[n] for n in intro.names])
    last, v = intro.verdict, intro.flush()
    if v is not last:
        fresh.append([v.loglik[n] for n in intro.names])
    offline = pose_library.curves(held_out.wrench[sl], pose[sl])
    np.testing.assert_allclose(fresh, np.column_stack([offline[n] for n in intro.names]), rtol=1e-9)


def test_skill_switches_on_the_first_tick_and_one_tick_skills_give_quiet_verdicts(library, held_out):
    rows = np.column_stack([held_out.wrench, held_out.pose])
    intro = Introspector(library)
    first = intro.update(rows[0], skill="approach")    # a skill named on the first tick starts it
    assert first.skill == "approach" and first.t == 0 and not first.anomaly
    intro.update(rows[1], skill="align")               # approach ran one tick
    switched = intro.update(rows[2], skill="insert")   # align too
    assert switched.skill == "insert" and switched.t == 0 and not switched.anomaly
    intro = Introspector(library)
    intro.reset("mate")
    assert intro.flush().t == 0 and not intro.flush().anomaly   # reset with no update
    with pytest.raises(ValueError, match="unknown skill 'screw'; the library has approach, align, insert, mate"):
        intro.update(rows[3], skill="screw")


def test_a_skill_the_library_lacks_is_refused_before_the_arm_moves(trials, tmp_path):
    lib = SkillLibrary.train(trials, "shdp-var1-wrench", dataclasses.replace(SETTINGS, sweeps=3),
                             skills=["align", "insert"], progress=False)
    world, sensor, arm = fake_rig(start_pose=(0, 0, 0.004, 0, 0, 0), period_s=1.0 / lib.rate_hz)
    with pytest.raises(ValueError, match=r"^plugin IntrospectionPlugin: the introspector's library has no model "
                                         r"of approach, press \(its skills: align, insert\), which task "
                                         r"'floor_press' runs"):
        run_trial(sensor, arm, floor_task(), plugins=[IntrospectionPlugin(Introspector(lib))],
                  recorder=trial_recorder(tmp_path / "t"), rate_hz=lib.rate_hz)
    assert world.commands == 0 and not (tmp_path / "t").exists()
