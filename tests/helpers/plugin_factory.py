"""Make throwaway 'installed' plugin distributions: a dist-info with an entry point, on sys.path."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path


def install_fake_plugin(root: Path, dist: str, version: str, points: dict[str, str], modules: dict[str, str]) -> Path:
    """Write modules and a `dist`-`version`.dist-info declaring `points` (name -> module) under `root`.

    Put `root` on sys.path (or PYTHONPATH) and importlib.metadata finds the distribution exactly as
    it finds a pip-installed one. A module of the same name imported before is forgotten.
    """
    root.mkdir(parents=True, exist_ok=True)
    for name, source in modules.items():
        sys.modules.pop(name, None)  # another test's module of the same name must not be reused
        (root / f"{name}.py").write_text(textwrap.dedent(source))
    info = root / f"{dist.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
    lines = "\n".join(f"{name} = {module}" for name, module in points.items())
    (info / "entry_points.txt").write_text(f"[poleharness]\n{lines}\n")
    return root
