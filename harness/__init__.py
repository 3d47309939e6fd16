"""poleharness core: the plugin system, budgets, the trial loop, results and the CLI."""

import os

# The harness's linear algebra is small (networks of tens of weights, GPs of a hundred points):
# OpenBLAS's threads only contend with the harness's own worker processes, slowing small solves
# up to 100-fold on a loaded machine. One thread unless the user says otherwise (before numpy).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# numpy's SIMD dispatch and OpenBLAS's kernels held to the reference environment of the shipped
# results (before numpy's first import: both read their choice from the environment at load).
from poleharness import numerics  # noqa: E402

numerics.pin()

# numba's and matplotlib's caches go to the per-user cache folder, never into the installation
# (before either is imported: both read their folder from the environment).
from poleharness import cache  # noqa: E402

cache.configure()

from importlib.metadata import PackageNotFoundError, version  # noqa: E402

from poleharness.hookspecs import hookimpl  # noqa: E402

try:
    __version__ = version("poleharness")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = ["hookimpl", "__version__"]
