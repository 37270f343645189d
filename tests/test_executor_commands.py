"""`introspect simulate` and `introspect run` on the simulated world."""
import json

import pytest

from introspection.cli import main
from introspection.datasets import read_trial


def test_simulate_records_mixed_trials_with_ground_truth(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "--trials", "3", "--anomaly", "mixed", "--seed", "4", "--out", str(out),
                 "--quiet"]) == 0
    assert "recorded 3 trials" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert [r["trial"] for r in summary["trials"]] == ["0000-nominal", "0001-misaligned", "0002-wedged"]
    for row in summary["trials"]:
        trial = read_trial(out / row["trial"])
        assert trial.outcome == row["outcome"] == "success" and row["assembled"]
        assert trial.meta["seed"] == row["seed"]
        if row["kind"] is None:
            assert trial.anomaly is None
        else:
            assert trial.anomaly["kind"] == row["kind"]
            # the true onset, on the recording's clock, precedes the first anomaly event
            first = next(e for e in trial.meta["events"] if e["event"] == "anomaly")
            assert 0 < trial.anomaly["onset_s"] <= first["t"] + 0.01
    # recording into the same folder again would overwrite: refused, one line, status 2
    assert main(["simulate", "--trials", "1", "--out", str(out), "--quiet"]) == 2
    assert "already holds a trial" in capsys.readouterr().err


def test_run_on_the_simulated_world_writes_json_record_and_diagram(tmp_path, capsys):
    rc = main(["run", "--driver", "sim", "--anomaly", "wedged", "--seed", "1",
               "--record", str(tmp_path / "t"), "--json", str(tmp_path / "r.json"),
               "--diagram", str(tmp_path / "chart.mmd")])
    assert rc == 0
    summary = json.loads((tmp_path / "r.json").read_text())
    assert summary["outcome"] == "success" and summary["world"]["assembled"]
    assert summary["anomalies"] >= 1 and summary["recoveries"] >= 1
    assert summary["tick_us"]["p99"] > 0
    assert read_trial(tmp_path / "t").outcome == "success"
    assert (tmp_path / "chart.mmd").read_text().startswith("stateDiagram-v2")
    assert capsys.readouterr().out.startswith("success: approach")


def test_run_user_errors_are_one_line(capsys):
    assert main(["run", "--driver", "jr3-udp"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs an arm" in err
    for rate in ("-5", "0"):
        assert main(["run", "--driver", "sim", "--rate", rate]) == 2
        assert "--rate and --max-seconds must be > 0" in capsys.readouterr().err
    assert main(["run", "--driver", "bogus"]) == 2
    err = capsys.readouterr().err
    assert "--driver bogus: unknown sensor driver; known: " in err and "jr3-can" in err
    assert main(["run", "--driver", "jr3-can", "--emulate", "--realtime"]) == 2
    assert "streams at its own rate" in capsys.readouterr().err


def test_run_refuses_simulated_world_options_off_the_simulated_world(capsys):
    assert main(["run", "--driver", "jr3-udp", "--arm", "ur-rtde", "--anomaly", "wedged", "--seed", "3"]) == 2
    err = capsys.readouterr().err
    assert err == ("introspect run: error: --anomaly wedged and --seed 3 configure the simulated world, which "
                   "--driver jr3-udp does not read (only --driver sim and --emulate do): drop --anomaly and --seed\n")
    assert main(["run", "--driver", "jr3-udp", "--arm", "ur-rtde", "--seed", "0"]) == 2
    assert "--seed 0 configures the simulated world" in capsys.readouterr().err


def test_run_help_names_every_arm_driver_for_every_sensor_driver(capsys):
    from drivers import arm_names

    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "jr3-can / jr3-udp (" not in out and "jr3-can or jr3-udp)" not in out
    assert f"arm driver, for every --driver but sim ({', '.join(arm_names())})" in out


def test_run_refuses_an_image_diagram_without_graphviz_before_anything_runs(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("fsm.chart.shutil.which", lambda name: None)
    record = tmp_path / "rec"
    assert main(["run", "--driver", "sim", "--diagram", str(tmp_path / "chart.svg"),
                 "--record", str(record)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "chart.svg: rendering .svg needs Graphviz" in err
    assert "install Graphviz, or write a .mmd" in err
    assert not record.exists() and not (tmp_path / "chart.svg").exists()


def test_simulate_defaults_the_rate_by_driver(tmp_path, capsys, monkeypatch):
    from introspection.commands import simulate as simulate_command

    rates = []
    monkeypatch.setattr(simulate_command, "simulate", lambda *args, **kw: rates.append(args[4]) or [])
    for driver in ("jr3-can", "jr3-udp", "sim"):
        assert main(["simulate", "--trials", "1", "--driver", driver, "--out", str(tmp_path / driver)]) == 0
    assert main(["simulate", "--trials", "1", "--driver", "sim", "--rate", "500", "--out", str(tmp_path)]) == 0
    assert rates == [1000.0, 1000.0, 200.0, 500.0]


def test_simulate_refuses_an_emulated_stream_off_1_khz_before_a_trial(tmp_path, capsys):
    """period_us=2000 recorded an aborted trial whose reason said to give --rate 500, which
    was refused in turn: both are refused before anything runs, naming what to change."""
    out = tmp_path / "trials"
    assert main(["simulate", "--trials", "1", "--driver", "jr3-can", "--option", "period_us=2000",
                 "--out", str(out), "--quiet"]) == 2
    assert capsys.readouterr().err == ("introspect simulate: error: --driver jr3-can streams the simulated world "
                                       "through its emulator at 1 kHz: the rate must be 1000 Hz, got 500 Hz from "
                                       "--option period_us\n")
    assert main(["simulate", "--trials", "1", "--driver", "jr3-udp", "--rate", "500", "--out", str(out)]) == 2
    assert "got --rate 500" in capsys.readouterr().err
    assert not out.exists()


def test_the_tick_line_of_a_run_without_ticks_names_none():
    import numpy as np

    from fsm import TrialResult
    from introspection.commands.run import tick_line

    none = TrialResult("failure", "sensor timeout", "failure", [], [], 0, 0, 0, 0.0, np.zeros(0),
                       np.zeros(0), 0, 0)
    assert tick_line(none) == "anomalies 0, recoveries 0, 0 ticks in 0.00 s, no tick timed, overruns 0"
    some = TrialResult("success", None, "success", [], [], 0, 0, 2, 0.01, np.array([100.0, 300.0]),
                       np.zeros(2), 0, 0)
    assert "2 ticks in 0.01 s, tick p50 200 us p99 298 us" in tick_line(some)


def _library_through(tmp_path, rate_hz, drivers, skills=None):
    """A small library (of `skills`, default all four) whose recordings came at `rate_hz` through
    `drivers`."""
    from introspection import SkillLibrary, TrainingSettings

    from skill_trials import make_trial

    trials = [make_trial(seed, length=120) for seed in range(3)]
    for t in trials:
        t.rate_hz = rate_hz
    settings = TrainingSettings(sweeps=5, folds=2, truncation=4, scoring_samples=1, model_rate_hz=0,
                                threshold="paper")
    lib = SkillLibrary.train(trials, "shdp-hmm-wrench", settings, skills=skills, progress=False)
    lib.conditions = {"rate_hz": rate_hz, "drivers": drivers}
    lib.save(tmp_path / "lib")
    return tmp_path / "lib"


def test_run_refuses_a_library_of_another_signal_path_before_the_arm_moves(tmp_path, capsys):
    lib = _library_through(tmp_path, 200.0, ["sim"])
    record = tmp_path / "rec"
    assert main(["run", "--driver", "sim", "--rate", "1000", "--library", str(lib),
                 "--record", str(record)]) == 2
    err = capsys.readouterr().err
    assert "trained at 200 Hz, this run ticks at 1000 Hz" in err and "introspect simulate" in err
    assert not record.exists()        # refused before anything ran
    assert main(["run", "--driver", "jr3-can", "--emulate", "--library", str(lib)]) == 2
    err = capsys.readouterr().err
    # both differences named at once: a sim library through jr3-can named the rate alone
    assert ("trained at 200 Hz, this run ticks at 1000 Hz; it was trained on recordings through sim, "
            "this run reads --driver jr3-can: record nominal trials through this path "
            "(`introspect simulate --driver jr3-can --emulate --rate 1000") in err
    lib2 = _library_through(tmp_path / "b", 1000.0, ["sim"])
    assert main(["run", "--driver", "jr3-can", "--emulate", "--library", str(lib2)]) == 2
    err = capsys.readouterr().err
    assert "through sim, this run reads --driver jr3-can" in err and "--driver jr3-can" in err


def test_run_warns_when_consecutive_overrides_the_calibrated_operating_point(tmp_path, capsys):
    from introspection.commands.run import load_introspector

    lib = _library_through(tmp_path, 200.0, ["sim"])
    skills = ["approach", "align", "insert", "mate"]
    for consecutive in (None, 3):           # the library's own: nothing to say
        load_introspector(lib, consecutive, 200.0, "sim", task_skills=skills)
        assert capsys.readouterr().err == ""
    plugin = load_introspector(lib, 5, 200.0, "sim", task_skills=skills)
    assert plugin.consecutive == 5
    assert "--consecutive 5 overrides the library's 3" in capsys.readouterr().err
    with pytest.raises(ValueError, match="--consecutive must be a whole number >= 1, not 0"):
        load_introspector(lib, 0, 200.0, "sim", task_skills=skills)


def test_run_refuses_a_library_without_a_skill_of_the_task_before_the_arm_moves(tmp_path, capsys):
    lib = _library_through(tmp_path, 200.0, ["sim"], skills=["approach", "align", "insert"])
    record = tmp_path / "rec"
    assert main(["run", "--driver", "sim", "--library", str(lib), "--record", str(record)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "has no model of mate" in err
    assert "this run's task (approach, align, insert, mate)" in err
    assert not record.exists()


def test_simulate_refuses_a_driver_option_the_driver_does_not_take_in_one_line(tmp_path, capsys):
    out = tmp_path / "trials"
    assert main(["simulate", "--trials", "1", "--driver", "jr3-udp", "--option", "bogus=1",
                 "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("introspect simulate: error: sensor driver 'jr3-udp': bad options") and "bogus" in err
    assert len(err.strip().splitlines()) == 1


def test_run_refuses_introspection_options_without_a_library_before_the_arm_moves(capsys):
    """--consecutive 0 without --library ran the arm with the option ignored, the bad value too."""
    assert main(["run", "--driver", "sim", "--consecutive", "0"]) == 2
    assert capsys.readouterr().err == ("introspect run: error: --consecutive configures the live introspection: "
                                       "give --library LIB, or drop it\n")
    assert main(["run", "--driver", "sim", "--consecutive", "3", "--unwatched-retries"]) == 2
    assert "--consecutive and --unwatched-retries configure the live" in capsys.readouterr().err


def test_run_refuses_an_emulated_stream_off_1_khz_before_the_librarys_advice(tmp_path, capsys):
    """The library's refusal came first and advised recording with this very run without
    --library, which --emulate at 500 Hz refuses in turn."""
    lib = _library_through(tmp_path, 1000.0, ["jr3-can"])
    assert main(["run", "--driver", "jr3-can", "--emulate", "--rate", "500", "--library", str(lib)]) == 2
    assert capsys.readouterr().err == ("introspect run: error: --emulate streams at 1 kHz: the run's rate "
                                       "must be 1000 Hz, got --rate 500\n")
