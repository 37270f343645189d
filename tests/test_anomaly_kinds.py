"""Anomaly kinds learned from labelled synthetic trials: recovery of the known kinds, "unknown"
for a kind never trained (with no tie at a floor), models per alarm cause (an overrun skill's
alarm judged by the kinds met as overtime), the online decision equal to the offline one,
persistence, bad input."""
import copy
import dataclasses
import math

import numpy as np
import pytest

from introspection import Introspector, SkillLibrary, TrainingSettings
from introspection.datasets import Segment, Trial
from introspection.skills.anomaly_kinds import UNKNOWN, alarm_key, alarm_window

from skill_trials import RATE, make_trial

SETTINGS = TrainingSettings(sweeps=40, folds=3, truncation=8, scoring_samples=3, model_rate_hz=50.0)
LENGTH = 300
ONSET = 2 * LENGTH + 100          # sample 100 of the insert segment


def anomalous(seed: int, kind: str) -> object:
    """A synthetic trial with an anomaly of `kind` from ONSET in its insert: "jolt" (a 20-sample
    half-sine push in fx), "creep" (fz ramps away) or "buzz" (fy oscillates, amplitude 6, period 8 samples; never trained)."""
    trial = make_trial(1000 + seed, length=LENGTH, name=f"{kind}-{seed}")
    w = trial.wrench.copy()
    n = np.arange(len(w) - ONSET)
    if kind == "jolt":
        w[ONSET:ONSET + 20, 0] += 15.0 * np.sin(np.pi * np.arange(20) / 20)
    elif kind == "creep":
        w[ONSET:, 2] += 0.15 * n
    elif kind == "buzz":
        w[ONSET:, 1] += 6.0 * np.sin(2 * np.pi * n / 8)
    return dataclasses.replace(trial, wrench=w, anomaly={"kind": kind, "onset_s": ONSET / RATE})


def stalled(seed: int) -> object:
    """A synthetic trial whose insert runs on for another LENGTH samples of the insert's own
    dynamics, as a guarded move that meets nothing does: no frame looks wrong, the skill overruns
    (labelled "stall" from the time it should have ended)."""
    a, b = make_trial(1000 + seed, length=LENGTH), make_trial(2000 + seed, length=LENGTH)
    cut = 3 * LENGTH
    wrench = np.vstack([a.wrench[:cut], b.wrench[2 * LENGTH:cut], a.wrench[cut:]])
    pose = np.vstack([a.pose[:cut], b.pose[2 * LENGTH:cut] - b.pose[2 * LENGTH] + a.pose[cut - 1], a.pose[cut:]])
    skills = [Segment(s.name, s.start, s.end) for s in a.skills[:2]] + [
        Segment("insert", 2 * LENGTH, 4 * LENGTH), Segment("mate", 4 * LENGTH, 5 * LENGTH)]
    n = len(wrench)
    return Trial(f"stall-{seed}", RATE, np.arange(n) / RATE, wrench, pose, skills,
                 anomaly={"kind": "stall", "onset_s": cut / RATE})


@pytest.fixture(scope="module")
def library():
    lib = SkillLibrary.train([make_trial(seed, length=LENGTH) for seed in range(5)], "shdp-var1-wrench",
                             SETTINGS, progress=False)
    for kind in ("jolt", "creep"):
        lib.add_anomaly_kind(kind, [anomalous(s, kind) for s in range(5)], lead_s=0.2, hold_s=0.4)
    return lib


def offline_call(lib, trial):
    window, alarmed, skill = alarm_window(lib, lib.kinds, trial)
    return lib.kinds.classify(window, skill), alarmed, skill


@pytest.mark.parametrize("kind", ["jolt", "creep"])
def test_held_out_trials_of_a_learned_kind_are_called_that_kind(library, kind):
    for seed in range(10, 14):
        decision, alarmed, skill = offline_call(library, anomalous(seed, kind))
        assert alarmed and skill == "insert"
        assert decision.kind == kind
        assert decision.posterior[kind] > 0.9 and math.isclose(sum(decision.posterior.values()), 1.0)


def test_a_kind_never_trained_is_called_unknown(library):
    for seed in range(10, 14):
        decision, alarmed, _ = offline_call(library, anomalous(seed, "buzz"))
        assert alarmed and decision.kind == UNKNOWN
        best = max(decision.per_frame, key=decision.per_frame.get)
        assert decision.per_frame[best] < library.kinds.models[best]["insert"].threshold
        assert decision.posterior[UNKNOWN] == max(decision.posterior.values())


def test_a_window_no_kind_explains_ties_no_kinds_and_is_unknown(library):
    # far from every model: with an outlier density each kind would score the same floor per frame
    window = np.full((30, len(library.standardizer.mean)), 40.0)
    decision = library.kinds.classify(window, "insert")
    assert decision.kind == UNKNOWN and len(set(decision.per_frame.values())) == 2


@pytest.fixture(scope="module")
def with_stall(library):
    lib = copy.deepcopy(library)
    lib.add_anomaly_kind("stall", [stalled(s) for s in range(5)])
    return lib


def test_an_overtime_alarm_is_judged_by_the_kinds_met_as_overtime(with_stall):
    kinds = with_stall.kinds
    assert set(kinds.models["stall"]) == {alarm_key("insert", True)} == {"insert (overtime)"}
    assert set(kinds.models["jolt"]) == set(kinds.models["creep"]) == {"insert"}
    for seed in range(10, 13):
        decision, alarmed, where = offline_call(with_stall, stalled(seed))
        assert alarmed and where == "insert (overtime)"
        assert decision.kind == "stall" and decision.posterior["jolt"] == decision.posterior["creep"] == 0.0
        # a signal's alarm in the insert is never a stall
        jolt, _, where = offline_call(with_stall, anomalous(seed, "jolt"))
        assert where == "insert" and jolt.kind == "jolt" and "stall" not in jolt.per_frame
    # online, the introspector reads the alarm's cause as offline
    offline, _, _ = offline_call(with_stall, stalled(10))
    alarm_t, v = online_decision(with_stall, stalled(10))
    assert alarm_t > with_stall.settings.overtime * len(with_stall.skills["insert"].expected.mu)
    assert v.kind == offline.kind == "stall" and v.kind_posterior == pytest.approx(offline.posterior, rel=1e-9)


def test_kind_models_are_per_skill_and_calibrated_on_pooled_held_out_windows(library):
    from introspection.skills.anomaly_kinds import robust_centre_scale

    kinds = library.kinds
    assert set(kinds.models) == {"jolt", "creep"}
    scores = []
    for per_skill in kinds.models.values():
        assert set(per_skill) == {"insert"}
        m = per_skill["insert"]
        held = m.info["held_out_per_frame"]
        assert len(held) == 5   # leave-one-out over the five labelled trials
        assert (m.info["centre"], m.info["scale"]) == robust_centre_scale(held, m.info["noise"])
        assert m.threshold == pytest.approx(m.info["centre"] - kinds.z * m.info["scale"])
        for i, v in enumerate(held):
            centre, scale = robust_centre_scale(held[:i] + held[i + 1:], m.info["noise"])
            scores.append((centre - v) / scale)
    # ten pooled scores cannot give a 5% quantile: z* is their largest (bounding the rate at 1/11),
    # or the normal 95% quantile if that is larger
    assert kinds.z == pytest.approx(max(max(scores), 1.6448536)) and kinds.bound == pytest.approx(1 / 11)
    # an alarm in a skill where no kind was met is of no known kind
    window = np.zeros((30, len(library.standardizer.mean)))
    assert kinds.classify(window, "mate").kind == UNKNOWN


def test_robust_centre_and_scale_ignore_one_wild_window():
    from introspection.skills.anomaly_kinds import robust_centre_scale

    centre, scale = robust_centre_scale([50.0, 51.0, 52.0, 53.0, 54.0, -1e5], 0.1)
    assert centre == pytest.approx(51.5) and scale == pytest.approx(1.4826 * 1.5)
    # a spread below the frames' own noise is floored at it
    assert robust_centre_scale([5.0, 5.0, 5.0], 0.4) == (5.0, 0.4)


def online_decision(lib, trial):
    """Feed the trial's insert segment tick by tick, raise the alarm as the plugin does (the
    library's `consecutive` fresh anomalous verdicts in a row) and return the verdict with the kind."""
    intro = Introspector(lib)
    sl = trial.segment("insert")
    rows = np.hstack([trial.wrench, trial.pose])[sl]
    intro.reset("insert")
    streak, alarm_t, decided = 0, None, None
    for row in rows:
        v = intro.update(row, skill="insert")
        if v.kind is not None:
            decided = v
            break
        if alarm_t is not None:
            assert v.kind_pending
        elif v.fresh:
            streak = streak + 1 if v.anomaly else 0
            if streak == intro.consecutive:
                alarm_t = v.t
                assert intro.mark_alarm() is None        # a hold: the kind comes later
    return alarm_t, decided or intro.flush()


def test_the_online_introspector_decides_the_kind_as_offline(library):
    for kind in ("jolt", "creep", "buzz"):
        trial = anomalous(20, kind)
        offline, _, _ = offline_call(library, trial)
        alarm_t, v = online_decision(library, trial)
        assert v.kind == offline.kind == (UNKNOWN if kind == "buzz" else kind)
        assert v.kind_t == alarm_t + library.kinds.hold
        assert v.kind_posterior == pytest.approx(offline.posterior, rel=1e-9)


def test_an_alarm_marked_before_any_skill_started_is_ignored(library):
    intro = Introspector(library)
    assert intro.mark_alarm() is None and intro.flush() is None


def test_save_and_load_keep_the_kinds(library, tmp_path):
    library.save(tmp_path / "lib")
    loaded = SkillLibrary.load(tmp_path / "lib")
    assert (loaded.kinds.lead, loaded.kinds.hold, loaded.kinds.z) == (library.kinds.lead, library.kinds.hold,
                                                                     library.kinds.z)
    trial = anomalous(30, "creep")
    a, _, _ = offline_call(library, trial)
    b, _, _ = offline_call(loaded, trial)
    assert a.kind == b.kind == "creep" and b.per_frame == pytest.approx(a.per_frame, rel=1e-12)


def test_bad_labels_are_refused_naming_the_trial(library):
    with pytest.raises(ValueError, match="creep-0.*labelled 'creep', not 'jolt'"):
        library.add_anomaly_kind("jolt", [anomalous(0, "creep")], replace=True)
    no_onset = dataclasses.replace(anomalous(1, "jolt"), anomaly={"kind": "jolt", "onset_s": None})
    with pytest.raises(ValueError, match="jolt-1.*no onset_s"):
        library.add_anomaly_kind("jolt", [no_onset], replace=True)
    for onset in (float("nan"), -2.0):   # NaN raised "cannot convert float NaN to integer"; -2 read as 0
        odd = dataclasses.replace(anomalous(1, "jolt"), anomaly={"kind": "jolt", "onset_s": onset})
        with pytest.raises(ValueError, match=rf"^trial 'jolt-1': anomaly 'jolt' has onset_s {onset}, not seconds "
                                             r"from the trial's first sample"):
            library.add_anomaly_kind("jolt", [odd], replace=True)
        with pytest.raises(ValueError, match=rf"anomaly.onset_s must be seconds from the trial's first sample "
                                             rf"\(0 or more\), got {onset}$"):
            odd.validate()
    with pytest.raises(ValueError, match="already in the library"):
        library.add_anomaly_kind("jolt", [anomalous(2, "jolt")])
    with pytest.raises(ValueError, match="other than 'unknown'"):
        library.add_anomaly_kind(UNKNOWN, [dataclasses.replace(anomalous(3, "jolt"),
                                                               anomaly={"kind": UNKNOWN, "onset_s": 7.0})])
    with pytest.raises(ValueError, match="at least|more trials"):
        library.add_anomaly_kind("buzz", [anomalous(4, "buzz")])
    with pytest.raises(ValueError, match="window of lead"):
        library.add_anomaly_kind("buzz", [anomalous(s, "buzz") for s in range(3)], hold_s=1.0)


def test_recalibrating_a_library_with_kinds_warns_that_their_windows_moved(library):
    lib = copy.deepcopy(library)
    with pytest.warns(UserWarning, match="retrain them"):
        lib.calibrate_on([make_trial(3000 + s, length=LENGTH) for s in range(4)])
    assert lib.calibration.source == "held-out trials" and lib.kinds.models.keys() == library.kinds.models.keys()


def test_labelled_trials_of_skills_the_library_has_no_model_of_are_warned_of(library):
    """A labelled trial of another task (its align called search) teaches a kind nothing of the
    skills the library lacks: said, naming them, before the kind is learned (here refused: one trial)."""
    peg = anomalous(4, "buzz")
    peg = dataclasses.replace(peg, skills=[dataclasses.replace(s, name="search" if s.name == "align" else s.name)
                                           for s in peg.skills])
    with pytest.warns(UserWarning, match=r"^labelled trial\(s\) buzz-4 hold skills the library has no model of, "
                                         r"search \(skills modelled: approach, align, insert, mate\)"):
        with pytest.raises(ValueError, match="at least|more trials"):
            library.add_anomaly_kind("buzz", [peg])


def test_kind_training_runs_each_fold_with_one_blas_thread_whatever_the_machine_allows(library, monkeypatch):
    """The kinds' held-out values (so their thresholds) came out in other last bits with
    OMP_NUM_THREADS=2 than with 1: their folds ran with the BLAS threads the environment allowed."""
    from threadpoolctl import threadpool_info, threadpool_limits

    import introspection.skills.anomaly_kinds as anomaly_kinds

    seen, fit = [], anomaly_kinds.run_fold

    def spying_fold(*args):
        seen.append(max(p["num_threads"] for p in threadpool_info()))
        return fit(*args)

    monkeypatch.setattr(anomaly_kinds, "run_fold", spying_fold)
    trials = [anomalous(s, "jolt") for s in range(5)]
    held = {}
    for threads in (1, 2):
        lib = copy.deepcopy(library)
        with threadpool_limits(limits=threads):
            lib.add_anomaly_kind("jolt", trials, replace=True)
        held[threads] = lib.kinds.models["jolt"]["insert"].info["held_out_per_frame"]
    assert seen and set(seen) == {1}
    assert held[1] == held[2] == library.kinds.models["jolt"]["insert"].info["held_out_per_frame"]
