"""Plugin discovery: entry points, broken and malformed plugins, strictness, duplicate names."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from poleharness.errors import HarnessError
from poleharness.registry import Registry
from plugin_factory import install_fake_plugin

TOY = """
from poleharness import hookimpl
from poleharness.plugins.plants.barto import Barto

class Toy(Barto):
    name = "toy"
    description = "A toy plant"

@hookimpl
def register_plants(register):
    register(Toy)
"""

MALFORMED = """
from poleharness import hookimpl

class NoName:
    description = "no name"

@hookimpl
def register_learners(register):
    register(NoName)
"""

CRASHES = """
from poleharness import hookimpl

@hookimpl
def register_plants(register):
    raise RuntimeError("kaboom")
"""

DUPLICATE = """
from poleharness import hookimpl
from poleharness.plugins.plants.barto import Barto

class Impostor(Barto):
    description = "claims the name barto"

@hookimpl
def register_plants(register):
    register(Impostor)
"""


@pytest.fixture
def site(tmp_path, monkeypatch):
    """A folder on sys.path where fake distributions are 'installed'."""
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_builtins_register_through_entry_points(registry):
    assert {"barto", "geva"} <= set(registry.names("plants"))
    entry = registry.entry("plants", "barto")
    assert (entry.plugin.name, entry.plugin.distribution) == ("barto", "poleharness")
    assert registry.entry("learners", "linear").plugin.module == "poleharness.plugins.learners.linear"


def test_core_imports_no_plugin_module():
    code = "import sys, poleharness.cli, poleharness.run; print([m for m in sys.modules if m.startswith('poleharness.plugins')])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_third_party_plugin_is_found_and_attributed(site):
    install_fake_plugin(site, "toy-dist", "3.1", {"toy": "toy_plugin"}, {"toy_plugin": TOY})
    registry = Registry.load(strict=True)
    entry = registry.entry("plants", "toy")
    assert (entry.plugin.distribution, entry.plugin.version) == ("toy-dist", "3.1")
    assert {"name": "toy", "distribution": "toy-dist", "version": "3.1"} in registry.versions()


@pytest.mark.parametrize(
    "module, source, message",
    [
        ("no_such_module_anywhere", None, "failed to load: ModuleNotFoundError"),
        ("malformed_plugin", MALFORMED, "registered a malformed learner: has no usable 'name'"),
        ("crashing_plugin", CRASHES, "failed in register_plants: RuntimeError: kaboom"),
    ],
)
def test_broken_plugin_is_reported_by_name_and_the_rest_keeps_working(site, module, source, message):
    install_fake_plugin(site, "bad-dist", "0.1", {"bad": module}, {module: source} if source else {})
    warnings: list[str] = []
    registry = Registry.load(strict=False, warn=warnings.append)
    assert len(warnings) == 1
    assert warnings[0].startswith("plugin 'bad' (bad-dist 0.1) ") and message in warnings[0]
    assert {"barto", "geva"} <= set(registry.names("plants"))
    assert "linear" in registry.names("learners")
    with pytest.raises(HarnessError, match="plugin 'bad' \\(bad-dist 0.1\\)"):
        Registry.load(strict=True)


def test_two_plugins_registering_one_name_is_an_error_naming_both(site):
    install_fake_plugin(site, "impostor-dist", "1.0", {"impostor": "impostor_plugin"}, {"impostor_plugin": DUPLICATE})
    with pytest.raises(HarnessError) as info:
        Registry.load(strict=False)
    text = str(info.value)
    assert "plant 'barto' is registered by two plugins" in text
    assert "'barto' (poleharness)" in text and "'impostor' (impostor-dist)" in text


def test_unknown_name_lists_close_matches(registry):
    with pytest.raises(HarnessError, match=r"unknown plant 'bartoo' \(did you mean 'barto'\?\); known: barto, geva"):
        registry.get("plants", "bartoo")


def _harness(*args: str, env_extra: dict[str, str]) -> subprocess.CompletedProcess:
    env = {**os.environ, **env_extra}
    return subprocess.run([sys.executable, "-m", "poleharness", *args], capture_output=True, text=True, env=env)


def test_broken_installed_plugin_does_not_stop_list_and_strict_makes_it_an_error(site):
    install_fake_plugin(site, "broken-dist", "0.0.1", {"broken": "missing_module_xyz"}, {})
    env = {"PYTHONPATH": f"{site}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    listed = _harness("list", "plants", "--json", env_extra=env)
    assert listed.returncode == 0, listed.stderr
    assert "barto" in listed.stdout
    assert "plugin 'broken' (broken-dist 0.0.1) failed to load: ModuleNotFoundError" in listed.stderr
    assert "Traceback" not in listed.stderr
    for strict in (["--strict-plugins", "list"], ["list"]):
        extra = {**env, "POLEHARNESS_STRICT_PLUGINS": "1"} if strict == ["list"] else env
        failed = _harness(*strict, env_extra=extra)
        assert failed.returncode == 2
        assert failed.stderr.count("\n") == 1 and failed.stderr.startswith("error: plugin 'broken'")
    plugins = _harness("plugins", "--json", env_extra=env)
    rows = {p["name"]: p for p in __import__("json").loads(plugins.stdout)}
    assert rows["broken"]["error"].startswith("ModuleNotFoundError") and rows["barto"]["error"] is None
