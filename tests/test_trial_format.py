import json
import re
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from introspection.datasets import (Segment, Trial, TrialError, TrialWriter, fill_dropped_rows, load_trials,
                                    read_trial, segments_from_labels)
from introspection.datasets.trial import checked_trials


def _record(folder, n=250, rate=1000.0, skills=(("approach", 0), ("align", 100), ("insert", 180)),
            extra_columns=(), finish="success"):
    rng = np.random.default_rng(7)
    w = rng.normal(size=(n, 6))
    p = rng.normal(size=(n, 6))
    starts = dict((i, name) for name, i in skills)
    writer = TrialWriter(folder, rate_hz=rate, extra_columns=extra_columns, meta={"seed": 7})
    for i in range(n):
        if i in starts:
            writer.start_skill(starts[i])
        extra = [float(i)] * len(extra_columns) if extra_columns else None
        writer.append(i / rate, w[i], p[i], extra)
    if finish:
        writer.finish(finish)
    return writer, w, p


def test_the_first_seconds_of_a_trial_cut_its_skills_as_if_the_recording_ended_there():
    n = 100
    t = 5.0 + np.arange(n) / 100.0                     # a clock that does not start at 0
    trial = Trial("t", 100.0, t, np.ones((n, 6)), np.zeros((n, 6)),
                  [Segment("approach", 0, 30), Segment("insert", 30, 80), Segment("mate", 80, 100)],
                  extra={"gap": np.arange(n, dtype=float)})
    head = trial.first(0.5)
    assert len(head) == 50 and head.t[-1] == pytest.approx(5.49)
    assert head.skills == [Segment("approach", 0, 30), Segment("insert", 30, 50)]
    assert head.extra["gap"].tolist() == list(range(50)) and head.validate() is head
    assert trial.first(10.0).skills == trial.skills and len(trial.first(10.0)) == n
    with pytest.raises(ValueError, match="positive"):
        trial.first(0.0)


def test_round_trip_exact(tmp_path):
    _, w, p = _record(tmp_path / "tr", extra_columns=("cmd_fz",))
    tr = read_trial(tmp_path / "tr")
    assert tr.name == "tr" and tr.rate_hz == 1000.0 and tr.outcome == "success"
    np.testing.assert_array_equal(tr.wrench, w)           # 17 significant digits round-trip exactly
    np.testing.assert_array_equal(tr.pose, p)
    np.testing.assert_array_equal(tr.extra["cmd_fz"], np.arange(250.0))
    assert tr.skills == [Segment("approach", 0, 100), Segment("align", 100, 180),
                         Segment("insert", 180, 250)]
    assert tr.segment("align") == slice(100, 180)
    t, ww, _ = tr.skill_arrays("insert")
    assert len(t) == 70 and np.array_equal(ww, w[180:])
    assert tr.meta["seed"] == 7 and tr.meta["finished"] is True
    doc = json.loads((tmp_path / "tr" / "trial.json").read_text())
    assert doc["format"] == "introspection-trial/1"
    assert list(doc["skills"][0]) == ["name", "start", "end"]


def test_anomaly_and_meta(tmp_path):
    w = TrialWriter(tmp_path / "a", rate_hz=200)
    w.start_skill("approach")
    w.append(0.0, [0] * 6, [0] * 6)
    w.set_anomaly("wedged", 12.5)
    w.update_meta(reason="force limit", gain=float("nan"))
    w.finish("failure")
    tr = read_trial(tmp_path / "a")
    assert tr.anomaly == {"kind": "wedged", "onset_s": 12.5}
    assert tr.meta["reason"] == "force limit" and tr.meta["gain"] is None
    assert tr.outcome == "failure"


def test_a_label_or_meta_that_trial_json_cannot_hold_is_refused_and_the_trial_still_finishes(tmp_path):
    """A NaN onset or an object in meta made every later trial.json write fail, finish included:
    the recording read back as aborted."""
    w = TrialWriter(tmp_path / "a", rate_hz=200)
    w.start_skill("approach")
    w.append(0.0, [0] * 6, [0] * 6)
    with pytest.raises(ValueError, match=r"^TrialWriter: anomaly onset must be seconds from the trial's first "
                                         r"sample \(0 or more\) or None, got nan$"):
        w.set_anomaly("wedged", float("nan"))
    with pytest.raises(ValueError, match=r"^TrialWriter: anomaly kind must be a non-empty name, got None$"):
        w.set_anomaly(None, 1.0)
    with pytest.raises(ValueError, match=r"^TrialWriter: meta 'handle' holds a value JSON cannot hold "
                                         r"\(Object of type object is not JSON serializable\)$"):
        w.update_meta(handle=object(), gain=2.0)
    w.append(0.005, [0] * 6, [0] * 6)
    w.finish("failure")
    tr = read_trial(tmp_path / "a")
    assert tr.outcome == "failure" and tr.anomaly is None and len(tr) == 2 and "gain" not in tr.meta


def test_extra_values_reused_only_for_the_same_tuple(tmp_path):
    w = TrialWriter(tmp_path / "e", rate_hz=100, extra_columns=("a", "b"))
    same, values = (1.5, -0.0), [1.0, 2.0]
    w.append(0.00, [0] * 6, [0] * 6, same)
    w.append(0.01, [0] * 6, [0] * 6, same)           # the very tuple again: text reused
    w.append(0.02, [0] * 6, [0] * 6, values)
    values[0] = 7.0                                  # a list changed in place is written anew
    w.append(0.03, [0] * 6, [0] * 6, values)
    w.append(0.04, [0] * 6, [0] * 6, (1.5, 0.0))     # an equal-looking new tuple: formatted
    w.append(0.05, [0] * 6, [0] * 6, {"b": 3.0})
    w.finish("success")
    tr = read_trial(tmp_path / "e")
    np.testing.assert_array_equal(tr.extra["a"], [1.5, 1.5, 1.0, 7.0, 1.5, np.nan])
    np.testing.assert_array_equal(tr.extra["b"], [-0.0, -0.0, 2.0, 2.0, 0.0, 3.0])
    assert np.signbit(tr.extra["b"][:2]).all() and not np.signbit(tr.extra["b"][4])


def test_killed_mid_way_reads_as_aborted(tmp_path):
    # 355 rows at 1 kHz, never finished: everything up to the last 10 ms flush is on disk
    writer, w, _ = _record(tmp_path / "k", n=355, finish=None)
    tr = read_trial(tmp_path / "k")
    assert tr.outcome == "aborted" and tr.meta["finished"] is False
    assert len(tr) == 350
    np.testing.assert_array_equal(tr.wrench, w[:len(tr)])
    assert tr.skills[-1] == Segment("insert", 180, len(tr))
    # a row cut by the crash is dropped with a warning
    csv = tmp_path / "k" / "signals.csv"
    with open(csv, "a") as f:
        f.write("0.9,1.0,2")
    with pytest.warns(UserWarning, match="truncated last line"):
        tr2 = read_trial(tmp_path / "k")
    assert len(tr2) == len(tr)


def test_context_manager_aborts_on_exception(tmp_path):
    with pytest.raises(RuntimeError, match="sensor timeout"):
        with TrialWriter(tmp_path / "x", rate_hz=100) as w:
            w.start_skill("approach")
            for i in range(30):
                w.append(i / 100, [1] * 6, [2] * 6)
            raise RuntimeError("sensor timeout")
    tr = read_trial(tmp_path / "x")
    assert tr.outcome == "aborted" and len(tr) == 30
    assert "sensor timeout" in tr.meta["abort_reason"]
    assert tr.skills == [Segment("approach", 0, 30)]


def test_flush_at_least_every_ten_milliseconds(tmp_path):
    w = TrialWriter(tmp_path / "f", rate_hz=1000)
    for i in range(11):
        w.append(i / 1000, [0] * 6, [0] * 6)
    rows = (tmp_path / "f" / "signals.csv").read_text().count("\n") - 1
    assert rows == 10       # the 10th row (10 ms) triggered a flush; the 11th is buffered
    w.finish("success")


def test_writer_rejects_bad_input(tmp_path):
    w = TrialWriter(tmp_path / "b", rate_hz=100)
    w.append(0.0, [0] * 6, [0] * 6)
    with pytest.raises(ValueError, match="not after"):
        w.append(0.0, [0] * 6, [0] * 6)
    with pytest.raises(ValueError, match="6 values"):
        w.append(0.1, [0] * 5, [0] * 6)
    with pytest.raises(ValueError, match="outcome"):
        w.finish("great")
    w.finish("success")
    with pytest.raises(RuntimeError, match="finished"):
        w.append(0.2, [0] * 6, [0] * 6)
    with pytest.raises(FileExistsError):
        TrialWriter(tmp_path / "b", rate_hz=100)


@pytest.mark.parametrize("t, wrench, pose, message", [
    ("x", [0] * 6, [0] * 6, r"time must be a number of seconds, got 'x'"),
    (None, [0] * 6, [0] * 6, r"time must be a number of seconds, got None"),
    (0.1, "abcdef", [0] * 6, r"wrench needs 6 numbers, got 'abcdef'"),
    (0.1, 5.0, [0] * 6, r"wrench needs 6 numbers, got 5.0"),
    (0.1, [0] * 6, [0, 0, 0, 0, 0, "a"], r"pose needs 6 numbers, got \[0, 0, 0, 0, 0, 'a'\]"),
    (0.1, [0] * 6, [0] * 7, r"pose needs 6 values, got 7"),
])
def test_a_row_of_no_numbers_is_refused_naming_its_part_and_keeps_the_rows_before(tmp_path, t, wrench, pose,
                                                                                   message):
    w = TrialWriter(tmp_path / "r", rate_hz=100)
    w.start_skill("approach")
    w.append(0.0, [1.0] * 6, [2.0] * 6)
    with pytest.raises(ValueError, match=r"^TrialWriter: " + message + "$"):
        w.append(t, wrench, pose)
    w.append(0.01, [1.0] * 6, [2.0] * 6)
    w.finish("success")
    trial = read_trial(tmp_path / "r")
    assert trial.wrench.tolist() == [[1.0] * 6] * 2


def _edit_json(folder, **changes):
    p = folder / "trial.json"
    doc = json.loads(p.read_text())
    doc.update(changes)
    p.write_text(json.dumps(doc))


@pytest.mark.parametrize("change, message", [
    ({"format": "introspection-trial/9"}, "format"),
    ({"rate_hz": "fast"}, "rate_hz"),
    ({"outcome": "meh"}, "outcome"),
    ({"skills": [{"name": "approach", "start": 0, "end": 999}]}, r"skills\[0\]"),
    ({"skills": [{"name": "a", "start": 0, "end": 100}, {"name": "b", "start": 50, "end": 120}]},
     r"skills\[1\]"),
    ({"skills": [{"name": "a", "start": 0}]}, "'end'"),
    ({"anomaly": {"onset_s": 1.0}}, "anomaly"),
])
def test_read_trial_validation_names_field(tmp_path, change, message):
    _record(tmp_path / "v")
    _edit_json(tmp_path / "v", **change)
    with pytest.raises(TrialError, match=message) as info:
        read_trial(tmp_path / "v")
    assert "trial.json" in str(info.value) or "v" in str(info.value)


def test_read_trial_missing_field_and_bad_csv(tmp_path):
    _record(tmp_path / "m")
    doc = json.loads((tmp_path / "m" / "trial.json").read_text())
    del doc["rate_hz"]
    (tmp_path / "m" / "trial.json").write_text(json.dumps(doc))
    with pytest.raises(TrialError, match="missing field 'rate_hz'"):
        read_trial(tmp_path / "m")
    _record(tmp_path / "c")
    csv = tmp_path / "c" / "signals.csv"
    lines = csv.read_text().split("\n")
    lines[5] = lines[5].replace(",", ",abc,", 1)
    csv.write_text("\n".join(lines))
    with pytest.raises(TrialError, match="line 6"):
        read_trial(tmp_path / "c")
    csv.write_text("t,fx,fy\n0,1,2\n")
    with pytest.raises(TrialError, match="header"):
        read_trial(tmp_path / "c")


def test_a_signal_file_that_ends_before_the_skills_is_named(tmp_path):
    _record(tmp_path / "cut")
    csv = tmp_path / "cut" / "signals.csv"
    csv.write_text("".join(csv.read_text().splitlines(keepends=True)[:151]))   # header and 150 rows
    with pytest.raises(TrialError, match=r"signals.csv has 150 samples but trial.json's skills\[2\] "
                                         r"\(insert\) runs to 250: the file ends early"):
        read_trial(tmp_path / "cut")


def test_load_trials_tree_sorted_and_skip_bad(tmp_path):
    for name in ("t3", "t1", "t2"):
        _record(tmp_path / "ds" / "group" / name)
    (tmp_path / "ds" / "group" / "t2" / "trial.json").write_text("{broken")
    with pytest.raises(TrialError, match="t2"):
        load_trials(tmp_path / "ds")
    with pytest.warns(UserWarning, match="t2"):
        trials = load_trials(tmp_path / "ds", skip_bad=True)
    assert [t.name for t in trials] == ["t1", "t3"]
    assert [t.name for t in load_trials(tmp_path / "ds" / "group" / "t1")] == ["t1"]
    with pytest.raises(TrialError, match="no trial folders"):
        (tmp_path / "empty").mkdir()
        load_trials(tmp_path / "empty")
    with pytest.raises(FileNotFoundError, match="nowhere"):
        load_trials(tmp_path / "nowhere")


def test_process_killed_while_recording_leaves_readable_trial(tmp_path):
    folder = tmp_path / "killed"
    code = (
        "import sys, numpy as np\n"
        "from introspection.datasets import TrialWriter\n"
        "w = TrialWriter(sys.argv[1], rate_hz=1000)\n"
        "w.start_skill('approach')\n"
        "i = 0\n"
        "while True:\n"
        "    if i == 500: w.start_skill('align')\n"
        "    w.append(i / 1000, np.full(6, float(i)), np.zeros(6)); i += 1\n"
    )
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.Popen([sys.executable, "-c", code, str(folder)], cwd=root)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            csv = folder / "signals.csv"
            if csv.exists() and csv.stat().st_size > 200_000:
                break
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")     # the last line may or may not be cut
        tr = read_trial(folder)
    assert tr.outcome == "aborted" and tr.meta["finished"] is False
    assert len(tr) > 500
    np.testing.assert_array_equal(tr.wrench[:, 0], np.arange(len(tr)))
    assert [(s.name, s.start, s.end) for s in tr.skills] == [("approach", 0, 500), ("align", 500, len(tr))]


def _spaced(folder, rate, t):
    writer = TrialWriter(folder, rate_hz=rate)
    writer.start_skill("approach")
    for ti in t:
        writer.append(ti, [0.0] * 6, [0.0] * 6)
    writer.finish("success")


@pytest.mark.parametrize("rate, t, message", [
    (1000.0, np.arange(400) / 200.0, r"rate_hz is 1000 \(samples 1 ms apart\) but t is spaced 5 ms: "
                                     r"the recording's rate is about 200 Hz: set rate_hz to it"),
    (200.0, np.arange(400) * 5.0, r"rate_hz is 200 \(samples 5 ms apart\) but t is spaced 5000 ms: "
                                  r"t looks like milliseconds: give it in seconds"),
])
def test_a_rate_that_the_time_stamps_contradict_is_refused_before_a_label_uses_it(tmp_path, rate, t, message):
    from introspection.datasets.labels import label_trial

    _spaced(tmp_path / "r", rate, t)
    with pytest.raises(TrialError, match=message) as info:
        read_trial(tmp_path / "r")
    assert str(tmp_path / "r") in str(info.value)
    with pytest.raises(TrialError, match=message):
        label_trial(tmp_path / "r", "wedged", 1.0)


def test_time_stamps_with_bursts_stalls_and_drops_at_the_right_rate_are_accepted(tmp_path):
    n = np.arange(3000)
    arrival = (n // 10) * 0.010 + (n % 10) * 20e-6    # a reader draining 10 samples every 10 ms
    arrival[1500:] += 0.5                              # a half-second stall
    kept = np.random.default_rng(1).random(len(n)) > 0.03   # 3% of the samples dropped
    _spaced(tmp_path / "j", 1000.0, arrival[kept])
    assert len(read_trial(tmp_path / "j")) == kept.sum()


def test_write_trial_takes_numpy_indices_and_names_meta_it_cannot_write(tmp_path):
    """Segment indices from np.flatnonzero are numpy integers, which json cannot write."""
    from introspection.datasets import write_trial
    starts = np.flatnonzero(np.diff(np.r_[0, np.repeat([1, 2], 10)]))   # np.int64 0 and 10
    trial = _trial(skills=[Segment("approach", starts[0], starts[1]), Segment("insert", starts[1], np.int64(10))],
                   anomaly={"kind": "jam", "onset_s": np.float64(0.01)}, meta={"gain": np.float32(2.0)})
    back = read_trial(write_trial(trial, tmp_path / "x"))
    assert back.skills == [Segment("approach", 0, 10), Segment("insert", 10, 10)] and back.meta["gain"] == 2.0
    with pytest.raises(TrialError, match=r"^trial 'x': meta holds a value JSON cannot hold \(Object of type "
                                         r"object is not JSON serializable\): give numbers, text, lists and dicts$"):
        write_trial(_trial(meta={"handle": object()}), tmp_path / "y")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x"]   # nothing half-written


def test_loading_a_trial_whose_stamps_span_more_periods_than_rows_warns(tmp_path):
    """Dropped samples without NaN rows in their place: rows and time drift apart."""
    from introspection.datasets import write_trial
    t = np.arange(1000) / 200.0
    for name, dropped in (("few", 5), ("many", 50)):
        keep = np.ones(1000, bool)
        keep[100:100 + dropped] = False
        n = int(keep.sum())
        write_trial(Trial(name, 200.0, t[keep], np.zeros((n, 6)), np.full((n, 6), np.nan),
                          [Segment("approach", 0, n)]), tmp_path / name)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert len(load_trials(tmp_path / "few")) == 1
        assert [t.periods_without_rows for t in load_trials(tmp_path / "many")] == [50]
    [warning] = caught
    assert f"{tmp_path / 'many'}: its time stamps span 50 sample periods more than its 950 rows" in str(warning.message)


def test_a_loggers_dropped_rows_become_nan_rows_on_its_rate_grid():
    """500 Hz rows with a clock jittering by up to 0.2 periods, rows 5, 6, 200 (the insert's
    first) and 300 dropped: each row lands in its own slot, the dropped ones are NaN rows in the
    skill of the row before them, and the trial then spans as many periods as it has rows."""
    rng = np.random.default_rng(3)
    n = 400
    t = 7.0 + (np.arange(n) + rng.uniform(-0.2, 0.2, n)) / 500.0
    wrench, pose = rng.normal(size=(n, 6)), rng.normal(size=(n, 6))
    labels = ["approach"] * 200 + ["insert"] * 200
    keep = np.ones(n, bool)
    keep[[5, 6, 200, 300]] = False
    grid, w, p, names = fill_dropped_rows(t[keep], 500.0, wrench[keep], pose[keep], labels=np.array(labels)[keep])
    np.testing.assert_allclose(grid, 7.0 + np.arange(n) / 500.0, atol=0.05 / 500.0)
    np.testing.assert_array_equal(np.isnan(w).all(axis=1), ~keep)
    np.testing.assert_array_equal(w[keep], wrench[keep])
    np.testing.assert_array_equal(p[keep], pose[keep])
    assert list(names) == ["approach"] * 201 + ["insert"] * 199   # the dropped row 200 goes on with the approach
    trial = Trial("logger", 500.0, grid - grid[0], w, p, segments_from_labels(names)).validate()
    assert trial.periods_without_rows == 0
    assert trial.skills == [Segment("approach", 0, 201), Segment("insert", 201, 400)]


@pytest.mark.parametrize("rate, message", [
    # a grid finer than the rows puts NaN rows between most of them: as Trial refuses t spaced so
    (1000.0, r"the rows lie a median 2 slots apart on the 1000 Hz grid, which would be mostly NaN rows: "
             r"is 1000 Hz the logger's rate\? Its median spacing says 500 Hz$"),
    (700.0, r"row 1 \(t = 0\.002000 s from the first\) lies 0\.40 periods off the 700 Hz grid \(at most 0\.25\): "
            r"is 700 Hz the logger's rate\? Its median spacing says 500 Hz"),
])
def test_rows_that_do_not_fit_the_rate_grid_are_refused_naming_them(rate, message):
    t = np.arange(10) / 500.0
    with pytest.raises(ValueError, match=r"^fill_dropped_rows: " + message):
        fill_dropped_rows(t, rate, np.zeros((10, 6)))


def test_rows_out_of_order_or_unlike_their_stamps_are_refused():
    with pytest.raises(ValueError, match=r"^fill_dropped_rows: rows 1 and 2 fall in one slot of the 500 Hz grid: "
                                         r"is 500 Hz the logger's rate\?$"):
        fill_dropped_rows(np.array([0.0, 0.002, 0.0021, 0.004, 0.006]), 500.0)
    with pytest.raises(ValueError, match=r"time stamps not increasing at rows 1 and 2 \(0\.002000, 0\.002000 s\)"):
        fill_dropped_rows(np.array([0.0, 0.002, 0.002]), 500.0)
    with pytest.raises(ValueError, match=r"a column of 2 rows beside 3 time stamps"):
        fill_dropped_rows(np.arange(3) / 500.0, 500.0, np.zeros((2, 6)))
    with pytest.raises(ValueError, match=r"rate_hz must be a positive number of Hz, got nan"):
        fill_dropped_rows(np.arange(3) / 500.0, float("nan"))


def test_a_rate_the_stamps_are_a_multiple_of_is_refused_not_filled_with_nan_rows():
    """A 200 Hz log put on a 1 kHz grid, or stamped in milliseconds, lands on the grid exactly:
    it would become a trial of four NaN rows in five, or 999 in 1000."""
    t = 3.0 + np.arange(400) / 200.0
    with pytest.raises(ValueError, match=r"^fill_dropped_rows: the rows lie a median 5 slots apart on the 1000 Hz "
                                         r"grid, which would be mostly NaN rows: is 1000 Hz the logger's rate\? "
                                         r"Its median spacing says 200 Hz$"):
        fill_dropped_rows(t, 1000.0, np.zeros((400, 6)))
    with pytest.raises(ValueError, match=r"median 1000 slots apart on the 200 Hz grid.* says 0.2 Hz "
                                         r"\(t in milliseconds\? give seconds\)$"):
        fill_dropped_rows(t * 1000.0, 200.0, np.zeros((400, 6)))
    with pytest.raises(ValueError, match=r"rate_hz must be a positive number of Hz, got '200'"):
        fill_dropped_rows(t, "200")


def _trial(**change):
    n = 10
    fields = dict(name="x", rate_hz=200.0, t=np.arange(n) / 200.0, wrench=np.zeros((n, 6)),
                  pose=np.full((n, 6), np.nan), skills=[Segment("approach", 0, n)])
    return Trial(**{**fields, **change})


@pytest.mark.parametrize("change, message", [
    ({"t": list(np.arange(10) / 200.0)}, r"t must be a 1-D numpy array of seconds, got list"),
    ({"pose": None}, r"pose must be a numpy array of shape \(10, 6\) \(all NaN where not recorded\), got NoneType None"),
    ({"wrench": [[0.0] * 6] * 10}, r"wrench must be a numpy array of shape \(10, 6\), got list"),
    ({"rate_hz": "200"}, r"rate_hz must be a positive number, got '200'"),
    ({"rate_hz": True}, r"rate_hz must be a positive number, got True"),
    ({"skills": [("approach", 0, 10)]}, r"skills\[0\] must be a Segment\(name, start, end\), got tuple \('approach', 0, 10\)"),
    ({"skills": (Segment("approach", 0, 10),)}, r"skills must be a list of Segment, got tuple"),
    ({"skills": [Segment("approach", 0.0, 10)]}, r"skills\[0\] \(approach\) needs whole-number sample indices"),
    ({"skills": [Segment(None, 0, 10)]}, r"skills\[0\] needs a non-empty name, got None"),
    ({"extra": {"cmd": [0.0] * 10}}, r"extra column 'cmd' must be a numpy array of shape \(10,\), got list"),
    ({"pose": np.zeros((10, 7))}, r"pose has shape \(10, 7\), expected \(10, 6\) \(x y z roll pitch yaw: "
                                  r"convert a quaternion to roll, pitch, yaw\)$"),
    ({"wrench": np.zeros((10, 3))}, r"wrench has shape \(10, 3\), expected \(10, 6\) \(fx fy fz mx my mz\)$"),
    ({"t": np.arange(10)[:, None] / 200.0}, r"t must be a 1-D numpy array of seconds, got an array of shape \(10, 1\)$"),
    ({"wrench": np.zeros((10, 6)).astype(str)}, r"wrench must hold numbers, got dtype <U32: convert it with \.astype\(float\)$"),
    ({"pose": np.zeros((10, 6), dtype=object)}, r"pose must hold numbers, got dtype object: convert it with \.astype\(float\)$"),
    ({"t": (np.arange(10) / 200.0).astype(str)}, r"t must hold numbers, got dtype <U32"),
])
def test_validate_names_a_field_of_the_wrong_type(change, message):
    with pytest.raises(TrialError, match=r"trial 'x': " + message):
        _trial(**change).validate()


@pytest.mark.parametrize("name", [5, "", None])
def test_a_trial_name_that_is_no_text_is_refused(name):
    """Scores, alarms and the library's calibration are keyed by it (an int was saved as a string key)."""
    with pytest.raises(TrialError, match=r"the name must be non-empty text, got "):
        _trial(name=name).validate()
    with pytest.raises(TrialError, match=r"the name must be non-empty text"):
        checked_trials([_trial(name=name)])




def test_segments_from_a_per_row_skill_column():
    labels = ["approach"] * 3 + ["", float("nan")] + ["insert"] * 2 + [None] + ["approach"] * 2
    assert segments_from_labels(labels) == [Segment("approach", 0, 3), Segment("insert", 5, 7),
                                            Segment("approach", 8, 10)]
    assert segments_from_labels(np.array(["mate", "mate"])) == [Segment("mate", 0, 2)]
    assert segments_from_labels([]) == []


@pytest.mark.parametrize("labels, type_name", [(np.array([b"mate", b"mate"]), "bytes_"),
                                               (np.array([0, 1]), "int64"), ([None, 2], "int")])
def test_labels_that_are_no_text_are_refused_not_read_as_no_skill(labels, type_name):
    bad = next(label for label in labels if label is not None)   # numpy 2 and 1 show its value differently
    shown = re.escape(f"{type_name} {bad!r}")
    with pytest.raises(TypeError, match=r"^segments_from_labels: row \d's label is " + shown + r", not a skill name: "
                                        r"give names as text \(decode bytes, map numeric codes to names\), empty where none$"):
        segments_from_labels(labels)


def test_a_clock_that_restarted_is_refused_saying_what_to_do():
    t = np.r_[1e9 + np.arange(5) / 200.0, np.arange(5) / 200.0]
    with pytest.raises(TrialError, match=r"^trial 'x': t is not increasing at sample 5 \(1000000000\.02 s then "
                                         r"0\.0 s\): rows out of order \(sort them\), or a clock that restarted "
                                         r"\(shift the later times to run on from the earlier ones\)$"):
        _trial(t=t).validate()


def test_a_time_left_out_says_how_a_dropped_sample_is_recorded():
    t = np.arange(10) / 200.0
    t[4] = np.nan
    with pytest.raises(TrialError, match=r"^trial 'x': t holds non-finite values \(a dropped sample keeps its "
                                         r"time; its wrench and pose are NaN\)$"):
        _trial(t=t).validate()


def test_validate_accepts_missing_samples_as_nan_rows():
    trial = _trial()
    trial.wrench[3] = np.nan
    assert trial.validate() is trial and not trial.has_pose
