"""Running the snap-assembly executor on the simulated world: shared by `simulate`, `run` and the
demo. Application code: it joins the robot packages (fsm, sim_drivers) and the trial format."""
from __future__ import annotations

import itertools
from pathlib import Path

from drivers import open_arm, open_sensor
from fsm import FixedRate, Plugin, SnapAssembly, run_trial
from introspection.datasets import trial_recorder
from sim_drivers.backends import SimArm, open_sim
from sim_drivers.scenario import ANOMALY_KINDS, RECOVERABLE, Scenario
from sim_drivers.world import World

CHOICES = ("none", "mixed") + ANOMALY_KINDS
EMULATED_DRIVERS = ("jr3-can", "jr3-udp")
EMULATED_RATE_HZ = 1000.0   # the emulators stream one sample per millisecond of the world


def default_rate_hz(driver: str, options: dict | None = None) -> float:
    """The control rate when none is given: the lockstep world's 200 Hz with `sim`, the JR3
    drivers' 1 kHz (their emulators stream at it; --emulate needs it), or jr3-can's own
    `period_us` option where the driver's options (`options`) set it. The loop ticks once per
    sample, and the sensor interface does not tell its rate: another driver's must be given."""
    if driver == "sim":
        return 200.0
    period_us = (options or {}).get("period_us")
    if driver == "jr3-can" and isinstance(period_us, (int, float)) and not isinstance(period_us, bool) \
            and period_us > 0:
        return 1e6 / period_us
    if driver in EMULATED_DRIVERS:
        return EMULATED_RATE_HZ
    raise ValueError(f"--driver {driver}: give the sensor's sample rate with --rate HZ (the control loop "
                     f"ticks once per sample; the rate is known for sim, {', '.join(EMULATED_DRIVERS)} only)")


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

    anomaly_kinds = ()

    def __init__(self, world):
        self.world, self.start = world, None

    def on_tick(self, obs):
        if self.start is None:
            self.start = self.world.t
        return None


def start_emulator(driver: str, options: dict, world, before_step=None):
    """Start the protocol emulator of `driver` streaming `world` (one physics period per sample);
    fills in `options` the sensor driver needs to reach it. before_step: called before each step
    in the emulator's thread (the robot emulator's program, in the world's time)."""
    def source(t):
        if before_step is not None:
            before_step()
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


EMULATED_ARMS = ("ur-rtde",)
EMULATED_ARM_TIMEOUT_S = 0.5  # as the sensor's read timeout: a busy machine may stall a thread
ROBOT_PERIOD_S = 0.002        # the emulated robot controller's period
# The program on a real robot holds once the command counter is 3 periods (6 ms) old. A busy
# shared machine stalls this Python loop for longer tens of times in a trial (measured: 11 to 36
# holds a trial, one trial in three failed); the emulated robot allows 50 ms, so that a run
# times the loop rather than the machine's load. A real host must keep its period.
EMULATED_HOLD_PERIODS = 25


class Emulators(list):
    """The emulators of one run, stopped together (the last started first)."""

    def stop(self) -> None:
        for emulator in reversed(self):
            emulator.stop()


def check_arm_options(arm: str | None, arm_options) -> None:
    """Refuse --arm-option without --arm: the world's arm would be driven directly, the options
    dropped without a word."""
    if arm is None and arm_options:
        raise ValueError(f"--arm-option {arm_options[0]} configures an arm driver: give --arm NAME too, "
                         "or drop it")


def check_emulated_address(options: dict, what: str) -> None:
    """Refuse a host or port the RTDE emulator would not serve on (it picks a free loopback port
    and fills both in): a user's port=N would otherwise be dropped without a word."""
    if options.get("host", "127.0.0.1") != "127.0.0.1":
        raise ValueError(f"{what} serves on 127.0.0.1, not host={options['host']!r}")
    if "port" in options:
        raise ValueError(f"{what} serves on a free port of its own, not port={options['port']!r}: drop it")


def start_arm_emulator(arm: str, options: dict, world):
    """Start the robot emulator of arm driver `arm` serving `world`'s arm; fills in `options`
    the arm driver needs to reach it. Its program runs in the world's time: the caller calls
    `program_period()` every `program_steps(emulator)` world steps."""
    if arm != "ur-rtde":
        raise ValueError(f"--arm {arm} --emulate: an emulator exists for {', '.join(EMULATED_ARMS)} only")
    from sim_drivers.rtde_emulator import RtdeRobot
    check_emulated_address(options, "--arm ur-rtde --emulate")
    # the program commands the world from the sensor emulator's thread: compile (or load) those
    # kernels here, in time
    world.command_pose(world.pose.copy())
    world.stop()
    robot = RtdeRobot(SimArm(world), external_program=True, period=ROBOT_PERIOD_S,
                      hold_periods=EMULATED_HOLD_PERIODS).start()
    options.update(host="127.0.0.1", port=robot.address[1])
    options.setdefault("timeout", EMULATED_ARM_TIMEOUT_S)
    return robot


def every(steps: int, fn):
    """A callable that calls `fn` on its first call and every `steps` calls after."""
    count = itertools.count()
    return lambda: fn() if next(count) % steps == 0 else None


def open_emulated(driver: str, options: dict, scenario: Scenario, seed: int, arm: str | None = None,
                  arm_options: dict | None = None):
    """(sensor, arm, world, emulators): the simulated world streamed through `driver`'s protocol
    emulator at 1 kHz; its arm driven directly, or with `arm` ("ur-rtde") through that driver
    and its robot emulator, whose program runs every 2 ms of the world's time (the e-Series
    controller's period)."""
    world = World(scenario, seed=seed, rate_hz=EMULATED_RATE_HZ)
    emulators = Emulators()
    try:
        program = None
        if arm is not None:
            arm_options = dict(arm_options or {})
            robot = start_arm_emulator(arm, arm_options, world)
            emulators.append(robot)
            program = every(round(EMULATED_RATE_HZ * ROBOT_PERIOD_S), robot.program_period)
        emulators.insert(0, start_emulator(driver, options, world, program))
        sensor = open_sensor(driver, **options)
        if arm is None:
            return sensor, SimArm(world), world, emulators
        try:
            return sensor, open_arm(arm, **arm_options), world, emulators
        except BaseException:
            sensor.close()
            raise
    except BaseException:
        emulators.stop()
        raise


def run_sim_trial(kind, seed: int, rate_hz: float = 200.0, out: Path | None = None, plugins=(),
                  detect: bool = True, realtime: bool = False, max_duration_s: float = 60.0,
                  meta: dict | None = None, onset_s: float | None = None, protocol: int = 1,
                  driver: str = "sim", driver_options: dict | None = None, arm: str | None = None,
                  arm_options: dict | None = None, task_options: dict | None = None):
    """One snap-assembly trial on a fresh simulated world; returns (TrialResult, ground truth).
    onset_s: when the anomaly is armed (a collision: when it strikes); the world's default if None.
    protocol: 1, or 2 for HIRO's second 2012 protocol (task and start pose, `fsm.snap`).
    driver: "sim" (lockstep with the world at `rate_hz`) or a sensor driver whose protocol
    emulator streams the world (at 1 kHz, which paces the loop), so that a recording sees the
    signal path the robot will; arm: None (the world's arm driven directly) or an arm driver whose
    robot emulator serves the world's arm ("ur-rtde"); task_options: further `SnapAssembly`
    arguments (e.g. insert_compliance)."""
    kit = SnapAssembly(detect=detect, protocol=protocol, **(task_options or {}))
    scenario = Scenario(anomaly=kind, onset_s=onset_s, protocol=protocol)
    emulator, clock = None, None
    if driver == "sim":
        if arm is not None:
            raise ValueError(f"--arm {arm}: the lockstep simulated world (--driver sim) drives its own "
                             "arm; choose an emulated sensor driver")
        sensor, robot, world = open_sim(scenario, seed=seed, rate_hz=rate_hz)
        truth = world_truth(world, rate_hz)
    else:
        if rate_hz != EMULATED_RATE_HZ:
            raise ValueError(f"--driver {driver} streams at {EMULATED_RATE_HZ:g} Hz: --rate must be "
                             f"{EMULATED_RATE_HZ:g}, got {rate_hz:g}")
        if realtime:
            raise ValueError(f"--driver {driver}: the emulator's stream paces the loop already")
        sensor, robot, world, emulator = open_emulated(driver, dict(driver_options or {}), scenario, seed,
                                                         arm, arm_options)
        clock = WorldClock(world)
        truth = world_truth(world, rate_hz, start=lambda: clock.start)
    try:
        result = run_trial(sensor, robot, kit.task, plugins=[kit.guard, *plugins, *([clock] if clock else [])],
                           recoveries=kit.recoveries, controller=kit.controller(rate_hz),
                           scheduler=FixedRate(rate_hz) if realtime else None, rate_hz=rate_hz,
                           recorder=trial_recorder(out), max_duration_s=max_duration_s,
                           read_timeout=0.5 if emulator else 0.1,
                           meta={"seed": seed, "source": "introspect simulate", "driver": driver,
                                 "arm": arm or "sim", "arm_options": dict(arm_options or {}), **(meta or {})},
                           anomaly=None if kind is None else (kind, None), ground_truth=truth)
    finally:
        sensor.close()
        robot.close()
        if emulator is not None:
            emulator.stop()
    return result, truth(result.t0)
