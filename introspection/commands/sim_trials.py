"""Running the snap-assembly executor on the simulated world: shared by `simulate`, `run` and the
demo. Application code: it joins the robot packages (fsm, sim_drivers) and the trial format."""
from __future__ import annotations

from pathlib import Path

from drivers import open_sensor
from fsm import FixedRate, Plugin, SnapAssembly, run_trial
from introspection.datasets import trial_recorder
from sim_drivers.backends import SimArm, open_sim
from sim_drivers.scenario import ANOMALY_KINDS, RECOVERABLE, Scenario
from sim_drivers.world import World

CHOICES = ("none", "mixed") + ANOMALY_KINDS
EMULATED_DRIVERS = ("jr3-can", "jr3-udp")
EMULATED_RATE_HZ = 1000.0   # the emulators stream one sample per millisecond of the world


def trial_kinds(anomaly: str, n: int) -> list:
    """The anomaly kind of each of `n` trials: all nominal, all one kind, or "mixed": nominal and
    the five kinds in turn."""
    if anomaly not in CHOICES:
        raise ValueError(f"--anomaly {anomaly!r}: choose from {', '.join(CHOICES)}")
    if anomaly == "mixed":
        cycle = (None,) + ANOMALY_KINDS
        return [cycle[i % len(cycle)] for i in range(n)]
    return [None if anomaly == "none" else anomaly] * n


def world_truth(world, rate_hz: float, start=None):
    """A ground_truth callable for run_trial: the world's record, onset on the trial's clock.
    start: a callable giving the world's time at the trial's first tick (a world streamed by an
    emulator runs on its own clock); by default the world's clock is the trial's (lockstep)."""
    def truth(t0: float) -> dict:
        info = world.ground_truth()
        kind, onset = info["anomaly"], info["onset_s"]
        origin = t0 if start is None else start()
        info["recoverable"] = kind is None or kind in RECOVERABLE
        info["anomaly"] = None if kind is None else (kind, None if onset is None else onset - origin)
        return info
    return truth


class WorldClock(Plugin):
    """Notes the emulated world's time at the trial's first tick, to put its ground truth on the
    trial's clock."""

    def __init__(self, world):
        self.world, self.start = world, None

    def on_tick(self, obs):
        if self.start is None:
            self.start = self.world.t
        return None


def start_emulator(driver: str, options: dict, world):
    """Start the protocol emulator of `driver` streaming `world` (one physics period per sample);
    fills in `options` the sensor driver needs to reach it."""
    def source(t):
        _, wrench, _ = world.step()
        return wrench[:3], wrench[3:]

    source(0.0)  # the first step compiles the physics: not in the emulator's thread, in time
    if driver == "jr3-can":
        from sim_drivers.jr3_can_node import Jr3CanNode
        options.setdefault("interface", "virtual")
        options.setdefault("channel", f"introspect-{id(world):x}")
        return Jr3CanNode(source, interface=options["interface"], channel=options["channel"],
                          node_id=options.get("node_id", 1)).start()
    if driver == "jr3-udp":
        from sim_drivers.rdt_server import RdtServer
        server = RdtServer(source, counts_per_force=options.get("counts_per_force", 1e6),
                           counts_per_torque=options.get("counts_per_torque", 1e6)).start()
        options.update(host="127.0.0.1", port=server.address[1])
        return server
    raise ValueError(f"--emulate works with the drivers {' and '.join(EMULATED_DRIVERS)}, not {driver!r}")


def open_emulated(driver: str, options: dict, scenario: Scenario, seed: int):
    """(sensor, arm, world, emulator): the simulated world streamed through `driver`'s protocol
    emulator at 1 kHz, its arm driven directly."""
    world = World(scenario, seed=seed, rate_hz=EMULATED_RATE_HZ)
    emulator = start_emulator(driver, options, world)
    try:
        return open_sensor(driver, **options), SimArm(world), world, emulator
    except BaseException:
        emulator.stop()
        raise


def run_sim_trial(kind, seed: int, rate_hz: float = 200.0, out: Path | None = None, plugins=(),
                  detect: bool = True, realtime: bool = False, max_duration_s: float = 60.0,
                  meta: dict | None = None, onset_s: float | None = None, protocol: int = 1,
                  driver: str = "sim", driver_options: dict | None = None):
    """One snap-assembly trial on a fresh simulated world; returns (TrialResult, ground truth).
    onset_s: when the anomaly is armed (a collision: when it strikes); the world's default if None.
    protocol: 1, or 2 for HIRO's second 2012 protocol (task and start pose, `fsm.snap`).
    driver: "sim" (lockstep with the world at `rate_hz`) or a sensor driver whose protocol
    emulator streams the world (at 1 kHz, which paces the loop), so that a recording sees the
    signal path the robot will."""
    kit = SnapAssembly(detect=detect, protocol=protocol)
    scenario = Scenario(anomaly=kind, onset_s=onset_s, protocol=protocol)
    emulator, clock = None, None
    if driver == "sim":
        sensor, arm, world = open_sim(scenario, seed=seed, rate_hz=rate_hz)
        truth = world_truth(world, rate_hz)
    else:
        if rate_hz != EMULATED_RATE_HZ:
            raise ValueError(f"--driver {driver} streams at {EMULATED_RATE_HZ:g} Hz: --rate must be "
                             f"{EMULATED_RATE_HZ:g}, got {rate_hz:g}")
        if realtime:
            raise ValueError(f"--driver {driver}: the emulator's stream paces the loop already")
        sensor, arm, world, emulator = open_emulated(driver, dict(driver_options or {}), scenario, seed)
        clock = WorldClock(world)
        truth = world_truth(world, rate_hz, start=lambda: clock.start)
    try:
        result = run_trial(sensor, arm, kit.task, plugins=[kit.guard, *plugins, *([clock] if clock else [])],
                           recoveries=kit.recoveries, controller=kit.controller(rate_hz),
                           scheduler=FixedRate(rate_hz) if realtime else None, rate_hz=rate_hz,
                           recorder=trial_recorder(out), max_duration_s=max_duration_s,
                           read_timeout=0.5 if emulator else 0.1,
                           meta={"seed": seed, "source": "introspect simulate", "driver": driver,
                                 **(meta or {})},
                           anomaly=None if kind is None else (kind, None), ground_truth=truth)
    finally:
        sensor.close()
        arm.close()
        if emulator is not None:
            emulator.stop()
    return result, truth(result.t0)
