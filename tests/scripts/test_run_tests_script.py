"""The README's test command (./run-tests) sets up the page tests' browser: as root it installs
Debian's chromium and chromium-driver; not as root it stops with one line naming both packages."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from helpers.paths import ROOT


def _ensure_browser(tmp_path: Path, uid: int) -> subprocess.CompletedProcess:
    """`ensure_browser` with a PATH of its own: no chromium on it, `id` saying `uid`, and an
    `apt-get` that only records how it was called."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "id").write_text(f"#!/bin/bash\necho {uid}\n")
    (bin_dir / "apt-get").write_text(f"#!/bin/bash\necho \"$@\" >> {tmp_path}/apt-calls\n")
    for tool in ("id", "apt-get"):
        (bin_dir / tool).chmod(0o755)
    (bin_dir / "dirname").symlink_to(shutil.which("dirname"))
    script = f"source {ROOT}/scripts/venv.sh; VENV={tmp_path}; ensure_browser; echo ready"
    return subprocess.run(["/bin/bash", "-c", script], env={"PATH": str(bin_dir)}, capture_output=True, text=True,
                          timeout=60)


def test_not_as_root_it_stops_with_one_line_naming_the_packages(tmp_path):
    done = _ensure_browser(tmp_path, 1000)
    assert done.returncode == 2 and "ready" not in done.stdout
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "chromium" in lines[0] and "chromium-driver" in lines[0]
    assert not (tmp_path / "apt-calls").exists()


def test_as_root_it_installs_both_packages(tmp_path):
    done = _ensure_browser(tmp_path, 0)
    assert done.returncode == 0 and "ready" in done.stdout
    calls = (tmp_path / "apt-calls").read_text().splitlines()
    assert calls[0].startswith("update") and "install" in calls[1]
    assert "chromium" in calls[1].split() and "chromium-driver" in calls[1].split()
