"""Running the snap-assembly executor on the simulated world: shared by `simulate`, `run` and the
demo. Application code: it joins the robot packages (fsm, sim_drivers) and the trial format."""
from __future__ import annotations

from pathlib import Path

from fsm import FixedRate, SnapAssembly, run_trial
from sim_drivers.backends import open_sim
from sim_drivers.scenario import ANOMALY_KINDS, RECOVERABLE, Scenario

CHOICES = ("none", "mixed") + ANOMALY_KINDS


def trial_kinds(anomaly: str, n: int) -> list:
    """The anomaly kind of each of `n` trials: all nominal, all one kind, or "mixed": nominal and
    the five kinds in turn."""
    if anomaly not in CHOICES:
        raise ValueError(f"--anomaly {anomaly!r}: choose from {', '.join(CHOICES)}")
    if anomaly == "mixed":
        cycle = (None,) + ANOMALY_KINDS
        return [cycle[i % len(cycle)] for i in range(n)]
    return [None if anomaly == "none" else anomaly] * n


def world_truth(world, rate_hz: float):
    """A ground_truth callable for run_trial: the world's record, onset on the trial's clock."""
    def truth(t0: float) -> dict:
        info = world.ground_truth()
        kind, onset = info["anomaly"], info["onset_s"]
        info["recoverable"] = kind is None or kind in RECOVERABLE
        info["anomaly"] = None if kind is None else (kind, None if onset is None else onset - t0)
        return info
    return truth


def run_sim_trial(kind, seed: int, rate_hz: float = 200.0, out: Path | None = None, plugins=(),
                  detect: bool = True, realtime: bool = False, max_duration_s: float = 60.0,
                  meta: dict | None = None, onset_s: float | None = None, protocol: int = 1):
    """One snap-assembly trial on a fresh simulated world; returns (TrialResult, ground truth).
    onset_s: when the anomaly is armed (a collision: when it strikes); the world's default if None.
    protocol: 1, or 2 for HIRO's second 2012 protocol (task and start pose, `fsm.snap`)."""
    kit = SnapAssembly(detect=detect, protocol=protocol)
    scenario = Scenario(anomaly=kind, onset_s=onset_s, protocol=protocol)
    sensor, arm, world = open_sim(scenario, seed=seed, rate_hz=rate_hz)
    truth = world_truth(world, rate_hz)
    try:
        result = run_trial(sensor, arm, kit.task, plugins=[kit.guard, *plugins],
                           recoveries=kit.recoveries, controller=kit.controller(rate_hz),
                           scheduler=FixedRate(rate_hz) if realtime else None, rate_hz=rate_hz,
                           recorder_path=out, max_duration_s=max_duration_s,
                           meta={"seed": seed, "source": "introspect simulate", **(meta or {})},
                           anomaly=None if kind is None else (kind, None), ground_truth=truth)
    finally:
        sensor.close()
        arm.close()
    return result, truth(result.t0)
