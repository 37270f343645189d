"""HIRO loader: quirks on small cuts of the real recordings and on synthetic folders."""
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from introspection.datasets import TrialError, load_trials, read_hiro_trial

HIRO = Path(os.environ.get("INTROSPECTION_HIRO_DATA",
                           Path(__file__).resolve().parents[1].parent / "shared" / "data" / "hiro"))
needs_hiro = pytest.mark.skipif(not HIRO.is_dir(), reason=f"HIRO recordings not found at {HIRO} "
                                "(set INTROSPECTION_HIRO_DATA)")


def _cut(src: Path, dst: Path, rows: int) -> Path:
    """Copy the first ``rows`` lines of each signal file and the whole state file."""
    dst.mkdir(parents=True)
    for f in src.iterdir():
        if f.name in ("R_Torques.dat", "R_CartPos.dat"):
            with open(f) as fin:
                head = [next(fin) for _ in range(rows)]
            (dst / f.name).write_text("".join(head))
        elif f.name == "R_State.dat":
            shutil.copy(f, dst / f.name)
    return dst


def _write(folder: Path, n=400, state="0.0\n0.5\n1.0\n1.5\n", pose_rows=None, torques_text=None):
    folder.mkdir(parents=True)
    t = np.arange(n) / 200.0
    rng = np.random.default_rng(1)
    w = rng.normal(size=(n, 6))
    lines = ["\t".join([repr(float(x)) for x in (t[i], *w[i])]) + " \t\n" for i in range(n)]
    (folder / "R_Torques.dat").write_text(torques_text if torques_text is not None else "".join(lines))
    m = n if pose_rows is None else pose_rows
    tp = np.arange(m) / 200.0
    (folder / "R_CartPos.dat").write_text("".join(f"{tp[i]}\t1\t2\t3\t4\t5\t{i}\n" for i in range(m)))
    (folder / "R_State.dat").write_text(state)
    return w


@needs_hiro
def test_real_four_skill_trial_cut(tmp_path):
    src = HIRO / "success_2012" / "20121127-HIROSA-S-03"
    folder = _cut(src, tmp_path / "success_2012" / src.name, rows=3400)
    tr = read_hiro_trial(folder)
    assert tr.rate_hz == 200.0 and tr.outcome == "success" and len(tr) == 3400
    assert tr.skill_names == ["approach", "align", "insert", "mate"]
    # R_State: 0.0 7.065 15.375 16.32 -> nearest samples
    assert [s.start for s in tr.skills] == [0, 1413, 3075, 3264]
    assert tr.skills[-1].end == 3400
    raw = np.loadtxt(src / "R_Torques.dat", max_rows=3400)
    np.testing.assert_array_equal(tr.wrench, raw[:, 1:])
    np.testing.assert_allclose(tr.t, raw[:, 0], atol=1e-12)
    assert tr.has_pose


@needs_hiro
def test_real_garbled_state_rejected_naming_file(tmp_path):
    src = HIRO / "success_2016" / "20160930-HIRO_SA-S-54"
    folder = _cut(src, tmp_path / "success_2016" / src.name, rows=500)
    with pytest.raises(TrialError, match=r"S-54.*R_State\.dat.*garbled"):
        read_hiro_trial(folder)


@needs_hiro
def test_real_failure_short_state_no_pose_and_one_sample_skill(tmp_path):
    e2 = _cut(HIRO / "failure_2016" / "20160930-HIRO_ERROR-02", tmp_path / "failure_2016" / "E2", 1000)
    tr = read_hiro_trial(e2)
    assert tr.outcome == "failure" and tr.skill_names == ["approach", "align"]
    assert tr.meta["pose_missing"] and not tr.has_pose and np.isnan(tr.pose).all()
    e5 = _cut(HIRO / "failure_2016" / "20160930-HIRO_ERROR-05", tmp_path / "failure_2016" / "E5", 1000)
    with pytest.warns(UserWarning, match="empty"):
        tr5 = read_hiro_trial(e5)
    assert tr5.skills == [] and "empty" in tr5.meta["skills_missing"]
    e6 = _cut(HIRO / "failure_2016" / "20160930-HIRO_ERROR-06", tmp_path / "failure_2016" / "E6", 2001)
    tr6 = read_hiro_trial(e6)
    assert len(tr6.skills[1]) == 1
    assert tr6.without_short_skills(2).skill_names == ["approach", "insert", "mate"]


@needs_hiro
def test_real_dataset_loads_with_s54_skipped():
    with pytest.warns(UserWarning) as record:
        trials = load_trials(HIRO / "success_2016", skip_bad=True, min_skill_samples=2)
    names = [t.name for t in trials]
    assert names == sorted(names) and len(names) == 7 and not any("S-54" in n for n in names)
    assert any("S-54" in str(w.message) for w in record)
    assert all("align" not in t.skill_names for t in trials)
    with pytest.raises(TrialError, match="S-54"):
        load_trials(HIRO / "success_2016")


def test_pose_longer_and_shorter_are_trimmed_to_common_span(tmp_path):
    w = _write(tmp_path / "success_x" / "long", pose_rows=427)
    tr = read_hiro_trial(tmp_path / "success_x" / "long")
    assert len(tr) == 400 and tr.meta["trimmed_samples"] == 0
    np.testing.assert_array_equal(tr.pose[:, 5], np.arange(400))
    np.testing.assert_array_equal(tr.wrench, w)
    _write(tmp_path / "success_x" / "short", pose_rows=399)
    tr = read_hiro_trial(tmp_path / "success_x" / "short")
    assert len(tr) == 399 and tr.meta["trimmed_samples"] == 1
    assert tr.skills[-1].end == 399


def test_a_trial_outside_a_success_or_failure_group_says_where_to_put_it(tmp_path):
    _write(tmp_path / "copied" / "s")
    with pytest.raises(TrialError, match="group folder 'copied': put the trial in a folder named success_"):
        read_hiro_trial(tmp_path / "copied" / "s")
    assert read_hiro_trial(tmp_path / "copied" / "s", outcome="success").outcome == "success"


@pytest.mark.parametrize("short", ["R_CartPos.dat", "R_Torques.dat"])
def test_a_signal_file_cut_before_a_skill_start_is_named(tmp_path, short):
    folder = tmp_path / "success_x" / "cut"
    _write(folder)                             # 400 rows, the mate skill starts at 1.5 s
    lines = (folder / short).read_text().splitlines(keepends=True)
    (folder / short).write_text("".join(lines[:250]))
    other = "R_Torques.dat" if short == "R_CartPos.dat" else "R_CartPos.dat"
    with pytest.raises(TrialError, match=rf"{short} \(0 to 1.245 s\): does not reach R_State.dat's time "
                                         rf"1.5 \(line 4\), which {other} \(0 to 1.995 s\) covers"):
        read_hiro_trial(folder)


def test_state_times_off_the_grid_map_to_nearest_sample(tmp_path):
    _write(tmp_path / "success_x" / "a", state="0.0\n0.50249\n1.0026\n1.4974\n")
    tr = read_hiro_trial(tmp_path / "success_x" / "a")
    assert [s.start for s in tr.skills] == [0, 100, 201, 299]


def test_five_state_times_end_the_mate_skill(tmp_path):
    _write(tmp_path / "success_x" / "a", state="0\n0.5\n1.0\n1.5\n1.75\n")
    tr = read_hiro_trial(tmp_path / "success_x" / "a")
    assert tr.skills[-1].name == "mate" and (tr.skills[-1].start, tr.skills[-1].end) == (300, 350)
    assert tr.meta["extra_state_times"] == [1.75]


@pytest.mark.parametrize("state, message", [
    ("0.0\n0.5 0.7\n", "line 2 holds 2 values"),
    ("0.0\nabc\n", "line 2 is not a time"),
    ("0.0\n1.0\n0.5\n", "before the previous"),
    ("0.0\n50.0\n", "outside the recording"),
])
def test_garbled_state_files_rejected(tmp_path, state, message):
    _write(tmp_path / "success_x" / "g", state=state)
    with pytest.raises(TrialError, match=message):
        read_hiro_trial(tmp_path / "success_x" / "g")


def test_spliced_lines_dropped_and_short_gap_interpolated(tmp_path):
    n = 60
    t = np.arange(n) / 200.0
    rows = [f"{t[i]}\t{i}\t0\t0\t0\t0\t0\t\n" for i in range(n)]
    rows[30] = f"{t[30]}\t30\t0\t0\t0 {t[12]}\t1\t2\t3\t4\t5\t6\n"   # two rows spliced
    rows[31] = "8\t0.0004\t\n"
    w = _write(tmp_path / "success_x" / "s", n=n, state="0\n", torques_text="".join(rows))
    with pytest.warns(UserWarning, match="malformed"):
        tr = read_hiro_trial(tmp_path / "success_x" / "s")
    assert len(tr) == n and "interpolated 2" in " ".join(tr.meta["repairs"])
    np.testing.assert_allclose(tr.wrench[:, 0], np.arange(n))   # linear refill of 30, 31
    del w


def test_long_gap_rejected(tmp_path):
    t = np.arange(100) / 200.0
    rows = [f"{t[i]}\t0\t0\t0\t0\t0\t0\n" for i in range(100) if not 20 <= i < 50]
    _write(tmp_path / "success_x" / "s", n=100, state="0\n", torques_text="".join(rows))
    with pytest.raises(TrialError, match="30 samples missing"):
        read_hiro_trial(tmp_path / "success_x" / "s")


def test_outcome_needs_a_group(tmp_path):
    _write(tmp_path / "somewhere" / "tr")
    with pytest.raises(TrialError, match="outcome"):
        read_hiro_trial(tmp_path / "somewhere" / "tr")
    assert read_hiro_trial(tmp_path / "somewhere" / "tr", outcome="failure").outcome == "failure"
    _write(tmp_path / "failure_x" / "tr")
    assert load_trials(tmp_path / "failure_x")[0].outcome == "failure"
