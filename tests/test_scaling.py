"""Costs that must stay proportional to the data, checked on small inputs: long recordings (tens of
minutes at 1 kHz) and folders of hundreds of trials reach these functions with far larger ones."""
from __future__ import annotations

import time
import tracemalloc
import warnings

import numpy as np
import pytest

from fake_world import fake_rig
from fsm_helpers import floor_task
from skill_trials import make_trial

from fsm import run_trial

from introspection.cli import main
from introspection.commands import memory_check
from introspection.datasets import Segment, Trial, TrialError, read_trial, write_trial
from introspection.datasets import trial_format
from introspection.evaluation.metrics import window_increments, window_stats
from introspection.skills.training_data_checks import warn_of_scale_setting_samples


def _per_frame_window_stats(curves, window, length, floor, robust):
    """window_stats's definition, frame by frame."""
    incs = [window_increments(c, window) for c in curves]
    wmu, wsigma = np.empty(length), np.empty(length)
    for t in range(length):
        vals = np.array([x[t] for x in incs if len(x) > t])
        if len(vals) < 2:
            wmu[t], wsigma[t] = (wmu[t - 1], wsigma[t - 1]) if t else (vals.mean() if len(vals) else 0.0, 0.0)
        elif robust:
            wmu[t] = np.median(vals)
            wsigma[t] = 1.4826 * np.median(np.abs(vals - wmu[t]))
        else:
            wmu[t], wsigma[t] = vals.mean(), vals.std(ddof=1)
    return wmu, np.maximum(wsigma, floor)


def test_window_stats_equals_its_per_frame_definition():
    rng = np.random.default_rng(0)
    cases = [[40, 7, 40, 25, 3], [12] * 20, [30, 0, 9], [18], [0, 5], [], [50, 49, 1, 2, 50, 33, 8, 8, 8, 41]]
    for lengths in cases:
        curves = [np.cumsum(rng.normal(size=n)) for n in lengths]
        for length in (0, 1, 30, 60):
            floor = rng.random(length) * 0.2
            for robust in (False, True):
                got = window_stats(curves, 4, length, floor, robust)
                want = _per_frame_window_stats(curves, 4, length, floor, robust)
                np.testing.assert_array_equal(got[0], want[0])
                np.testing.assert_array_equal(got[1], want[1])


def test_window_stats_takes_no_python_step_per_frame():
    # four held-out curves of a 17 min skill at 200 Hz: a Python step per frame took some 3 s,
    # the array form 0.03 s
    rng = np.random.default_rng(1)
    curves = [np.cumsum(rng.normal(size=200_000 - 1_000 * i)) for i in range(4)]
    start = time.process_time()
    window_stats(curves, 20, 200_000, np.ones(200_000))
    assert time.process_time() - start < 0.5


def _written_trial(folder, n: int):
    rng = np.random.default_rng(2)
    trial = Trial("long", 1000.0, np.arange(n) / 1000.0, rng.normal(size=(n, 6)), rng.normal(size=(n, 6)),
                  [Segment("mate", 0, n)])
    return write_trial(trial, folder / "long"), trial


def test_reading_a_trial_holds_its_numbers_not_its_text(tmp_path):
    # the text of a signals file is twice its numbers' size: read whole and split into lines, a
    # 30 min trial at 1 kHz (187 MB of numbers) peaked at 1.17 GB
    folder, trial = _written_trial(tmp_path, 40_000)
    numbers = 13 * 8 * len(trial)
    tracemalloc.start()
    try:
        back = read_trial(folder)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    np.testing.assert_array_equal(back.wrench, trial.wrench)
    assert peak < 3 * numbers, f"reading held {peak / numbers:.1f} times the trial's numbers"


def test_signals_read_in_blocks_are_read_as_one(tmp_path, monkeypatch):
    folder, trial = _written_trial(tmp_path, 500)
    csv = folder / trial_format.SIGNALS_CSV
    with open(csv, "a", encoding="utf-8") as f:
        f.write("0.5,1,2")                                   # a truncated last line
    monkeypatch.setattr(trial_format, "SIGNALS_BLOCK_CHARS", 997)   # blocks end mid-line
    with pytest.warns(UserWarning, match="truncated last line 502 "):
        back = read_trial(folder)
    np.testing.assert_array_equal(back.t, trial.t)
    np.testing.assert_array_equal(back.pose, trial.pose)
    lines = csv.read_text(encoding="utf-8").split("\n")
    lines[400] = lines[400].replace(",", ";", 1)
    csv.write_text("\n".join(lines[:-1]) + "\n", encoding="utf-8")
    with pytest.raises(TrialError, match="line 401 has 12 fields"):
        read_trial(folder)


@pytest.fixture
def two_trials(tmp_path):
    for seed in (1, 2):
        write_trial(make_trial(seed, length=60), tmp_path / "data" / f"t{seed}")
    return tmp_path / "data"


def test_trials_too_big_for_the_memory_available_are_refused_before_loading(two_trials, tmp_path, capsys,
                                                                             monkeypatch):
    numbers = memory_check.numbers_bytes([two_trials])
    assert abs(numbers - 2 * 240 * memory_check.ROW_BYTES) < 0.05 * numbers   # 240 rows each, estimated
    monkeypatch.setattr(memory_check, "available_bytes", lambda: numbers // 2)
    monkeypatch.setattr("introspection.commands.trial_options.load_trials",
                        lambda *a, **k: pytest.fail("loaded trials that cannot fit"))
    for argv in (["train", two_trials, "--out", tmp_path / "lib"],
                 ["crossval", two_trials, "--folds", "2", "--configs", "hmm-wrench", "--json", tmp_path / "cv.json"]):
        assert main(list(map(str, argv))) == 2
        err = capsys.readouterr().err
        assert "GiB of numbers once loaded, more than" in err and "Traceback" not in err
    assert not (tmp_path / "lib").exists()


def test_trials_that_a_command_would_likely_outgrow_are_warned_of(two_trials, monkeypatch):
    numbers = memory_check.numbers_bytes([two_trials])
    monkeypatch.setattr(memory_check, "available_bytes", lambda: memory_check.BASE_BYTES + 2 * numbers)
    with pytest.warns(UserWarning, match="may run out"):
        memory_check.check_memory([two_trials], "DATA")
    monkeypatch.setattr(memory_check, "available_bytes", lambda: memory_check.BASE_BYTES + 3 * numbers)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        memory_check.check_memory([two_trials], "DATA")


def test_evaluate_says_how_far_its_scoring_is(two_trials, tmp_path, capsys, monkeypatch):
    # hours of recordings take evaluate minutes to score: in a log, a line every few minutes
    lib = tmp_path / "lib"
    assert main(["train", str(two_trials), "--out", str(lib), "--config", "hmm-wrench", "--quiet"]) == 0
    capsys.readouterr()
    monkeypatch.setattr("introspection.progress.LOG_EVERY_S", 0.0)
    argv = ["evaluate", "--library", str(lib), "--nominal", str(two_trials), "--json", str(tmp_path / "e.json")]
    assert main(argv) == 0
    assert "scoring trials: 1 of 2 jobs done (50% of the work)" in capsys.readouterr().err
    assert main(argv + ["--quiet"]) == 0
    assert "scoring trials" not in capsys.readouterr().err


def test_the_scale_check_of_training_takes_a_channel_at_a_time():
    # it held every training sample of every channel at once, with their trial and row: 2.4 times
    # the trials' numbers beside the trials themselves (0.6 GB on four 10 min trials at 1 kHz);
    # a channel at a time 0.6 times
    trials = [make_trial(seed, length=5_000) for seed in (1, 2)]
    numbers = sum(13 * 8 * len(t) for t in trials)
    tracemalloc.start()
    try:
        warn_of_scale_setting_samples(trials, {"approach", "align", "insert", "mate"}, with_pose=True)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < numbers, f"the check held {peak / numbers:.2f} times the trials' numbers"


def _traced_peak(hold_s: float) -> tuple[int, int]:
    """(ticks, peak traced bytes) of a trial on the fake spring floor at 1 kHz, no recorder."""
    world, sensor, arm = fake_rig()
    tracemalloc.start()
    try:
        res = run_trial(sensor, arm, floor_task(hold_s=hold_s), rate_hz=1000.0)
        return len(res.tick_us), tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_the_executor_keeps_a_few_doubles_a_tick():
    """An hour at 1 kHz is 3.6 million ticks: the loop's bookkeeping per tick (its timings) must be
    bytes, not Python objects (a list of floats took 64 bytes a tick, 230 MB an hour)."""
    _traced_peak(0.3)                     # imports and compilation out of the way
    short, long_ = _traced_peak(1.0), _traced_peak(4.0)
    assert long_[1] > short[1]
    per_tick = (long_[1] - short[1]) / (long_[0] - short[0])
    assert per_tick < 60, f"{per_tick:.0f} bytes a tick"
