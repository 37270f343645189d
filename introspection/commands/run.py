"""`introspect run`: one snap-assembly run with live introspection, on the simulated world or a
real force-torque sensor.

    introspect run --driver sim [--anomaly wedged] [--library LIB] [--realtime] [--record DIR] [--json OUT]
                   [--mcap] [--live PORT]                # trial.mcap in the recording, Foxglove live view
    introspect run --driver jr3-can --emulate ...       # JR3 CAN emulator streaming the simulated world
    introspect run --driver jr3-can --emulate --arm ur-rtde --emulate ...   # and the arm over RTDE
    introspect run --driver jr3-udp --option host=192.168.1.10 --arm my-arm ...

With `--driver sim` the sensor and arm share one simulated world in lockstep (as fast as possible,
or paced at `--rate` with `--realtime`). With any other sensor driver (jr3-can, jr3-udp or a
plug-in, see `drivers.registry`) the sensor's stream paces the loop and an arm driver is named
with `--arm`; for jr3-can and jr3-udp, `--emulate` instead starts the protocol emulator fed by
the simulated world at 1 kHz and drives that world's arm (directly, or with
`--arm ur-rtde --emulate` through the ur-rtde driver and the RTDE robot emulator). `--library` adds the
learned introspector (its anomalies start the recoveries); the physical guard of the task runs
unless `--no-guard`. Application code: it may use every robot package.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from atomic_io import write_text
from drivers import DriverError, arm_names, open_arm, open_sensor, sensor_names
from fsm import FixedRate, IntrospectionPlugin, SnapAssembly, TrialInterrupted, run_trial, write_diagram
from fsm.chart import DIAGRAM_SUFFIXES
from introspection.commands.emulate_option import add_emulate_option
from introspection.commands.output_paths import check_file, check_trial_folder
from introspection.commands.sensor import parse_option
from introspection.commands.sim_trials import (EMULATED_ARMS, EMULATED_DRIVERS, EMULATED_RATE_HZ, check_arm_options,
                                               default_rate_hz, open_emulated, world_truth)
from introspection.commands.telemetry_options import add_telemetry_options, open_telemetry, with_telemetry
from introspection.commands.whole_number import seed
from introspection.datasets import trial_recorder
from introspection.telemetry import TelemetryError
from sim_drivers.scenario import ANOMALY_KINDS, Scenario

USER_ERRORS = (DriverError, FileExistsError, ImportError, TelemetryError)
DEFAULT_SEED = 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--driver", required=True, help=f"sensor driver ({', '.join(sensor_names())})")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                        help="sensor driver option, repeatable (e.g. channel=can0, host=192.168.1.1)")
    parser.add_argument("--arm", help=f"arm driver, for every --driver but sim ({', '.join(arm_names())})")
    parser.add_argument("--arm-option", action="append", default=[], metavar="KEY=VALUE",
                        help="arm driver option, repeatable")
    add_emulate_option(parser, "jr3-can / jr3-udp: stream the simulated world through the protocol emulator")
    parser.add_argument("--anomaly", default="none", choices=("none",) + ANOMALY_KINDS,
                        help="simulated world (--driver sim, or --emulate): the anomaly to inject")
    parser.add_argument("--seed", type=seed,
                        help=f"simulated world (--driver sim, or --emulate): seed (default {DEFAULT_SEED})")
    parser.add_argument("--rate", type=float, help="control rate [Hz], the sensor's sample rate (sim: 200; "
                                                   "jr3 drivers: 1000; other drivers: required)")
    parser.add_argument("--library", type=Path, help="skill library folder: live introspection")
    parser.add_argument("--consecutive", type=int,
                        help="anomalous verdicts in a row before the introspector raises an anomaly "
                             "(default: the library's, which its false-alarm rate was calibrated for)")
    parser.add_argument("--no-guard", action="store_true", help="the task's physical guard raises no anomalies")
    parser.add_argument("--unwatched-retries", action="store_true",
                        help="the introspector raises no anomaly in a skill run again after a recovery")
    parser.add_argument("--realtime", action="store_true",
                        help="sim: pace the loop at --rate on the wall clock (a sensor stream paces itself)")
    parser.add_argument("--record", type=Path, help="record the trial into this (new) folder")
    parser.add_argument("--json", type=Path, help="write the run's summary as JSON")
    parser.add_argument("--diagram", type=Path, help=f"write the task chart ({', '.join(DIAGRAM_SUFFIXES)})")
    parser.add_argument("--max-seconds", type=float, default=60.0, help="fail the trial after this long")
    add_telemetry_options(parser, "with --record: also write DIR/trial.mcap (wrench, pose, skill, "
                                  "verdicts, events) for Foxglove")


def simulate_command(driver: str, rate_hz: float, arm: str) -> str | None:
    """The `introspect simulate` command line that records nominal trials through this run's
    path, or None where the simulated world cannot (a sensor or arm driver without an emulator,
    an emulated sensor at another rate than its stream's)."""
    if driver == "sim" and arm == "sim":
        return f"introspect simulate --rate {rate_hz:g} --trials 20 --out trials/"
    if driver not in EMULATED_DRIVERS or rate_hz != EMULATED_RATE_HZ or arm not in ("sim",) + EMULATED_ARMS:
        return None
    through_arm = "" if arm == "sim" else f" --arm {arm} --emulate"
    return f"introspect simulate --driver {driver} --emulate{through_arm} --rate {rate_hz:g} --trials 20 --out trials/"


def check_path(library, driver: str, rate_hz: float, folder: Path, arm: str = "sim") -> None:
    """Refuse, before the arm moves, a library trained through another signal path: the models
    learn the path (rate, sensor driver, its quantisation and timing, the arm's driver and its
    latency) as well as the task."""
    trained = library.conditions
    drivers = [d for d in trained.get("drivers", []) if d != "unknown"]
    arms = [a for a in trained.get("arms", []) if a != "unknown"]
    simulate = simulate_command(driver, rate_hz, arm)
    how = ("record nominal trials through this path (" + (f"`{simulate}` or " if simulate else "")
           + "this `introspect run` without --library, with --record DIR, once per trial on the robot) "
           "and train on them")
    differences = []   # every one named, so that one new recording covers them all
    if abs(float(trained.get("rate_hz", library.rate_hz)) - rate_hz) > 1e-9 * rate_hz:
        differences.append(f"was trained at {library.rate_hz:g} Hz, this run ticks at {rate_hz:g} Hz")
    if drivers and driver not in drivers:
        differences.append(f"was trained on recordings through {', '.join(drivers)}, this run reads "
                           f"--driver {driver}")
    if arms and arm not in arms:
        differences.append(f"was trained on recordings with the arm through {', '.join(arms)}, this "
                           f"run's arm is {arm}")
    if differences:
        raise ValueError(f"--library {folder} {'; it '.join(differences)}: {how}")


def check_skills(library, task_skills, folder: Path) -> None:
    """Refuse, before the arm moves, a library without a model of a skill the task runs: the
    introspector could not watch that skill, and the trial would fail when it starts."""
    missing = [s for s in task_skills if s not in library.skills]
    if missing:
        raise ValueError(f"--library {folder} has no model of {', '.join(missing)}: its skills "
                         f"({', '.join(library.skills)}) do not match this run's task "
                         f"({', '.join(task_skills)}); train one on nominal trials of this task, every "
                         "skill kept (`introspect simulate` at its default --protocol 1, then "
                         "`introspect train` without --skills)")


def load_introspector(folder: Path, consecutive: int | None, rate_hz: float, driver: str, *,
                      task_skills, watch_retries: bool = True, arm: str = "sim") -> IntrospectionPlugin:
    try:
        from introspection import Introspector, SkillLibrary
        from introspection.commands.trial_options import warnings_on_stderr
    except ImportError as exc:
        raise ValueError(f"--library {folder}: this installation has no skill library ({exc})") from exc
    with warnings_on_stderr():
        library = SkillLibrary.load(folder)
    check_path(library, driver, rate_hz, folder, arm)
    check_skills(library, task_skills, folder)
    if consecutive is not None and consecutive < 1:
        raise ValueError(f"--consecutive must be a whole number >= 1, not {consecutive}")
    if consecutive is not None and consecutive != library.consecutive:
        print(f"warning: --consecutive {consecutive} overrides the library's {library.consecutive}, the "
              "operating point its false-alarm rate was calibrated for: that rate no longer holds",
              file=sys.stderr)
    return IntrospectionPlugin(Introspector(library, rate_hz=rate_hz), consecutive=consecutive,
                               watch_retries=watch_retries)


def simulated_seed(args) -> int | None:
    """The simulated world's seed, or None where the run reads no simulated world; refuses the
    options that set that world up (--anomaly, --seed) there, as --realtime is."""
    if args.driver == "sim" or args.emulate:
        return DEFAULT_SEED if args.seed is None else args.seed
    given = ([f"--anomaly {args.anomaly}"] if args.anomaly != "none" else []) + \
            ([f"--seed {args.seed}"] if args.seed is not None else [])
    if given:
        raise ValueError(f"{' and '.join(given)} configure{'s' if len(given) == 1 else ''} the simulated "
                         f"world, which --driver {args.driver} does not read (only --driver sim and "
                         f"--emulate do): drop {' and '.join(option.split()[0] for option in given)}")
    return None


def _open(args, rate_hz: float, world_seed: int | None):
    """(sensor, arm, world or None, emulator or None) for the chosen driver."""
    options = dict(parse_option(t) for t in args.option)
    arm_options = dict(parse_option(t, "--arm-option") for t in args.arm_option)
    scenario = Scenario(anomaly=None if args.anomaly == "none" else args.anomaly)
    if args.driver == "sim":
        if args.emulate or args.emulate_arm or args.arm:
            raise ValueError("--driver sim drives its own simulated arm: drop --emulate and --arm")
        sensor = open_sensor("sim", scenario=scenario, seed=world_seed, rate_hz=rate_hz, **options)
        return sensor, open_arm("sim", world=sensor.world), sensor.world, None
    if args.emulate:
        if args.arm and not args.emulate_arm:
            raise ValueError("--emulate drives the simulated world's arm: drop --arm, or serve that "
                             "arm through a driver with --arm ur-rtde --emulate")
        return open_emulated(args.driver, options, scenario, world_seed, args.arm, arm_options)
    if args.emulate_arm:
        raise ValueError(f"--arm {args.arm} --emulate serves the simulated world's arm: the sensor must "
                         f"read that world too (--driver {args.driver} --emulate --arm {args.arm} --emulate)")
    if not args.arm:
        raise ValueError(f"--driver {args.driver} needs an arm: --arm NAME ({', '.join(arm_names())}) "
                         "or --emulate")
    sensor = open_sensor(args.driver, **options)
    try:
        return sensor, open_arm(args.arm, **arm_options), None, None
    except BaseException:   # an arm that cannot be reached: the sensor's bus or socket is let go
        sensor.close()
        raise


def check_outputs(args) -> None:
    """Refuse, before the arm moves, a --record, --json or --diagram that cannot be written."""
    if args.record is not None:
        check_trial_folder(args.record, "--record")
    if args.json is not None:
        check_file(args.json, "--json")
    if args.diagram is not None:
        check_file(args.diagram, "--diagram")
        if args.diagram.suffix.lower() not in DIAGRAM_SUFFIXES:
            raise ValueError(f"--diagram {args.diagram}: unknown diagram type {args.diagram.suffix!r} "
                             f"(use {', '.join(DIAGRAM_SUFFIXES)})")


def _write_json(path: Path, obj) -> None:
    write_text(path, json.dumps(obj, indent=1, default=_plain) + "\n", mkdir=True)


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def tick_line(result) -> str:
    """The run's counts, with the tick times' percentiles where any tick ran."""
    ticks = (f"tick p50 {result.tick_percentile_us(50):.0f} us p99 {result.tick_percentile_us(99):.0f} us"
             if result.ticks else "no tick timed")
    return (f"anomalies {result.anomalies}, recoveries {result.recoveries}, {result.ticks} ticks in "
            f"{result.duration_s:.2f} s, {ticks}, overruns {result.overruns}")


def run(args) -> int:
    if args.driver not in sensor_names():
        raise ValueError(f"--driver {args.driver}: unknown sensor driver; known: {', '.join(sensor_names())}")
    check_arm_options(args.arm, args.arm_option)
    sensor_options = dict(parse_option(t) for t in args.option)
    rate_hz = default_rate_hz(args.driver, sensor_options) if args.rate is None else args.rate
    if not rate_hz > 0 or not args.max_seconds > 0:
        raise ValueError(f"--rate and --max-seconds must be > 0, got {rate_hz} and {args.max_seconds}")
    if args.realtime and args.driver != "sim":
        # a timer on top of a stream lets samples queue up behind it: stale wrenches, unstable control
        raise ValueError(f"--realtime paces the simulated world; --driver {args.driver} streams at "
                         "its own rate, which paces the loop already")
    if args.emulate and args.driver != "sim" and rate_hz != EMULATED_RATE_HZ:
        # before the library's check, whose advice to record through this path would be refused
        given = f"--rate {rate_hz:g}" if args.rate is not None else f"{rate_hz:g} Hz from --option period_us"
        raise ValueError(f"--emulate streams at 1 kHz: the run's rate must be 1000 Hz, got {given}")
    world_seed = simulated_seed(args)
    check_outputs(args)
    kit = SnapAssembly(detect=not args.no_guard)
    if args.diagram:
        write_diagram(kit.task, args.diagram)
    plugins = [kit.guard]
    arm_name = args.arm or "sim"
    if not args.library:
        given = [o for o, on in (("--consecutive", args.consecutive is not None),
                                 ("--unwatched-retries", args.unwatched_retries)) if on]
        if given:
            raise ValueError(f"{' and '.join(given)} configure{'s' if len(given) == 1 else ''} the live "
                             "introspection: give --library LIB, or drop "
                             f"{'it' if len(given) == 1 else 'them'}")
    if args.library:
        plugins.append(load_introspector(args.library, args.consecutive, rate_hz, args.driver,
                                         task_skills=kit.task.skill_names,
                                         watch_retries=not args.unwatched_retries, arm=arm_name))
    if args.mcap and not args.record:
        raise ValueError("--mcap writes into the recording: give --record DIR")
    introspection, telemetry = (plugins[-1] if args.library else None), None
    sensor, arm, world, emulator = _open(args, rate_hz, world_seed)
    # a lockstep world's clock is the trial's; an emulated world ran ahead before the trial began
    truth = world_truth(world, rate_hz) if world is not None and emulator is None else None
    interrupted = None
    try:
        telemetry = open_telemetry(args)
        plugins, probe = with_telemetry(telemetry, plugins, introspection, args.record, args.mcap)
        try:
            result = run_trial(sensor, arm, kit.task, plugins=plugins, recoveries=kit.recoveries,
                               controller=kit.controller(rate_hz), rate_hz=rate_hz,
                               scheduler=FixedRate(rate_hz) if args.realtime else None,
                               recorder=trial_recorder(args.record), max_duration_s=args.max_seconds,
                               read_timeout=0.5, ground_truth=truth,
                               meta={"source": "introspect run", "driver": args.driver, "arm": arm_name,
                                     "arm_options": dict(parse_option(t, "--arm-option") for t in args.arm_option),
                                     "seed": world_seed, "library": str(args.library or "")})
        except TrialInterrupted as exc:   # ended aborted: its summary is written and printed all the same
            result, interrupted = exc.result, exc
    finally:   # each is closed even when one before it raises (a driver whose wire has failed)
        close_errors = _close_all([("sensor", sensor.close), ("arm", arm.close),
                                   ("emulator", emulator.stop if emulator is not None else None),
                                   ("telemetry", telemetry.close if telemetry is not None else None)])
    summary = result.summary()
    if world is not None:
        summary["world"] = world.ground_truth() if truth is None else truth(result.t0)
    if args.json:
        _write_json(args.json, summary)
    skills = " ".join(name for name, _, _ in result.skills)
    print(f"{result.outcome}: {skills}" + (f" ({result.reason})" if result.reason else ""))
    print(tick_line(result))
    if probe is not None and probe.info and probe.info["mcap"]:
        print(f"mcap: {probe.info['mcap']} ({probe.info['messages']} messages)")
    for line in close_errors:
        print(f"warning: {line}", file=sys.stderr)
    if interrupted is not None:
        raise interrupted
    return 0 if result.outcome == "success" else 1


def _close_all(closers) -> list[str]:
    """Call every (what, close) in turn, also after one raised; what each error was, one line each."""
    errors = []
    for what, close in closers:
        if close is None:
            continue
        try:
            close()
        except Exception as exc:
            errors.append(f"closing the {what} failed: {type(exc).__name__}: {exc}")
    return errors
