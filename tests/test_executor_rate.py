"""The control rate against the sensor's own time stamps: the executor stops a loop that ticks at
another rate than its sensor streams, and `introspect run` asks a plug-in driver's rate."""
from __future__ import annotations

import json
from importlib.metadata import EntryPoint

import pytest

from drivers import WrenchSample, registry
from fake_world import FakeSensor, fake_rig
from fsm import run_trial
from fsm.executor import PERIOD_CHECK_SAMPLES
from fsm_helpers import floor_task
from introspection.cli import main
from introspection.commands.sim_trials import default_rate_hz
from introspection.datasets import TrialError, read_trial, trial_recorder

START = (0, 0, 0.004, 0, 0, 0)


def _long_task():
    return floor_task(hold_s=5.0)   # longer than the check at every rate tried here


def test_a_sensor_slower_than_the_loop_aborts_the_trial_naming_both_rates_and_keeps_the_recording(tmp_path):
    world, sensor, arm = fake_rig(start_pose=START, period_s=0.005)     # a 200 Hz stream
    res = run_trial(sensor, arm, _long_task(), rate_hz=1000.0, recorder=trial_recorder(tmp_path / "t"))
    assert res.outcome == "aborted" and world.stopped
    assert res.reason == ("the sensor's samples are 5 ms apart (200 Hz) but the control loop ticks at "
                          "1000 Hz (1 ms): give the sensor's rate (--rate 200; rate_hz=200 in run_trial)")
    assert res.ticks == PERIOD_CHECK_SAMPLES - 1
    doc = json.loads((tmp_path / "t" / "trial.json").read_text())
    assert doc["outcome"] == "aborted" and doc["meta"]["failure_reason"] == res.reason
    rows = (tmp_path / "t" / "signals.csv").read_text().splitlines()[1:]
    assert len(rows) == res.ticks
    with pytest.raises(TrialError, match=r"rate_hz is 1000 \(samples 1 ms apart\) but t is spaced 5 ms"):
        read_trial(tmp_path / "t")


def test_a_sensor_faster_than_the_loop_aborts_before_the_skill_gets_far():
    world, sensor, arm = fake_rig(start_pose=START, period_s=0.001)     # a 1 kHz stream
    res = run_trial(sensor, arm, _long_task(), rate_hz=200.0)
    assert res.outcome == "aborted" and world.stopped
    assert "1 ms apart (1000 Hz) but the control loop ticks at 200 Hz" in res.reason
    assert "--rate 1000" in res.reason and res.ticks < PERIOD_CHECK_SAMPLES


class BurstySensor(FakeSensor):
    """Time stamps of a driver that stamps arrival times on a busy host: the reader thread wakes
    every 10 ms and drains 10 samples in 0.2 ms, and once stalls for 60 ms, losing those samples."""

    def read(self, timeout=0.1):
        sample = super().read(timeout)
        n = sample.seq + (60 if sample.seq > 50 else 0)
        t = (n // 10) * 0.010 + (n % 10) * 20e-6
        return WrenchSample(t, sample.force, sample.torque, n)


def test_jitter_bursts_and_a_stall_at_the_right_rate_pass_the_check():
    world, _, arm = fake_rig(start_pose=START, period_s=0.001)
    res = run_trial(BurstySensor(world), arm, floor_task(hold_s=0.3), rate_hz=1000.0)
    assert res.outcome == "success", res.reason
    assert res.ticks > PERIOD_CHECK_SAMPLES


class SlowingSensor(FakeSensor):
    """A sender that halves its rate after `after` reads (a UDP bridge under load, a box
    reconfigured from its web page): 1 ms apart, then 2 ms."""

    def __init__(self, world, after):
        super().__init__(world)
        self.after = after

    def read(self, timeout=0.1):
        sample = super().read(timeout)
        k = self.reads - 1
        t = k * 0.001 if k < self.after else self.after * 0.001 + (k - self.after) * 0.002
        return WrenchSample(t, sample.force, sample.torque, sample.seq)


def test_a_sensor_that_changes_its_rate_mid_trial_aborts_it_and_the_recording_stays_readable(tmp_path):
    world, _, arm = fake_rig(start_pose=START, period_s=0.001)
    settle = 20  # the reads after the tare (ZERO_SETTLE_S at 1 kHz) are not ticks
    sensor = SlowingSensor(world, after=settle + 2 * PERIOD_CHECK_SAMPLES)
    res = run_trial(sensor, arm, _long_task(), rate_hz=1000.0, recorder=trial_recorder(tmp_path / "t"))
    assert res.outcome == "aborted" and world.stopped
    assert res.reason == ("the sensor changed its rate mid-trial: its samples are 2 ms apart (500 Hz) after "
                          "sample 400, but the control loop ticks at 1000 Hz (1 ms)")
    assert res.ticks == 3 * PERIOD_CHECK_SAMPLES - 1
    trial = read_trial(tmp_path / "t")  # most of it at the rate it says
    assert trial.outcome == "aborted" and len(trial.t) == res.ticks


class FrozenClockSensor(FakeSensor):
    """A driver that stamps every sample with the same time."""

    def read(self, timeout=0.1):
        sample = super().read(timeout)
        return WrenchSample(1.0, sample.force, sample.torque, sample.seq)


def test_time_stamps_that_do_not_increase_abort_the_trial_naming_the_field():
    world, _, arm = fake_rig(start_pose=START, silent_after=1000)   # a loop that sees no time pass ends
    res = run_trial(FrozenClockSensor(world), arm, _long_task())
    assert res.outcome == "aborted" and world.stopped
    assert res.reason == ("the sensor's time stamps do not increase over 20 samples "
                          "(WrenchSample.t must be seconds on the driver's clock)")


def _declare_sensor(monkeypatch, name):
    """Add a sensor driver entry point as an installed plug-in would."""
    real = registry.entry_points
    extra = EntryPoint(name, "fake_world:FakeSensor", registry.SENSOR_GROUP)
    monkeypatch.setattr(registry, "entry_points",
                        lambda group: [*real(group=group), *([extra] if group == registry.SENSOR_GROUP else [])])


def test_run_with_a_plug_in_sensor_asks_for_its_rate(monkeypatch, capsys, tmp_path):
    _declare_sensor(monkeypatch, "my-sensor")
    assert main(["run", "--driver", "my-sensor", "--arm", "sim", "--record", str(tmp_path / "rec")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "--driver my-sensor: give the sensor's sample rate with --rate HZ" in err
    assert not (tmp_path / "rec").exists()


@pytest.mark.parametrize("driver, options, rate", [
    ("sim", {}, 200.0), ("jr3-udp", {}, 1000.0), ("jr3-can", {}, 1000.0),
    ("jr3-can", {"period_us": 2000}, 500.0),      # the node streams at the period the driver asks for
    ("jr3-can", {"period_us": 0}, 1000.0),        # refused by the driver itself, not turned into a rate
])
def test_the_default_rate_is_the_drivers_own(driver, options, rate):
    assert default_rate_hz(driver, options) == rate


class StallingSensor(FakeSensor):
    """A stream whose reader fell behind once for 9 s (the loop stalled, the queue overflowed):
    the next sample is stamped 9 s after the one before, at the right rate either side."""

    def read(self, timeout=0.1):
        sample = super().read(timeout)
        k = self.reads - 1
        t = k * 0.001 + (9.0 if k > 100 else 0.0)
        return WrenchSample(t, sample.force, sample.torque, sample.seq)


def test_samples_further_apart_than_the_read_timeout_fail_the_trial_naming_the_gap(tmp_path):
    """Such a trial was recorded as a success with a 9 s hole in its clock, the skills' set-points
    jumped ahead by it."""
    world, _, arm = fake_rig(start_pose=START, period_s=0.001)
    res = run_trial(StallingSensor(world), arm, _long_task(), rate_hz=1000.0,
                    recorder=trial_recorder(tmp_path / "t"))
    assert res.outcome == "failure" and world.stopped
    assert res.reason.startswith("sensor timeout: samples ") and "are 9 s apart, more than the read timeout (0.1 s)" in res.reason
    assert read_trial(tmp_path / "t").outcome == "failure"
