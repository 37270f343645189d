"""Training models at most max_segment_s seconds of each segment, in chunks spread from its start
to its end; the held-out curves, expected curves and calibration still cover the segments whole."""
import numpy as np
import pytest

from introspection import SkillLibrary, StickyHDPHMM, TrainingSettings
from introspection.skills.segment_budget import spread_chunks

from skill_trials import SKILLS, make_trial

SETTINGS = dict(sweeps=15, folds=2, truncation=5, scoring_samples=2, model_rate_hz=50.0)


@pytest.fixture(scope="module")
def trials():
    return [make_trial(seed, length=300) for seed in range(3)]   # 100 Hz: 3 s per skill


def test_chains_model_the_budget_and_curves_cover_whole_segments(trials):
    whole = SkillLibrary.train(trials, "shdp-var1-wrench", TrainingSettings(**SETTINGS, max_segment_s=0),
                               progress=False)
    capped = SkillLibrary.train(trials, "shdp-var1-wrench",
                                TrainingSettings(**SETTINGS, max_segment_s=1.0, chunk_s=0.2), progress=False)
    for name in SKILLS:
        frames = [len(y) for y in whole.raw_segments(trials, name)]
        assert min(frames) > 100
        assert whole.skills[name].info["frames"] == sum(frames)
        assert capped.skills[name].info["frames"] == 3 * 50           # 1 s at 50 Hz per segment
        assert capped.skills[name].info["segments"] == 3
        assert capped.skills[name].info["sequences"] == 3 * 5          # in 5 chunks of 0.2 s each
        # the expected curve spans the longest held-out segment, not the modelled part
        assert len(capped.skills[name].expected) == len(whole.skills[name].expected) == max(frames)
    assert capped.calibration.n_trials == whole.calibration.n_trials == 3
    y = capped.segment_features(*(a[trials[0].segment("mate")] for a in (trials[0].wrench, trials[0].pose)))
    assert np.isfinite(capped.skills["mate"].scorer.cumulative(y)).all()


def test_chunks_span_the_segment_from_start_to_end():
    y = np.arange(1000)[:, None]
    chunks = spread_chunks(y, 100, 20)
    assert [len(c) for c in chunks] == [20] * 5
    assert chunks[0][0, 0] == 0 and chunks[-1][-1, 0] == 999
    starts = [int(c[0, 0]) for c in chunks]
    assert np.ptp(np.diff(starts)) <= 1                               # evenly placed
    for c in chunks:                                                  # contiguous slices of y
        assert np.array_equal(c[:, 0], np.arange(c[0, 0], c[0, 0] + 20))
    assert [len(c) for c in spread_chunks(y, 110, 20)] == [22] * 5    # no chunk shorter than asked
    assert spread_chunks(y, 100, 200)[0][-1, 0] == 99                 # one chunk: the first frames
    assert spread_chunks(y, 1000, 20)[0] is y                         # within the budget: whole


def test_late_behaviour_of_a_long_segment_is_modelled():
    """Segments whose dynamics change half-way: a model of the spread chunks explains their late
    frames, one of the first frames alone does not (it never saw them)."""
    rng = np.random.default_rng(0)

    def segment():
        x, out = np.zeros(2), []
        for t in range(600):
            a = 0.1 if t < 300 else 0.97
            x = a * x + rng.standard_normal(2) * np.sqrt(1 - a * a)
            out.append(x.copy())
        return np.array(out)

    train, late = [segment() for _ in range(3)], segment()[300:]
    fit = lambda seqs: StickyHDPHMM("ar", order=1, truncation=5, seed=0, progress=False).fit(seqs, sweeps=40)
    first = fit([c for y in train for c in spread_chunks(y, 120, 200)])
    spread = fit([c for y in train for c in spread_chunks(y, 120, 30)])
    per_frame = lambda m: m.log_likelihood(late) / len(late)
    assert per_frame(spread) > per_frame(first) + 0.2


@pytest.mark.parametrize("budget, chunk", [(0, 5), (10, 0), (2.5, 1)])
def test_spread_chunks_refuses_bad_budgets(budget, chunk):
    with pytest.raises(ValueError, match="whole numbers"):
        spread_chunks(np.zeros((50, 1)), budget, chunk)


def test_max_segment_s_and_chunk_s_checked():
    with pytest.raises(ValueError, match="max_segment_s"):
        TrainingSettings(max_segment_s=-1.0)
    with pytest.raises(ValueError, match="chunk_s"):
        TrainingSettings(chunk_s=0.0)
