"""The `introspect` command line.

Each subcommand lives in its own module with `add_arguments(parser)` and `run(args) -> int`; only
the module of the command being run is imported, so `introspect --help` stays fast and the robot
packages are loaded only by the commands that drive a robot. A module may name extra exception
types that count as user errors in `USER_ERRORS`; those, `ValueError` and `OSError` become one line
on stderr and exit status 2. Ctrl-C ends a command with one line and status 130; SIGTERM (a service
manager stopping it, `timeout`, `kill`) is handled as Ctrl-C is, so that a running trial stops the
arm and keeps its recording and summary, and ends it with status 143. A command whose output's
reader went away (`| head`) ends quietly with status 141, its files written.
"""
from __future__ import annotations

import argparse
import importlib
import os
import select
import signal
import sys
import threading
from contextlib import contextmanager

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("introspection.commands.demo",
             "the whole system on the simulated snap assembly: record, train, run with live introspection and recovery"),
    "synthetic": ("introspection.commands.synthetic",
                  "fit the sticky HDP VAR(r) HMM to synthetic switching data and print what it learned"),
    "sensor": ("introspection.commands.sensor",
               "stream a force-torque sensor's readings to the terminal (rate, wrench, drops) for a bench check"),
    "arm": ("introspection.commands.arm",
            "connect to an arm (ur-rtde): print its mode, pose and package rate, jog a few millimetres"),
    "simulate": ("introspection.commands.simulate",
                 "record snap-assembly trials by running the executor on the simulated world"),
    "run": ("introspection.commands.run",
            "run the snap assembly once with live introspection (the simulated world, or any sensor and arm driver)"),
    "train": ("introspection.commands.train",
              "train a skill library (one model per skill) on nominal trials, and anomaly kinds on labelled ones"),
    "label": ("introspection.commands.label",
              "label a recorded trial's anomaly: its kind and onset, for training anomaly kinds"),
    "evaluate": ("introspection.commands.evaluate",
                 "skill identification, decision times and anomaly ROC of a trained library on trials"),
    "crossval": ("introspection.commands.crossval",
                 "the paper's Table I and ROC by outer k-fold cross-validation over configurations"),
    "import": ("introspection.commands.import_bags",
               "ROS bags (ROS 1, ROS 2 SQLite or MCAP) to trials in the project's format"),
}


def _top_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="introspect",
        description="Robot introspection in contact tasks with sticky HDP VAR(r) HMMs.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: raised in the main thread where Ctrl-C's KeyboardInterrupt would be."""

    def __init__(self):
        super().__init__("SIGTERM")


def _raise_terminated(signum, frame):
    raise Terminated()


@contextmanager
def sigterm_as_interrupt():
    """Within: SIGTERM raises Terminated (the main thread only can set a handler)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    top = _top_parser()
    name = next((a for a in argv if not a.startswith("-")), None)
    if name not in COMMANDS:
        if name is not None:
            top.error(f"unknown command {name!r} (choose from {', '.join(COMMANDS)})")
        top.print_help()
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    try:   # a Ctrl-C while the command's libraries load is one line too
        with sigterm_as_interrupt():
            return _run(name, argv)
    except KeyboardInterrupt as exc:
        if _by_sigterm(exc):
            print(f"introspect {name}: terminated (SIGTERM)", file=sys.stderr)
            return 143
        print(f"introspect {name}: interrupted", file=sys.stderr)
        return 130


def _by_sigterm(exc: BaseException | None) -> bool:
    """Whether Terminated raised `exc` or what it was raised from (a trial ended aborted re-raises
    the interrupt as fsm's TrialInterrupted)."""
    while exc is not None:
        if isinstance(exc, Terminated):
            return True
        exc = exc.__cause__ or exc.__context__
    return False


def _run(name: str, argv: list[str]) -> int:
    module = importlib.import_module(COMMANDS[name][0])
    parser = argparse.ArgumentParser(prog=f"introspect {name}", description=COMMANDS[name][1])
    module.add_arguments(parser)
    args = parser.parse_args(argv[argv.index(name) + 1:])
    user_errors = (ValueError, OSError) + tuple(getattr(module, "USER_ERRORS", ()))
    try:
        return int(module.run(args) or 0)
    except user_errors as exc:
        if isinstance(exc, BrokenPipeError) and _reader_gone(sys.stdout):
            return _quiet_stdout()
        print(f"introspect {name}: error: {exc}", file=sys.stderr)
        return 2


def _reader_gone(stream) -> bool:
    """Whether `stream` is a pipe whose reader has closed it (`introspect run ... | head`)."""
    try:
        poll = select.poll()
        poll.register(stream.fileno(), select.POLLOUT)
        return any(events & select.POLLERR for _, events in poll.poll(0))
    except (AttributeError, OSError, ValueError):
        return False


def _quiet_stdout() -> int:
    """What a command does when its reader went away: nothing more to say, and no error at exit
    from flushing what is left (the command's files are written); 128 + SIGPIPE, as a shell
    tool killed by it."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    return 128 + signal.SIGPIPE


if __name__ == "__main__":
    sys.exit(main())
