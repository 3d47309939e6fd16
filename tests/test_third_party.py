"""A third-party plugin plugs in through its entry point alone, without touching the core.

tests/example_plugin is a separate distribution, `poleharness-ice` 0.2.0, registering the plant
`ice`. It is installed, offline, into a throwaway virtual environment that sees the project's own
environment through a .pth file; the CLI there must list and run `ice`, and the project's own
environment must not know it.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).parent / "example_plugin"
DIST, VERSION = "poleharness-ice", "0.2.0"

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
    purelib = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], root).stdout.strip())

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


def test_third_party_plant_is_listed(ice_venv: tuple[Path, Path]) -> None:
    python, work = ice_venv
    plants = _plants(python, work)
    assert "barto" in plants and plants["barto"]["distribution"] == "poleharness"
    ice = plants["ice"]
    assert (ice["kind"], ice["plugin"], ice["distribution"], ice["version"]) == ("plants", "ice", DIST, VERSION)
    assert ice["description"] == "Cart-pole on ice: the barto plant without friction"


def test_third_party_plant_runs(ice_venv: tuple[Path, Path]) -> None:
    python, work = ice_venv
    out = work / "out"
    cmd = [python, "-m", "poleharness", "run", "--plant", "ice", "--learner", "linear", "--max-steps", "500"]
    done = _run(cmd + ["--out", out, "--json"], work)
    result = json.loads(done.stdout)
    assert result["plant"]["name"] == "ice"
    assert result["plant"]["params"]["mu_r"] == 0 and result["plant"]["params"]["mu_p"] == 0
    assert {"name": "ice", "distribution": DIST, "version": VERSION} in result["plugins"]
    assert result["learner"]["name"] == "linear"


def test_core_environment_is_untouched(ice_venv: tuple[Path, Path]) -> None:
    _, work = ice_venv
    plants = _plants(sys.executable, work)
    assert "barto" in plants and "ice" not in plants
    assert not list(EXAMPLE.glob("build")) and not list(EXAMPLE.glob("*.egg-info"))
