"""``convert --compress``'s measuring runs numpy's products on one OpenBLAS thread (they are
small and many), and a library caller of :func:`skin2gltf.deliver.compressed` gets its own
thread count back afterwards. The reference is OpenBLAS's own count (tests/helpers/blas.py)."""

from __future__ import annotations

import pytest
from helpers.blas import blas_threads, blas_threads_or_skip, set_blas_threads
from helpers.rigs import star_rig

from skin2gltf import deliver


def test_the_measuring_runs_on_one_thread_and_the_callers_count_comes_back(monkeypatch):
    before = blas_threads_or_skip()
    if not set_blas_threads(2):
        pytest.skip("this OpenBLAS has one thread only")
    during = []
    inner = deliver._prepared

    def counted(*args, **kwargs):
        during.append(blas_threads())
        return inner(*args, **kwargs)

    monkeypatch.setattr(deliver, "_prepared", counted)
    try:
        deliver.compressed(star_rig(4, 2, vertices=60))
        assert during == [1]
        assert blas_threads() == 2
    finally:
        set_blas_threads(before)
