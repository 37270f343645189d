"""The skill library and the online introspector on small synthetic trials."""
import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from introspection import Introspector, SkillLibrary, TrainingSettings
from introspection.datasets import Segment
from introspection.evaluation.metrics import capped_evidence, identify
from introspection.skills.calibration import skill_groups
from introspection.skills.training_skills import training_skills

from skill_trials import SKILLS, make_trial

SETTINGS = TrainingSettings(sweeps=40, folds=3, truncation=8, scoring_samples=3, model_rate_hz=50.0)


@pytest.fixture(scope="module")
def trials():
    return [make_trial(seed, length=300) for seed in range(6)]


@pytest.fixture(scope="module")
def library(trials):
    return SkillLibrary.train(trials[:5], "shdp-var1-wrench", SETTINGS, progress=False)


def segment(trial, skill):
    sl = trial.segment(skill)
    return trial.wrench[sl], trial.pose[sl]


def test_held_out_segments_are_identified(library, trials):
    for skill in SKILLS:
        result = identify(library.curves(*segment(trials[5], skill)), skill)
        assert result.correct, skill
    assert set(library.skills) == set(SKILLS)
    assert all(not m.info["in_sample"] and m.info["segments"] == 5 for m in library.skills.values())


def online_curves(intro, trial, skill, nan_ticks=()):
    sl = trial.segment(skill)
    intro.reset(skill)
    fresh, verdicts = [], []
    for i in range(sl.start, sl.stop):
        row = np.r_[trial.wrench[i], trial.pose[i]]
        if i - sl.start in nan_ticks:
            row[:6] = np.nan
        v = intro.update(row, skill=skill)
        verdicts.append(v)
        if v.fresh:
            fresh.append([v.loglik[n] for n in intro.names])
    last = intro.verdict
    v = intro.flush()
    if v is not last:  # the frame still spreading over the next block's ticks
        verdicts.append(v)
        fresh.append([v.loglik[n] for n in intro.names])
    return np.array(fresh), verdicts


@pytest.mark.parametrize("config, relative", [("shdp-var2-wrench-pose", False), ("shdp-var1-wrench-pose", True),
                                              ("shdp-hmm-wrench", False), ("hmm-wrench", False)])
def test_online_introspector_reproduces_the_offline_curves(config, relative, trials):
    settings = TrainingSettings(**{**SETTINGS.to_dict(), "relative_pose": relative})
    lib = SkillLibrary.train(trials[:2], config, settings, progress=False)
    for spread in (False, True):
        intro = Introspector(lib, spread=spread)
        assert intro.q == 2
        for skill in SKILLS:
            online, verdicts = online_curves(intro, trials[5], skill)
            offline = lib.curves(*segment(trials[5], skill))
            np.testing.assert_allclose(online, np.column_stack([offline[n] for n in intro.names]),
                                       rtol=1e-9, atol=1e-9)
            assert [v.t for v in verdicts if v.fresh] == list(range(1, len(online) + 1))


@pytest.mark.parametrize("cap", [0.0, 0.5, 10.0])
def test_online_identification_caps_each_frames_evidence_as_offline(library, trials, cap):
    saved = library.settings
    library.settings = dataclasses.replace(saved, frame_evidence_cap=cap)
    try:
        intro = Introspector(library)
        changed = False
        for skill in SKILLS:
            _, verdicts = online_curves(intro, trials[5], skill)
            fresh = [v for v in verdicts if v.fresh]
            offline = library.curves(*segment(trials[5], skill))
            evidence = np.column_stack([capped_evidence(offline, cap)[n] for n in intro.names])
            plain = np.column_stack([offline[n] for n in intro.names])
            for v, row, raw in zip(fresh, evidence, plain):
                if v.t <= library.config.order:
                    continue
                assert v.identified == intro.names[int(np.argmax(row))]
                posterior = np.exp(row - row.max()) / np.exp(row - row.max()).sum()
                assert v.confidence == pytest.approx(posterior.max(), rel=1e-9, abs=1e-12)
                uncapped = np.exp(raw - raw.max()) / np.exp(raw - raw.max()).sum()
                changed |= abs(uncapped.max() - posterior.max()) > 1e-6
        if cap != 10.0:   # a small cap moves the confidence; 0 leaves the raw evidence
            assert changed == (cap == 0.5)
    finally:
        library.settings = saved


def test_spread_forward_steps_share_the_work_over_the_next_block(library, trials):
    """At 4 ticks per frame the filters of a frame advance over 4 ticks: its verdict comes one
    block later than without spreading, with the same numbers."""
    slow = TrainingSettings(**{**SETTINGS.to_dict(), "model_rate_hz": 25.0})
    lib = SkillLibrary.train(trials[:2], "shdp-var1-wrench", slow, progress=False)
    plain, spread = Introspector(lib, spread=False), Introspector(lib, spread=True)
    assert plain.q == spread.q == 4
    assert plain.chunks == [0, len(plain.pairs)] and len(spread.chunks) == 5
    assert spread.chunks[0] == 0 and spread.chunks[-1] == len(spread.pairs)
    a, va = online_curves(plain, trials[5], "mate")
    b, vb = online_curves(spread, trials[5], "mate")
    np.testing.assert_array_equal(a, b)
    ticks_a = [i for i, v in enumerate(va) if v.fresh]
    ticks_b = [i for i, v in enumerate(vb) if v.fresh]
    # the first frame (conditioned on, order 1) is immediate; later ones arrive a block late
    assert ticks_b[0] == ticks_a[0] and all(tb >= ta for ta, tb in zip(ticks_a, ticks_b))


def test_chunks_of_spread_work_are_as_even_as_they_can_be():
    from itertools import combinations

    from introspection.skills.introspector import _balanced_chunks

    def capacity(work, bounds, last_share):
        """The capacity a cut needs: its largest run, the last run counted at 1 / last_share."""
        runs = [work[a:b].sum() for a, b in zip(bounds[:-1], bounds[1:])]
        return max(max(runs[:-1]), runs[-1] / last_share)

    rng = np.random.default_rng(0)
    for last_share in (1.0, 0.5):
        for _ in range(20):   # against every contiguous cut of a few filters into 3 runs
            states = rng.integers(1, 17, size=7)
            work = states * (4 * 10 + states)
            bounds = _balanced_chunks(states, 4, 10, 3, last_share)
            best = min(capacity(work, [0, *c, 7], last_share)
                       for c in combinations(range(8), 2) if c[0] <= c[1])
            assert bounds[0] == 0 and bounds[-1] == 7 and np.all(np.diff(bounds) >= 0)
            assert capacity(work, bounds, last_share) <= best + 1e-9
    states = np.array([2] * 5 + [9] * 5 + [16] * 5 + [12] * 5)   # the demo's four skill models
    work = states * (18 * 54 + states)
    by_count = capacity(work, [0, 4, 8, 12, 16, 20], 1.0)            # four filters a tick
    assert capacity(work, _balanced_chunks(states, 18, 54, 5), 1.0) < 0.8 * by_count
    assert _balanced_chunks(states, 18, 54, 1) == [0, 20]


def test_a_nan_tick_is_flagged_and_skipped_without_corrupting_the_filters(library, trials):
    intro = Introspector(library)
    trial = trials[5]
    online, verdicts = online_curves(intro, trial, "align", nan_ticks=(20, 21))  # one whole block
    assert any(v.skipped for v in verdicts) and not verdicts[-1].skipped
    w, p = segment(trial, "align")
    w = w.copy()
    w[20:22] = np.nan
    offline = library.curves(w, p)
    np.testing.assert_allclose(online, np.column_stack([offline[n] for n in intro.names]), rtol=1e-9)
    assert np.all(np.isfinite(online))


def test_verdicts_identify_the_skill_and_flag_an_anomaly(library, trials):
    intro = Introspector(library)
    _, nominal = online_curves(intro, trials[5], "insert")
    assert nominal[-1].identified == "insert" and nominal[-1].confidence > 0.99
    assert nominal[-1].threshold < nominal[-1].expected
    assert not any(v.anomaly for v in nominal)
    _, shifted = online_curves(intro, make_trial(99, length=300, gain=3.0), "insert")
    assert any(v.anomaly for v in shifted)
    assert shifted[-1].score > nominal[-1].score + intro.k


def test_the_constructor_loads_the_per_tick_kernels_so_that_the_first_ticks_do_not_stall(library, tmp_path):
    library.save(tmp_path / "lib")
    code = ("from introspection import Introspector, SkillLibrary\n"
            "from introspection.skills import introspector, signals\n"
            f"intro = Introspector(SkillLibrary.load({str(tmp_path / 'lib')!r}))\n"
            "kernels = (signals._push_tick, introspector._forward_filters, introspector._mixtures)\n"
            "print([bool(k.signatures) for k in kernels], intro.skill, intro.verdict)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split("\n")[-2] == "[True, True, True] None None"


def test_unknown_skill_raises(library):
    intro = Introspector(library)
    with pytest.raises(ValueError, match="unknown skill 'screw'"):
        intro.reset("screw")
    with pytest.raises(ValueError, match="^unknown skill 'screw'; the library has "):
        library.threshold_for("screw")   # not the largest threshold, as for a skill of no statistic
    with pytest.raises(RuntimeError, match="reset"):
        Introspector(library).update(np.zeros(12))


def test_an_introspector_refuses_what_is_no_library_and_a_threshold_that_is_no_number(library, tmp_path):
    with pytest.raises(TypeError, match=r"^Introspector takes a SkillLibrary, got PosixPath: load a folder with "
                                        r"SkillLibrary.load\(folder\)$"):
        Introspector(tmp_path)
    with pytest.raises(ValueError, match=r"^Introspector: k must be a finite frame score, got nan \(None: the "
                                         r"library's thresholds\)$"):
        Introspector(library, k=float("nan"))
    intro = Introspector(library)
    intro.reset("align")
    with pytest.raises(ValueError, match=r"^a tick row holds numbers: could not convert string to float"):
        intro.update(np.array(["1.0"] * 11 + ["x"]))


def test_flush_before_the_first_reset_has_nothing_to_finish(library):
    intro = Introspector(library)
    assert intro.flush() is None and intro.mark_alarm() is None


def test_a_tick_row_of_the_wrong_length_is_refused_and_changes_nothing(library, trials):
    intro = Introspector(library)
    reference, _ = online_curves(intro, trials[5], "align")
    sl = trials[5].segment("align")
    intro.reset("align")
    fresh = []
    for i in range(sl.start, sl.stop):
        with pytest.raises(ValueError, match="a tick row holds 12 values .* got 13"):
            intro.update(np.zeros(13), skill="align")
        v = intro.update(np.r_[trials[5].wrench[i], trials[5].pose[i]], skill="align")
        if v.fresh:
            fresh.append([v.loglik[n] for n in intro.names])
    last, v = intro.verdict, intro.flush()
    if v is not last:
        fresh.append([v.loglik[n] for n in intro.names])
    np.testing.assert_array_equal(fresh, reference)


def test_save_and_load_give_identical_curves(library, trials, tmp_path):
    library.save(tmp_path / "lib")
    loaded = SkillLibrary.load(tmp_path / "lib")
    for skill in SKILLS:
        a, b = library.curves(*segment(trials[5], skill)), loaded.curves(*segment(trials[5], skill))
        for name in SKILLS:
            np.testing.assert_array_equal(a[name], b[name])
    assert loaded.config == library.config and loaded.settings == library.settings
    assert not any(p.name.endswith(".tmp") for p in (tmp_path / "lib").iterdir())


def test_a_library_saved_before_the_evidence_cap_identifies_uncapped(library, tmp_path):
    library.save(tmp_path / "lib")
    assert SkillLibrary.load(tmp_path / "lib").settings.frame_evidence_cap == 10.0   # the default
    path = tmp_path / "lib" / "library.json"
    doc = json.loads(path.read_text())
    del doc["settings"]["frame_evidence_cap"]
    path.write_text(json.dumps(doc))
    assert SkillLibrary.load(tmp_path / "lib").settings.frame_evidence_cap == 0.0


def test_a_library_saved_before_the_outlier_tails_scores_with_a_flat_outlier_density(library, tmp_path):
    library.save(tmp_path / "lib")
    path = tmp_path / "lib" / "library.json"
    doc = json.loads(path.read_text())
    del doc["settings"]["outlier_tail"]
    path.write_text(json.dumps(doc))
    for npz in (tmp_path / "lib").glob("skill-*.npz"):
        with np.load(npz) as arrays:
            old = {k: arrays[k] for k in arrays.files if k != "outlier_tail"}
        np.savez(npz, **old)
    loaded = SkillLibrary.load(tmp_path / "lib")
    assert library.settings.outlier_tail > 0 and loaded.settings.outlier_tail == 0.0
    trial = make_trial(90, name="far")
    wrench, pose = segment(trial, "insert")
    wrench = wrench.copy()
    wrench[40:46] += 400.0                               # frames far outside the feature box
    flat = {n: dataclasses.replace(m.scorer, outlier_tail=0.0).cumulative(library.segment_features(wrench, pose))
            for n, m in library.skills.items()}
    got, tailed = loaded.curves(wrench, pose), library.curves(wrench, pose)
    for name in SKILLS:
        assert loaded.skills[name].scorer.outlier_tail == 0.0
        np.testing.assert_allclose(got[name], flat[name], rtol=1e-12)
        assert tailed[name][-1] < got[name][-1] - 100   # the tails charge those frames' distance


def test_load_errors_name_the_problem(library, tmp_path):
    with pytest.raises(FileNotFoundError, match="no library.json"):
        SkillLibrary.load(tmp_path)
    library.save(tmp_path / "lib")
    doc = json.loads((tmp_path / "lib" / "library.json").read_text())
    (tmp_path / "lib" / "library.json").write_text(json.dumps({**doc, "format": "other/2"}))
    with pytest.raises(ValueError, match="other/2"):
        SkillLibrary.load(tmp_path / "lib")
    (tmp_path / "lib" / "library.json").write_text(json.dumps({**doc, "config": "shdp-var9"}))
    with pytest.raises(ValueError, match="unknown configuration 'shdp-var9'"):
        SkillLibrary.load(tmp_path / "lib")


def test_a_broken_library_folder_is_named_in_one_error(library, tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere: no such folder"):
        SkillLibrary.load(tmp_path / "nowhere")
    library.save(tmp_path / "lib")
    model = tmp_path / "lib" / "skill-1.npz"
    model.write_bytes(model.read_bytes()[:1000])        # a copy cut short
    with pytest.raises(ValueError, match="skill-1.npz: not a readable model file"):
        SkillLibrary.load(tmp_path / "lib")
    model.unlink()
    with pytest.raises(FileNotFoundError, match="skill-1.npz: missing, library.json lists it for skill 'align'"):
        SkillLibrary.load(tmp_path / "lib")


def _edited(library, folder, edit):
    library.save(folder)
    doc = json.loads((folder / "library.json").read_text())
    edit(doc)
    (folder / "library.json").write_text(json.dumps(doc))
    return folder


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["calibration"].update(threshold=None), "field 'calibration': threshold must be a number, not None"),
    (lambda d: d["calibration"].update(false_alarm_rate=1.5), "field 'calibration': false_alarm_rate must lie in"),
    (lambda d: d.update(rate_hz="fast"), "field 'rate_hz': must be a positive number, not 'fast'"),
    (lambda d: d["standardizer"].update(std=[0.0] * len(d["standardizer"]["std"])),
     "field 'standardizer': .*std finite and positive"),
    (lambda d: d["settings"].update(sweeps="many"), "field 'settings': sweeps must be a whole number"),
    (lambda d: d.update(conditions={"rate_hz": None}), "field 'conditions': must be a positive number"),
    (lambda d: d["skills"]["insert"].update(expected=[]), "skill 'insert': field 'expected'"),
])
def test_a_bad_field_of_library_json_is_named(library, tmp_path, edit, message):
    with pytest.raises(ValueError, match="library.json: " + message):
        SkillLibrary.load(_edited(library, tmp_path / "lib", edit))


def test_a_library_saved_before_calibration_scores_with_the_paper_threshold_and_says_so(library, tmp_path):
    folder = _edited(library, tmp_path / "lib", lambda d: d.pop("calibration"))
    with pytest.warns(UserWarning, match="no calibration .* the paper's threshold mu - 3 sigma, 3 frames"):
        loaded = SkillLibrary.load(folder)
    assert loaded.calibration.scheme == "paper" and loaded.threshold == 3.0


def test_a_new_skill_is_added_without_retraining_the_others(trials):
    three = [t.without_short_skills(0) for t in trials[:4]]
    lib = SkillLibrary.train(three, "shdp-var1-wrench", SETTINGS, skills=["approach", "align", "insert"],
                             progress=False)
    before = {n: m.scorer.W.copy() for n, m in lib.skills.items()}
    lib.add_skill("mate", trials[:4], progress=False)
    assert list(lib.skills) == ["approach", "align", "insert", "mate"]
    for n, W in before.items():
        np.testing.assert_array_equal(lib.skills[n].scorer.W, W)
    assert identify(lib.curves(*segment(trials[5], "mate")), "mate").correct
    with pytest.raises(ValueError, match="already in the library"):
        lib.add_skill("mate", trials[:4])


def test_a_recorded_recovery_is_not_trained_as_a_skill(trials):
    """Training trials with recoveries hold segments named `recovering` (the executor's state)."""
    from dataclasses import replace as copy
    from introspection.datasets import RECOVERY_SEGMENT, Segment

    first = trials[0]
    mate = first.skills[-1]
    half = (mate.start + mate.end) // 2
    retried = copy(first, skills=first.skills[:-1] + [Segment(RECOVERY_SEGMENT, mate.start, half),
                                                      Segment("mate", half, mate.end)])
    lib = SkillLibrary.train([retried, *trials[1:3]], "shdp-var1-wrench",
                             TrainingSettings(sweeps=4, folds=2, truncation=4, scoring_samples=1,
                                              model_rate_hz=50.0), progress=False)
    assert list(lib.skills) == list(SKILLS)


def test_parallel_training_equals_serial(trials):
    serial = SkillLibrary.train(trials[:3], "shdp-var1-wrench", SETTINGS, n_jobs=1, progress=False)
    parallel = SkillLibrary.train(trials[:3], "shdp-var1-wrench", SETTINGS, n_jobs=2, progress=False)
    for name in SKILLS:
        np.testing.assert_array_equal(serial.skills[name].scorer.W, parallel.skills[name].scorer.W)
        np.testing.assert_array_equal(serial.skills[name].expected.mu, parallel.skills[name].expected.mu)


def test_training_input_errors(trials):
    with pytest.raises(ValueError, match="no trials"):
        SkillLibrary.train([], "shdp-var1-wrench", SETTINGS)
    with pytest.raises(ValueError, match="unknown configuration"):
        SkillLibrary.train(trials, "var7", SETTINGS)
    with pytest.raises(ValueError, match=r"^no training trial has a skill named 'screw'; the trials' skills: "
                                         r"approach, align, insert, mate$"):
        SkillLibrary.train(trials[:2], "shdp-var1-wrench", SETTINGS, skills=["approach", "screw"])
    with pytest.raises(ValueError, match=r"named 'insrt' \(did you mean 'insert'\?\)"):
        SkillLibrary.train(trials[:2], "shdp-var1-wrench", SETTINGS, skills=["insrt"])
    with pytest.raises(TypeError, match=r"skills='approach' is a string: give a list of skill names, "
                                        r"e.g. skills=\['approach'\]"):
        SkillLibrary.train(trials[:2], "shdp-var1-wrench", SETTINGS, skills="approach")
    no_pose = make_trial(7, length=300)
    no_pose.pose[:] = np.nan
    with pytest.raises(ValueError, match="needs it"):
        SkillLibrary.train([no_pose], "shdp-var1-wrench-pose", SETTINGS)
    unlabelled = [dataclasses.replace(t, skills=[]) for t in trials[:2]]
    with pytest.raises(ValueError, match=r"no trial has labelled skills to train on \(no skill segments in synthetic-0, synthetic-1\)"):
        SkillLibrary.train(unlabelled, "shdp-var1-wrench", SETTINGS)
    one_sample_align = [dataclasses.replace(t, skills=[Segment("approach", 0, 150), Segment("align", 150, 151),
                                                       Segment("insert", 151, 300)]) for t in trials[:2]]
    with pytest.raises(ValueError, match=r"skill\(s\) align in the training trials: a segment needs \d+ "
                                         r"samples, the longest has 1; .*--min-skill-samples N"):
        SkillLibrary.train(one_sample_align, "shdp-var1-wrench", SETTINGS)
    no_wrench = dataclasses.replace(trials[1], wrench=trials[1].wrench.copy())
    no_wrench.wrench[no_wrench.segment("align")] = np.nan
    with pytest.raises(ValueError, match=r"trial 'synthetic-1': skill 'align' \(samples \d+ to \d+\) has 0 "
                                         "model frames with a finite wrench"):
        SkillLibrary.train([trials[0], no_wrench], "shdp-var1-wrench", SETTINGS)
    failed = dataclasses.replace(trials[1], outcome="failure")
    jammed = dataclasses.replace(trials[0], anomaly={"kind": "jam", "onset_s": 0.5})
    with pytest.raises(ValueError, match=r"synthetic-0 \(labelled anomalous: jam\), synthetic-1 \(outcome "
                                         r"failure\) are not nominal"):
        SkillLibrary.train([jammed, failed], "shdp-var1-wrench", SETTINGS)


def test_skill_names_that_differ_only_by_case_are_warned_of(trials):
    relabelled = dataclasses.replace(trials[2], skills=[dataclasses.replace(s, name="Align") if s.name == "align"
                                                        else s for s in trials[2].skills])
    with pytest.warns(UserWarning, match=r"skill names 'align' and 'Align' differ only by case \('align' in "
                                         r"synthetic-0, synthetic-1; 'Align' in synthetic-2\): they train as "
                                         r"separate skills; label the trials with one spelling"):
        SkillLibrary.plan_training([*trials[:2], relabelled], "shdp-var1-wrench", SETTINGS)


def test_expected_spread_is_at_least_the_noise_of_the_frames(library):
    for model in library.skills.values():
        t = np.arange(1, len(model.expected.sigma) + 1) - library.config.lag
        assert np.all(model.expected.sigma >= np.sqrt(np.maximum(t, 0) * model.scorer.dim / 2) - 1e-12)


def test_a_skill_running_far_longer_than_in_training_is_an_anomaly(library, trials):
    intro = Introspector(library)
    trial = trials[5]
    sl = trial.segment("approach")
    rows = np.column_stack([trial.wrench[sl], trial.pose[sl]])
    intro.reset("approach")
    verdicts = [intro.update(r, "approach") for r in np.vstack([rows, rows])]  # twice as long
    limit = library.settings.overtime * len(library.skills["approach"].expected.mu)
    assert not any(v.overtime for v in verdicts if v.t <= limit)
    assert verdicts[-1].overtime and verdicts[-1].anomaly


def test_relative_pose_features_ignore_where_a_skill_starts(trials):
    settings = TrainingSettings(**{**SETTINGS.to_dict(), "relative_pose": True})
    lib = SkillLibrary.train(trials[:2], "shdp-var1-wrench-pose", settings, progress=False)
    w, p = segment(trials[5], "align")
    moved = p.copy()
    moved[:, :3] += [0.004, -0.003, 0.01]
    moved[:, 5] += 2 * np.pi  # the same orientation, yaw wrapped
    np.testing.assert_allclose(lib.segment_features(w, moved), lib.segment_features(w, p), atol=1e-9)


def test_a_pose_library_trains_on_and_scores_trials_with_a_dropped_sample_as_a_nan_row(trials):
    from introspection.evaluation.protocol import evaluate
    dropped = []
    for trial in trials[:3]:
        gap = dataclasses.replace(trial, wrench=trial.wrench.copy(), pose=trial.pose.copy())
        gap.wrench[400] = gap.pose[400] = np.nan   # the logger lost the row: all its values missing
        dropped.append(gap)
    lib = SkillLibrary.train(dropped[:2], "shdp-var1-wrench-pose", SETTINGS, progress=False)
    assert set(lib.skills) == set(SKILLS)
    assert set(lib.deployed_statistics(dropped[2])) == set(SKILLS)
    assert evaluate(lib, [dropped[2]])["skills"]["align"]["n"] == 1


def test_the_default_model_rate_sees_the_final_tick_of_every_200_hz_segment():
    """A skill's ending event (the snap's force drop that ends an insert) is its last tick or two:
    at the default rate it is in the features whatever the segment's length, as it is not with
    blocks of ticks (there it falls in the dropped tail of some segments, by the blocks' phase)."""
    from introspection.skills.signals import decimation, raw_features

    q = decimation(200.0, TrainingSettings().model_rate_hz)
    rng = np.random.default_rng(0)
    for n in range(40, 44):  # every phase of a block of 4 ticks
        wrench = rng.standard_normal((n, 6))
        dropped = wrench.copy()
        dropped[-1, 2] -= 15.0
        plain, ends = raw_features(wrench, None, 200.0, q, False), raw_features(dropped, None, 200.0, q, False)
        assert not np.allclose(plain[-1], ends[-1]), n


def _segments_ending_in_a_release(n, seed):
    """AR(1) segments whose last two frames jump far (40-80 noise sd), differently in each: the
    snap release that ends an insertion."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        y = np.zeros((int(rng.integers(60, 90)), 4))
        for t in range(1, len(y)):
            y[t] = 0.6 * y[t - 1] + rng.standard_normal(4) * 0.5
        jump = rng.standard_normal(4)
        y[-2:] += jump * rng.uniform(40, 80) / np.linalg.norm(jump)
        out.append(y)
    return out


def test_states_of_a_brief_ending_event_are_kept_for_scoring():
    from introspection.skills import get_config
    from introspection.skills.training import fit_scorer

    train, held_out = _segments_ending_in_a_release(20, 0), _segments_ending_in_a_release(5, 1)
    config = get_config("shdp-var1-wrench")
    ends = {}
    for stray in (0.0, 0.5):   # the default keeps them; 0.5 prunes states of < 10 frames
        settings = TrainingSettings(sweeps=60, truncation=10, scoring_samples=3, stray_frames_per_segment=stray)
        ends[stray] = np.array([[np.diff(scorer.cumulative(y))[-2:].sum() for y in held_out]
                                for scorer in (fit_scorer(config, settings, train, seed)[0] for seed in range(4))])
    assert TrainingSettings().stray_frames_per_segment == 0.0
    assert np.all(ends[0.0].mean(axis=1) >= ends[0.5].mean(axis=1) - 1.0)   # chain by chain, never worse
    assert ends[0.0].mean() > 1.5 * ends[0.5].mean()                         # and far better overall



def test_a_model_rate_above_the_recordings_rate_says_the_models_run_at_the_recordings_rate(trials):
    settings = dataclasses.replace(SETTINGS, sweeps=5, model_rate_hz=4 * trials[0].rate_hz)
    with pytest.warns(UserWarning, match=f"a model rate of {4 * trials[0].rate_hz:g} Hz .* above the recordings' "
                                         f"{trials[0].rate_hz:g} Hz: the models run at {trials[0].rate_hz:g} Hz"):
        lib = SkillLibrary.train(trials[:3], "shdp-var1-wrench", settings, progress=False)
    assert lib.q == 1


def test_more_inner_folds_than_trials_trains_leave_one_out_and_says_so(trials):
    settings = dataclasses.replace(SETTINGS, sweeps=10)
    with pytest.warns(UserWarning, match="3 inner folds asked for 2 training trials: leave-one-out"):
        lib = SkillLibrary.train(trials[:2], "shdp-var1-wrench", settings, progress=False)
    assert lib.calibration.n_trials == 2


def test_the_skills_are_in_task_order_when_the_first_trial_lacks_one():
    """The calibration's skill groups are runs of consecutive skills: a skill the first training
    trial lacks (a one-sample align dropped) goes where it runs, not last."""
    full = make_trial(1, length=60)
    no_align = dataclasses.replace(make_trial(0, length=60),
                                   skills=[s for s in full.skills if s.name != "align"])
    assert training_skills([no_align, full]) == ["approach", "align", "insert", "mate"]
    assert skill_groups(training_skills([no_align, full]), 39, 0.05) == [["approach", "align"], ["insert", "mate"]]
