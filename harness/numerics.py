"""The floating-point environment a result depends on, beyond its inputs and seed, and its pin.

A run is a pure function of its inputs and seed on one machine, but not across machines: numpy
picks its SIMD loops (tanh, exp) by the CPU's features (AVX2 or AVX-512 give different last bits),
and OpenBLAS its kernels by the CPU's core type (another summation order in every dot, gemm and
Cholesky). A long chaotic run (a policy search of thousands of trials) turns a last-bit difference
into other trials: the README's main job (seed 0) took 173 trials with numpy held to x86-64-v3 and
OpenBLAS to its Haswell kernels, 84 with numpy's own dispatch on an AVX-512 CPU, 55 with
OpenBLAS's SkylakeX kernels too.

So before numpy's first import (`poleharness/__init__.py`, which every way the harness starts
goes through: the console script, `python -m poleharness`, bench's spawned workers, which inherit
the variables) `pin` holds both to the environment the shipped results were computed in:
`NPY_ENABLE_CPU_FEATURES=X86_V3` when the CPU has x86-64-v3, and `OPENBLAS_CORETYPE=Haswell` when
that variable is unset and the CPU has AVX2 and FMA. A value the machine or the user set is never
overridden; `POLEHARNESS_NATIVE_NUMERICS=1` opts out. `environment()` records what actually held
(numpy's enabled dispatch targets, the OpenBLAS cores in use) and `pinned`, true only when it is
the reference environment; where it is not, the harness says so once, in one line.
"""

from __future__ import annotations

import ctypes
import glob
import os
import platform
import sys
from collections.abc import Iterable, Mapping, MutableMapping
from dataclasses import dataclass, field
from functools import cache
from typing import Any, TextIO

#: numpy's variable restricting its dispatch, and the target the reference results used.
NUMPY_VARIABLE = "NPY_ENABLE_CPU_FEATURES"
NUMPY_TARGET = "X86_V3"
#: numpy's other dispatch variable: set by the user, it too decides the loops (never overridden).
NUMPY_DISABLE_VARIABLE = "NPY_DISABLE_CPU_FEATURES"
#: OpenBLAS's variable naming its kernels, and the core the reference results used.
OPENBLAS_VARIABLE = "OPENBLAS_CORETYPE"
OPENBLAS_CORE = "Haswell"
#: Set to 1: leave numpy's and OpenBLAS's choices to the machine (results record `pinned: false`).
OPT_OUT = "POLEHARNESS_NATIVE_NUMERICS"

#: /proc/cpuinfo flags of x86-64-v3 (numpy's X86_V3: AVX, AVX2, BMI1/2, F16C, FMA, LZCNT, MOVBE,
#: above x86-64-v2's SSE4.2, POPCNT, CX16, LAHF): without all of them numpy refuses the pin.
X86_V3_FLAGS = frozenset({"ssse3", "sse4_1", "sse4_2", "popcnt", "cx16", "lahf_lm", "avx", "avx2", "bmi1", "bmi2",
                          "f16c", "fma", "abm", "movbe", "xsave"})
#: What OpenBLAS's Haswell kernels execute.
HASWELL_FLAGS = frozenset({"avx2", "fma"})


@dataclass(frozen=True)
class Pin:
    """What `plan` decided: the variables to set, and why a layer could not be pinned."""

    sets: dict[str, str] = field(default_factory=dict)
    problems: tuple[str, ...] = ()
    opted_out: bool = False


def cpu_flags(lines: Iterable[str]) -> frozenset[str] | None:
    """The feature flags of the first CPU in /proc/cpuinfo's lines, or None if they name none
    (read no further than the first flags line: the file has a block per core)."""
    for line in lines:
        key, _, value = line.partition(":")
        if key.strip() == "flags":
            return frozenset(value.split())
    return None


def plan(environ: Mapping[str, str], machine: str, flags: frozenset[str] | None, numpy_loaded: bool) -> Pin:
    """The pin for this process (module docstring): a pure function of the environment, the
    architecture, the CPU's flags (None: unknown) and whether numpy is already imported."""
    if environ.get(OPT_OUT) == "1":
        return Pin(opted_out=True)
    if numpy_loaded:
        return Pin(problems=("numpy was imported before poleharness, so its loops and OpenBLAS's kernels were "
                             "already chosen",))
    if machine not in ("x86_64", "AMD64"):
        return Pin(problems=(f"the reference environment is x86-64-v3, and this CPU is {machine or 'unknown'}",))
    if flags is None:
        return Pin(problems=("the CPU's features are unknown (no /proc/cpuinfo)",))
    sets, problems = {}, []
    if NUMPY_VARIABLE not in environ and NUMPY_DISABLE_VARIABLE not in environ:
        if X86_V3_FLAGS <= flags:
            sets[NUMPY_VARIABLE] = NUMPY_TARGET
        else:
            problems.append(f"the CPU lacks x86-64-v3 ({', '.join(sorted(X86_V3_FLAGS - flags))})")
    if OPENBLAS_VARIABLE not in environ:
        if HASWELL_FLAGS <= flags:
            sets[OPENBLAS_VARIABLE] = OPENBLAS_CORE
        else:
            problems.append("the CPU lacks AVX2 and FMA for OpenBLAS's Haswell kernels")
    return Pin(sets, tuple(problems))


#: The pin this process made (set by `pin`; None when the harness was imported some other way).
_pin: Pin | None = None


def pin(environ: MutableMapping[str, str] = os.environ) -> Pin:
    """Hold numpy and OpenBLAS to the reference environment (module docstring), before numpy's first
    import; records the decision for `environment`."""
    global _pin
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            flags = cpu_flags(f)
    except OSError:
        flags = None
    _pin = plan(environ, platform.machine(), flags, "numpy" in sys.modules)
    environ.update(_pin.sets)
    return _pin


def _openblas_core(package: str) -> str | None:
    """The core type the OpenBLAS bundled with `package` (numpy or scipy) chose, or None."""
    import importlib.util

    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        return None
    libs = sorted(glob.glob(os.path.join(next(iter(spec.submodule_search_locations)), os.pardir,
                                         f"{package}.libs", "*openblas*")))
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for symbol in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename64_",
                       "openblas_get_corename"):
            function = getattr(lib, symbol, None)
            if function is not None:
                function.restype = ctypes.c_char_p
                return function().decode()
    return None


def judge(numpy_dispatch: list[str], openblas: list[str | None], opted_out: bool) -> tuple[bool, str | None]:
    """Whether what held is the reference environment, and if not, why (one clause)."""
    if opted_out:
        return False, f"{OPT_OUT}=1"
    if numpy_dispatch != [NUMPY_TARGET]:
        targets = ", ".join(numpy_dispatch) or "its baseline only"
        return False, f"numpy dispatches to {targets}, not {NUMPY_TARGET} alone"
    cores = sorted({str(c) for c in openblas if c != OPENBLAS_CORE})
    if cores:
        return False, f"OpenBLAS runs its {', '.join(cores)} kernels, not {OPENBLAS_CORE}"
    return True, None


#: Where the one-line note of an unpinned environment goes (stderr; tests point it elsewhere).
note_stream: TextIO | None = None
_noted = False


def note_unpinned(reason: str, problems: tuple[str, ...] = ()) -> None:
    """Say once per process that results here are not in the reference environment."""
    global _noted
    if _noted:
        return
    _noted = True
    why = "; ".join(problems) if problems else reason
    print(f"poleharness: numerics not pinned ({why}): results may differ in their last bits from the shipped "
          "ones (README, Reproducibility)", file=note_stream or sys.stderr)


def leave_note_to_caller() -> None:
    """In a worker process: no note of its own (bench says it once, for the results it writes)."""
    global _noted
    _noted = True


@cache
def environment() -> dict[str, Any]:
    """What decides the last bits of a result here, as it actually held: architecture, C library,
    numpy's enabled dispatch targets, the OpenBLAS cores of numpy and scipy, the numerical
    packages' versions, and `pinned` (module docstring)."""
    import numba
    import numpy
    import scipy
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    dispatch = [t for t in __cpu_dispatch__ if __cpu_features__.get(t)]
    openblas = [_openblas_core("numpy"), _openblas_core("scipy")]
    made = _pin if _pin is not None else Pin(problems=("poleharness.numerics.pin never ran",))
    pinned, reason = judge(dispatch, openblas, made.opted_out)
    if not pinned and not made.opted_out:
        note_unpinned(str(reason), made.problems)
    libc = platform.libc_ver()
    return {
        "machine": platform.machine(),
        "libc": " ".join(p for p in libc if p) or None,
        "numpy_dispatch": dispatch,
        "openblas_numpy": openblas[0],
        "openblas_scipy": openblas[1],
        "pinned": pinned,
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
    }
