"""`--mcap` and `--live PORT` for the commands that run trials (`run`, `demo`): the options, and
wrapping a trial's plugin list with the telemetry probe."""
from __future__ import annotations

import argparse
import socket
from pathlib import Path

from introspection.commands.telemetry_plugin import TelemetryPlugin

MCAP_NAME = "trial.mcap"
USER_ERRORS = (ImportError,)   # a library of the ros extra missing: the message names the extra


def add_telemetry_options(parser: argparse.ArgumentParser, mcap_help: str) -> None:
    parser.add_argument("--mcap", action="store_true", help=mcap_help)
    parser.add_argument("--live", type=int, metavar="PORT",
                        help="serve the wrench, pose, skill, verdicts and events live over the Foxglove "
                             "WebSocket protocol on PORT while the trials run")
    parser.add_argument("--live-host", default="127.0.0.1",
                        help="address the live server listens on (default 127.0.0.1; 0.0.0.0 for all)")


def check_telemetry_options(args) -> None:
    """Fail now (not after minutes of work) when --mcap or --live needs a library not installed."""
    from introspection.telemetry.publisher import require
    if args.mcap or args.live is not None:
        require("mcap", *(("websockets",) if args.live is not None else ()))


def open_telemetry(args):
    """A Telemetry for the options given, or None when neither --mcap nor --live is given."""
    if not args.mcap and args.live is None:
        return None
    from introspection.telemetry import Telemetry
    tel = Telemetry(live_port=args.live, live_host=args.live_host)
    if args.live is not None:
        print(f"live: Foxglove WebSocket on {live_address(args.live_host, tel.port)} "
              "(open the layout docs/foxglove-layout.json)", flush=True)
    return tel


def live_address(host: str, port: int) -> str:
    """The address a viewer connects to: a wildcard host is no address to connect to, so this
    machine's name stands for it."""
    if host in ("0.0.0.0", "::", ""):
        return f"ws://{socket.gethostname()}:{port} (listening on every interface)"
    return f"ws://[{host}]:{port}" if ":" in host else f"ws://{host}:{port}"


def with_telemetry(tel, plugins: list, introspection=None, record: Path | None = None,
                   mcap: bool = False) -> tuple[list, TelemetryPlugin | None]:
    """(plugins for run_trial, the probe or None): every plugin watched, the probe last; the MCAP
    file goes into the trial's recording folder `record` when `mcap` is set."""
    if tel is None:
        return list(plugins), None
    probe = TelemetryPlugin(tel, introspection=introspection,
                            mcap_path=Path(record) / MCAP_NAME if mcap and record is not None else None)
    return [probe.watch(p) for p in plugins] + [probe], probe
