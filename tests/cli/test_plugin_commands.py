"""Sub-commands from plugins (entry-point group poleharness.commands): `rig serve` comes from the
rig plugin, goes with --disable-plugin rig (as the rig plant does), and its module loads neither
numpy nor numba, so that `poleharness --help` stays fast."""

from __future__ import annotations

import subprocess
import sys


def test_the_rig_command_comes_from_the_rig_plugin_and_goes_with_it(cli, monkeypatch):
    assert cli("rig", "--help").code == 0
    assert "rig" in cli("--help").out
    off = cli("--disable-plugin", "rig", "rig", "serve")
    assert off.code == 2 and "No such command 'rig'" in off.err
    plants = [row["name"] for row in cli("--disable-plugin", "rig", "list", "plants", "--json").json()]
    assert "rig" not in plants and "barto" in plants
    monkeypatch.setenv("POLEHARNESS_DISABLE_PLUGINS", "poleharness:rig")
    assert cli("rig", "serve", "--help").code == 2
    monkeypatch.delenv("POLEHARNESS_DISABLE_PLUGINS")
    served = cli("rig", "serve", "--help")  # looked up afresh for each command line, as a group
    assert served.code == 0 and "poleharness rig serve [OPTIONS]" in served.out


def test_a_command_module_loads_neither_numpy_nor_numba():
    code = ("import sys; from poleharness.cli.app import main; main(['--help']); "
            "print(sorted(m for m in ('numpy', 'numba') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip().splitlines()[-1] == "[]"
