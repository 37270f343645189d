"""The `introspect` command line.

Each subcommand lives in its own module with `add_arguments(parser)` and `run(args) -> int`; only
the module of the command being run is imported, so `introspect --help` stays fast and the robot
packages are loaded only by the commands that drive a robot. A module may name extra exception
types that count as user errors in `USER_ERRORS`; those, `ValueError` and `OSError` become one line
on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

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
        module = importlib.import_module(COMMANDS[name][0])
        parser = argparse.ArgumentParser(prog=f"introspect {name}", description=COMMANDS[name][1])
        module.add_arguments(parser)
        rest = argv[argv.index(name) + 1:]
        args = parser.parse_args(rest)
        user_errors = (ValueError, OSError) + tuple(getattr(module, "USER_ERRORS", ()))
        try:
            return int(module.run(args) or 0)
        except user_errors as exc:
            print(f"introspect {name}: error: {exc}", file=sys.stderr)
            return 2
    except KeyboardInterrupt:
        print(f"introspect {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
