"""`introspect sensor`: stream a force-torque sensor to the terminal for a bench check.

Shows the sample rate, the last wrench and the loss counters. `--emulate` starts the matching
protocol emulator (a JR3 CAN node on python-can's virtual bus, or an RDT server on loopback), so
the whole path can be tried without hardware. This is application code: it may use the robot
packages.
"""
from __future__ import annotations

import argparse
import math
import sys
import time

from drivers import DriverError, SensorTimeout, open_sensor, sensor_names

USER_ERRORS = (DriverError,)

EMULATED_CHANNEL = "introspect-emulated"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--driver", required=True,
                        help=f"sensor driver name ({', '.join(n for n in sensor_names() if n != 'sim')})")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                        help="driver option, repeatable (e.g. channel=can0, node_id=1, host=192.168.1.1)")
    parser.add_argument("--seconds", type=float, default=10.0, help="stop after this long (0: until Ctrl-C)")
    parser.add_argument("--timeout", type=float, default=0.5, help="fail if no sample arrives for this long [s]")
    parser.add_argument("--zero", action="store_true", help="tare the sensor once it streams")
    parser.add_argument("--emulate", action="store_true",
                        help="start the driver's protocol emulator (virtual CAN bus or loopback UDP) first")


def parse_option(text: str, flag: str = "--option") -> tuple[str, object]:
    """KEY=VALUE with VALUE read as int, float, true/false/none, else kept as text; `flag` names
    the command-line option it came from in an error."""
    key, sep, value = text.partition("=")
    if not sep or not key.isidentifier():
        raise ValueError(f"{flag} {text!r}: expected KEY=VALUE with KEY a name")
    lowered = value.lower()
    if lowered in ("true", "false"):
        return key, lowered == "true"
    if lowered == "none":
        return key, None
    for kind in (int, float):
        try:
            return key, kind(value)
        except ValueError:
            pass
    return key, value


def bench_signal(t: float):
    """A slowly varying wrench for the emulators: a press of about 20 N with small sways."""
    w = 2 * math.pi * t
    force = (5 * math.sin(0.5 * w), 3 * math.cos(0.3 * w), -20 + 2 * math.sin(w))
    torque = (0.4 * math.sin(0.2 * w), -0.3 * math.cos(0.7 * w), 0.1 * math.sin(1.5 * w))
    return force, torque


def start_emulator(driver: str, options: dict):
    """Start the emulator for `driver`, completing `options` to reach it; returns the emulator."""
    if driver == "jr3-can":
        from sim_drivers.jr3_can_node import Jr3CanNode
        if options.setdefault("interface", "virtual") != "virtual":
            raise ValueError(f"--emulate runs the node on python-can's virtual bus, not interface={options['interface']!r}")
        options.setdefault("channel", EMULATED_CHANNEL)
        return Jr3CanNode(bench_signal, channel=options["channel"], node_id=options.get("node_id", 1)).start()
    if driver == "jr3-udp":
        from sim_drivers.rdt_server import RdtServer
        if options.get("host", "127.0.0.1") != "127.0.0.1":
            raise ValueError(f"--emulate serves on 127.0.0.1, not host={options['host']!r}")
        server = RdtServer(bench_signal, counts_per_force=options.get("counts_per_force", 1e6),
                           counts_per_torque=options.get("counts_per_torque", 1e6)).start()
        options.update(host="127.0.0.1", port=server.address[1])
        return server
    raise ValueError(f"--emulate supports the drivers jr3-can and jr3-udp, not {driver!r}")


def _line(elapsed: float, rate: float, sample, stats: dict) -> str:
    f = " ".join(f"{v:8.3f}" for v in sample.force)
    m = " ".join(f"{v:7.4f}" for v in sample.torque)
    status = f" status 0x{sample.status:08x}" if sample.status else ""
    return (f"{elapsed:6.1f} s {rate:8.1f} Hz  F [{f}] N  M [{m}] N m  received {stats['received']} "
            f"dropped {stats['dropped']} out-of-order {stats['out_of_order']} malformed {stats['malformed']}{status}")


def run(args) -> int:
    if args.seconds < 0 or not args.timeout > 0:
        raise ValueError(f"--seconds must be >= 0 and --timeout > 0, got {args.seconds} and {args.timeout}")
    if args.driver == "sim":
        raise ValueError("--driver sim: the simulated sensor reads its world, which only a trial steps, so "
                         "its rate here would mean nothing; bench-check a sensor path through its protocol "
                         "emulator: introspect sensor --driver jr3-can --emulate (or jr3-udp)")
    options = dict(parse_option(text) for text in args.option)
    emulator = start_emulator(args.driver, options) if args.emulate else None
    tty = sys.stdout.isatty()
    refresh = 0.25 if tty else 1.0
    try:
        sensor = open_sensor(args.driver, **options)
        try:
            sensor.start()
            if args.zero:
                sensor.zero()
            t0 = last_print = time.monotonic()
            since_print, sample = 0, None
            while args.seconds == 0 or time.monotonic() - t0 < args.seconds:
                try:
                    sample = sensor.read(timeout=args.timeout)
                except SensorTimeout as exc:
                    raise DriverError(f"{exc} (stats {sensor.stats})") from exc
                since_print += 1
                now = time.monotonic()
                if now - last_print >= refresh:
                    text = _line(now - t0, since_print / (now - last_print), sample, sensor.stats)
                    print(("\r" + text) if tty else text, end="" if tty else "\n", flush=True)
                    last_print, since_print = now, 0
            if tty:
                print()
            print(f"{args.driver}: {sensor.stats}")
        finally:
            sensor.close()
    finally:
        if emulator is not None:
            emulator.stop()
    return 0
