"""Where bench's jobs run: in this process (`Inline`), in a pool of spawned worker processes
(`Pool`) that die with the process that started them, however it ends (`kill -9` included):
on Linux by PR_SET_PDEATHSIG, elsewhere by a thread in each worker watching its parent's pid;
or, with `--executor dask`, on an existing Dask cluster (`poleharness.bench.dask_executor`). Every
executor returns `concurrent.futures.Future`s of (result document, traceback); `Executors`
makes them for bench (`poleharness.bench.executors` picks one by the command's `--executor`).
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
import traceback
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any, Protocol

from poleharness import numerics
from poleharness.bench.suite import Job
from poleharness.engine.run import execute
from poleharness.engine.setup import RunSpec
from poleharness.engine.train import TrainSpec, train
from poleharness.errors import HarnessError
from poleharness.registry.manager import Registry

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>

_worker_registry: Registry | None = None


def run_spec(spec: RunSpec | TrainSpec, registry: Registry, command: list[str]) -> tuple[dict[str, Any], str]:
    """Run one plain spec (a training or a control run), resolved through `registry`: its result
    document, and the traceback of the plugin's exception that ended it in an error ("" when none)."""
    traces: list[str] = []

    def keep(failure) -> None:
        traces.append("".join(traceback.format_exception(failure.error)))

    if isinstance(spec, TrainSpec):
        return train(spec, registry, command, on_error=keep), "".join(traces)
    return execute(spec, registry, command, on_error=keep), "".join(traces)


def run_job(job: Job, registry: Registry, command: list[str]) -> tuple[dict[str, Any], str]:
    """Run one job of a suite (its spec; the suite's labels stay with bench)."""
    return run_spec(job.spec, registry, command)


def _work(args: tuple[Job, list[str]]) -> tuple[dict[str, Any], str]:
    job, command = args
    assert _worker_registry is not None
    return run_job(job, _worker_registry, command)


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def _die_with(parent: int) -> None:
    """End this worker as soon as its parent ends, however it ends: Linux's
    PR_SET_PDEATHSIG (SIGKILL), elsewhere a thread watching the parent's pid."""
    if sys.platform.startswith("linux"):
        try:
            armed = ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL) == 0
        except (OSError, AttributeError):
            armed = False
        if armed:
            if os.getppid() != parent:  # the parent died before the signal was armed
                os._exit(1)
            return
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True, name="poleharness-parent-watch").start()


def _init(strict: bool, disabled: tuple[str, ...], parent: int) -> None:
    """A worker's start: die with the parent, load the registry as the parent did."""
    global _worker_registry
    _die_with(parent)
    _worker_registry = Registry.load(strict=strict, warn=lambda _m: None, disable=disabled)
    numerics.leave_note_to_caller()


class Inline:
    """Runs each job at once in this process (one worker: no process to spawn)."""

    def __init__(self, registry: Registry) -> None:
        self.registry = registry

    def submit(self, job: Job, command: list[str]) -> Future:
        future: Future = Future()
        try:
            future.set_result(run_job(job, self.registry, command))
        except Exception as exc:  # a plugin can raise anything: the job failed, not the bench
            future.set_exception(exc)
        return future

    def shutdown(self) -> None:
        pass


class Pool:
    """Worker processes (spawned: fork is unsafe once OpenMP threads exist) that die with us."""

    def __init__(self, workers: int, registry: Registry) -> None:
        context = multiprocessing.get_context("spawn")
        self.pool = ProcessPoolExecutor(workers, mp_context=context, initializer=_init,
                                        initargs=(registry.strict, registry.disabled, os.getpid()))

    def submit(self, job: Job, command: list[str]) -> Future:
        return self.pool.submit(_work, (job, command))

    def shutdown(self) -> None:
        self.pool.shutdown(cancel_futures=True)


class ExecutorLost(HarnessError):
    """The executor can run no more jobs (a Dask scheduler gone): not any job's failure."""


class Executor(Protocol):
    """What bench submits jobs to: futures of (document, traceback); `shutdown` cancels the rest."""

    def submit(self, job: Job, command: list[str]) -> Future: ...
    def shutdown(self) -> None: ...


class Executors:
    """Local executors: `Inline` for one worker, else a `Pool` of `workers` processes; by
    default one worker per core."""

    name = "processes"

    def __init__(self, registry: Registry) -> None:
        self.registry = registry

    def default_workers(self) -> int:
        return os.cpu_count() or 1

    def make(self, workers: int) -> Executor:
        return Inline(self.registry) if workers == 1 else Pool(workers, self.registry)

    def describe(self) -> str:
        return "local worker processes"
