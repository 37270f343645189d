"""`--emulate` of `run` and `simulate`: after `--arm NAME` it asks for the arm's robot emulator,
anywhere else for the sensor's protocol emulator, so that
`--driver jr3-can --emulate --arm ur-rtde --emulate` emulates both ends of the loop."""
from __future__ import annotations

import argparse


class EmulateAction(argparse.Action):
    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=False, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, "emulate_arm" if getattr(namespace, "arm", None) else self.dest, True)


def add_emulate_option(parser: argparse.ArgumentParser, sensor_help: str) -> None:
    parser.add_argument("--emulate", action=EmulateAction,
                        help=f"{sensor_help}; after --arm ur-rtde: serve the simulated world's arm "
                             "through the RTDE robot emulator")
    parser.set_defaults(emulate_arm=False)
