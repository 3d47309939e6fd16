"""The numerics pin (poleharness.numerics): its decision on fake environments, what the recorded environment
judges pinned, and the one-line note where the pin cannot hold. Nothing here changes this
machine's OPENBLAS_CORETYPE or OPENBLAS_L2_SIZE: the decision logic is a pure function."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import pytest

from poleharness import numerics
from poleharness.numerics import (
    HASWELL_FLAGS,
    NUMPY_VARIABLE,
    OPENBLAS_VARIABLE,
    OPT_OUT,
    X86_V3_FLAGS,
    cpu_flags,
    judge,
    plan,
)

V3 = X86_V3_FLAGS | {"fpu", "sse", "sse2"}
AVX512 = V3 | {"avx512f", "avx512bw", "avx512vl", "avx512dq", "avx512cd"}


@pytest.mark.parametrize("flags", [V3, AVX512])
def test_an_x86_64_v3_cpu_in_a_clean_environment_gets_both_pins(flags):
    assert plan({}, "x86_64", frozenset(flags), numpy_loaded=False).sets == {NUMPY_VARIABLE: "X86_V3",
                                                                           OPENBLAS_VARIABLE: "Haswell"}


def test_what_the_machine_or_the_user_set_is_never_overridden():
    user = {NUMPY_VARIABLE: "X86_V3 X86_V4", OPENBLAS_VARIABLE: "SkylakeX"}
    pin = plan(user, "x86_64", frozenset(AVX512), numpy_loaded=False)
    assert pin.sets == {} and pin.problems == ()
    assert plan({"NPY_DISABLE_CPU_FEATURES": "AVX512F"}, "x86_64", frozenset(AVX512), False).sets == {
        OPENBLAS_VARIABLE: "Haswell"}
    assert plan({OPENBLAS_VARIABLE: "Haswell", "OPENBLAS_L2_SIZE": "1048576"}, "x86_64", frozenset(V3), False).sets == {
        NUMPY_VARIABLE: "X86_V3"}


def test_the_opt_out_sets_nothing_and_says_it_opted_out():
    pin = plan({OPT_OUT: "1"}, "x86_64", frozenset(V3), numpy_loaded=False)
    assert pin.sets == {} and pin.opted_out
    assert plan({OPT_OUT: "0"}, "x86_64", frozenset(V3), False).sets  # only 1 opts out


@pytest.mark.parametrize("environ, machine, flags, loaded, problem", [
    ({}, "x86_64", V3, True, "numpy was imported before poleharness"),
    ({}, "aarch64", frozenset({"asimd"}), False, "this CPU is aarch64"),
    ({}, "x86_64", None, False, "features are unknown"),
    ({}, "x86_64", frozenset({"sse4_2", "avx"}), False, "lacks x86-64-v3"),
])
def test_where_the_pin_is_impossible_it_says_why_and_sets_nothing(environ, machine, flags, loaded, problem):
    pin = plan(environ, machine, None if flags is None else frozenset(flags), loaded)
    assert not pin.sets and not pin.opted_out and any(problem in p for p in pin.problems)


def test_a_cpu_with_avx2_and_fma_but_not_all_of_v3_gets_only_openblas_pinned():
    pin = plan({}, "x86_64", frozenset(HASWELL_FLAGS | {"avx"}), numpy_loaded=False)
    assert pin.sets == {OPENBLAS_VARIABLE: "Haswell"} and "lacks x86-64-v3" in pin.problems[0]


def test_cpu_flags_reads_the_first_flags_line():
    text = "processor\t: 0\nflags\t\t: fpu avx2 fma\nbugs\t: x\nprocessor\t: 1\nflags\t\t: fpu\n"
    assert cpu_flags(text.splitlines()) == {"fpu", "avx2", "fma"}
    assert cpu_flags(["processor: 0"]) is None


@pytest.mark.parametrize("dispatch, cores, opted_out, pinned, why", [
    (["X86_V3"], ["Haswell", "Haswell"], False, True, None),
    (["X86_V3", "X86_V4", "AVX512_ICL"], ["Haswell", "Haswell"], False, False, "X86_V3, X86_V4, AVX512_ICL"),
    ([], ["Haswell", "Haswell"], False, False, "baseline only"),
    (["X86_V3"], ["Haswell", "SkylakeX"], False, False, "SkylakeX kernels"),
    (["X86_V3"], ["Haswell", None], False, False, "None kernels"),
    (["X86_V3"], ["Haswell", "Haswell"], True, False, OPT_OUT),
])
def test_pinned_means_the_reference_environment_held(dispatch, cores, opted_out, pinned, why):
    got, reason = judge(dispatch, cores, opted_out)
    assert got is pinned and (why is None and reason is None or why in reason)


def test_the_note_of_an_unpinned_environment_comes_once(monkeypatch):
    stream = io.StringIO()
    monkeypatch.setattr(numerics, "note_stream", stream)
    monkeypatch.setattr(numerics, "_noted", False)
    numerics.note_unpinned("OpenBLAS runs its SkylakeX kernels, not Haswell", ())
    numerics.note_unpinned("again", ())
    assert stream.getvalue().count("\n") == 1 and "SkylakeX kernels" in stream.getvalue()


def test_this_test_process_computes_where_the_pin_put_it():
    """The suite imports poleharness before numpy (conftest), so the pin is in force here whenever
    the CPU allows it: the harness's variables are set unless the machine had set them."""
    pin = numerics._pin
    assert pin is not None and not any("numpy was imported" in p for p in pin.problems)
    for name, value in pin.sets.items():
        assert numerics.os.environ[name] == value


def test_a_command_in_an_unpinnable_environment_records_it_and_says_so_once(tmp_path):
    """numpy held below its X86_V3 loops by the user (never overridden): the result says
    pinned false and stderr carries the note once."""
    env = {k: v for k, v in numerics.os.environ.items() if not k.startswith("NPY_")}
    env["NPY_DISABLE_CPU_FEATURES"] = "X86_V3"
    done = subprocess.run([sys.executable, "-m", "poleharness", "numerics", "--json"], env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0
    recorded = json.loads(done.stdout)
    assert recorded["pinned"] is False and "X86_V3" not in recorded["numpy_dispatch"]
    assert done.stderr.count("numerics not pinned") == 1 and "not X86_V3 alone" in done.stderr
