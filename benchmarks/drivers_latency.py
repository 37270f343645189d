"""Read latency and CPU use of the jr3-can and jr3-udp drivers at 1 kHz, against their emulators.

Latency: from the emulator having sent a sample (the last of its frames) to `read()` returning it
in a consumer that reads continuously. CPU: thread CPU time of the driver's reader thread and of
the consumer, as a percentage of one core (the emulator's thread is reported apart).

    python benchmarks/drivers_latency.py [--seconds 5]
"""
from __future__ import annotations

import argparse
import math
import threading
import time

import numpy as np

from drivers import open_sensor
from sim_drivers.jr3_can_node import Jr3CanNode
from sim_drivers.rdt_server import RdtServer


def signal(t: float):
    return (math.sin(t), math.cos(t), -20.0), (0.1, 0.2, 0.3)


def thread_cpu(thread: threading.Thread) -> float:
    return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))


def measure(name: str, emulator, options: dict, first_seq: int, seconds: float) -> None:
    with emulator:
        sensor = open_sensor(name, **options)
        sensor.start()
        try:
            sensor.read(timeout=1.0)
            reader, consumer = sensor.reader_thread, threading.current_thread()
            cpu0 = [thread_cpu(t) for t in (reader, consumer, emulator._thread)]
            wall0 = time.monotonic()
            latencies = []
            while time.monotonic() - wall0 < seconds:
                sample = sensor.read(timeout=1.0)
                got = time.monotonic()
                sent = emulator.send_times.pop(sample.seq - first_seq, None)
                if sent is not None:
                    latencies.append(got - sent)
            wall = time.monotonic() - wall0
            cpu = [(thread_cpu(t) - c) / wall * 100 for t, c in zip((reader, consumer, emulator._thread), cpu0)]
            stats = sensor.stats
        finally:
            sensor.close()
    lat = np.array(latencies) * 1e6
    print(f"{name}: {len(lat)} samples in {wall:.1f} s ({len(lat) / wall:.0f} Hz), "
          f"read latency median {np.median(lat):.0f} us, p99 {np.percentile(lat, 99):.0f} us, "
          f"max {lat.max():.0f} us; CPU reader {cpu[0]:.1f} % + consumer {cpu[1]:.1f} % of a core "
          f"(emulator {cpu[2]:.1f} %); dropped {stats['dropped']}, overflow {stats['overflow']}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    args = parser.parse_args()
    measure("jr3-can", Jr3CanNode(signal, channel="latency-benchmark", log_times=True),
            dict(interface="virtual", channel="latency-benchmark", node_id=1, period_us=1000), 0, args.seconds)
    server = RdtServer(signal, log_times=True)
    measure("jr3-udp", server, dict(host="127.0.0.1", port=server.address[1]), 1, args.seconds)


if __name__ == "__main__":
    main()
