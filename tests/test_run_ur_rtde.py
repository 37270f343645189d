"""`run` and `simulate` through JR3 CAN and ur-rtde on their emulators: the options, the recorded
arm path, and a library refused when trained with another arm path."""
import argparse
import json
import re
import shlex
import socket

import pytest

from drivers import open_sensor
from introspection.cli import main
from introspection.commands import run as run_command
from introspection.commands.sim_trials import run_sim_trial
from introspection.datasets import read_trial


def parse_run(*argv):
    parser = argparse.ArgumentParser()
    run_command.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_emulate_after_arm_emulates_the_arm():
    both = parse_run("--driver", "jr3-can", "--emulate", "--arm", "ur-rtde", "--emulate")
    assert both.emulate and both.emulate_arm
    sensor_only = parse_run("--driver", "jr3-can", "--emulate", "--arm", "ur-rtde")
    assert sensor_only.emulate and not sensor_only.emulate_arm
    arm_only = parse_run("--driver", "jr3-can", "--arm", "ur-rtde", "--emulate")
    assert not arm_only.emulate and arm_only.emulate_arm


@pytest.mark.parametrize("argv, message", [
    (["--driver", "jr3-can", "--emulate", "--arm", "ur-rtde"], "drop --arm, or serve that arm"),
    (["--driver", "jr3-can", "--arm", "ur-rtde", "--emulate"], "the sensor must read that world too"),
    (["--driver", "jr3-can", "--emulate", "--arm", "sim", "--emulate"], "an emulator exists for ur-rtde only"),
    (["--driver", "jr3-can", "--emulate", "--arm", "ur-rtde", "--emulate", "--arm-option", "host=10.0.0.1"],
     "serves on 127.0.0.1"),
    (["--driver", "jr3-can", "--emulate", "--arm", "ur-rtde", "--emulate", "--arm-option", "port=30004"],
     "serves on a free port of its own, not port=30004"),
    (["--driver", "jr3-can", "--emulate", "--arm", "ur-rtde", "--emulate", "--arm-option", "frequency"],
     "--arm-option 'frequency': expected KEY=VALUE"),
    (["--driver", "jr3-can", "--emulate", "--arm-option", "frequency=100"],
     "--arm-option frequency=100 configures an arm driver: give --arm NAME too"),
    (["--driver", "sim", "--arm-option", "frequency=100"], "--arm-option frequency=100 configures an arm driver"),
    (["--driver", "jr3-can", "--emulate", "--option", "period_us=5000", "--arm", "ur-rtde", "--emulate"],
     "got 200 Hz from --option period_us"),    # no --rate was given to name
    (["--driver", "jr3-can", "--emulate", "--rate", "500", "--arm", "ur-rtde", "--emulate"], "got --rate 500"),
])
def test_run_arm_emulation_user_errors(capsys, argv, message):
    assert main(["run", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_run_through_both_emulators_records_the_arm_path(tmp_path, capsys):
    # a short run: the plumbing, not the whole assembly (that is the benchmark's)
    assert main(["run", "--driver", "jr3-can", "--emulate", "--arm", "ur-rtde", "--emulate", "--arm-option",
                 "frequency=250", "--max-seconds", "0.5", "--record", str(tmp_path / "t"),
                 "--json", str(tmp_path / "r.json")]) == 1
    summary = json.loads((tmp_path / "r.json").read_text())
    assert summary["reason"] == "trial not done within 0.5 s" and summary["ticks"] >= 250  # (a busy machine drops samples)
    trial = read_trial(tmp_path / "t")
    assert trial.meta["arm"] == "ur-rtde" and trial.meta["driver"] == "jr3-can"
    assert trial.meta["arm_options"] == {"frequency": 250}   # the user's, not the emulator's port
    assert trial.pose[-1, 2] < trial.pose[0, 2]  # the approach moved the arm down over RTDE
    assert "trial not done" in capsys.readouterr().out


def test_simulate_records_through_the_rtde_arm(tmp_path):
    result, truth = run_sim_trial(None, 3, 1000.0, out=tmp_path / "t", driver="jr3-can", arm="ur-rtde",
                                  arm_options={"frequency": 250}, max_duration_s=0.3)
    assert result.outcome == "failure" and "not done" in result.reason
    trial = read_trial(tmp_path / "t")
    assert trial.meta["arm"] == "ur-rtde" and truth["anomaly"] is None
    assert trial.meta["arm_options"] == {"frequency": 250}
    with pytest.raises(ValueError, match="drives its own arm"):
        run_sim_trial(None, 3, 200.0, driver="sim", arm="ur-rtde")


def test_run_refuses_a_library_trained_with_another_arm_path(tmp_path, capsys):
    from test_executor_commands import _library_through

    lib = _library_through(tmp_path, 1000.0, ["jr3-can"])
    doc = json.loads((lib / "library.json").read_text())
    doc["conditions"]["arms"] = ["sim"]
    (lib / "library.json").write_text(json.dumps(doc))
    assert main(["run", "--driver", "jr3-can", "--emulate", "--arm", "ur-rtde", "--emulate",
                 "--library", str(lib)]) == 2
    err = capsys.readouterr().err
    assert "with the arm through sim, this run's arm is ur-rtde" in err and "--arm ur-rtde --emulate" in err


def _suggested_simulate(err: str) -> list[str]:
    """The `introspect simulate ...` command line a refusal suggests, as argv after the command."""
    command = re.search(r"`introspect simulate ([^`]*)`", err)
    assert command, err
    return shlex.split(command.group(1))


@pytest.mark.parametrize("trained_arms, argv", [
    (["ur-rtde"], ["--driver", "jr3-can", "--emulate"]),                 # the run's arm is the world's
    (["sim"], ["--driver", "jr3-can", "--emulate", "--arm", "ur-rtde", "--emulate"]),
    (["sim"], ["--driver", "sim", "--rate", "1000"]),                    # the run's driver is sim
])
def test_a_refused_library_suggests_a_simulate_command_that_parses(tmp_path, capsys, trained_arms, argv):
    from test_executor_commands import _library_through

    from introspection.commands import simulate as simulate_command

    lib = _library_through(tmp_path, 1000.0, ["jr3-can"])
    doc = json.loads((lib / "library.json").read_text())
    doc["conditions"]["arms"] = trained_arms
    (lib / "library.json").write_text(json.dumps(doc))
    assert main(["run", *argv, "--library", str(lib)]) == 2
    parser = argparse.ArgumentParser()
    simulate_command.add_arguments(parser)
    args = parser.parse_args(_suggested_simulate(capsys.readouterr().err))
    run_args = parse_run(*argv)
    assert (args.driver, args.rate, args.arm) == (run_args.driver, 1000.0, run_args.arm)


def test_an_arm_that_cannot_be_reached_closes_the_sensor_opened_before_it(capsys, monkeypatch):
    """A wrong host or port is one line and exit 2; the sensor already opened (a CAN bus) is
    closed, not left to warn at exit that it was not shut down."""
    closed = []

    def open_and_note(name, **options):
        sensor = open_sensor(name, **options)
        close = sensor.close
        sensor.close = lambda: (closed.append(name), close())
        return sensor

    monkeypatch.setattr(run_command, "open_sensor", open_and_note)
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert main(["run", "--driver", "jr3-can", "--option", "interface=virtual", "--option", "channel=unreached-arm",
                 "--arm", "ur-rtde", "--arm-option", "host=127.0.0.1", "--arm-option", f"port={port}"]) == 2
    err = capsys.readouterr().err
    assert "cannot connect" in err and err.count("\n") == 1
    assert closed == ["jr3-can"]


def test_simulate_refuses_an_arm_option_without_an_arm(tmp_path, capsys):
    assert main(["simulate", "--driver", "jr3-can", "--emulate", "--arm-option", "frequency=100",
                 "--trials", "1", "--out", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err
    assert "--arm-option frequency=100 configures an arm driver" in err and err.count("\n") == 1
    assert not (tmp_path / "t").exists()
