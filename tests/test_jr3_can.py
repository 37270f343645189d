"""End to end: the jr3-can driver against the emulated JR3 CAN node on python-can's virtual bus."""
from __future__ import annotations

import itertools
import time

import can
import numpy as np
import pytest

from drivers import DriverError, SensorFault, SensorTimeout, open_sensor
from drivers import jr3_can_protocol as proto
from driver_streams import drain, read_until
from sim_drivers.emulator_faults import FaultPlan
from sim_drivers.jr3_can_node import Jr3CanNode

FULL_SCALES = (200, 300, 500, 12.5, 15.0, 20.0)
_channels = itertools.count()


@pytest.fixture
def channel(request):
    return f"jr3-test-{request.node.name}-{next(_channels)}"


def random_source(seed: int, n: int = 997) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.5, 1.5, size=(n, 6)) * np.asarray(FULL_SCALES)


def open_driver(channel, **options):
    return open_sensor("jr3-can", interface="virtual", channel=channel, node_id=options.pop("node_id", 3),
                       period_us=1000, **options)


def expected_values(table, seqs, counter_start=0):
    """What the driver must report for these samples: the node's raw values times the scaling."""
    fs_n = np.array(FULL_SCALES[:3])
    fs_dnm = np.rint(np.array(FULL_SCALES[3:]) * 10)
    raw_per_unit = np.concatenate([16384 / fs_n, 16384 * 10 / fs_dnm])
    rows = table[(np.asarray(seqs) - counter_start) % len(table)]
    raw = np.clip(np.rint(rows * raw_per_unit), -32768, 32767)
    return np.concatenate([raw[:, :3] * fs_n / 16384, raw[:, 3:] * fs_dnm / (16384 * 10)], axis=1), rows


def test_stream_is_complete_and_exact_to_the_scaling(channel):
    table = random_source(1)
    n = 1500
    with Jr3CanNode(table, channel=channel, node_id=3, full_scales=FULL_SCALES):
        sensor = open_driver(channel)
        sensor.start()
        try:
            samples = read_until(sensor, n - 1)
            stats = sensor.stats
        finally:
            sensor.close()
    seqs = [s.seq for s in samples]
    assert seqs == list(range(n))
    got = np.array([s.wrench for s in samples])
    expected, source = expected_values(table, seqs)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=0)
    lsb = np.array(FULL_SCALES) / 16384
    inside = np.abs(source) <= 2 * np.array(FULL_SCALES) * 0.999  # saturation aside, within half an LSB
    assert np.all(np.abs(got - source)[inside] <= (lsb / 2 + 1e-12)[np.nonzero(inside)[1]])
    assert stats["dropped"] == stats["out_of_order"] == stats["malformed"] == stats["duplicates"] == 0
    np.testing.assert_allclose(sensor.full_scales, FULL_SCALES)
    ts = np.array([s.t for s in samples])
    assert np.all(np.diff(ts) >= 0)


def test_every_injected_fault_is_detected_and_counted_across_the_counter_wrap(channel):
    n = 1600
    plan = FaultPlan.sampled(np.random.default_rng(7), n, drop=6, reorder=5, corrupt=8)
    start = proto.COUNTER_MODULUS - 800  # the 16-bit counter wraps mid-test
    table = random_source(2)
    with Jr3CanNode(table, channel=channel, node_id=3, full_scales=FULL_SCALES, faults=plan,
                    counter_start=start):
        sensor = open_driver(channel)
        sensor.start()
        try:
            samples = read_until(sensor, start + n - 1)
            stats = sensor.stats
        finally:
            sensor.close()
    seqs = [s.seq - start for s in samples]
    lost = plan.drop | plan.reorder | plan.corrupt  # late samples are counted, not delivered
    assert seqs == [k for k in range(n) if k not in lost]
    assert stats["dropped"] == len(plan.drop) + len(plan.corrupt)
    assert stats["out_of_order"] == len(plan.reorder)
    assert stats["malformed"] == len(plan.corrupt)
    expected, _ = expected_values(table, [s.seq for s in samples], counter_start=start)
    np.testing.assert_allclose([s.wrench for s in samples], expected, rtol=1e-12, atol=0)


def test_silent_node_raises_sensor_timeout_within_the_timeout_and_resumes(channel):
    with Jr3CanNode(random_source(3), channel=channel, node_id=3, full_scales=FULL_SCALES) as node:
        sensor = open_driver(channel)
        sensor.start()
        try:
            before = read_until(sensor, 200)
            assert len(before) == 201
            node.set_silent(True)
            last = drain(sensor) or before[-1]
            t0 = time.monotonic()
            with pytest.raises(SensorTimeout, match="jr3-can node 3"):
                sensor.read(timeout=0.05)
            assert 0.045 <= time.monotonic() - t0 < 0.2
            silent_until = node.index
            node.set_silent(False)
            sample = sensor.read(timeout=0.5)
            assert sample.seq >= silent_until
            assert sample.seq > last.seq + 1
            assert sensor.stats["dropped"] == sample.seq - last.seq - 1
        finally:
            sensor.close()


def test_node_not_ready_is_a_sensor_fault(channel):
    with Jr3CanNode(random_source(4), channel=channel, node_id=3, full_scales=FULL_SCALES,
                    faults=FaultPlan(not_ready=True)) as node:
        sensor = open_driver(channel)
        with pytest.raises(SensorFault, match="not initialised"):
            sensor.start()
        node.set_not_ready(False)
        sensor.start()
        try:
            sensor.read(timeout=0.5)
            node.set_not_ready(True)
            with pytest.raises(SensorFault, match="zero offsets"):
                sensor.zero()
        finally:
            sensor.close()


def test_zero_tares_the_current_load(channel):
    load = ([10.0, -20.0, 30.0], [1.0, -2.0, 0.5])
    with Jr3CanNode(lambda t: load, channel=channel, node_id=3, full_scales=FULL_SCALES):
        sensor = open_driver(channel)
        sensor.start()
        try:
            before = sensor.read(timeout=0.5)
            assert np.all(np.abs(before.wrench - np.concatenate(load)) < 0.01)
            sensor.zero()
            drain(sensor, timeout=0.0)
            after = sensor.read(timeout=0.5)
        finally:
            sensor.close()
    np.testing.assert_array_equal(after.wrench, np.zeros(6))


def test_stray_and_malformed_frames_are_skipped_and_counted(channel):
    with Jr3CanNode(random_source(5), channel=channel, node_id=3, full_scales=FULL_SCALES):
        sensor = open_driver(channel)
        other = can.Bus(interface="virtual", channel=channel)
        sensor.start()
        try:
            read_until(sensor, 50)
            bad = [can.Message(arbitration_id=0x780 | 3, is_extended_id=False, data=b"\1\2"),   # unknown op
                   can.Message(arbitration_id=proto.MOMENTS | 3, is_extended_id=False, data=b"\0" * 5),
                   can.Message(arbitration_id=proto.ACK | 3, is_extended_id=False, data=b"\0" * 4)]
            harmless = [can.Message(arbitration_id=proto.FORCES | 9, is_extended_id=False, data=b"\0" * 3),
                        can.Message(arbitration_id=proto.FORCES | 3, is_extended_id=True, data=b"\0"),
                        can.Message(arbitration_id=proto.GET_STATE | 3, is_extended_id=False)]
            for msg in bad + harmless:
                other.send(msg)
            samples = read_until(sensor, 400)
            stats = sensor.stats
        finally:
            other.shutdown()
            sensor.close()
    assert stats["malformed"] == len(bad)
    assert stats["dropped"] == stats["out_of_order"] == 0
    assert [s.seq for s in samples] == list(range(samples[0].seq, 401))


def test_no_node_on_the_bus_times_out_on_the_first_acknowledgement(channel):
    sensor = open_driver(channel, ack_timeout=0.1)
    sent, send = [], sensor.bus.send
    sensor.bus.send = lambda msg, timeout=None: (sent.append(msg.arbitration_id), send(msg, timeout))[1]
    t0 = time.monotonic()
    with pytest.raises(SensorTimeout, match="get state within 0.1 s"):
        sensor.start()
    # one command, one wait of the timeout asked: no retries, no other command's wait (the
    # bound is loose: a loaded machine once took 1.1 s over the 0.1 s wait)
    assert sent == [proto.GET_STATE | 3]
    assert time.monotonic() - t0 < 2.0
    with pytest.raises(DriverError, match="before start"):
        sensor.read()
    sensor.close()


@pytest.mark.parametrize("options, message", [
    (dict(node_id=0), "node_id"),
    (dict(node_id=128), "node_id"),
    (dict(period_us=0), "period_us"),
    (dict(cutoff_hz=1000.0), "cut-off"),
    # the UDP driver's scaling, which python-can took as a bus option and ignored
    (dict(counts_per_force=1e6), "jr3-can: counts_per_force is a jr3-udp option; a JR3 CAN node reports"),
    (dict(host="10.0.0.2", port=49152), "host, port are jr3-udp options"),
])
def test_bad_options_are_rejected_by_name(channel, options, message):
    args = dict(interface="virtual", channel=channel, node_id=1, period_us=1000) | options
    with pytest.raises(ValueError, match=message):
        open_sensor("jr3-can", **args)


def test_unknown_interface_is_a_driver_error():
    with pytest.raises(DriverError, match="no-such-interface"):
        open_sensor("jr3-can", interface="no-such-interface", channel="x")


def test_a_lost_half_never_pairs_with_a_sample_one_counter_wrap_later(channel):
    """A moments frame whose forces frame was lost must not wait for the counter to come round
    (65.5 s at 1 kHz; here jumps of under half the wrap stand in for the frames between) and
    then lend its torques to the new sample of the same counter."""
    def frame(op, raw, counter):
        wire.send(can.Message(arbitration_id=op | 3, is_extended_id=False,
                              data=proto.encode_data(raw, counter)))

    with Jr3CanNode(lambda t: ([0, 0, 0], [0, 0, 0]), channel=channel, node_id=3, full_scales=FULL_SCALES):
        sensor = open_sensor("jr3-can", interface="virtual", channel=channel, node_id=3,
                             period_us=10_000_000)  # the node sends sample 0, then this test has the wire
        wire = can.Bus(interface="virtual", channel=channel)
        sensor.start()
        try:
            assert sensor.read(timeout=1.0).seq == 0
            frame(proto.MOMENTS, (1000, 2000, 3000), 100)  # its forces frame never arrives
            for counter in (30000, 60000, 90):
                frame(proto.FORCES, (0, 0, 0), counter)
                frame(proto.MOMENTS, (0, 0, 0), counter)
            frame(proto.FORCES, (1, 2, 3), 100)
            frame(proto.MOMENTS, (-5, -6, -7), 100)
            samples = [sensor.read(timeout=1.0) for _ in range(4)]
        finally:
            wire.shutdown()
            sensor.close()
    assert [s.seq for s in samples] == [30000, 60000, 90 + proto.COUNTER_MODULUS, 100 + proto.COUNTER_MODULUS]
    moment_scale = np.rint(np.array(FULL_SCALES[3:]) * 10) / (16384 * 10)
    np.testing.assert_allclose(samples[-1].torque, np.array([-5, -6, -7]) * moment_scale, rtol=1e-12)


def test_a_timeout_names_the_error_frames_and_bad_frames_that_came_instead_of_samples(channel):
    with Jr3CanNode(random_source(6), channel=channel, node_id=3, full_scales=FULL_SCALES) as node:
        sensor = open_driver(channel)
        other = can.Bus(interface="virtual", channel=channel)
        sensor.start()
        try:
            read_until(sensor, 50)
            node.set_silent(True)
            drain(sensor)
            for _ in range(5):  # a bus in trouble: error frames, and a data frame cut short
                other.send(can.Message(is_error_frame=True, arbitration_id=0x040, dlc=8))
            other.send(can.Message(arbitration_id=proto.FORCES | 3, is_extended_id=False, data=b"\0" * 6))
            with pytest.raises(SensorTimeout, match=r"no sample within 0.2 s \(since the last sample it "
                                                    r"discarded 5 CAN error frames, 1 data frames of a wrong length\)"):
                sensor.read(timeout=0.2)
            assert sensor.stats["bus_errors"] == 5
            node.set_silent(False)
            sensor.read(timeout=0.5)
            node.set_silent(True)
            drain(sensor)
            with pytest.raises(SensorTimeout, match=r"within 0.05 s; check the sensor's cable"):  # a sample came: counted afresh
                sensor.read(timeout=0.05)
        finally:
            other.shutdown()
            sensor.close()


def test_close_after_the_bus_failed_does_not_raise_and_still_shuts_down(channel):
    """A bus gone off (or a transmit queue that no node acknowledges any more) makes every send
    fail; closing, as a program's clean-up does after the trial's own error, must not raise."""
    def bus_off(msg, timeout=None):
        raise can.CanOperationError("Transmit buffer full")

    with Jr3CanNode(random_source(7), channel=channel, node_id=3, full_scales=FULL_SCALES):
        sensor = open_driver(channel)
        sensor.start()
        read_until(sensor, 20)
        sensor.bus.send = bus_off
        with pytest.raises(DriverError, match="Transmit buffer full"):
            sensor.zero()
        sensor.close()
    assert not sensor.running
    with pytest.raises(DriverError, match="before start"):
        sensor.read()


def test_a_node_that_restarts_mid_stream_is_a_fault_at_once_not_a_timeout(channel):
    with Jr3CanNode(random_source(8), channel=channel, node_id=3, full_scales=FULL_SCALES):
        sensor = open_driver(channel)
        other = can.Bus(interface="virtual", channel=channel)
        sensor.start()
        try:
            before = read_until(sensor, 50)
            other.send(can.Message(arbitration_id=proto.RESET | 3, is_extended_id=False))  # as a power glitch does
            samples = []
            with pytest.raises(DriverError, match="node 3 .*: reading stopped: the node restarted") as fault:
                for _ in range(1000):
                    samples.append(sensor.read(timeout=0.5))
            assert not isinstance(fault.value, SensorTimeout)
            assert sensor.stats["bootups"] == 1
            sensor.start()  # starting again brings the stream back
            assert sensor.read(timeout=0.5).seq > (samples or before)[-1].seq
        finally:
            other.shutdown()
            sensor.close()
    assert [s.seq for s in before + samples] == list(range(len(before) + len(samples)))


def test_acknowledgements_to_another_host_do_not_pile_up(channel):
    with Jr3CanNode(random_source(9), channel=channel, node_id=3, full_scales=FULL_SCALES):
        sensor = open_driver(channel)
        other = can.Bus(interface="virtual", channel=channel)
        sensor.start()
        try:
            for _ in range(200):  # another host on the bus polls the node's state
                other.send(can.Message(arbitration_id=proto.GET_STATE | 3, is_extended_id=False))
            deadline = time.monotonic() + 0.3  # the reader takes them in, among the stream's frames
            while time.monotonic() < deadline:
                sensor.read(timeout=0.5)
            assert sensor._acks.qsize() <= 16
            sensor.zero()  # our own command still finds its answer
        finally:
            other.shutdown()
            sensor.close()


def test_a_value_clipped_at_the_frame_limit_is_flagged_not_passed_as_a_measurement(channel):
    """A load over twice the full scale does not fit an int16 frame: the node sends the limit."""
    load = lambda t: ([0.0, 0.0, -3.0 * FULL_SCALES[2] if t >= 0.05 else 10.0], [0.0, 0.0, 0.0])
    with Jr3CanNode(load, channel=channel, node_id=3, full_scales=FULL_SCALES):
        sensor = open_driver(channel)
        sensor.start()
        try:
            samples = read_until(sensor, 100)
            stats = sensor.stats
        finally:
            sensor.close()
    flagged = [s for s in samples if s.status]
    assert flagged and all(s.status == proto.STATUS_CLIPPED and s.force[2] == -2 * FULL_SCALES[2]
                           for s in flagged)
    assert all(s.force[2] != -2 * FULL_SCALES[2] for s in samples if not s.status)
    # the reader thread goes on: samples it took in but this test did not read may be clipped too
    assert len(flagged) <= stats["clipped"] <= len(flagged) + stats["received"] - len(samples)


def test_samples_queued_before_the_tare_or_a_second_start_are_dropped(channel):
    load = ([10.0, -20.0, 30.0], [1.0, -2.0, 0.5])
    with Jr3CanNode(lambda t: load, channel=channel, node_id=3, full_scales=FULL_SCALES) as node:
        sensor = open_driver(channel)
        sensor.start()
        try:
            sensor.read(timeout=0.5)
            time.sleep(0.1)  # a caller busy elsewhere: a backlog of samples taken before the tare
            sensor.zero()
            tared = sensor.read(timeout=0.5)
            np.testing.assert_array_equal(tared.wrench, np.zeros(6))
            time.sleep(0.2)  # about 200 samples queue up
            at_start = node.index
            sensor.start()  # already running: from now on, as a trial that reuses the sensor asks
            # the queue is dropped; what the reader thread had not yet taken off the bus (it lags
            # on a loaded machine) may still come, but not most of the backlog
            backlog = at_start - tared.seq
            assert backlog > 100 and sensor.read(timeout=0.5).seq - tared.seq > backlog / 2
        finally:
            sensor.close()
