"""The floating-point environment a result depends on, beyond its inputs and seed.

A run is a pure function of its inputs and seed on one machine, but not across machines: numpy
picks its SIMD loops (tanh, exp) by the CPU's features (AVX2 or AVX-512 give different last bits),
and OpenBLAS its kernels by the CPU's core type (another summation order in every dot, gemm and
Cholesky). A long chaotic run (a policy search of thousands of trials, an optimizer near its
round-off) turns a last-bit difference into another trajectory: on 2026-12-18 an AMD EPYC (AVX2,
OpenBLAS's Haswell kernels) reran the shipped results of an earlier machine to within the last
digit on short runs, and to other trials on the long ones (bayesopt seed 14: 153 trials to success,
not 51). `fingerprint()` names the environment so results can say where they hold exactly.
"""

from __future__ import annotations

import ctypes
import glob
import os
import platform
from functools import cache
from typing import Any

#: The CPU features numpy dispatches its float64 loops on (the highest present decides the loop).
SIMD_FEATURES = ("AVX512_SKX", "AVX512F", "X86_V4", "X86_V3", "AVX2", "FMA3", "ASIMD", "NEON", "VSX")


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


@cache
def fingerprint() -> dict[str, Any]:
    """What decides the last bits of a result here: architecture, numpy's SIMD features, the
    OpenBLAS core types of numpy and scipy, and the numerical packages' versions."""
    import numba
    import numpy
    import scipy
    from numpy._core._multiarray_umath import __cpu_features__

    return {
        "machine": platform.machine(),
        "simd": sorted(f for f in SIMD_FEATURES if __cpu_features__.get(f)),
        "openblas_numpy": _openblas_core("numpy"),
        "openblas_scipy": _openblas_core("scipy"),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
    }
