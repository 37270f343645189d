"""`introspect arm`: the bench check against the RTDE emulator, its program output and bad input."""
import re

import pytest

from introspection.cli import main


def test_arm_watches_and_jogs_the_emulated_robot(capsys):
    assert main(["arm", "--emulate", "--seconds", "0.3", "--jog", "1,0,-2", "--speed", "10"]) == 0
    out = capsys.readouterr().out
    assert "robot mode 7 (running), safety 1 (normal), program playing" in out
    rate = float(re.search(r"([\d.]+) Hz", out).group(1))
    assert 300 < rate < 700  # 500 Hz packages (first refresh)
    moved = [float(v) for v in re.search(r"moved (\S+) (\S+) (\S+) mm", out).groups()]
    assert moved == pytest.approx([1.0, 0.0, -2.0], abs=0.3)  # the simulated arm rings a little


def test_arm_prints_the_robot_program_for_an_offset(capsys):
    assert main(["arm", "--program", "--option", "register_offset=30"]) == 0
    out = capsys.readouterr().out
    assert "REGISTER_OFFSET = 30" in out and "servoj(" in out


@pytest.mark.parametrize("argv, message", [
    (["--jog", "0,0,30", "--emulate"], "30.0 mm is more than 10 mm"),
    (["--jog", "0,1", "--emulate"], "expected three numbers"),
    (["--speed", "50", "--emulate"], "--speed must be"),
    (["--arm", "sim", "--emulate"], "works with --arm ur-rtde"),
    (["--emulate", "--option", "port=30004"], "serves on a free port of its own, not port=30004"),
    (["--arm", "sim", "--seconds", "1"], "bench-check it through the RTDE robot emulator"),
    (["--option", "host=127.0.0.1", "--option", "port=1"], "cannot connect"),
    (["--program", "--option", "host=10.0.0.2"], "takes only --option register_offset=N, not host"),
    (["--program", "--option", "register_offset=44"], "register_offset must be an integer in 0..42"),
    (["--program", "--option", "register_offset=24.5"], "register_offset must be an integer in 0..42"),
])
def test_arm_user_errors_are_one_line_and_exit_2(capsys, argv, message):
    assert main(["arm", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_arm_help_does_not_offer_the_simulated_arm(capsys):
    with pytest.raises(SystemExit):
        main(["arm", "--help"])
    offered = re.search(r"arm driver \(([^)]*)\)", " ".join(capsys.readouterr().out.split())).group(1)
    assert "ur-rtde" in offered.split(", ") and "sim" not in offered.split(", ")
