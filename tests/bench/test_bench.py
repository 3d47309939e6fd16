"""`poleharness bench`: failed jobs contained, resuming by provenance, suites safe to kill and
to share (claims, workers that die with their parent), per-suite summaries, housekeeping."""

from __future__ import annotations

import csv
import importlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from poleharness.bench import workers
from poleharness.bench.claims import HOST, Claims, Owner
from poleharness.bench.code_hash import code_hash
from poleharness.bench.plan import Planned, plan, stored_key
from poleharness.bench.runner import bench
from poleharness.bench.suite import load
from poleharness.registry.manager import Registry
from poleharness.results import read

from helpers.bench_plugins import OPTIMIZERS, until
from helpers.plugin_factory import install_fake_plugin

FIXED = """
from poleharness import hookimpl
from poleharness.plugins.optimizers.gd import GradientDescent

class Boom(GradientDescent):
    name = "boom"
    description = "fixed: gradient descent"

@hookimpl
def register_optimizers(register):
    register(Boom)
"""


def suite_text(optimizers: list[str], seeds: int) -> str:
    return (f"kind = 'training'\ntasks = ['sin']\noptimizers = {json.dumps(optimizers)}\nseeds = {seeds}\n"
            "max_flops = 3e4\n[[network]]\nlabel = 'small'\nhidden = 2\n")


def install(site: Path, version: str, source: str = OPTIMIZERS, module: str = "ph_test_optimizers") -> None:
    for info in site.glob("ph_test_dist-*.dist-info"):
        shutil.rmtree(info)
    sys.modules.pop(module, None)
    install_fake_plugin(site, "ph-test-dist", version, {"ph-test": module}, {module: source})
    importlib.invalidate_caches()  # importlib.metadata caches what it found on sys.path


@pytest.fixture
def site(tmp_path, monkeypatch):
    """The fake distribution, 'installed' on sys.path (and on PYTHONPATH for subprocesses)."""
    root = tmp_path / "site"
    install(root, "1.0")
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]))
    for name in ("PH_BARRIER", "PH_SLEEP", "PH_COUNTER"):
        monkeypatch.delenv(name, raising=False)
    return root


def write_suite(tmp_path: Path, optimizers: list[str], seeds: int, name: str = "suite") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(suite_text(optimizers, seeds))
    return path


def rows(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(path.open()))


def test_a_failing_job_first_is_contained_recorded_and_retried(cli, site, tmp_path):
    suite, out = write_suite(tmp_path, ["boom", "gd"], 2), tmp_path / "out"
    r = cli("bench", str(suite), "--out", str(out), "--jobs", "1")
    assert r.code == 1
    failed = [line for line in r.err.splitlines() if line.startswith("failed: ")]
    assert len(failed) == 2
    assert all("suite: sin boom seed" in f and "RuntimeError: boom from the plugin" in f for f in failed)
    assert "2 run now, 0 found done, 2 FAILED" in r.out
    assert [p.name.split("-seed")[0] for p in sorted((out / "runs").glob("*.json"))] == ["sin-gd", "sin-gd"]
    records = sorted((out / "runs").glob("*.failed"))
    assert [p.name.split("-seed")[0] for p in records] == ["sin-boom", "sin-boom"]
    record = json.loads(records[0].read_text())
    assert record["error"] == {"kind": "optimizer", "entry": "boom", "plugin": "ph-test",
                               "distribution": "ph-test-dist", "version": "1.0", "type": "RuntimeError",
                               "message": "boom from the plugin"}
    assert "boom from the plugin" in record["traceback"] and record["pid"] == os.getpid()
    assert [(f["label"], f["seed"]) for f in rows(out / "failures.csv")] == [
        ("boom", "0"), ("boom", "1")]
    assert [(s["optimizer"], s["seed"]) for s in rows(out / "summary.csv")] == [("gd", "0"), ("gd", "1")]
    assert rows(out / "summaries" / "suite.failures.csv") == rows(out / "failures.csv")
    assert cli("report", str(out), "--out", str(tmp_path / "fig")).code == 0  # failure records are not results

    again = cli("bench", str(suite), "--out", str(out), "--jobs", "1", "--json")
    info = again.json()
    assert again.code == 1 and (info["ran"], info["reused"], info["retried"], info["failed"]) == (0, 2, 2, 2)
    assert info["failures"][0]["error"]["message"] == "boom from the plugin"

    install(site, "1.1", FIXED, "ph_test_fixed")  # the plugin's author fixes boom
    fixed = cli("bench", str(suite), "--out", str(out), "--jobs", "1", "--json")
    info = fixed.json()
    assert fixed.code == 0 and (info["ran"], info["reused"], info["retried"], info["failed"]) == (2, 2, 2, 0)
    assert not list((out / "runs").glob("*.failed")) and not (out / "failures.csv").exists()
    assert len(rows(out / "summary.csv")) == 4


def test_a_plugin_raising_while_its_job_is_set_up_fails_that_job_only(cli, site, tmp_path):
    suite, out = write_suite(tmp_path, ["fragile", "gd"], 1), tmp_path / "out"
    r = cli("bench", str(suite), "--out", str(out), "--jobs", "1", "--json")
    assert r.code == 1 and [f["error"] for f in r.json()["failures"]] == [{
        "kind": "optimizer", "entry": "fragile", "plugin": "ph-test", "distribution": "ph-test-dist", "version": "1.0",
        "type": "ValueError", "message": "bad init"}]
    assert r.json()["ran"] == 1
    assert "failed: suite: sin fragile seed 0: ValueError: bad init (runs/sin-fragile-seed0-" in r.err
    again = cli("bench", str(suite), "--out", str(out), "--jobs", "1", "--json").json()
    assert (again["ran"], again["reused"], again["retried"], again["failed"]) == (0, 1, 1, 1)


def test_a_job_that_kills_its_worker_or_raises_in_one_is_contained(cli, site, tmp_path):
    suite, out = write_suite(tmp_path, ["die", "boom", "gd"], 1), tmp_path / "out"
    r = cli("bench", str(suite), "--out", str(out), "--jobs", "2", "--json")
    info = r.json()
    assert r.code == 1 and (info["ran"], info["failed"]) == (1, 2)
    errors = {f["job"]: f["error"]["type"] for f in info["failures"]}
    assert errors == {"suite: sin die seed 0": "WorkerDied", "suite: sin boom seed 0": "RuntimeError"}
    assert [s["optimizer"] for s in rows(out / "summary.csv")] == ["gd"]


def test_a_document_ending_in_error_is_a_failure_not_a_result(registry, tmp_path, monkeypatch):
    real = workers.run_job
    error = {"kind": "optimizer", "entry": "scg", "plugin": "scg", "distribution": "poleharness", "version": "0.1.0",
             "type": "ZeroDivisionError", "message": "division by zero"}

    def run(job, registry, command):
        document, trace = real(job, registry, command)
        if job.spec.optimizer == "rprop":
            return {**document, "metrics": {}}, trace  # not a valid document
        if job.spec.optimizer == "scg":
            return {**document, "stop_reason": "error", "error": error}, trace
        return document, trace

    jobs = load(write_suite(tmp_path, ["gd", "scg", "rprop"], 1))
    monkeypatch.setattr(workers, "run_job", run)
    result = bench(jobs, registry, tmp_path / "out", ["test"], workers=1)
    assert result.ran == 1 and [f.error for f in result.failures][0] == error
    assert result.failures[1].error["type"] == "InvalidResult" and "metrics" in result.failures[1].error["message"]
    row = rows(tmp_path / "out" / "failures.csv")[0]
    assert (row["error"], row["message"], row["provider"]) == ("ZeroDivisionError", "division by zero",
                                                               "scg poleharness 0.1.0")
    assert [p.name.split("-seed")[0] for p in (tmp_path / "out" / "runs").glob("*.json")] == ["sin-gd"]


def test_a_plugin_version_bump_reruns_exactly_its_jobs(cli, site, tmp_path):
    suite, out = write_suite(tmp_path, ["bumpy", "gd"], 2), tmp_path / "out"
    first = cli("bench", str(suite), "--out", str(out), "--jobs", "1", "--json").json()
    assert (first["ran"], first["reused"], first["stale"]) == (4, 0, 0)
    keys = {p.name: read(p)["resume_key"] for p in (out / "runs").glob("*.json")}
    assert len(set(keys.values())) == 4 and all(len(k) == 32 for k in keys.values())

    install(site, "1.1")
    r = cli("bench", str(suite), "--out", str(out), "--jobs", "1")
    assert r.code == 0
    assert "2 run now, 2 found done, 2 rerun because their plugins' versions or the harness changed" in r.out
    rerun = {p.name for p in (out / "runs").glob("*.json") if read(p)["resume_key"] != keys[p.name]}
    assert sorted(n.split("-seed")[0] for n in rerun) == ["sin-bumpy", "sin-bumpy"] and set(keys) >= rerun

    install(site, "1.2")
    kept = cli("bench", str(suite), "--out", str(out), "--jobs", "1", "--reuse-stale", "--json").json()
    assert (kept["ran"], kept["reused"], kept["stale_reused"], kept["stale"]) == (0, 4, 2, 0)
    again = cli("bench", str(suite), "--out", str(out), "--jobs", "1", "--json").json()
    assert (again["ran"], again["reused"], again["stale"]) == (2, 2, 2)


def test_a_change_of_the_harness_code_reruns_everything(registry, tmp_path, monkeypatch):
    import poleharness.bench.plan as bench_module

    jobs = load(write_suite(tmp_path, ["gd"], 2))
    assert bench(jobs, registry, tmp_path / "out", ["test"], workers=1).ran == 2
    assert bench(jobs, registry, tmp_path / "out", ["test"], workers=1).reused == 2
    digest = code_hash()
    assert len(digest) == 16 and int(digest, 16) >= 0 and code_hash() is digest
    monkeypatch.setattr(bench_module, "code_hash", lambda: "0" * 16)
    result = bench(jobs, registry, tmp_path / "out", ["test"], workers=1)
    assert (result.ran, result.stale, result.reused) == (2, 2, 0)


def test_the_stored_key_follows_the_documents_provenance(registry, tmp_path):
    """Once documents record provenance (indirect entries included), the key bench expects is
    computed from the providers it names, at their current versions."""
    (p,) = plan(load(write_suite(tmp_path, ["gd"], 1)), registry, tmp_path)
    assert stored_key(p, {}, registry) == p.resume_key  # no provenance: the job's direct entries
    def entry(kind, name, version):
        return {"kind": kind, "name": name, "plugin": name, "distribution": "poleharness", "version": version}
    current = registry.entry("optimizers", "gd").plugin.version
    provenance = {"task": entry("tasks", "sin", current), "optimizer": entry("optimizers", "gd", current),
                  "uses": [entry("optimizers", "scg", current)]}
    key = stored_key(p, {"provenance": provenance}, registry)
    assert key != p.resume_key  # the inner optimizer counts
    from poleharness.bench.plan import recorded_providers, resume_key

    provenance["uses"][0] = entry("optimizers", "scg", "0.0.1")  # written by an older version
    assert resume_key(p.run_id, recorded_providers({"provenance": provenance})) != key
    assert stored_key(p, {"provenance": provenance}, registry) == key


def _children(pid: int) -> set[int]:
    """Live processes whose parent is `pid` (from /proc)."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.add(int(stat.parent.name))
    return found


def _workers(pid: int) -> set[int]:
    """The pool's worker processes among the children of `pid` (not its resource tracker)."""
    found = set()
    for child in _children(pid):
        try:
            if b"spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes():
                found.add(child)
        except OSError:
            pass
    return found


def _claimants(out: Path) -> set[int]:
    """The pids holding claims in `out`."""
    pids = set()
    for path in (out / "claims").glob("*.claim"):
        try:
            pids.add(json.loads(path.read_text())["pid"])
        except (OSError, ValueError, KeyError):
            pass  # just released, or being written
    return pids


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _bench_process(suite: Path, out: Path, jobs: int, log: Path, **env: str) -> subprocess.Popen:
    """`poleharness bench ... --json` in a process of its own, its output to files (`log`.out,
    `log`.err: not pipes, which a surviving worker would hold open)."""
    with open(f"{log}.out", "w") as stdout, open(f"{log}.err", "w") as stderr:
        return subprocess.Popen(
            [sys.executable, "-m", "poleharness", "bench", str(suite), "--out", str(out), "--jobs", str(jobs),
             "--json"],
            env={**os.environ, **env}, stdout=stdout, stderr=stderr)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_kill_9_of_bench_leaves_no_worker_and_no_partial_file_and_resumes(cli, site, tmp_path):
    suite, out, hold = write_suite(tmp_path, ["slow"], 8), tmp_path / "out", tmp_path / "hold"
    process = _bench_process(suite, out, 2, tmp_path / "bench", PH_SLEEP="0.5", PH_HOLD=str(hold))
    try:
        until(lambda: list((out / "runs").glob("*.json")), 60, "a first result")
        hold.touch()  # the jobs now running last a minute, unless their worker dies
        workers = until(lambda: _children(process.pid) if len(_workers(process.pid)) == 2 else None, 10, "the workers")
        time.sleep(0.6)  # the workers are inside their held jobs
    finally:
        process.kill()  # SIGKILL: no cleanup of any kind in the parent
        process.wait()
    assert process.returncode == -signal.SIGKILL
    until(lambda: not any(_alive(pid) for pid in workers), 5, f"workers {sorted(workers)} to die with their parent")
    hold.unlink()
    done = list((out / "runs").glob("*.json"))
    assert 0 < len(done) < 8
    for path in done:  # whole documents, each with its CSV (written first)
        read(path)
        assert path.with_suffix(".csv").exists()
    assert list((out / "claims").glob("*.claim"))  # the dead process's claims are left behind...
    resumed = cli("bench", str(suite), "--out", str(out), "--jobs", "1", "--json").json()
    assert (resumed["ran"], resumed["reused"], resumed["failed"]) == (8 - len(done), len(done), 0)
    assert not list((out / "claims").glob("*.claim")) and not list(out.rglob(".*.tmp"))  # ...and taken over
    assert len(rows(out / "summary.csv")) == 8


def test_two_bench_processes_on_one_out_compute_each_job_once(site, tmp_path):
    suite = write_suite(tmp_path, ["slow"], 6)
    out, counter, barrier = tmp_path / "out", tmp_path / "count", tmp_path / "go"
    env = {"PH_BARRIER": str(barrier), "PH_COUNTER": str(counter), "PH_SLEEP": "0.2"}
    processes = [_bench_process(suite, out, 1, tmp_path / f"bench{i}", **env) for i in range(2)]
    try:  # both have claimed a job (so they overlap) before any job may finish
        until(lambda: len(_claimants(out)) == 2, 60, "both processes to claim a job")
        barrier.touch()
        codes = [p.wait(timeout=120) for p in processes]
    finally:
        for p in processes:
            p.kill()
    assert codes == [0, 0], [Path(f"{tmp_path}/bench{i}.err").read_text() for i in range(2)]
    infos = [json.loads(Path(f"{tmp_path}/bench{i}.out").read_text()) for i in range(2)]
    lines = counter.read_text().splitlines()
    assert len(lines) == 6 and len({line.split()[1] for line in lines}) == 6  # each job computed once
    assert len({line.split()[0] for line in lines}) == 2  # by both processes
    assert sum(i["ran"] for i in infos) == 6 and sum(i["by_other"] for i in infos) >= 1
    assert all(i["ran"] + i["reused"] + i["by_other"] == 6 and i["failed"] == 0 for i in infos)
    assert len(rows(out / "summary.csv")) == 6 and len(list((out / "runs").glob("*.json"))) == 6
    assert not list((out / "claims").glob("*.claim"))


def test_summaries_are_kept_per_suite(cli, tmp_path):
    a, b, out = write_suite(tmp_path, ["gd"], 2, "a"), write_suite(tmp_path, ["rprop"], 1, "b.x"), tmp_path / "out"
    assert cli("bench", str(a), "--out", str(out), "--jobs", "1").code == 0
    assert cli("bench", str(b), "--out", str(out), "--jobs", "1").code == 0
    assert sorted(p.name for p in (out / "summaries").iterdir()) == ["a.csv", "b-x.csv"]
    assert [(r["suite"], r["optimizer"]) for r in rows(out / "summary.csv")] == [("a", "gd"), ("a", "gd"),
                                                                                 ("b.x", "rprop")]
    assert cli("bench", str(a), "--out", str(out), "--jobs", "1", "--seeds", "1").code == 0  # replaces a's rows only
    assert [(r["suite"], r["seed"]) for r in rows(out / "summary.csv")] == [("a", "0"), ("b.x", "0")]


def test_a_control_row_counts_its_successful_trials_and_older_rows_combine(cli, tmp_path):
    """`successes` counts the trials that ended in success (figure 6.4's runs go on after one); a
    suite's summary written before the column existed still joins control-summary.csv, its cell
    empty."""
    out = tmp_path / "out"
    for name, seed in (("a", 0), ("b", 1)):
        (tmp_path / f"{name}.toml").write_text(
            'kind = "control"\nplant = "barto"\nlearner = "random-search"\nstart = "perturbed-barto"\n'
            f'seeds = 1\nfirst_seed = {seed}\nmax_trials = 300\nmax_steps = 20\nstop_on_success = false\n')
    assert cli("bench", str(tmp_path / "a.toml"), "--out", str(out), "--jobs", "1").code == 0
    (row,) = rows(out / "control-summary.csv")
    document = read(out / row["file"])
    assert int(row["successes"]) == sum(t["ended"] == "max_steps" for t in document["trials"]) > 0
    old = out / "summaries" / "a.control.csv"
    lines = old.read_text().splitlines()
    old.write_text("\n".join(line.rsplit(",", 1)[0] for line in lines) + "\n")  # the header before `successes`
    assert cli("bench", str(tmp_path / "b.toml"), "--out", str(out), "--jobs", "1").code == 0
    combined = rows(out / "control-summary.csv")
    assert [(r["suite"], r["successes"] == "") for r in combined] == [("a", True), ("b", False)]


def test_an_invalid_suite_creates_no_out_folder(cli, tmp_path):
    suite = write_suite(tmp_path, ["gd", "nope"], 1)
    r = cli("bench", str(suite), "--out", str(tmp_path / "out"))
    assert r.code == 2 and "unknown optimizer 'nope'" in r.err and not (tmp_path / "out").exists()


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def _claim(out: Path, key: str, pid: int) -> Path:
    path = out / "claims" / f"{key}.claim"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"pid": pid, "host": HOST}))
    return path


def test_claims_are_exclusive_and_stale_ones_are_taken_over(tmp_path):
    live = _claim(tmp_path, "a" * 16, os.getppid())
    _claim(tmp_path, "b" * 16, _dead_pid())
    claims = Claims(tmp_path)
    assert claims.take("a" * 16) == Owner(os.getppid(), HOST) and claims.owner("a" * 16) == Owner(os.getppid(), HOST)
    assert claims.take("b" * 16) is None
    assert json.loads((tmp_path / "claims" / ("b" * 16 + ".claim")).read_text())["pid"] == os.getpid()
    assert claims.take("c" * 16) is None and claims.held == {"b" * 16, "c" * 16}
    assert Owner(1, "elsewhere").alive()  # another host's claim cannot be checked: it counts as live
    assert not Owner(os.getppid(), HOST, "1").alive()  # that pid now belongs to a process started later
    claims.release_all()
    assert sorted(p.name for p in (tmp_path / "claims").iterdir()) == [live.name]


def test_leftovers_are_cleaned_at_start(tmp_path):
    (tmp_path / "runs").mkdir()
    young, old = tmp_path / "runs" / ".x.json.abc.tmp", tmp_path / "runs" / ".y.csv.def.tmp"
    for path in (young, old):
        path.write_text("partial")
    os.utime(old, (time.time() - 3600, time.time() - 3600))
    stale = _claim(tmp_path, "d" * 16, _dead_pid())
    live = _claim(tmp_path, "e" * 16, os.getppid())
    assert Claims(tmp_path).clean() == 2  # another process is at work: only what it cannot be writing
    assert young.exists() and not old.exists() and not stale.exists() and live.exists()
    live.unlink()
    assert Claims(tmp_path).clean() == 1 and not young.exists()


def test_planned_jobs_name_their_files_and_keys(registry, tmp_path):
    planned = plan(load(write_suite(tmp_path, ["gd", "scg"], 1)), registry, tmp_path)
    assert all(isinstance(p, Planned) for p in planned) and len({p.resume_key for p in planned}) == 2
    assert [p.failure_path.name.split("-seed")[0] for p in planned] == ["sin-gd", "sin-scg"]
    assert planned[0].providers == ({"kind": "tasks", "name": "sin", "plugin": "functions",
                                     "distribution": "poleharness",
                                     "version": registry.entry("tasks", "sin").plugin.version},
                                    {"kind": "optimizers", "name": "gd", "plugin": "gd", "distribution": "poleharness",
                                     "version": registry.entry("optimizers", "gd").plugin.version})


def test_a_job_another_live_process_claimed_is_waited_for_then_taken_over(registry, tmp_path):
    import threading

    planned = plan(load(write_suite(tmp_path, ["gd"], 2)), registry, tmp_path / "out")
    claim = _claim(tmp_path / "out", planned[1].run_id, os.getppid())  # a live process: not stale
    said: list[str] = []

    def release_when_waited_for() -> None:  # the other process ends without finishing it
        until(lambda: said, 60, "the wait to be announced")
        claim.unlink()

    thread = threading.Thread(target=release_when_waited_for)
    thread.start()
    result = bench([p.job for p in planned], registry, tmp_path / "out", ["test"], workers=1, say=said.append)
    thread.join()
    assert said == [f"1 job claimed by another bench process (pid {os.getppid()}), waiting"]
    assert (result.ran, result.by_other, result.failures) == (2, 0, [])


def test_suites_that_share_a_run_compute_it_once(cli, tmp_path):
    folder = tmp_path / "suites"
    folder.mkdir()
    for name in ("one", "two"):
        write_suite(folder, ["gd"], 1, name)
    info = cli("bench", str(folder), "--out", str(tmp_path / "out"), "--jobs", "2", "--json").json()
    assert (info["jobs"], info["runs"], info["ran"]) == (2, 1, 1)
    assert [(r["suite"], r["run_id"]) for r in rows(tmp_path / "out" / "summary.csv")] == [
        ("one", info_id := rows(tmp_path / "out" / "summary.csv")[0]["run_id"]), ("two", info_id)]


def test_a_worker_death_found_at_the_next_submit_is_contained(site, tmp_path, monkeypatch):
    """The pool may only notice a dead worker when the next job is submitted (a race of the
    real pool, made deterministic here): that job is innocent and runs later."""
    import threading
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool

    import poleharness.bench.runner as bench_module

    registry = Registry.load(strict=True)

    class Pool:  # runs jobs at once, except `die`, whose worker is found dead at the next submit (or in 0.5 s)
        def __init__(self) -> None:
            self.dying: Future | None = None
            self.lock = threading.Lock()

        def _notice(self) -> bool:
            with self.lock:
                if self.dying is not None and not self.dying.done():
                    self.dying.set_exception(BrokenProcessPool("a worker died"))
                return self.dying is not None

        def submit(self, job, command) -> Future:
            if self._notice():
                raise BrokenProcessPool("the pool is not usable anymore")
            future: Future = Future()
            if job.spec.optimizer == "die":
                self.dying = future
                threading.Timer(0.5, self._notice).start()
            else:
                try:
                    future.set_result(workers.run_job(job, registry, command))
                except Exception as exc:
                    future.set_exception(exc)
            return future

        def shutdown(self) -> None:
            self._notice()

    monkeypatch.setattr(bench_module._Runner, "_executor", lambda self: Pool())
    result = bench(load(write_suite(tmp_path, ["die", "boom", "gd"], 1)), registry, tmp_path / "out", ["test"],
                   workers=2)
    assert result.ran == 1 and {f.planned.job.spec.optimizer: f.error["type"] for f in result.failures} == {
        "die": "WorkerDied", "boom": "RuntimeError"}


def test_a_failed_control_job_is_listed_beside_the_control_summary(registry, tmp_path, monkeypatch):
    suite = tmp_path / "control.toml"
    suite.write_text("kind = 'control'\nplant = 'barto'\nlearner = 'linear'\nseeds = 2\n"
                     "max_trials = 1\nmax_steps = 10\n")
    real = workers.run_job

    def run(job, registry, command):
        if job.spec.seed == 1:
            raise FloatingPointError("the learner overflowed")
        return real(job, registry, command)

    monkeypatch.setattr(workers, "run_job", run)
    result = bench(load(suite), registry, tmp_path / "out", ["test"], workers=1)
    assert result.first_summary == tmp_path / "out" / "control-summary.csv" and result.ran == 1
    assert [(r["plant"], r["learner"], r["seed"]) for r in rows(result.first_summary)] == [("barto", "linear", "0")]
    (row,) = rows(tmp_path / "out" / "failures.csv")
    assert (row["suite"], row["subject"], row["label"], row["name"], row["seed"], row["error"], row["message"]) == (
        "control", "barto", "linear", "linear", "1", "FloatingPointError", "the learner overflowed")
    assert sorted(p.name for p in (tmp_path / "out" / "summaries").iterdir()) == ["control.control.csv",
                                                                                  "control.failures.csv"]


PARENT = """
import multiprocessing, os, sys, time
from pathlib import Path

def child(parent, armed):
    sys.platform = "other"  # not Linux: the portable way, a thread watching the parent's pid
    from poleharness.bench.workers import _die_with
    _die_with(parent)
    Path(armed).touch()
    time.sleep(60)

if __name__ == "__main__":
    process = multiprocessing.get_context("spawn").Process(target=child, args=(os.getpid(), sys.argv[1]))
    process.start()
    print(process.pid, flush=True)
    time.sleep(60)
"""


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_without_pdeathsig_a_worker_still_dies_with_its_parent(tmp_path):
    script, armed = tmp_path / "parent.py", tmp_path / "armed"
    script.write_text(PARENT)
    parent = subprocess.Popen([sys.executable, str(script), str(armed)], stdout=subprocess.PIPE, text=True)
    try:
        child = int(parent.stdout.readline())
        until(armed.exists, 60, "the child to watch its parent")
    finally:
        parent.kill()
        parent.wait()
        parent.stdout.close()
    until(lambda: not _alive(child), 5, "the child to die with its parent")
