"""The Dask executor's overhead per job against `--executor processes`, side by side, on a suite
of short training jobs (sin, gd, a 2-hidden-unit network, 3e4 flops: milliseconds each).

Each side benches the same suite of N jobs into a fresh folder, two at a time (`--jobs 2`):
processes with its own pool of two spawned workers (as every `bench` does), Dask on a
`LocalCluster` of two one-thread worker processes on loopback, started and warmed once before
(an existing cluster: its start is not counted; connecting is); and Dask again with four in
flight (`dask-4`: bench's default there, twice the cluster's threads). The cost of a job in
the steady state is the interval between completions, (t_last - t_first) / (N - 1), the
client's atomic writes of each result included; it is reported apart from the start-up (until
the first result: spawning and loading a pool, or connecting to the scheduler). Reported, never asserted;
run alone on a quiet machine for figures worth quoting (`./run-tests benchmarks -k dask -s`).
"""

from __future__ import annotations

import importlib.metadata
import logging
import statistics
import time

import dask
import pytest
from distributed import LocalCluster
from distributed.utils import get_mp_context

from poleharness.bench.dask_executor import DaskExecutors
from poleharness.bench.runner import bench
from poleharness.bench.suite import load
from poleharness.registry.manager import Registry

N = 40
ROUNDS = 3
SUITE = ("kind = 'training'\ntasks = ['sin']\noptimizers = ['gd']\nseeds = {seeds}\nmax_flops = 3e4\n"
         "[[network]]\nlabel = 'small'\nhidden = 2\n")
#: side -> [(seconds to the first result, seconds per job after it)] of each round
TIMES: dict[str, list[tuple[float, float]]] = {}


@pytest.fixture(scope="module")
def address():
    with dask.config.set({"distributed.worker.multiprocessing-method": "forkserver"}):
        preload = {entry.module for entry in importlib.metadata.entry_points(group="poleharness")}
        get_mp_context().set_forkserver_preload(["distributed", "poleharness.bench.dask_executor", *sorted(preload)])
        local = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                             dashboard_address=None, silence_logs=logging.CRITICAL)
    try:
        yield local.scheduler_address
    finally:
        local.close()


def _bench(side: str, jobs: int, address: str, tmp_path_factory) -> tuple[float, float]:
    registry = Registry.load(strict=True)
    folder = tmp_path_factory.mktemp("suite")
    (folder / "s.toml").write_text(SUITE.format(seeds=jobs))
    suite = load(folder / "s.toml")
    out = tmp_path_factory.mktemp(side)
    done: list[float] = []
    def on_done(_p, _status):
        done.append(time.perf_counter())
    t0 = time.perf_counter()
    if side.startswith("dask"):  # "dask-4": four jobs in flight on the two workers (the default, twice its threads)
        with DaskExecutors.connect(address, registry) as executors:
            result = bench(suite, registry, out, ["bench"], workers=int(side.partition("-")[2] or 2), on_done=on_done,
                           executors=executors)
    else:
        result = bench(suite, registry, out, ["bench"], workers=2, on_done=on_done)
    assert result.ran == jobs == len(done) and not result.failures
    return done[0] - t0, (done[-1] - done[0]) / (jobs - 1)


@pytest.mark.parametrize("side", ["processes", "dask", "dask-4"])
def test_bench_short_jobs(benchmark, side, address, tmp_path_factory):
    if side == "dask":
        _bench("dask", 2, address, tmp_path_factory)  # the workers load their plugins once, as a running cluster has
    rounds: list[tuple[float, float]] = []
    benchmark.pedantic(lambda: rounds.append(_bench(side, N, address, tmp_path_factory)), rounds=ROUNDS, iterations=1)
    TIMES[side] = rounds
    benchmark.extra_info.update(side=side, jobs=N, start_s=statistics.median(r[0] for r in rounds),
                                per_job_s=statistics.median(r[1] for r in rounds))


def test_overhead_per_job_ratio(benchmark):
    if len(TIMES) < 3:
        pytest.skip("needs every side of test_bench_short_jobs")
    start = {side: statistics.median(r[0] for r in rounds) for side, rounds in TIMES.items()}
    per_job = {side: statistics.median(r[1] for r in rounds) for side, rounds in TIMES.items()}
    ratio = {side: per_job[side] / per_job["processes"] for side in ("dask", "dask-4")}
    benchmark.extra_info.update(start_s=start, per_job_s=per_job, per_job_ratio_over_processes=ratio)
    benchmark.pedantic(lambda: None, rounds=1, iterations=1)
    for side in ("processes", "dask", "dask-4"):
        print(f"\n{side:<10} per job {per_job[side] * 1e3:8.2f} ms (median of {ROUNDS} rounds of {N} jobs; "
              f"rounds: {', '.join(f'{r[1] * 1e3:.1f}' for r in TIMES[side])})  start-up {start[side]:6.2f} s")
    print(f"per job in the steady state, over processes (--jobs 2): dask --jobs 2 {ratio['dask']:.2f} x, "
          f"dask --jobs 4 {ratio['dask-4']:.2f} x")
