"""`introspect sensor` against the emulators: streams, summarises, fails in one line."""
from __future__ import annotations

import ast

import pytest

from introspection.cli import main
from introspection.commands.sensor import parse_option


@pytest.mark.parametrize("driver", ["jr3-can", "jr3-udp"])
def test_emulated_sensor_streams_without_loss(driver, capsys):
    assert main(["sensor", "--driver", driver, "--emulate", "--seconds", "0.6", "--zero"]) == 0
    out = capsys.readouterr().out
    summary = out.strip().splitlines()[-1]
    assert summary.startswith(f"{driver}: ")
    stats = ast.literal_eval(summary.split(": ", 1)[1])
    assert stats["received"] >= 400  # 1 kHz for 0.6 s, with slack for a loaded machine
    assert stats["dropped"] == stats["out_of_order"] == stats["malformed"] == 0


def test_user_errors_are_one_line(capsys):
    assert main(["sensor", "--driver", "jr9"]) == 2
    assert "unknown sensor driver 'jr9'" in capsys.readouterr().err
    assert main(["sensor", "--driver", "jr3-can", "--emulate", "--option", "interface=pcan"]) == 2
    assert "virtual bus" in capsys.readouterr().err
    assert main(["sensor", "--driver", "jr3-udp", "--option", "nonsense"]) == 2
    assert "KEY=VALUE" in capsys.readouterr().err
    assert main(["sensor", "--driver", "sim", "--seconds", "0.2"]) == 2     # unpaced outside a trial
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "introspect sensor --driver jr3-can --emulate" in err


def test_option_values_are_typed():
    assert parse_option("node_id=3") == ("node_id", 3)
    assert parse_option("counts_per_force=1e6") == ("counts_per_force", 1e6)
    assert parse_option("channel=can0") == ("channel", "can0")
    assert parse_option("receive_own_messages=false") == ("receive_own_messages", False)
