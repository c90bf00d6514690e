"""OpenBLAS's own count of its threads in this process (its ``get_num_threads``, asked
through ctypes), the reference for the tests that set it."""

from __future__ import annotations

import ctypes

import numpy as np

GETTERS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
           "openblas_get_num_threads64_", "openblas_get_num_threads")


def _library() -> ctypes.CDLL | None:
    np.ones((2, 2)) @ np.ones((2, 2))
    with open("/proc/self/maps") as maps:
        paths = sorted({ln.split()[-1] for ln in maps if "openblas" in ln.lower() and ".so" in ln})
    for path in paths:
        lib = ctypes.CDLL(path)
        if any(hasattr(lib, name) for name in GETTERS):
            return lib
    return None


def set_blas_threads(count: int) -> bool:
    """Ask OpenBLAS for ``count`` threads; whether it has them now."""
    lib = _library()
    if lib is None:
        return False
    for name in (n.replace("_get_", "_set_") for n in GETTERS):
        if hasattr(lib, name):
            getattr(lib, name)(ctypes.c_int(count))
            break
    return blas_threads() == count


def blas_threads() -> int | None:
    """OpenBLAS's thread count in this process (None: no OpenBLAS loaded)."""
    lib = _library()
    if lib is None:
        return None
    return int(next(getattr(lib, n) for n in GETTERS if hasattr(lib, n))())


def blas_threads_or_skip() -> int:
    """:func:`blas_threads`, the test skipped where it cannot be read (not Linux) or numpy
    uses no OpenBLAS."""
    import pytest

    try:
        count = blas_threads()
    except OSError:
        pytest.skip("no /proc/self/maps: not Linux")
    if count is None:
        pytest.skip("numpy here uses no OpenBLAS")
    return count
