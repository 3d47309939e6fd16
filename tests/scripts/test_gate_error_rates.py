"""The shipped gate error rates (results/gate/, docs/gate-error-rates.md, the README's table) are
what scripts/gate-error-rates.py computes from the shipped pool of per-seed outcomes."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

from helpers.paths import ROOT

SHIPPED = ROOT / "results" / "gate"


def test_the_shipped_error_rates_are_regenerated_from_the_shipped_pool(tmp_path):
    shutil.copy(SHIPPED / "pool.csv", tmp_path / "pool.csv")
    subprocess.run([sys.executable, str(ROOT / "scripts" / "gate-error-rates.py"), "--from-pool", "--out",
                    str(tmp_path), "--doc", str(tmp_path / "doc.md")], check=True, capture_output=True, timeout=300)
    assert (tmp_path / "error-rates.json").read_text() == (SHIPPED / "error-rates.json").read_text()
    assert (tmp_path / "doc.md").read_text() == (ROOT / "docs" / "gate-error-rates.md").read_text()
    rates = json.loads((SHIPPED / "error-rates.json").read_text())
    assert rates["results"]["none"]["suite_failing"]["rate"] <= 0.05  # the gate's target false-alarm rate: 5%
    assert {c: v["seeds"] for c, v in rates["cells"].items()} == {"ase-ace": 16, "linear": 16}  # as tasks/ci runs


def test_the_readme_quotes_the_shipped_rates():
    readme = (ROOT / "README.md").read_text()
    rates = json.loads((SHIPPED / "error-rates.json").read_text())["results"]
    for key, cell in [("none", "ase-ace"), ("doubled", "ase-ace")]:
        interval = rates[key]["cells"][cell]["failing"]
        low, high = interval["wilson95"]
        assert f"{100 * interval['rate']:.1f}% [{100 * low:.1f}, {100 * high:.1f}]" in readme
