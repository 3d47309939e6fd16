"""The reference runs (results/reference-runs.json, poleharness.checks.reference) in subprocesses, as a
user's machine starts the harness: with numpy's NPY_* variables unset, with every dispatch target
this CPU has requested, and with the opt-out. Wherever the result says pinned, every run must equal
the file; the opt-out must say pinned false. OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE stay as the
machine set them (poleharness.numerics)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

from poleharness.checks.reference import SHIPPED, differences, load, outcome
from poleharness.numerics import NUMPY_VARIABLE, OPT_OUT


def _clean() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if not k.startswith("NPY_") and k != OPT_OUT}


def _every_target() -> str:
    """numpy's dispatch targets this CPU has, asked of numpy left to its own dispatch."""
    code = ("from numpy._core._multiarray_umath import __cpu_dispatch__ as d, __cpu_features__ as f; "
            "print(' '.join(t for t in d if f.get(t)))")
    return subprocess.run([sys.executable, "-c", code], env=_clean(), capture_output=True, text=True,
                          check=True).stdout.strip()


@pytest.fixture(scope="module")
def reports() -> dict[str, dict]:
    """`poleharness check reference --json` under each condition, the three run side by side."""
    every = _every_target()
    conditions = {"unset": _clean(), "every feature": {**_clean(), **({NUMPY_VARIABLE: every} if every else {})},
                  "opt-out": {**_clean(), OPT_OUT: "1"}}
    started = {name: subprocess.Popen([sys.executable, "-m", "poleharness", "check", "reference", "--json"], env=env,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
               for name, env in conditions.items()}
    done = {}
    for name, process in started.items():
        out, err = process.communicate(timeout=600)
        assert process.returncode in (0, 1), f"{name}: exit {process.returncode}: {err[-2000:]}"
        done[name] = json.loads(out)
    return done


def test_the_pinned_runs_equal_the_file(reports):
    pinned = {name: r for name, r in reports.items() if r["numerics"]["pinned"]}
    assert "unset" in pinned or reports["unset"]["numerics"]["machine"] != "x86_64"
    for name, report in pinned.items():
        assert report["equal"], f"{name}: " + "; ".join(d for r in report["runs"] for d in r["differences"])
        assert [r["name"] for r in report["runs"]] == [e["name"] for e in load(SHIPPED)["runs"]]


def test_the_opt_out_says_not_pinned(reports):
    assert reports["opt-out"]["numerics"]["pinned"] is False


def test_the_file_holds_the_main_job_the_newer_learners_and_both_activations():
    runs = load(SHIPPED)["runs"]
    learners = {e["spec"].get("learner") for e in runs}
    assert {"predictor", "predictor-eb", "bayesopt", "cma-es", "model-based"} <= learners
    assert {e["spec"].get("activation") for e in runs if e["kind"] == "training"} == {"tanh", "logsig"}
    main = next(e for e in runs if e["name"] == "main-job")
    assert main["spec"]["learner"] == "predictor" and main["spec"]["plant"] == "barto" and main["spec"]["seed"] == 0


def test_a_changed_bit_is_a_difference():
    document = {"stop_reason": "success", "metrics": {"trials": 3, "flops": 10, "wall_s": 1.0},
                "trials": [{"steps": 5, "seconds": 0.1}]}
    base = outcome(document)
    assert "wall_s" not in base["metrics"]
    later = outcome({**document, "metrics": {**document["metrics"], "wall_s": 9.0}})
    assert differences(base, later) == []
    moved = outcome({**document, "trials": [{"steps": 5, "seconds": math.nextafter(0.1, 1.0)}]})
    assert differences(base, moved) == [f"trials: {base['trials']!r} != {moved['trials']!r}"]
    assert differences(base, outcome({**document, "metrics": {**document["metrics"], "flops": 11}})) == [
        "metrics.flops: 10 != 11"]
