"""scripts/check-speed: it fails on a kernel that got slower and names it, passes on the baseline's
own ratios, and exits 2 on bad usage or a missing baseline. Measurements are faked except where a
real one is the point (a deliberately slowed plant step, really measured)."""

from __future__ import annotations

import copy
import importlib.machinery
import importlib.util
import io
import json
import subprocess
import sys

from numba import njit

from poleharness.plugins.plants.barto import Barto, cartpole_step

from benchmarks import kernel_ratios
from helpers.paths import ROOT

SCRIPT = ROOT / "scripts" / "check-speed"


def load_script():
    """scripts/check-speed as a module (not run: its re-exec in the checkout's .venv is for runs)."""
    loader = importlib.machinery.SourceFileLoader("check_speed", str(SCRIPT))
    spec = importlib.util.spec_from_loader("check_speed", loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def faked(ratios: dict[str, list[float]]):
    """A `measure` giving each case's ratios in turn (the last repeated), counting the calls."""
    calls: list[str] = []

    def measure(name: str, rounds: int) -> kernel_ratios.Measurement:
        calls.append(name)
        seq = ratios[name]
        ratio = seq[min(calls.count(name), len(seq)) - 1]
        return kernel_ratios.Measurement(name, ratio, 1.0, 1.0, "steps", rounds)

    measure.calls = calls
    return measure


def baseline_with(**ratios: float) -> dict:
    return {"machine": kernel_ratios.machine(), "cases": {k: {"ratio": v} for k, v in ratios.items()}}


def check(baseline: dict, measure, **kwargs) -> tuple[int, str]:
    out = io.StringIO()
    code = kernel_ratios.check(baseline, list(baseline["cases"]), measure=measure, out=out, **kwargs)
    return code, out.getvalue()


def test_a_ratio_that_fell_fails_and_is_named():
    code, out = check(baseline_with(**{"plant-barto": 0.5, "ase-ace": 0.5}),
                      faked({"plant-barto": [0.5], "ase-ace": [0.3]}))
    assert code == 1
    assert out.splitlines()[-1] == "failed: ase-ace"
    assert [line for line in out.splitlines() if "FELL" in line][0].startswith("ase-ace ")


def test_the_baselines_own_ratios_pass():
    stored = kernel_ratios.read_baseline()
    assert set(stored["cases"]) == set(kernel_ratios.CASES)
    code, out = check(stored, faked({k: [v["ratio"]] for k, v in stored["cases"].items()}))
    assert code == 0 and "FELL" not in out, out


def test_the_tolerance_is_the_bound():
    baseline = baseline_with(**{"plant-barto": 1.0})
    assert check(baseline, faked({"plant-barto": [0.71]}))[0] == 0
    assert check(baseline, faked({"plant-barto": [0.69]}))[0] == 1
    assert check(baseline, faked({"plant-barto": [0.69]}), tolerance=0.4)[0] == 0


def test_a_fall_is_measured_once_more_before_it_fails():
    measure = faked({"plant-barto": [0.2, 0.95]})
    assert check(baseline_with(**{"plant-barto": 1.0}), measure)[0] == 0
    assert measure.calls == ["plant-barto", "plant-barto"]
    assert check(baseline_with(**{"plant-barto": 1.0}), faked({"plant-barto": [0.2, 0.3]}))[0] == 1


def test_a_kernel_that_disagrees_with_its_reference_fails():
    def measure(name, rounds):
        raise AssertionError("collapses: kernel 3, reference 4")

    code, out = check(baseline_with(**{"q-boxes": 0.6}), measure)
    assert code == 1 and "q-boxes: the kernel and its reference disagree: collapses" in out
    assert out.splitlines()[-1] == "failed: q-boxes"


def test_a_baseline_from_another_machine_is_noted():
    baseline = copy.deepcopy(baseline_with(**{"plant-barto": 0.5}))
    baseline["machine"]["cpu"] = "another CPU"
    code, out = check(baseline, faked({"plant-barto": [0.5]}))
    assert code == 0 and out.startswith("note: the baseline was recorded on another machine (cpu differ)")


@njit(cache=True)
def slowed_step(s, u, p):
    """`cartpole_step` that also takes three steps it throws away (each from another force, so
    that none is computed once for all): the same states, about four times the work."""
    out = cartpole_step(s, u, p)
    for k in range(3):
        extra = cartpole_step(out, u + k, p)
        out = (out[0] + 0.0 * extra[0], out[1], out[2], out[3])
    return out


def test_a_slowed_plant_step_is_caught(monkeypatch):
    """Measured for real: the plant's step made four times the work, the checker fails it."""
    stored = kernel_ratios.read_baseline()
    monkeypatch.setattr(Barto, "step_one", slowed_step)
    code, out = check(baseline_with(**{"plant-barto": stored["cases"]["plant-barto"]["ratio"]}), kernel_ratios.measure,
                      rounds=3)
    assert code == 1 and out.splitlines()[-1] == "failed: plant-barto", out


def test_usage_errors_and_a_missing_baseline_exit_2(tmp_path, capsys):
    script = load_script()
    for argv, message in ((["--baseline", str(tmp_path / "none.json")], "cannot read the baseline"),
                          (["--case", "nope"], "unknown case 'nope'"),
                          (["--tolerance", "30"], "--tolerance must be between 0 and 1"),
                          (["--rounds", "0"], "--rounds must be at least 1")):
        assert script.main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"check-speed: {message}") and err.count("\n") == 1, err
    (tmp_path / "bad.json").write_text('{"cases": {"plant-barto": {"ratio": "fast"}}}')
    assert script.main(["--baseline", str(tmp_path / "bad.json")]) == 2


def test_update_rewrites_the_baseline_atomically_keeping_other_cases(tmp_path, monkeypatch):
    script = load_script()
    path = tmp_path / "baseline.json"
    path.write_text(json.dumps(baseline_with(**{"ase-ace": 0.5, "q-boxes": 0.6})))
    monkeypatch.setattr(kernel_ratios, "measure", faked({"ase-ace": [0.55]}))
    assert script.main(["--update", "--case", "ase-ace", "--baseline", str(path)]) == 0
    doc = kernel_ratios.read_baseline(path)
    assert {k: v["ratio"] for k, v in doc["cases"].items()} == {"ase-ace": 0.55, "q-boxes": 0.6}
    assert doc["machine"] == kernel_ratios.machine() and [p.name for p in tmp_path.iterdir()] == ["baseline.json"]


def test_the_command_runs_and_explains_itself():
    done = subprocess.run([sys.executable, str(SCRIPT), "--help"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "--tolerance" in done.stdout and "plant-barto" in done.stdout
    done = subprocess.run([sys.executable, str(SCRIPT), "--baseline", "/nonexistent/baseline.json"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.startswith("check-speed: cannot read the baseline")
