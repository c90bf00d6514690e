"""The float32 FMA chain that the fast LBS kernel's positions are, written with numpy
(``np.longdouble`` holds a float32 product exactly plus its float32 addend, so one rounding to
float32 is the fused one); callers skip where ``np.finfo(np.longdouble).nmant < 63``."""

from __future__ import annotations

import numpy as np


def fma32(a, b, c):
    """float32 ``a * b + c`` rounded once (to the longdouble sum's rounding, exact here)."""
    return (a.astype(np.longdouble) * b.astype(np.longdouble) + c).astype(np.float32)


def fma_chain(p, joints, w, mats):
    """(F, V, 3) float32: the chain of FMAs of the module docstring, vertex by vertex."""
    order = np.argsort(joints, axis=1, kind="stable")
    js = np.take_along_axis(joints, order, axis=1)
    ws = np.take_along_axis(w, order, axis=1)
    m32 = mats[:, :, :3, :].astype(np.float32)
    acc = np.zeros((mats.shape[0], p.shape[0], 3), np.float32)
    for slot in range(js.shape[1]):
        live = ws[:, slot] != 0.0
        a = np.empty((p.shape[0], 4), np.float32)
        a[:, :3] = ws[:, slot, None] * p
        a[:, 3] = ws[:, slot]
        m = m32[:, js[:, slot]]  # (F, V, 3, 4)
        for c in range(3):
            for r in range(4):
                acc[..., c] = np.where(live, fma32(m[..., c, r], a[:, r], acc[..., c]),
                                       acc[..., c])
    return acc
