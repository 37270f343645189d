"""Running independent jobs: here, in a local process pool, or on a Dask distributed cluster.

A job is a function and its arguments. Every job runs with one BLAS and OpenMP thread, wherever
it runs, so that its result does not depend on where (hmmlearn's EM and k-means start sum in
another order with more threads and differ in the last bits). Each job's randomness comes from a
seed among its arguments, so a run on a cluster, in a pool or in this process gives the same
results, returned in the order of the jobs.

`scheduler` is the address of a running Dask scheduler (``tcp://host:8786``); its workers must have
this project installed (``pip install -e '.[cluster]'``) and should run one thread each (the
sampler holds the interpreter lock): ``dask worker ADDRESS --nthreads 1 --nworkers N``.
"""
from __future__ import annotations

import functools
import gc
import logging
import sys
import threading
from concurrent.futures import CancelledError, ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np
from joblib import Parallel, delayed
from threadpoolctl import threadpool_limits
from tqdm import tqdm

from introspection.checkpoint import MISSING, Checkpoint, code_digest
from introspection.progress import JobProgress

Job = tuple[Callable, tuple]

CONNECT_TIMEOUT_S = 10.0   # to reach the scheduler
WORKER_TIMEOUT_S = 30.0    # for a first worker to join it
RESUBMITS = 3              # times a job whose shared data was lost with a worker is sent again


class SchedulerError(ValueError):
    """The Dask scheduler cannot be reached, has no workers, or was lost during the run."""


def single_threaded(fn: Callable, *args):
    """fn(*args) with one BLAS and OpenMP thread (threadpoolctl limits only the libraries loaded,
    hence hmmlearn's, and so scikit-learn's OpenMP, first)."""
    import hmmlearn.hmm  # noqa: F401
    with threadpool_limits(limits=1):
        return fn(*args)


@functools.cache
def loaded_code_digest() -> str:
    """`code_digest` as this process first read it (a worker: at its first job, when it has just
    loaded the package): a file changed since is not what the process runs."""
    return code_digest()


def checked_on_worker(digest: str, fn: Callable, *args):
    """`single_threaded(fn, *args)` on a cluster worker whose copy of this package has the
    client's `code_digest`; else SchedulerError: a worker of another checkout or version, or one
    started before the code changed (it keeps what it loaded), would give other results, and a
    checkpoint would file them under the client's code."""
    if loaded_code_digest() != digest:
        from distributed import get_worker
        raise SchedulerError(f"Dask worker {get_worker().address} runs other code of this package "
                             f"({Path(__file__).resolve().parent}, as it was when the worker loaded it) "
                             "than this command: install the same checkout on every worker, and restart "
                             "the workers after changing it")
    return single_threaded(fn, *args)


def run_jobs(jobs: Sequence[Job], n_jobs: int = 1, scheduler: str | None = None,
             progress: bool | str = False, desc: str = "jobs", costs: Sequence[float] | None = None,
             checkpoint: Checkpoint | None = None) -> list:
    """The results of `jobs`, in their order: on the Dask scheduler at `scheduler` if given, else
    in `n_jobs` local worker processes (1: in this process). With `costs` (one per job, e.g. the
    frames a chain models) the costliest jobs start first, so that a long one does not start
    last while the other workers idle. With a `checkpoint`, jobs whose result it holds are not
    run, and each other job's result is stored there as soon as it finishes. `progress`: True (a
    bar), "log" (a line on stderr every few minutes, for runs in the background) or False."""
    jobs = list(jobs)
    if costs is not None and len(costs) != len(jobs):
        raise ValueError(f"run_jobs: {len(costs)} costs for {len(jobs)} jobs")
    if not scheduler and (int(n_jobs) != n_jobs or n_jobs < 1):
        raise ValueError(f"jobs must be a whole number >= 1, not {n_jobs!r}")
    out = [None] * len(jobs)
    keys = [checkpoint.key(fn, args) for fn, args in jobs] if checkpoint else None
    todo = []
    for i in range(len(jobs)):
        stored = checkpoint.load(keys[i]) if checkpoint else MISSING
        if stored is MISSING:
            todo.append(i)
        else:
            out[i] = stored
    if costs is not None:
        todo.sort(key=lambda i: -costs[i])
    if checkpoint and len(todo) < len(jobs):
        print(f"{desc}: {len(jobs) - len(todo)} of {len(jobs)} jobs' results from {checkpoint.folder}",
              file=sys.stderr)
    pending = [jobs[i] for i in todo]
    finished = (() if not pending else _on_cluster(pending, scheduler) if scheduler
                else _in_processes(pending, int(n_jobs)))
    shown = JobProgress([costs[i] for i in todo] if costs is not None else [1.0] * len(todo), desc, progress)
    done = 0
    try:
        for j, result in finished:
            out[todo[j]] = result
            if checkpoint:
                checkpoint.save(keys[todo[j]], result)
            done += 1
            shown.finished(j)
    except SchedulerError as exc:
        if not checkpoint:
            raise
        raise SchedulerError(f"{exc}; {_kept(len(jobs) - len(todo) + done, len(jobs), checkpoint)}") from None
    except KeyboardInterrupt:   # Ctrl-C: say what a rerun resumes from, the interrupt goes on
        if checkpoint:
            print(f"{desc}: {_kept(len(jobs) - len(todo) + done, len(jobs), checkpoint)}", file=sys.stderr)
        raise
    finally:
        shown.close()
    return out


def _kept(kept: int, total: int, checkpoint: Checkpoint) -> str:
    return f"{kept} of {total} jobs' results are kept in {checkpoint.folder}, a rerun with it runs the rest"


def _in_processes(jobs: list[Job], n_jobs: int) -> Iterator[tuple[int, object]]:
    """(index, result) of each job as it finishes, in `n_jobs` local processes."""
    run = _indexed if n_jobs == 1 else _in_worker
    tasks = (delayed(run)(j, fn, *args) for j, (fn, args) in enumerate(jobs))
    yield from Parallel(n_jobs=n_jobs, return_as="generator_unordered")(tasks)


def _indexed(j: int, fn: Callable, *args):
    return j, single_threaded(fn, *args)


def _in_worker(j: int, fn: Callable, *args):
    """`_indexed` in a pool worker, with tqdm's lock a thread lock: its default, a multiprocessing
    lock, is a named semaphore that the worker, killed when the run is interrupted (Ctrl-C), leaves
    to the resource tracker, which warns of "leaked semaphore objects" at exit. A job's progress
    bar (off in a worker) needs no lock across processes."""
    tqdm.set_lock(threading.RLock())
    return _indexed(j, fn, *args)


def _on_cluster(jobs: list[Job], address: str) -> Iterator[tuple[int, object]]:
    """(index, result) of each job as it finishes on the Dask scheduler at `address`."""
    try:
        from distributed import Client, KilledWorker, as_completed
    except ImportError:
        raise ValueError("--scheduler needs Dask's distributed scheduler: "
                         "pip install 'introspection[cluster]'") from None
    _check_answers(address)
    with _quiet_client_log(), _client(Client, address) as client:
        try:
            client.wait_for_workers(1, timeout=WORKER_TIMEOUT_S)
        except (OSError, TimeoutError):
            raise SchedulerError(f"Dask scheduler {address}: no worker joined within "
                                 f"{WORKER_TIMEOUT_S:g} s") from None
        shared = SharedData(client, [args for _, args in jobs])
        index, placed, sent, digest = {}, {}, [0] * len(jobs), code_digest()

        def submit(j: int):
            fn, args = jobs[j]
            placed[j] = shared.placed(args)
            future = client.submit(checked_on_worker, digest, fn, *placed[j], pure=False)
            index[future.key] = j
            sent[j] += 1
            return future

        try:
            with client.as_current():
                running = as_completed([submit(j) for j in range(len(jobs))], with_results=True)
                for future, result in running:
                    j = index.pop(future.key)
                    if future.status != "finished":
                        if shared.lost(placed[j]) and sent[j] <= RESUBMITS:
                            # a worker holding its shared data died: the scheduler cannot recompute
                            # scattered data and cancels the job, so it goes again with the data
                            running.add(submit(j))
                            continue
                        # a future the scheduler cancelled (it dropped this client, say, after
                        # missed heartbeats) comes back with its exception as its result
                        raise result if isinstance(result, BaseException) else CancelledError(future.status)
                    yield j, result
        except (OSError, CancelledError, KilledWorker) as exc:
            raise SchedulerError(f"Dask scheduler {address}: lost it or its workers during the run "
                                 f"({_reason(exc)})") from None
        except Exception as exc:
            reason = _import_failure(exc)
            if reason is None:
                raise
            raise SchedulerError(f"Dask scheduler {address}: it or a worker cannot import what the jobs need "
                                 f"({reason}): install this project where the scheduler and every worker "
                                 "run") from None


def _import_failure(exc: Exception) -> str | None:
    """Why the scheduler or a worker could not import what a job needs, or None if `exc` is not
    such a failure: an ImportError in a job; unpickling data scattered to a worker, which
    distributed relays as a plain Exception naming the error; or the scheduler unpickling a job."""
    if isinstance(exc, ImportError) or any(f"{name}(" in str(exc) for name in ("ModuleNotFoundError", "ImportError")):
        return _reason(exc)
    if isinstance(exc, RuntimeError) and "deserialization of the task graph" in str(exc):
        return _reason(exc.__cause__) if exc.__cause__ is not None else "the scheduler cannot read the jobs"
    return None


@contextmanager
def _quiet_client_log():
    """Dask's client logs a lost scheduler as tracebacks on stderr (its reconnect failing, its
    close cancelled); the run reports it in one line, `SchedulerError`, so they are held back."""
    log = logging.getLogger("distributed.client")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


def _check_answers(address: str) -> None:
    """SchedulerError unless a Dask scheduler answers at `address` within the connect timeout.
    Distributed's client waits without end for the handshake of a server that takes the connection
    and does not answer (the dashboard's port, another service) and fails with a traceback on one
    that answers something else, so one handshake is made here under a deadline first (in a
    thread of its own: the caller's may run an event loop already, as a notebook's does)."""
    import asyncio
    from distributed.comm import connect

    async def handshake():
        comm = await connect(address, timeout=CONNECT_TIMEOUT_S)
        await comm.close()

    try:
        with ThreadPoolExecutor(1) as thread:
            thread.submit(lambda: asyncio.run(asyncio.wait_for(handshake(), 2 * CONNECT_TIMEOUT_S))).result()
        return
    except TimeoutError:   # the connection was taken and never answered
        reason = (f"no Dask handshake within {2 * CONNECT_TIMEOUT_S:g} s: give the scheduler's own "
                  "address (its log's 'Scheduler at:'), not its dashboard's or another service's")
    except (OSError, ValueError) as exc:
        reason = f"cannot connect ({_reason(exc)})"
    except Exception as exc:   # noqa: BLE001 - whatever answered garbles the handshake
        reason = f"what answers is not a Dask scheduler ({type(exc).__name__})"
    raise SchedulerError(f"Dask scheduler {address}: {reason}")


def _client(Client, address: str):
    """A Dask client of the scheduler at `address`, or SchedulerError naming why not.

    A client whose constructor failed after starting its IO loop (a malformed address fails
    there) lives on in a reference cycle, and its finaliser takes distributed's loop lock, which
    is not reentrant. Left to the cyclic collector, it may be finalised while a later client
    holds that lock to start its own loop: in that client's thread a deadlock, in the new loop's
    thread a start that times out after 10 s with a failed assertion. It is finalised here."""
    try:
        return Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, ValueError) as exc:   # TimeoutError is an OSError
        reason = f"cannot connect ({_reason(exc)})"
    except AssertionError:                 # distributed's IO loop did not start within 10 s
        reason = "the Dask client's IO loop did not start"
    gc.collect()   # outside the except clause: the failure's traceback no longer holds the client
    raise SchedulerError(f"Dask scheduler {address}: {reason}")


class SharedData:
    """Each list or array that several jobs share (a skill's training segments, passed to its
    every chain) sent to the workers once, as a future, instead of with every job: the scheduler
    then holds no copy of it, let alone one per chain. Scattered data lives on the worker that
    holds it alone, and the scheduler cannot recompute it: once lost with that worker, the jobs
    given it are cancelled (`lost`), and `placed` scatters it again for their next submission."""

    def __init__(self, client, arg_lists: list[tuple]):
        self.client = client
        self.uses: dict[int, int] = {}
        for args in arg_lists:
            for a in args:
                if isinstance(a, (list, np.ndarray)):
                    self.uses[id(a)] = self.uses.get(id(a), 0) + 1
        self.futures: dict[int, object] = {}   # id of the data -> its latest future
        self.scattered: dict[int, object] = {}  # id of every future made -> the future

    def placed(self, args: tuple) -> tuple:
        """`args` with each shared one replaced by a future that holds it."""
        row = []
        for a in args:
            if self.uses.get(id(a), 0) > 1:
                future = self.futures.get(id(a))
                if future is None or self._gone(future):
                    future = self.futures[id(a)] = self.client.scatter([a], hash=False)[0]
                    self.scattered[id(future)] = future
                a = future
            row.append(a)
        return tuple(row)

    def lost(self, placed: tuple) -> bool:
        """Whether a future among `placed` (as `placed` returned them) no longer holds its data."""
        return any(id(a) in self.scattered and self._gone(a) for a in placed)

    @staticmethod
    def _gone(future) -> bool:
        return getattr(future, "status", "finished") != "finished"


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__
