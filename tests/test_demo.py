"""`introspect demo` end to end on a tiny plan: its figures on a fixed seed, the schema of its JSON
and its plots."""
import json

import pytest

from introspection import cli
from introspection.commands import demo


TINY = demo.Plan(train=3, nominal=1, per_kind=1, sweeps=10, folds=2, kind_train=4, collisions=3, calibration=0)


def tiny_demo(tmp_path, monkeypatch, *options) -> tuple:
    """(output folder, JSON summary) of `introspect demo --quick` on the tiny plan."""
    monkeypatch.setitem(demo.PLANS, "quick", TINY)
    out, js = tmp_path / "demo", tmp_path / "demo.json"
    assert cli.main(["demo", "--quick", "--out", str(out), "--json", str(js), "--quiet", "--jobs", "1",
                     *options]) == 0
    return out, json.loads(js.read_text())


def test_tiny_demo_writes_the_summary_and_plots(tmp_path, monkeypatch, capsys):
    from introspection.commands import demo_kinds
    confusions, plot = [], demo_kinds.plot_confusion
    monkeypatch.setattr(demo_kinds, "plot_confusion", lambda path, counts, title: (
        confusions.append(counts), plot(path, counts, title))[1])
    out, summary = tiny_demo(tmp_path, monkeypatch, "--holdout-kind", "slip")
    printed = capsys.readouterr().out   # --quiet: no step messages, the summary all the same
    assert "recording 3 nominal trials" not in printed
    assert "nominal trials: 1/1 completed" in printed and f"recordings, library and plots in {out}" in printed
    assert summary["settings"]["kinds_from"] == "learned" and summary["settings"]["holdout_kind"] == "slip"
    # 3 calibration trials, the largest as threshold: 9 libraries in 10 flag less than 1 - 0.1^(1/3)
    assert summary["settings"]["calibration_trials"] == 3 and summary["settings"]["calibration_source"] == "inner folds"
    assert abs(summary["settings"]["false_alarm_rate_90"] - (1 - 0.1 ** (1 / 3))) < 1e-9
    kinds = json.loads((out / "library" / "library.json").read_text())["anomaly_kinds"]["kinds"]
    assert "slip" not in kinds and {"misaligned", "wedged", "missing_part"} <= set(kinds)
    assert sorted(p.parent.parent.name for p in (out / "kinds").glob("*/*/trial.json")) == sorted(
        ["misaligned"] * 4 + ["wedged"] * 4 + ["missing_part"] * 4 + ["collision"] * 3)
    a = summary["anomalous"]
    assert a["holdout"]["kind"] == "slip" and a["holdout"]["trials"] == 1
    # over the four trials of learned kinds: right calls / trials (the undetected collision counts
    # wrong)
    right = sum(a["by_kind"][k]["classified"].get(k, 0) for k in ("misaligned", "wedged", "missing_part", "collision"))
    assert a["kind_accuracy"] == right / 4 and right >= 2
    for kind, k in a["by_kind"].items():
        assert sum(k["classified"].values()) == k["detected"]   # a detected anomaly's kind was decided
    called = [r for r in summary["trials"] if r["called_kind"] is not None]
    assert all(min(r["alarms_s"]) <= r["kind_decided_s"] and r["onset_s"] - 0.02 <= r["kind_decided_s"]
               for r in called)
    assert summary["nominal"]["trials"] == 1 and summary["anomalous"]["trials"] == 5
    assert set(summary["nominal"]) >= {"trials", "completed", "false_alarms"}
    assert set(summary["anomalous"]) >= {"trials", "detected", "recovered", "by_kind"}
    for kind in ("misaligned", "wedged", "missing_part", "collision", "slip"):
        assert set(summary["anomalous"]["by_kind"][kind]) >= {"trials", "detected", "recovered"}
    # the figures of this fixed seed and plan (a regression: each fails on a broken detector,
    # identifier or kind model): no false alarm, three of the four segments identified (models of
    # 10 sweeps on 3 trials: the insert goes to another model here; over seeds 0 to 7 such a
    # plan identifies 2 to 4 of 4, with the paper's prior on the dynamics as with the default),
    # the misaligned, wedged, missing part and slip trials detected (the tiny plan's 3 labelled
    # collisions are too few to learn their kind, and its collision goes unnoticed), and the
    # misaligned, wedged and missing part trials called right
    assert summary["nominal"]["false_alarms"] == 0 and summary["nominal"]["completed"] == 1
    assert summary["skill_accuracy"] == 0.75
    assert a["detected"] >= 4
    for kind in ("misaligned", "wedged", "missing_part"):
        assert a["by_kind"][kind]["classified"] == {kind: 1}, kind
    assert summary["tick_us"]["p50"] > 0 and summary["tick_us"]["p99"] >= summary["tick_us"]["p50"]
    # unrecoverable kinds never end as a success
    for row in summary["trials"]:
        if row["kind"] in ("missing_part", "slip"):
            assert row["outcome"] == "failure"
    assert (out / "library" / "library.json").is_file()
    stored = json.loads((out / "library" / "library.json").read_text())["settings"]
    assert stored["frame_evidence_cap"] == TINY.evidence_cap == summary["settings"]["evidence_cap"]
    assert {p.name for p in (out / "plots").iterdir()} >= {"loglik.png", "trial-nominal.png", "kind-confusion.png"}
    # the summary says what each figure is: identification's decision time as a share of the skill,
    # the tick against its period; a kind's calls list the right one first
    assert "decided after" in printed and "% of it" in printed and "(period 5000 us;" in printed
    a["by_kind"]["wedged"]["classified"] = {"collision": 1, "unknown": 1, "wedged": 2}
    demo.print_summary(summary)
    (line,) = [l for l in capsys.readouterr().out.splitlines() if l.strip().startswith("wedged") and "called" in l]
    assert "called wedged 2, collision 1, unknown 1" in line
    # the confusion matrix counts every anomalous trial, an undetected one as "not detected"
    (counts,) = confusions
    for kind, k in a["by_kind"].items():
        assert sum(counts[kind].values()) == k["trials"], kind
        assert counts[kind][demo_kinds.NOT_DETECTED] == k["trials"] - k["detected"], kind


def test_demo_refuses_a_used_output_folder(tmp_path, capsys):
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "file").write_text("x")
    assert cli.main(["demo", "--quick", "--out", str(tmp_path / "used"), "--quiet"]) == 2
    assert "not empty" in capsys.readouterr().err


def test_demo_refuses_a_live_port_in_use_before_recording(tmp_path, monkeypatch, capsys):
    import socket
    monkeypatch.setattr(demo, "record_nominal", lambda *a, **k: pytest.fail("recorded before the port was taken"))
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert cli.main(["demo", "--quick", "--out", str(tmp_path / "d"), "--quiet", "--live", str(port)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"127.0.0.1:{port}" in err[0] and "in use" in err[0]
    assert not (tmp_path / "d").exists()


def test_demo_rejects_an_unknown_configuration_before_recording(tmp_path, capsys):
    assert cli.main(["demo", "--quick", "--config", "shdp-var9", "--out", str(tmp_path / "d"), "--quiet"]) == 2
    assert "unknown configuration 'shdp-var9'" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


def test_labelled_collisions_strike_in_each_skill_in_turn(tmp_path):
    """The demo's labelled collisions cover the short skills as well as the long approach: the
    i-th strikes within skill i mod 4's typical span, before the shortest task ends."""
    import numpy as np

    from introspection.commands import demo_kinds
    from introspection.commands.sim_trials import run_sim_trial
    from introspection.datasets import load_trials

    spans = [(0.0, 5.0), (5.0, 8.0), (8.0, 8.75), (8.75, 10.0)]
    for i in range(40):
        onset = demo_kinds.labelled_collision_onset(1000 + i, i, spans, task_s=9.7)
        start, end = spans[i % 4]
        assert start < onset < min(end, 9.2), (i, onset)
    for i in range(2):
        run_sim_trial(None, 50 + i, 200.0, out=tmp_path / "nominal" / f"{i}", detect=False)
    nominal = load_trials(tmp_path / "nominal")
    spans = demo_kinds.skill_spans(nominal)
    assert [round(a, 3) for a, _ in spans] == [
        round(float(np.median([t.skills[j].start / t.rate_hz for t in nominal])), 3) for j in range(4)]
    task_s = min(len(t.t) for t in nominal) / 200.0
    labelled = demo_kinds.record_kind_training(tmp_path / "kinds", ["collision"], 0, 4, 7_000, spans,
                                               task_s, 200.0, False)["collision"]
    struck = []
    for trial in labelled:
        tick = round(trial.anomaly["onset_s"] * trial.rate_hz)
        struck.append(next(s.name for s in trial.skills if s.start <= tick < s.end))
    assert struck == ["approach", "align", "insert", "mate"]


def test_demo_calibrates_on_held_out_trials(tmp_path, monkeypatch):
    out, summary = tiny_demo(tmp_path, monkeypatch, "--calibration-trials", "4")
    settings = summary["settings"]
    assert settings["calibration_source"] == "held-out trials" and settings["calibration_trials"] == 4
    cal = json.loads((out / "library" / "library.json").read_text())["calibration"]
    assert sorted(cal["scores"]["approach"]) == [f"{i:04d}-nominal" for i in range(4)]
    assert len(list((out / "calibration").glob("*/trial.json"))) == 4
    assert cli.main(["demo", "--quick", "--out", str(tmp_path / "bad"), "--quiet", "--calibration-trials", "-1"]) == 2



def test_demo_refuses_calibration_trials_that_would_reach_the_next_seeds_trials(tmp_path, capsys):
    assert cli.main(["demo", "--quick", "--out", str(tmp_path / "bad"), "--quiet", "--calibration-trials", "40001"]) == 2
    assert "must be 0 to 40000 (more would reach the next seed's world seeds)" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
    assert cli.main(["demo", "--quick", "--out", str(tmp_path / "bad"), "--quiet", "--calibration-trials", "-1"]) == 2
