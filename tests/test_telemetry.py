"""MCAP recordings and the Foxglove live view: a recorded run's trial.mcap read back (one wrench
message per tick, the skill changes, the verdicts), and a WebSocket client on 127.0.0.1 that
subscribes and receives messages while a run goes on."""
import json
import socket
import struct
import threading
import time

import numpy as np
import pytest

pytest.importorskip("mcap")
pytest.importorskip("websockets")

from fsm import IntrospectionPlugin
from introspection.cli import main
from introspection.commands.sim_trials import run_sim_trial
from introspection.commands.telemetry_options import with_telemetry
from introspection import SkillLibrary
from introspection.datasets import read_trial
from introspection.telemetry import Telemetry, TelemetryError

from telemetry_stubs import FlushingStubIntrospector, StubIntrospector, read_mcap


def test_a_recorded_run_writes_one_wrench_message_per_tick(tmp_path, capsys):
    folder = tmp_path / "run"
    assert main(["run", "--driver", "sim", "--record", str(folder), "--mcap"]) == 0
    assert "trial.mcap" in capsys.readouterr().out
    trial = read_trial(folder)
    msgs, schemas = read_mcap(folder / "trial.mcap")
    wrench = msgs["/wrench"]
    assert len(wrench) == len(trial)
    got = np.array([[m["force"][k] for k in "xyz"] + [m["torque"][k] for k in "xyz"] for _, m in wrench])
    np.testing.assert_allclose(got, trial.wrench, rtol=0, atol=1e-12)
    np.testing.assert_allclose([m["t"] for _, m in wrench], trial.t, rtol=0, atol=1e-12)
    pose = np.array([[m["position"][k] for k in "xyz"] + [m["orientation"][k] for k in ("roll", "pitch", "yaw")]
                     for _, m in msgs["/pose"]])
    np.testing.assert_allclose(pose, trial.pose, rtol=0, atol=1e-12)
    assert [m["name"] for _, m in msgs["/skill"]] == trial.skill_names
    # the skill changes at the recorded segment starts
    np.testing.assert_allclose([m["t"] for _, m in msgs["/skill"]], [trial.t[s.start] for s in trial.skills])
    log_times = [ns for _, ch in msgs.items() for ns, _ in ch]
    assert min(log_times) > 1.5e18          # wall-clock nanoseconds
    assert msgs["/events"][-1][1]["event"] == "trial_end" and msgs["/events"][-1][1]["outcome"] == "success"
    assert schemas["/wrench"].encoding == "jsonschema" and schemas["/wrench"].name == "introspection.Wrench"
    assert "force" in json.loads(schemas["/wrench"].data)["properties"]


def test_the_verdicts_and_plugin_events_are_recorded(tmp_path):
    with Telemetry() as tel:
        plugin = IntrospectionPlugin(StubIntrospector(), consecutive=1000)
        plugins, probe = with_telemetry(tel, [plugin], plugin, tmp_path / "t", mcap=True)
        # the watched plugin reports what the plugin does, the probe no anomaly: the recoveries' kinds are checked
        assert [p.anomaly_kinds for p in plugins] == [(), ()]
        result, _ = run_sim_trial(None, 1, 200.0, out=tmp_path / "t", plugins=plugins)
    assert result.outcome == "success" and probe.info["lost"] == 0
    msgs, _ = read_mcap(tmp_path / "t" / "trial.mcap")
    verdicts = [m for _, m in msgs["/introspection"]]
    skills = [s for s, start, end in result.skills for _ in range(start, end, 5)]
    assert [v["skill"] for v in verdicts] == skills           # one per model frame, none in between
    first = [v for v in verdicts if v["skill"] == "align"]
    assert [v["loglik"] for v in first[:3]] == [0.0, -1.0, -2.0]
    assert first[0]["threshold"] == -10.0 and first[0]["identified"] == "align"
    assert [v["anomaly"] for v in first[10:13]] == [False, True, True]
    assert first[0]["kind"] is None
    # the frame score that decides the anomaly flag against the limit, and the overtime that also raises it
    assert [(v["score"], v["limit"], v["anomaly"], v["overtime"]) for v in first[10:14]] == [
        (10.0, 10.0, False, False), (11.0, 10.0, True, False), (12.0, 10.0, True, False),
        (13.0, 10.0, True, True)]
    assert all(v["score"] is None and v["limit"] is None and v["overtime"] is False
               for v in verdicts if v["skill"] == "mate")
    starts = [m for _, m in msgs["/events"] if m["event"] == "skill_start"]
    assert [m["skill"] for m in starts] == ["approach", "align", "insert", "mate"]


def test_the_verdict_finished_as_a_skill_ends_is_recorded(tmp_path):
    # the last frame of a skill, and a kind decided then, come from the introspector's flush at
    # the next skill's start, on no tick of the skill they belong to
    with Telemetry() as tel:
        plugin = IntrospectionPlugin(FlushingStubIntrospector(), consecutive=1000)
        plugins, probe = with_telemetry(tel, [plugin], plugin, tmp_path / "t", mcap=True)
        result, _ = run_sim_trial(None, 1, 200.0, out=tmp_path / "t", plugins=plugins)
    assert result.outcome == "success"
    msgs, _ = read_mcap(tmp_path / "t" / "trial.mcap")
    decided = [m for _, m in msgs["/introspection"] if m["kind"] is not None]
    assert [(m["skill"], m["kind"]) for m in decided] == [("approach", "wedged"), ("align", "wedged"),
                                                         ("insert", "wedged")]
    starts = {m["skill"]: m["t"] for _, m in msgs["/events"] if m["event"] == "skill_start"}
    assert [m["t"] for m in decided] == [starts["align"], starts["insert"], starts["mate"]]
    assert len(msgs["/wrench"]) == result.ticks   # no tick added for them


def test_each_recovery_of_a_trial_has_its_own_attempt(tmp_path):
    with Telemetry() as tel:   # every skill anomalous after 10 frames: recovered until retries run out
        plugin = IntrospectionPlugin(StubIntrospector(), consecutive=1)
        plugins, _ = with_telemetry(tel, [plugin], plugin, tmp_path / "t", mcap=True)
        result, _ = run_sim_trial(None, 1, 200.0, out=tmp_path / "t", plugins=plugins)
    msgs, _ = read_mcap(tmp_path / "t" / "trial.mcap")
    recovering = [m["attempt"] for _, m in msgs["/skill"] if m["name"] == "recovering"]
    assert result.recoveries >= 2 and recovering == list(range(1, len(recovering) + 1))


def test_ticks_lost_by_a_worker_a_whole_ring_behind_are_reported(tmp_path, capsys):
    with Telemetry(capacity=16) as tel:   # an unpaced trial fills 16 rows in far less than a poll
        plugins, probe = with_telemetry(tel, [], None, tmp_path / "t", mcap=True)
        result, _ = run_sim_trial(None, 1, 200.0, out=tmp_path / "t", plugins=plugins)
    lost = probe.info["lost"]
    assert 0 < lost < result.ticks
    msgs, _ = read_mcap(tmp_path / "t" / "trial.mcap")
    assert len(msgs["/wrench"]) == result.ticks - lost
    err = capsys.readouterr().err
    assert f"{lost} of {result.ticks} ticks are missing" in err and "trial.mcap" in err


class Client(threading.Thread):
    """Subscribes to every channel; keeps (wall time, topic, payload) of each message frame."""

    def __init__(self, port, protocol="foxglove.websocket.v1", seconds=60.0):
        super().__init__(daemon=True)
        self.port, self.protocol, self.seconds = port, protocol, seconds
        self.frames, self.ops, self.subscribed, self.error = [], [], threading.Event(), None

    def run(self):
        from websockets.sync.client import connect
        try:
            end = time.monotonic() + self.seconds
            with connect(f"ws://127.0.0.1:{self.port}", subprotocols=[self.protocol], open_timeout=10) as ws:
                self.subprotocol = ws.subprotocol
                topics = {}
                while time.monotonic() < end:
                    try:
                        msg = ws.recv(timeout=1.0)
                    except TimeoutError:
                        if self.frames and self.frames[-1][1] == "/events" and \
                                json.loads(self.frames[-1][2])["event"] == "trial_end":
                            return
                        continue
                    if isinstance(msg, str):
                        doc = json.loads(msg)
                        self.ops.append(doc["op"])
                        if doc["op"] == "advertise":
                            topics = {c["id"]: c for c in doc["channels"]}
                            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": 100 + cid, "channelId": cid} for cid in topics]}))
                            self.channels = topics
                            self.subscribed.set()
                    else:
                        op, sid, ns = struct.unpack_from("<BIQ", msg)
                        assert op == 1
                        self.frames.append((time.monotonic(), topics[sid - 100]["topic"], msg[13:]))
        except Exception as exc:   # reported by the test
            self.error = exc
            self.subscribed.set()


@pytest.mark.parametrize("protocol", ["foxglove.websocket.v1", "foxglove.sdk.v1"])
def test_a_live_run_streams_to_a_websocket_client(tmp_path, protocol):
    with Telemetry(live_port=0) as tel:
        client = Client(tel.port, protocol)
        client.start()
        assert client.subscribed.wait(20) and client.error is None
        deadline = time.monotonic() + 20
        while tel.live_status()["subscriptions"] < 5 and time.monotonic() < deadline:
            time.sleep(0.05)   # the server has taken the subscriptions: no message goes by unseen
        assert tel.live_status() == {"clients": 1, "subscriptions": 5, "dropped": 0}
        assert client.ops[:2] == ["serverInfo", "advertise"] and client.subprotocol == protocol
        assert {c["topic"] for c in client.channels.values()} == {"/wrench", "/pose", "/skill",
                                                                 "/introspection", "/events"}
        assert all(c["encoding"] == "json" and c["schemaEncoding"] == "jsonschema"
                   for c in client.channels.values())
        plugin = IntrospectionPlugin(StubIntrospector(), consecutive=1000)
        plugins, _ = with_telemetry(tel, [plugin], plugin)
        start = time.monotonic()
        result, _ = run_sim_trial(None, 2, 200.0, plugins=plugins, realtime=True, max_duration_s=3.0)
        end = time.monotonic()
        client.join(20)
    assert client.error is None
    assert result.ticks > 100
    wrench = [f for f in client.frames if f[1] == "/wrench"]
    assert len(wrench) == result.ticks                 # at 200 Hz every tick goes out live
    np.testing.assert_allclose([json.loads(p)["t"] for _, _, p in wrench[:3]], [0.0, 0.005, 0.01])
    during = [f for f in wrench if f[0] < end]
    assert len(during) > 0.5 * result.ticks and during[0][0] < start + 0.5 * (end - start)  # while it ran
    skills = [json.loads(p)["name"] for _, topic, p in client.frames if topic == "/skill"]
    assert skills[0] == "approach"
    last = json.loads(client.frames[-1][2])
    assert last["event"] == "trial_end" and last["ticks"] == result.ticks


def test_a_client_message_the_server_cannot_use_gets_a_status_and_keeps_the_client():
    from websockets.sync.client import connect
    from introspection.telemetry.foxglove_server import FoxgloveServer
    server = FoxgloveServer(port=0)
    try:
        with connect(f"ws://127.0.0.1:{server.port}", subprotocols=["foxglove.websocket.v1"],
                     open_timeout=10) as ws:
            assert [json.loads(ws.recv(timeout=10))["op"] for _ in range(2)] == ["serverInfo", "advertise"]
            bad = ["not json", "[1, 2]", '{"op": "subscribe", "subscriptions": "all"}',
                   '{"op": "subscribe", "subscriptions": [{"channelId": 1}]}',
                   '{"op": "subscribe", "subscriptions": [{"id": 7, "channelId": 4242}]}',
                   '{"op": "advertise"}', b"\x01binary"]
            for message in bad:
                ws.send(message)
            statuses = [json.loads(ws.recv(timeout=10)) for _ in bad]
            assert all(s["op"] == "status" and s["level"] == 1 and s["message"] for s in statuses)
            assert "4242" in statuses[4]["message"] and "'advertise'" in statuses[5]["message"]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 9, "channelId": 3}]}))
            deadline = time.monotonic() + 10
            while server.status()["subscriptions"] < 1 and time.monotonic() < deadline:
                time.sleep(0.02)
            server.publish([("/skill", 5, b'{"t":0,"name":"approach","attempt":1}')])
            frame = ws.recv(timeout=10)   # still connected: the good subscription works
            assert struct.unpack_from("<BIQ", frame) == (1, 9, 5) and b"approach" in frame[13:]
    finally:
        server.close()


def test_run_options_errors(tmp_path, capsys, monkeypatch):
    assert main(["run", "--driver", "sim", "--mcap"]) == 2
    assert "--record" in capsys.readouterr().err
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "mcap" else real(name, *a))
    assert main(["run", "--driver", "sim", "--record", str(tmp_path / "r"), "--mcap"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "introspection[ros]" in err[0]


def test_a_taken_port_is_a_clear_error():
    with Telemetry(live_port=0) as tel:
        with pytest.raises(TelemetryError, match=f"127.0.0.1:{tel.port}: port {tel.port} is in use.*--live 0"):
            Telemetry(live_port=tel.port)


def test_the_live_address_printed_is_one_a_viewer_can_connect_to():
    from introspection.commands.telemetry_options import live_address
    assert live_address("127.0.0.1", 8765) == "ws://127.0.0.1:8765"
    assert live_address("::1", 8765) == "ws://[::1]:8765"
    assert live_address("0.0.0.0", 8765) == f"ws://{socket.gethostname()}:8765 (listening on every interface)"
    assert live_address("::", 1) == f"ws://{socket.gethostname()}:1 (listening on every interface)"


def test_the_demo_records_mcap_with_the_real_introspector(tmp_path, monkeypatch, capsys):
    from introspection.commands import demo
    monkeypatch.setitem(demo.PLANS, "quick", demo.Plan(train=3, nominal=2, per_kind=0, sweeps=10, folds=2,
                                                       calibration=0))
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--out", str(out), "--quiet", "--jobs", "1", "--mcap", "--live", "0"]) == 0
    assert "ws://127.0.0.1:" in capsys.readouterr().out
    runs = sorted((out / "runs").iterdir())
    assert len(runs) == 2
    library = SkillLibrary.load(out / "library")
    k = {skill: library.threshold_for(skill) for skill in library.skills}
    for folder in runs:
        trial = read_trial(folder)
        msgs, _ = read_mcap(folder / "trial.mcap")
        assert len(msgs["/wrench"]) == len(trial)
        verdicts = [m for _, m in msgs["/introspection"]]
        # one verdict per model frame (200 Hz: one a tick, after the VAR(2)'s first frames)
        skill_ticks = sum(len(s) for s in trial.skills if s.name != "recovering")
        assert 0.9 * skill_ticks < len(verdicts) <= skill_ticks
        assert {v["identified"] for v in verdicts} - {None} <= set(demo.SKILLS)
        # the real verdict's frame score, over its limit (the skill's threshold) on every anomalous
        # frame but overtime
        assert all(v["score"] is not None and v["limit"] == k[v["skill"]] for v in verdicts)
        assert all(v["score"] > v["limit"] or v["overtime"] for v in verdicts if v["anomaly"])
        recorded = trial.extra["loglik"][np.isfinite(trial.extra["loglik"])]
        assert set(np.round([v["loglik"] for v in verdicts if v["loglik"] is not None], 6)) \
            <= set(np.round(recorded, 6))
