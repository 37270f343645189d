"""`introspect arm`: a bench check of an arm driver: connect, print the robot's mode, the tool pose
and the package rate, and on request jog the tool a few millimetres and back to a hold.

    introspect arm --option host=192.168.1.10 [--seconds 5] [--jog 0,0,2]
    introspect arm --emulate --jog 0,0,-3         # the RTDE emulator on the simulated world's arm
    introspect arm --program [--option register_offset=24] > rtde_register_control.script

`--program` prints the robot-side URScript program of `ur-rtde` for that register offset.
Application code: it may use every robot package.
"""
from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from drivers import DriverError, arm_names, open_arm
from introspection.commands.sensor import parse_option

USER_ERRORS = (DriverError,)

MAX_JOG_MM = 10.0
MAX_SPEED_MM_S = 20.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--arm", default="ur-rtde",
                        help=f"arm driver ({', '.join(bench_arm_names())}); default ur-rtde")
    parser.add_argument("--option", "--arm-option", dest="option", action="append", default=[],
                        metavar="KEY=VALUE", help="driver option, repeatable (e.g. host=192.168.1.10, "
                                                  "register_offset=24, frequency=500)")
    parser.add_argument("--seconds", type=float, default=3.0, help="watch the arm this long [s] (0: until Ctrl-C)")
    parser.add_argument("--jog", metavar="DX,DY,DZ",
                        help=f"move the tool by this much [mm, base frame, at most {MAX_JOG_MM:g} mm] "
                             "after the watch, then hold")
    parser.add_argument("--speed", type=float, default=5.0,
                        help=f"jog speed [mm/s], at most {MAX_SPEED_MM_S:g}; default 5")
    parser.add_argument("--emulate", action="store_true",
                        help="ur-rtde: start the RTDE robot emulator on the simulated world's arm first")
    parser.add_argument("--program", action="store_true",
                        help="ur-rtde: print the robot-side URScript program and exit")


def bench_arm_names() -> list[str]:
    """The arm drivers a bench check can drive: not `sim`, whose arm moves only as its world is
    stepped by a trial (`--emulate` serves it through the RTDE emulator instead)."""
    return [name for name in arm_names() if name != "sim"]


def arm_stats(arm) -> dict:
    """The driver's counters (received, late, ...), where it keeps any: `Arm` does not require them."""
    return getattr(arm, "stats", {})


def parse_jog(text: str) -> np.ndarray:
    try:
        d = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ValueError(f"--jog {text!r}: expected three numbers in mm, e.g. 0,0,2") from None
    if d.shape != (3,) or not np.all(np.isfinite(d)):
        raise ValueError(f"--jog {text!r}: expected three numbers in mm, e.g. 0,0,2")
    if np.linalg.norm(d) > MAX_JOG_MM:
        raise ValueError(f"--jog {text!r}: {np.linalg.norm(d):.1f} mm is more than {MAX_JOG_MM:g} mm")
    return d / 1000.0


def start_emulator(options: dict):
    """The RTDE emulator serving a simulated world's arm (the world advanced by the emulator)."""
    from introspection.commands.sim_trials import check_emulated_address
    from sim_drivers.backends import SimArm
    from sim_drivers.rtde_emulator import RtdeRobot
    from sim_drivers.world import World
    check_emulated_address(options, "--emulate")
    world = World(rate_hz=500.0)
    # compile (or load) the kernels here: in the emulator's thread they would silence it
    world.step()
    world.command_pose(world.pose.copy())
    world.stop()
    robot = RtdeRobot(SimArm(world), step=world.step).start()
    options.update(host="127.0.0.1", port=robot.address[1])
    return robot


def describe(arm) -> str:
    from drivers import rtde_protocol as rtde
    mode = getattr(arm, "robot_mode", None)
    safety = getattr(arm, "safety_status", None)
    runtime = getattr(arm, "runtime_state", None)
    if mode is None:
        return type(arm).__name__
    return (f"robot mode {mode} ({rtde.ROBOT_MODE.get(mode, '?')}), safety {safety} "
            f"({rtde.SAFETY_STATUS.get(safety, '?')}), program {rtde.RUNTIME_STATE.get(runtime, '?')}")


def _line(elapsed: float, rate: float, state, stats: dict) -> str:
    x = " ".join(f"{1000 * v:9.2f}" for v in state.pose[:3])
    r = " ".join(f"{math.degrees(v):8.2f}" for v in state.pose[3:])
    counters = " ".join(f"{k} {stats[k]}" for k in ("received", "late", "counter") if k in stats)
    return f"{elapsed:6.1f} s {rate:7.1f} Hz  xyz [{x}] mm  rpy [{r}] deg  {counters}"


def watch(arm, seconds: float) -> None:
    tty = sys.stdout.isatty()
    refresh = 0.25 if tty else 1.0
    t0 = last = time.monotonic()
    received = arm_stats(arm).get("received", 0)
    while seconds == 0 or time.monotonic() - t0 < seconds:
        time.sleep(min(refresh, max(seconds - (time.monotonic() - t0), 0.0)) if seconds else refresh)
        state, stats, now = arm.state(), arm_stats(arm), time.monotonic()
        rate = (stats.get("received", 0) - received) / max(now - last, 1e-9)
        received, last = stats.get("received", 0), now
        text = _line(now - t0, rate, state, stats)
        print(("\r" + text) if tty else text, end="" if tty else "\n", flush=True)
    if tty:
        print()


def jog(arm, delta: np.ndarray, speed: float, rate_hz: float, settle_s: float = 0.3) -> np.ndarray:
    """Straight-line pose targets from the current pose to pose + delta at `speed` [m/s], then
    the final target held for `settle_s`; returns the pose reached."""
    start = arm.state().pose.copy()
    duration = np.linalg.norm(delta) / speed
    period = 1.0 / rate_hz
    t0 = time.monotonic()
    while True:
        s = min((time.monotonic() - t0) / duration, 1.0) if duration > 0 else 1.0
        target = start.copy()
        target[:3] += s * delta
        arm.state()  # raises on a fault
        arm.command_pose(target)
        if time.monotonic() - t0 > duration + settle_s:
            break
        time.sleep(period)
    reached = arm.state().pose.copy()
    arm.stop()
    return reached


def run(args) -> int:
    options = dict(parse_option(text) for text in args.option)
    if args.program:
        if args.arm != "ur-rtde":
            raise ValueError(f"--program prints the ur-rtde robot program, not one for {args.arm!r}")
        others = sorted(set(options) - {"register_offset"})
        if others:
            raise ValueError(f"--program takes only --option register_offset=N, not {', '.join(others)}")
        from drivers.ur_rtde import robot_program
        print(robot_program(options.get("register_offset", 24)), end="")
        return 0
    if args.seconds < 0:
        raise ValueError(f"--seconds must be >= 0, got {args.seconds}")
    if not 0 < args.speed <= MAX_SPEED_MM_S:
        raise ValueError(f"--speed must be in (0, {MAX_SPEED_MM_S:g}] mm/s, got {args.speed}")
    delta = parse_jog(args.jog) if args.jog else None
    if args.emulate and args.arm != "ur-rtde":
        raise ValueError(f"--emulate starts the RTDE robot emulator: it works with --arm ur-rtde, not {args.arm!r}")
    if args.arm == "sim":
        raise ValueError("--arm sim: the simulated arm moves only inside a trial, as its world is stepped; "
                         "bench-check it through the RTDE robot emulator: introspect arm --emulate")
    emulator = start_emulator(options) if args.emulate else None
    try:
        arm = open_arm(args.arm, **options)
        try:
            print(f"{args.arm}: {describe(arm)}")
            watch(arm, args.seconds)
            if delta is not None:
                before = arm.state().pose.copy()
                reached = jog(arm, delta, args.speed / 1000.0, getattr(arm, "frequency", 125.0))
                moved = 1000 * (reached[:3] - before[:3])
                print(f"jog {' '.join(f'{1000 * v:g}' for v in delta)} mm: moved "
                      f"{' '.join(f'{v:.2f}' for v in moved)} mm, holding")
            print(f"{args.arm}: {describe(arm)}; {arm_stats(arm)}")
        finally:
            arm.close()
    finally:
        if emulator is not None:
            emulator.stop()
    return 0
