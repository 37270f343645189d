"""Training models at most the first max_segment_s seconds of each segment; the held-out curves,
expected curves and calibration still cover the segments whole."""
import numpy as np
import pytest

from introspection import SkillLibrary, TrainingSettings

from skill_trials import SKILLS, make_trial

SETTINGS = dict(sweeps=15, folds=2, truncation=5, scoring_samples=2, model_rate_hz=50.0)


@pytest.fixture(scope="module")
def trials():
    return [make_trial(seed, length=300) for seed in range(3)]   # 100 Hz: 3 s per skill


def test_chains_model_the_first_seconds_and_curves_cover_whole_segments(trials):
    whole = SkillLibrary.train(trials, "shdp-var1-wrench", TrainingSettings(**SETTINGS, max_segment_s=0),
                               progress=False)
    capped = SkillLibrary.train(trials, "shdp-var1-wrench", TrainingSettings(**SETTINGS, max_segment_s=1.0),
                                progress=False)
    for name in SKILLS:
        frames = [len(y) for y in whole.raw_segments(trials, name)]
        assert min(frames) > 100
        assert whole.skills[name].info["frames"] == sum(frames)
        assert capped.skills[name].info["frames"] == 3 * 50           # 1 s at 50 Hz per segment
        # the expected curve spans the longest held-out segment, not the modelled part
        assert len(capped.skills[name].expected) == len(whole.skills[name].expected) == max(frames)
    assert capped.calibration.n_trials == whole.calibration.n_trials == 3
    y = capped.segment_features(*(a[trials[0].segment("mate")] for a in (trials[0].wrench, trials[0].pose)))
    assert np.isfinite(capped.skills["mate"].scorer.cumulative(y)).all()


def test_max_segment_s_must_not_be_negative():
    with pytest.raises(ValueError, match="max_segment_s"):
        TrainingSettings(max_segment_s=-1.0)
