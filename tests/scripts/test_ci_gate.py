"""The CI recipe run locally: scripts/ci-gate (what .github/workflows/leaderboard.yml runs) on the
CI suite tasks/ci. The main branch's results are benched once; the unchanged code passes, and each
of three degraded pull requests (ase-ace's alpha 0.01 or gamma 0.5, linear's k_theta -5, each given
as the learner's parameter, which `compare --ignore-params` judges as a changed default) fails,
naming its cell and only its cell."""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

import pytest

from poleharness.bench.suite import discover, load
from poleharness.bench.summaries import read_summary

from helpers.paths import ROOT

SUITE = ROOT / "tasks" / "ci"
WORKFLOW = ROOT / ".github" / "workflows" / "leaderboard.yml"
COMMAND = f"{sys.executable} -m poleharness"


def _gate(suite: Path, base: Path, tmp_path: Path, summary: Path | None = None) -> tuple[int, dict, Path, str]:
    """scripts/ci-gate SUITE BASE NEW SITE 10, as the workflow runs it (with --jobs 2)."""
    site = tmp_path / "site"
    env = {**os.environ, "POLEHARNESS": COMMAND, "BENCH_JOBS": "2"}
    env.pop("GITHUB_STEP_SUMMARY", None)
    if summary is not None:
        env["GITHUB_STEP_SUMMARY"] = str(summary)
    done = subprocess.run([str(ROOT / "scripts" / "ci-gate"), str(suite), str(base), str(tmp_path / "new-out"),
                           str(site), "10"], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode in (0, 1), done.stderr
    return done.returncode, json.loads((site / "compare.json").read_text()), site, done.stdout

ASE_ACE_CELL = "ase-ace on barto from barto, 200 trials of 10000 steps"  # compare's labels of the two cells
LINEAR_CELL = "linear on barto from random, 5 trials of 100000 steps"


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    """The main branch's results of the CI suite (this checkout's code)."""
    out = tmp_path_factory.mktemp("gate") / "base-out"
    subprocess.run([*COMMAND.split(), "bench", str(SUITE), "--out", str(out), "--jobs", "2"], check=True,
                   capture_output=True, timeout=600)
    return out


def test_every_cell_of_the_ci_suite_has_seeds_and_trials_to_spare(base):
    """Each cell runs at least 10 seeds and succeeds well inside its trial budget, so a lost
    success and a slower one can both show (a cell at its cap could only lose successes)."""
    rows = read_summary(base / "control-summary.csv")
    budgets = {job.entry_label: job.spec.budget.max_trials for path in discover(SUITE) for job in load(path)}
    assert sorted(budgets) == ["ase-ace", "linear"]
    for cell, max_trials in budgets.items():
        outcomes = [int(r["trials_to_success"]) if r["trials_to_success"] else max_trials + 1
                    for r in rows if r["learner"] == cell]
        assert len(outcomes) >= 10
        assert statistics.median(outcomes) <= max_trials / 2


def test_the_unchanged_code_passes_writes_the_job_summary_and_publishes_index_html(base, tmp_path):
    summary = tmp_path / "step-summary.md"
    summary.write_text("earlier step\n")
    code, comparison, site, log = _gate(SUITE, base, tmp_path, summary)
    assert code == 0, log
    assert [c["verdict"] for c in comparison["cells"]] == ["no significant change"] * 2
    assert comparison["failing"] == []
    written = summary.read_text()
    assert written.startswith("earlier step\n")  # appended, as GitHub expects of every step
    assert written[len("earlier step\n"):] == (site / "compare.md").read_text()
    assert f"| {ASE_ACE_CELL} |" in written and f"| {LINEAR_CELL} |" in written
    assert (site / "index.html").read_bytes() == (site / "leaderboard.html").read_bytes()


def _pull_request(tmp_path: Path, cell: str, params: str) -> Path:
    """tasks/ci with `params` set for `cell`'s learner, as a pull request changing its default would."""
    suite = tmp_path / "suite"
    shutil.copytree(SUITE, suite)
    with (suite / f"{cell}.toml").open("a") as f:
        f.write(f"\n[params]\n{params}\n")
    return suite


@pytest.mark.parametrize(("cell", "params"), [("ase-ace", "alpha = 0.01"), ("ase-ace", "gamma = 0.5"),
                                              ("linear", "k_theta = -5.0")])
def test_a_degraded_pull_request_fails_the_gate_on_its_cell(base, tmp_path, cell, params):
    code, comparison, _site, log = _gate(_pull_request(tmp_path, cell, params), base, tmp_path)
    assert code == 1, log
    label = {"ase-ace": ASE_ACE_CELL, "linear": LINEAR_CELL}[cell]
    assert comparison["failing"] == [label]
    verdicts = {c["label"]: c["verdict"] for c in comparison["cells"]}
    assert verdicts == {ASE_ACE_CELL: "no significant change", LINEAR_CELL: "no significant change", label: "worse"}


def test_the_workflow_runs_the_gate_on_the_ci_suite_caches_pip_and_passes_actionlint():
    workflow = WORKFLOW.read_text()
    assert "new/scripts/ci-gate new/tasks/ci base-out new-out site 10" in workflow
    assert "base/poleharness bench base/tasks/ci --out base-out" in workflow
    assert "cache: pip" in workflow
    actionlint = Path(sys.executable).with_name("actionlint")
    done = subprocess.run([str(actionlint), "-no-color", str(WORKFLOW)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


def test_actionlint_catches_a_broken_workflow(tmp_path):
    """The check above can fail: a step that uses an input the action does not have."""
    broken = tmp_path / "broken.yml"
    broken.write_text(WORKFLOW.read_text().replace("path: new\n", "path: new\n          no_such_input: 1\n", 1))
    actionlint = Path(sys.executable).with_name("actionlint")
    done = subprocess.run([str(actionlint), "-no-color", str(broken)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 1 and 'input "no_such_input" is not defined' in done.stdout


def test_bad_usage_is_exit_2(tmp_path):
    done = subprocess.run([str(ROOT / "scripts" / "ci-gate"), "only-one"], capture_output=True, text=True)
    assert done.returncode == 2 and done.stderr.startswith("usage: scripts/ci-gate")
