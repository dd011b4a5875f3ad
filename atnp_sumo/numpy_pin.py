"""numpy's CPU-specific loops kept out of a run, so that one seed gives the same bytes on
another machine.

numpy picks SIMD loops for exp, arctan2, arcsin, sorting and more when it is imported, by the
CPU it finds. Several give other last bits than the C library's (measured with numpy 2.4.6 on an
AVX-512 machine: 1,504 of 20,000 ``arctan2`` values, 1,689 of ``arcsin``, 897 of ``exp``), and
the compiled kernels call the C library: so the committed results, made on a machine without
AVX-512, did not reproduce on one with it. :func:`pin_numpy`, called when :mod:`atnp_sumo` is
imported, sets ``NPY_ENABLE_CPU_FEATURES`` to numpy's baseline first; numpy then runs its
baseline loops, which give the C library's bits. A name an older numpy does not know leaves it
at its baseline too (with an ImportWarning, hidden by default). Nothing is set when numpy is
already imported (too late) or either of numpy's variables is set (the user's choice).

The variable is set only while numpy is imported (numpy reads it then, and only then) and is
removed after: the host's environment is left as it was, so the host's own child processes
keep numpy's fastest loops. Children of ours that import numpy before this package (Dask's
workers) get it from :func:`child_environment`.
"""

from __future__ import annotations

import os
import platform
import sys

#: numpy's baseline CPU features by machine (``platform.machine()``, lower case)
NUMPY_BASELINE = {"x86_64": "X86_V2", "amd64": "X86_V2", "aarch64": "ASIMD", "arm64": "ASIMD"}
VARIABLES = ("NPY_ENABLE_CPU_FEATURES", "NPY_DISABLE_CPU_FEATURES")


#: what :func:`pin_numpy` asked numpy for (empty: nothing, numpy came first or the user chose)
_PINNED: dict[str, str] = {}


def pin_numpy() -> None:
    """Import numpy with its baseline loops only, the environment as it was after (see the
    module docstring)."""
    if "numpy" in sys.modules or any(name in os.environ for name in VARIABLES):
        return
    baseline = NUMPY_BASELINE.get(platform.machine().lower())
    if not baseline:
        return
    os.environ["NPY_ENABLE_CPU_FEATURES"] = baseline
    try:
        import numpy  # noqa: F401 - reads the variable now
    finally:
        del os.environ["NPY_ENABLE_CPU_FEATURES"]
    _PINNED["NPY_ENABLE_CPU_FEATURES"] = baseline


def child_environment() -> dict[str, str]:
    """The variables a child process needs to pin numpy as this one did, when it imports numpy
    before this package: empty unless :func:`pin_numpy` pinned it here (a setting of the
    user's is in the environment, which children inherit)."""
    return dict(_PINNED)


def numpy_dispatch() -> list[str]:
    """numpy's CPU-specific SIMD targets that are on in this process, beyond its baseline: empty
    when only the baseline loops run."""
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:  # numpy 1
        from numpy.core import _multiarray_umath as umath
    features = getattr(umath, "__cpu_features__", {})
    return [name for name in getattr(umath, "__cpu_dispatch__", ()) if features.get(name)]


def numpy_dispatch_warning() -> str | None:
    """One line when numpy runs CPU-specific loops (it was imported before this package with
    neither variable set), else None."""
    targets = numpy_dispatch()
    if not targets:
        return None
    baseline = NUMPY_BASELINE.get(platform.machine().lower(), "its baseline")
    return (f"warning: numpy was imported before atnp_sumo and runs its CPU-specific loops "
            f"({' '.join(targets)}): results can differ in the last bits from another "
            f"machine's; import atnp_sumo first, or set NPY_ENABLE_CPU_FEATURES={baseline}")
