"""A third-party plugin plugs in through its entry point alone, without touching the core.

tests/example_plugin is a separate distribution, `poleharness-ice` 0.3.0, with one entry of every
kind (docs/plugins.md). It is installed, offline, into a throwaway virtual environment that sees
the project's own environment through a .pth file; the CLI there must list, show, run, record,
train, bench and conformance-check its entries beside the built-ins, its result documents must name
its distribution and version, and the project's own environment must not know it.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import site
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from helpers.paths import TESTS

EXAMPLE = TESTS / "example_plugin"
DIST, VERSION = "poleharness-ice", "0.3.0"
ENTRIES = {("plants", "ice"), ("plants", "ice-rig"), ("learners", "ice-ase"), ("learners", "one-plus-one"),
           ("optimizers", "backtrack"), ("tasks", "saddle"), ("decoders", "ice81")}
PROVIDER = {"name": "ice", "distribution": DIST, "version": VERSION}
BUILTIN_VERSION = importlib.metadata.version("poleharness")
#: A bench folder mixing built-in and plugin entries, in a training and a control suite.
SUITES = {
    "mixed-training.toml": """
kind = "training"
tasks = ["sin", "saddle"]
optimizers = ["gd", "backtrack"]
seeds = 1
max_flops = 2e4
""",
    "mixed-control.toml": """
kind = "control"
plant = "ice"
learner = "ase-ace"
seeds = 1
max_trials = 3
max_steps = 200
[[variant]]
label = "ase-ace-ice81"
params = {decoder = "ice81"}
[[variant]]
label = "ice-ase"
learner = "ice-ase"
[[variant]]
label = "one-plus-one"
learner = "one-plus-one"
""",
}

def _env() -> dict[str, str]:
    """The environment without pip configuration (no index, no find-links) and strict plugins."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PIP_") and k != "PYTHONPATH"}
    return env | {
        "PIP_CONFIG_FILE": os.devnull,
        "PIP_DISABLE_PIP_VERSION_CHECK": "1",
        "POLEHARNESS_STRICT_PLUGINS": "1",
    }


def _run(cmd: list[str | Path], cwd: Path, check: bool = True) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(
        [str(c) for c in cmd], cwd=cwd, env=_env(), capture_output=True, text=True, timeout=180
    )
    if check and done.returncode != 0:
        pytest.fail(f"{' '.join(map(str, cmd))} exited {done.returncode}\n{done.stdout}\n{done.stderr}")
    return done


def _plants(python: str | Path, cwd: Path) -> dict[str, dict]:
    listed = json.loads(_run([python, "-m", "poleharness", "list", "plants", "--json"], cwd).stdout)
    return {entry["name"]: entry for entry in listed}


@pytest.fixture(scope="module")
def ice_venv(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(python of a temporary venv with poleharness-ice installed, an empty working directory)."""
    root = tmp_path_factory.mktemp("third_party")
    work = root / "work"
    work.mkdir()
    venv = root / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], root)
    python = venv / "bin" / "python"
    where = _run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], root)
    purelib = Path(where.stdout.strip())

    # The project's environment, .pth files included (the editable poleharness is a .pth finder).
    ours = dict.fromkeys(site.getsitepackages() + [sysconfig.get_paths()[k] for k in ("purelib", "platlib")])
    lines = [f"import site; site.addsitedir({d!r})" for d in ours if Path(d).is_dir()]
    (purelib / "_poleharness_parent.pth").write_text("\n".join(lines) + "\n")

    src = root / "example_plugin"  # build/ and *.egg-info land here, not in the source tree
    shutil.copytree(EXAMPLE, src, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    # --no-build-isolation: the build uses the project environment's setuptools (the dev extra
    # pins one that builds wheels itself), so nothing is fetched.
    _run([python, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index", src], work)
    return python, work


def _cli(python: Path, work: Path, *args: str | Path) -> subprocess.CompletedProcess[str]:
    return _run([python, "-m", "poleharness", *args], work)


def _names_provider(document: dict) -> None:
    """A result document lists the example's plugin, and its `provenance` names, for every entry
    the run used, the distribution that provided it: the example's (and its version) for the
    example's entries, poleharness for the built-ins."""
    assert PROVIDER in document["plugins"]
    provenance = document["provenance"]
    used = [v for k, v in provenance.items() if k != "uses"] + provenance["uses"]
    for p in used:
        ours = (p["kind"], p["name"]) in ENTRIES
        assert (p["distribution"], p["version"]) == ((DIST, VERSION) if ours else ("poleharness", BUILTIN_VERSION)), p


def test_every_entry_is_listed_with_its_distribution(ice_venv: tuple[Path, Path]) -> None:
    python, work = ice_venv
    listed = json.loads(_cli(python, work, "list", "--json").stdout)
    ours = {(e["kind"], e["name"]): e for e in listed if e["distribution"] == DIST}
    assert set(ours) == ENTRIES
    assert {(e["plugin"], e["version"]) for e in ours.values()} == {("ice", VERSION)}
    ice = ours[("plants", "ice")]
    assert ice["description"] == "Cart-pole on ice: the frictionless cart-pole (eqs B.23-B.24 without friction)"
    assert any(e["name"] == "barto" and e["distribution"] == "poleharness" for e in listed)


def test_entries_are_shown(ice_venv: tuple[Path, Path]) -> None:
    python, work = ice_venv
    shown = json.loads(_cli(python, work, "show", "learner", "ice-ase", "--json").stdout)
    assert (shown["distribution"], shown["version"], shown["plugin"]) == (DIST, VERSION, "ice")
    assert [p["name"] for p in shown["parameters"]] == ["alpha", "delta", "noise", "force"]
    text = _cli(python, work, "show", "plant", "ice-rig").stdout
    assert f"ice-rig (plant, plugin ice, {DIST} {VERSION})" in text and "force_limit" in text


@pytest.mark.parametrize(("plant", "learner", "params"), [
    ("ice", "linear", []),
    ("ice-rig", "ice-ase", []),
    ("barto", "one-plus-one", []),
    ("ice", "ase-ace", ["--param", "decoder=ice81"]),
])
def test_entries_run_beside_builtins(ice_venv: tuple[Path, Path], plant: str, learner: str, params: list[str]) -> None:
    python, work = ice_venv
    done = _cli(python, work, "run", "--plant", plant, "--learner", learner, *params, "--max-trials", "3",
                "--max-steps", "300", "--out", work / "out" / f"{plant}-{learner}", "--json")
    document = json.loads(done.stdout)
    assert (document["plant"]["name"], document["learner"]["name"]) == (plant, learner)
    assert document["stop_reason"] in ("success", "max_trials", "converged")
    _names_provider(document)


def test_the_ice_plant_equals_barto_without_friction(ice_venv: tuple[Path, Path]) -> None:
    """The example's own compiled physics against the built-in cart-pole with friction zeroed."""
    python, work = ice_venv
    script = """
import numpy as np
from poleharness.plugins.plants.barto import Barto
from poleharness_ice.plant import Ice
states = np.random.default_rng(1).uniform(-0.2, 0.2, (64, 4))
forces = np.random.default_rng(2).uniform(-10, 10, 64)
gap = np.abs(Ice().step(states, forces) - Barto(mu_p=0.0, mu_r=0.0).step(states, forces)).max()
print(gap)
"""
    assert float(_run([python, "-c", script], work).stdout) < 1e-12


def test_a_live_plant_records_a_trajectory(ice_venv: tuple[Path, Path]) -> None:
    python, work = ice_venv
    out = work / "rig.csv"
    info = json.loads(_cli(python, work, "trajectory", "--plant", "ice-rig", "--learner", "linear", "--steps", "50",
                           "--out", out, "--json").stdout)
    assert info == {"file": str(out), "rows": 50, "collapsed": False, "start": "perturbed-barto"}
    assert out.read_text().splitlines()[0] == "t,theta,theta_dot,x,x_dot,u"


def test_the_optimizer_and_task_train(ice_venv: tuple[Path, Path]) -> None:
    python, work = ice_venv
    document = json.loads(_cli(python, work, "train", "--task", "saddle", "--optimizer", "backtrack",
                               "--max-flops", "1e5", "--out", work / "train", "--json").stdout)
    assert (document["task"]["name"], document["optimizer"]["name"]) == ("saddle", "backtrack")
    assert document["stop_reason"] == "flops" and document["metrics"]["flops"] <= 1e5
    assert document["curve"][-1]["objective"] < document["curve"][0]["objective"]
    _names_provider(document)


def test_bench_mixes_builtin_and_plugin_entries(ice_venv: tuple[Path, Path]) -> None:
    python, work = ice_venv
    suites = work / "suites"
    suites.mkdir()
    for name, text in SUITES.items():
        (suites / name).write_text(text)
    out = work / "bench"
    info = json.loads(_cli(python, work, "bench", suites, "--out", out, "--jobs", "1", "--json").stdout)
    assert (info["jobs"], info["ran"], info["reused"]) == (7, 7, 0)
    training = (out / "summary.csv").read_text().splitlines()
    assert {tuple(row.split(",")[1:5:3]) for row in training[1:]} == {
        ("sin", "gd"), ("sin", "backtrack"), ("saddle", "gd"), ("saddle", "backtrack")}
    control = (out / "control-summary.csv").read_text().splitlines()
    assert sorted(row.split(",")[3] for row in control[1:]) == ["ase-ace", "ice-ase", "one-plus-one"]
    documents = [json.loads(path.read_text()) for path in sorted((out / "runs").glob("*.json"))]
    for document in documents:
        _names_provider(document)
    named = {(p["kind"], p["name"]) for d in documents for k, p in d["provenance"].items() if k != "uses"}
    assert {("tasks", "saddle"), ("optimizers", "backtrack"), ("learners", "ice-ase"), ("learners", "one-plus-one"),
            ("tasks", "sin"), ("optimizers", "gd"), ("learners", "ase-ace")} <= named


def test_check_plugin_passes_on_the_example(ice_venv: tuple[Path, Path]) -> None:
    python, work = ice_venv
    report = json.loads(_cli(python, work, "check", "plugin", DIST, "--json").stdout)
    assert report["failed"] == 0 and report["entries"] == len(ENTRIES)
    assert {(c["kind"], c["name"]) for c in report["checks"]} == ENTRIES
    status = {(c["name"], c["check"]): c["status"] for c in report["checks"]}
    assert status[("ice-ase", "kernel-agreement")] == status[("ice-ase", "declared-flops")] == "ok"
    assert status[("ice-rig", "runs")] == status[("backtrack", "flop-ledger")] == "ok"


def test_core_environment_is_untouched(ice_venv: tuple[Path, Path]) -> None:
    _, work = ice_venv
    plants = _plants(sys.executable, work)
    assert "barto" in plants and "ice" not in plants
    assert not list(EXAMPLE.glob("build")) and not list(EXAMPLE.glob("*.egg-info"))
