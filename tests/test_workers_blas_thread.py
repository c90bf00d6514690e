"""Forked workers compute numpy's products on their own thread (workers.one_blas_thread).

The reference is OpenBLAS's own count of its threads (its ``get_num_threads``), asked through
ctypes in the worker and in this process.
"""

from __future__ import annotations

from helpers.blas import blas_threads, blas_threads_or_skip

from skin2gltf.workers import parallel_map


def counted(_item: int) -> int | None:
    return blas_threads()


def test_a_worker_runs_one_blas_thread_and_leaves_the_parent_as_it_was():
    before = blas_threads_or_skip()
    assert parallel_map(counted, range(2), size=2) == [1, 1]
    assert blas_threads() == before
