"""A worker is forked with the stop signals held back, so that one arriving before the worker
has set its own handlers waits for them (the parent's raise ``Stopped``); the worker then lets
them through, and the parent's mask is as it was."""

import signal

from skin2gltf.io.atomic import STOP_SIGNALS
from skin2gltf.workers import WorkerPool


def _blocked(_item):
    return sorted(int(s) for s in signal.pthread_sigmask(signal.SIG_BLOCK, []))


def test_workers_take_stop_signals_and_the_parent_mask_is_restored():
    before = signal.pthread_sigmask(signal.SIG_BLOCK, [])
    with WorkerPool(2, _blocked, lambda item, code: None) as pool:
        masks = [result for _, result in pool.run(range(2))]
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == before
    assert len(masks) == 2
    for mask in masks:
        assert not set(mask) & {int(s) for s in STOP_SIGNALS}, mask
