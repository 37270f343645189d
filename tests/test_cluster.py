"""Training and crossval on a Dask cluster of two local worker processes equal the serial runs;
an unreachable scheduler, or one without workers, is one line and exit 2."""
import asyncio
import importlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager

import numpy as np
import pytest

from introspection import SkillLibrary, TrainingSettings, parallel
from introspection.checkpoint import MISSING, Checkpoint
from introspection.cli import main
from introspection.evaluation.protocol import crossval

from skill_trials import SKILLS, make_trial
from test_cli_evaluation import write

distributed = pytest.importorskip("distributed", reason="the cluster extra (dask distributed) is not installed")

SETTINGS = TrainingSettings(sweeps=20, folds=2, truncation=5, scoring_samples=2, model_rate_hz=50.0,
                            hmm_states=3)
FAST = ["--sweeps", "15", "--inner-folds", "2", "--truncation", "5", "--model-rate", "50", "--quiet"]


@pytest.fixture(scope="module")
def scheduler():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        yield cluster.scheduler_address


@pytest.fixture(scope="module")
def trials():
    return [make_trial(seed, length=160) for seed in range(4)]


def without_timings(result: dict) -> dict:
    return {k: v for k, v in result.items() if k not in ("seconds", "wall_seconds")}


def _one_line_error(capsys, argv) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_nothing_behind_the_address_is_exit_2(folders, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT_S", 2.0)
    address = f"tcp://127.0.0.1:{_free_port()}"
    for command in (["crossval", str(folders), "--folds", "3", "--configs", "shdp-hmm-wrench",
                     "--json", str(tmp_path / "x.json")],
                    ["train", str(folders), "--out", str(tmp_path / "lib")]):
        err = _one_line_error(capsys, [*command, *FAST, "--scheduler", address])
        assert address in err and "cannot connect" in err
    assert not (tmp_path / "x.json").exists() and not (tmp_path / "lib").exists()
    assert "cannot connect" in _one_line_error(capsys, ["train", str(folders), "--out", str(tmp_path / "l"),
                                                        *FAST, "--scheduler", "not an address"])


NOT_A_SCHEDULER = """
import sys
from introspection import parallel
parallel.CONNECT_TIMEOUT_S = 1.0
try:
    parallel.run_jobs([(abs, (-1,))], scheduler=sys.argv[1])
except parallel.SchedulerError as exc:
    print(exc)
"""


def _answers(reply: bytes | None):
    """A listening socket that takes connections and sends `reply` (None: says nothing)."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)

    def serve():
        while True:
            conn, _ = server.accept()
            if reply is not None:
                conn.sendall(reply)
    if reply is not None:
        threading.Thread(target=serve, daemon=True).start()
    return server


@pytest.mark.parametrize("reply, error", [(None, "no Dask handshake within 2 s"),
                                          (b"HTTP/1.1 400 Bad Request\r\n\r\n", "not a Dask scheduler")])
def test_a_service_that_is_not_a_scheduler_is_one_line(reply, error):
    # the dashboard's port takes the connection and never answers: the client waited without end
    with _answers(reply) as server:
        address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
        run = subprocess.run([sys.executable, "-c", NOT_A_SCHEDULER, address], capture_output=True, text=True,
                             timeout=60)
    assert run.stdout.strip().startswith(f"Dask scheduler {address}: ") and error in run.stdout, run
    assert "Traceback" not in run.stderr, run.stderr


def test_a_scheduler_is_reached_from_a_running_event_loop(scheduler):
    # as in a notebook: the address check ran its handshake with asyncio.run, refused there
    async def in_a_loop():
        return parallel.run_jobs([(abs, (-1,))], scheduler=scheduler)
    assert asyncio.run(in_a_loop()) == [1]


def _scheduler_process(port: int) -> subprocess.Popen:
    """A scheduler in a process of its own, as a lab's would be, once it listens."""
    proc = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                             "--port", str(port), "--no-dashboard"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while True:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return proc
        assert proc.poll() is None and time.monotonic() < deadline, "the scheduler did not start"
        time.sleep(0.2)


@contextmanager
def _scheduler_and_worker():
    """(address, scheduler process) of a scheduler and one worker in processes of their own,
    both killed afterwards."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = _scheduler_process(port)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
                               "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        yield address, scheduler
    finally:
        for proc in (scheduler, worker):
            proc.kill()
            proc.wait(30)


def test_a_scheduler_without_workers_is_exit_2(folders, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(parallel, "WORKER_TIMEOUT_S", 1.0)
    port = _free_port()
    empty = _scheduler_process(port)
    try:
        err = _one_line_error(capsys, ["train", str(folders), "--out", str(tmp_path / "lib"), *FAST,
                                       "--scheduler", f"tcp://127.0.0.1:{port}"])
    finally:
        empty.terminate()
        empty.wait(30)
    assert "no worker" in err


# run in a process of its own: Dask's logging writes to the stderr of the process that imported it
LOSE_THE_SCHEDULER = """
import os, signal, sys, threading, time
from introspection import parallel
from introspection.checkpoint import Checkpoint
address, pid, folder = sys.argv[1], int(sys.argv[2]), sys.argv[3]
checkpoint = Checkpoint(folder)
def stop_once_checkpointed():
    while not list(checkpoint.folder.glob("*.pkl")):
        time.sleep(0.05)
    os.kill(pid, signal.SIGTERM)
threading.Thread(target=stop_once_checkpointed, daemon=True).start()
try:
    parallel.run_jobs([(time.sleep, (0.05,)), (time.sleep, (60.0,)), (time.sleep, (60.0,))],
                      scheduler=address, checkpoint=checkpoint)
except parallel.SchedulerError as exc:
    print(exc, file=sys.stderr)
"""


def test_a_scheduler_lost_during_the_run_is_one_line_without_dask_tracebacks(tmp_path):
    with _scheduler_and_worker() as (address, lost):
        run = subprocess.run([sys.executable, "-c", LOSE_THE_SCHEDULER, address, str(lost.pid), str(tmp_path / "ck")],
                             capture_output=True, text=True, timeout=120)
    err = run.stderr.strip()
    assert "lost it or its workers during the run" in err and "1 of 3 jobs' results are kept" in err, err
    assert len(err.splitlines()) == 1, err



def test_library_trained_on_the_cluster_equals_the_serial_one(scheduler, trials):
    serial = SkillLibrary.train(trials[:3], "shdp-var1-wrench", SETTINGS, progress=False)
    remote = SkillLibrary.train(trials[:3], "shdp-var1-wrench", SETTINGS, progress=False, scheduler=scheduler)
    for name in SKILLS:
        np.testing.assert_array_equal(serial.skills[name].scorer.W, remote.skills[name].scorer.W)
        np.testing.assert_array_equal(serial.skills[name].expected.mu, remote.skills[name].expected.mu)
    assert serial.calibration == remote.calibration


def test_crossval_on_the_cluster_equals_the_serial_run(scheduler, trials):
    anomalous = [make_trial(100 + s, length=160, gain=3.0, name=f"anomalous-{s}") for s in range(2)]
    kw = dict(folds=2, configs=["shdp-var1-wrench", "hmm-wrench"], settings=SETTINGS, progress=False)
    serial = crossval(trials, anomalous, n_jobs=1, **kw)
    remote = crossval(trials, anomalous, scheduler=scheduler, **kw)
    assert without_timings(serial) == without_timings(remote)
    assert serial["configs"]["shdp-var1-wrench"]["anomaly"]["n_anomalous"] == 2


def _drop_clients_once_checkpointed(address: str, folder, stored: int) -> None:
    """When `folder` holds `stored` results, have the scheduler drop every other client, as it
    does one whose heartbeats stopped (its process suspended, its network gone)."""
    while len(list(folder.glob("*.pkl"))) < stored:
        time.sleep(0.02)
    with distributed.Client(address) as own:
        def drop(dask_scheduler, keep=own.id):
            for client in [c for c in dask_scheduler.clients if c != keep and c != "fire-and-forget"]:
                dask_scheduler.remove_client(client)
        own.run_on_scheduler(drop)


def test_jobs_the_scheduler_cancels_raise_and_are_not_checkpointed(scheduler, tmp_path):
    checkpoint = Checkpoint(tmp_path / "ck")
    jobs = [(time.sleep, (0.05,)), (time.sleep, (6.0,)), (time.sleep, (6.0,))]   # the long ones outlast the drop
    dropper = threading.Thread(target=_drop_clients_once_checkpointed,
                               args=(scheduler, checkpoint.folder, 1), daemon=True)
    dropper.start()
    with pytest.raises(parallel.SchedulerError, match="cancelled.*1 of 3 jobs. results are kept"):
        parallel.run_jobs(jobs, scheduler=scheduler, checkpoint=checkpoint)
    dropper.join(10)
    keys = [checkpoint.key(fn, args) for fn, args in jobs]
    assert [checkpoint.load(k) for k in keys] == [None, MISSING, MISSING]   # the finished job only
    assert parallel.run_jobs(jobs, scheduler=scheduler, checkpoint=checkpoint) == [None, None, None]


def test_a_worker_running_other_code_is_refused(scheduler, monkeypatch, tmp_path):
    # a worker from another checkout (the client's code digest is made to differ here) would
    # give other results, and the checkpoint would file them under the client's code
    monkeypatch.setattr(parallel, "code_digest", lambda: "another checkout")
    checkpoint = Checkpoint(tmp_path / "ck")
    with pytest.raises(parallel.SchedulerError, match="runs other code of this package.*0 of 1 jobs"):
        parallel.run_jobs([(abs, (-1,))], scheduler=scheduler, checkpoint=checkpoint)
    assert not list(checkpoint.folder.iterdir())


def test_a_worker_keeps_the_digest_of_the_code_it_loaded(monkeypatch):
    # a worker started before the checkout changed runs what it loaded, not what is on disk now
    parallel.loaded_code_digest.cache_clear()
    try:
        loaded = parallel.loaded_code_digest()
        assert parallel.checked_on_worker(loaded, abs, -1) == 1
        monkeypatch.setattr(parallel, "code_digest", lambda: "the checkout edited since")
        assert parallel.checked_on_worker(loaded, abs, -1) == 1   # it still runs the code it loaded
        assert parallel.loaded_code_digest() == loaded
    finally:
        parallel.loaded_code_digest.cache_clear()


def test_a_worker_that_cannot_import_what_a_job_needs_is_one_line(scheduler):
    with pytest.raises(parallel.SchedulerError, match="a worker cannot import .*no_such_module.*install this"):
        parallel.run_jobs([(importlib.import_module, ("no_such_module",))], scheduler=scheduler)


def test_a_scheduler_that_cannot_import_the_jobs_is_one_line(tmp_path, monkeypatch):
    # the scheduler unpickles each job: one without this project (a lab's own) failed with a traceback
    (tmp_path / "client_only.py").write_text("def job():\n    return 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    client_only = importlib.import_module("client_only")
    with _scheduler_and_worker() as (address, _):
        with pytest.raises(parallel.SchedulerError, match="cannot import .*client_only.*where the scheduler"):
            parallel.run_jobs([(client_only.job, ())], scheduler=address)


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("cluster-trials")
    for s in range(3):
        write(make_trial(s, length=150), root / f"n{s}")
    return root


def test_crossval_command_with_scheduler_writes_the_serial_json(scheduler, folders, tmp_path):
    common = ["crossval", str(folders), "--folds", "3", "--configs", "shdp-hmm-wrench", *FAST]
    assert main([*common, "--json", str(tmp_path / "serial.json"), "--jobs", "1"]) == 0
    assert main([*common, "--json", str(tmp_path / "cluster.json"), "--scheduler", scheduler]) == 0
    serial, remote = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("serial", "cluster"))
    assert without_timings(serial) == without_timings(remote)


class CountingClient:
    def __init__(self):
        self.scattered = []

    def scatter(self, data, hash=True):
        self.scattered.append(data[0])
        return [f"future-{len(self.scattered)}"]


def test_data_shared_by_several_jobs_goes_to_the_cluster_once():
    segments, other, config = [np.zeros(3)], [np.ones(2)], object()
    client = CountingClient()
    jobs = [(config, segments, 1), (config, segments, 2), (config, other, 3)]
    shared = parallel.SharedData(client, jobs)
    args = [shared.placed(a) for a in jobs]
    assert client.scattered == [segments]        # the list two jobs share; not a list one job has
    assert args == [(config, "future-1", 1), (config, "future-1", 2), (config, other, 3)]


def _kill_the_worker_holding_scattered_data(address: str) -> None:
    """SIGKILL the worker process that holds the first data scattered to the scheduler at
    `address`, as a machine that fails or a job that runs out of memory would."""
    with distributed.Client(address) as own:
        def holders(dask_scheduler):
            return [ws.address for key, ts in dask_scheduler.tasks.items()
                    if str(key).startswith("list-") for ws in ts.who_has]
        deadline = time.monotonic() + 20
        while not (held := own.run_on_scheduler(holders)):
            assert time.monotonic() < deadline, "nothing was scattered"
            time.sleep(0.02)
        pid = own.run(os.getpid, workers=held[:1])[held[0]]
    os.kill(pid, signal.SIGKILL)


def test_jobs_whose_shared_data_died_with_a_worker_run_again(scheduler):
    def slow_len(data, seconds):   # defined here: sent by value, the workers need not import this file
        time.sleep(seconds)
        return len(data)
    segments = list(range(100))
    jobs = [(slow_len, (segments, 1.0)) for _ in range(4)]
    killer = threading.Thread(target=_kill_the_worker_holding_scattered_data, args=(scheduler,), daemon=True)
    killer.start()
    assert parallel.run_jobs(jobs, scheduler=scheduler) == [100] * 4
    killer.join(30)


FINALISED_AT_ONCE = """
import gc, sys, threading
from distributed import Client
from distributed.utils import LoopRunner
from introspection import parallel
gc.disable()
try:
    parallel._client(Client, "not an address")
except parallel.SchedulerError:
    pass
left = sum(isinstance(c, Client) and c.status != "closed" for c in gc.get_objects())
done = threading.Event()
def start_of_another_client():   # a collection while the loop lock is held, as in a client's start
    with LoopRunner._lock:
        gc.collect()
    done.set()
threading.Thread(target=start_of_another_client, daemon=True).start()
print(left, done.wait(20))
"""


def test_a_client_that_failed_to_start_is_finalised_at_once():
    # a malformed address fails inside distributed's Client after its IO loop started; left to
    # the cyclic collector, it was finalised while the next test's client held the loop lock, and
    # the suite hung (in a process of its own here, so that a deadlock cannot spread)
    run = subprocess.run([sys.executable, "-c", FINALISED_AT_ONCE], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["0", "True"], run.stdout


def test_an_io_loop_that_does_not_start_is_one_line():
    class NoLoop:   # distributed fails an assertion when its IO loop's thread does not start in 10 s
        def __init__(self, address, **kwargs):
            raise AssertionError

    with pytest.raises(parallel.SchedulerError, match="IO loop did not start"):
        parallel._client(NoLoop, "tcp://127.0.0.1:1")
