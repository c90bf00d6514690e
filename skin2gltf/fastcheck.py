"""The largest distance between two skinnings of one mesh, compiled: what ``convert --compress``
measures (:func:`skin2gltf.compress.delivery_errors`) when the work is large.

A mesh posed two ways (the input and the delivered file: the same vertices, each with its own
rest positions, morph deltas, influences and skinning matrices) is compared vertex for vertex
at F times, without keeping the posed arrays: per vertex and time, morph targets then linear
blend skinning (``x = sum_k w_k S_(j_k) [p + sum_i m_i d_i; 1]``, as
:func:`skin2gltf.evaluate.pose` poses it), in float64, influence by influence (48 multiply-adds a
vertex, where the dense product of :class:`skin2gltf.keyerror.Poser` takes 12 a joint the mesh
uses). Returns the largest distance and the first skinning's bounding box.

numba compiles the kernel (``cache=True``); importing numba and loading the kernel from its
cache take about a second (numba's registries import scipy.linalg), so
:func:`skin2gltf.compress.delivery_errors` imports this only for work of at least
:data:`skin2gltf.compress.COMPILED_POSES` vertex poses (a hundred million), and poses with
numpy otherwise (products on the mesh's rows, about a fifth slower a pose), or without numba
(or with ``SKIN2GLTF_NO_NUMBA=1``). Both give the same distances to rounding
(``tests/test_fastcheck_kernel.py``).
"""

from __future__ import annotations

import os

import numpy as np

from .dtypes import F64

try:
    if os.environ.get("SKIN2GLTF_NO_NUMBA"):
        raise ImportError("disabled by SKIN2GLTF_NO_NUMBA")
    import numba
except ImportError:  # pragma: no cover - the optional dependency is missing
    numba = None


def available() -> bool:
    """Whether the compiled kernel can run (numba imported)."""
    return numba is not None


if numba is not None:

    @numba.njit(cache=True, nogil=True, inline="always")
    def _posed(f, v, p, d, j, w, m, mw):  # pragma: no cover - compiled
        """Vertex ``v`` at frame ``f``: morph targets, then the blend of its influences."""
        q0, q1, q2 = p[v, 0], p[v, 1], p[v, 2]
        for i in range(d.shape[0]):
            q0 += mw[f, i] * d[i, v, 0]
            q1 += mw[f, i] * d[i, v, 1]
            q2 += mw[f, i] * d[i, v, 2]
        x0 = x1 = x2 = 0.0
        for k in range(j.shape[1]):
            wk = w[v, k]
            if wk != 0.0:
                jk = j[v, k]
                x0 += wk * (m[jk, f, 0, 0] * q0 + m[jk, f, 0, 1] * q1 + m[jk, f, 0, 2] * q2
                            + m[jk, f, 0, 3])
                x1 += wk * (m[jk, f, 1, 0] * q0 + m[jk, f, 1, 1] * q1 + m[jk, f, 1, 2] * q2
                            + m[jk, f, 1, 3])
                x2 += wk * (m[jk, f, 2, 0] * q0 + m[jk, f, 2, 1] * q1 + m[jk, f, 2, 2] * q2
                            + m[jk, f, 2, 3])
        return x0, x1, x2

    @numba.njit(cache=True, nogil=True)
    def _kernel(pa, da, ja, wa, ma, mwa, pb, db, jb, wb, mb, mwb, box):  # pragma: no cover
        worst = 0.0
        lo0, lo1, lo2 = box[0, 0], box[0, 1], box[0, 2]
        hi0, hi1, hi2 = box[1, 0], box[1, 1], box[1, 2]
        for v in range(pa.shape[0]):
            for f in range(ma.shape[1]):
                a0, a1, a2 = _posed(f, v, pa, da, ja, wa, ma, mwa)
                b0, b1, b2 = _posed(f, v, pb, db, jb, wb, mb, mwb)
                worst = max(worst, (a0 - b0) ** 2 + (a1 - b1) ** 2 + (a2 - b2) ** 2)
                lo0, lo1, lo2 = min(lo0, a0), min(lo1, a1), min(lo2, a2)
                hi0, hi1, hi2 = max(hi0, a0), max(hi1, a1), max(hi2, a2)
        box[0, 0], box[0, 1], box[0, 2] = lo0, lo1, lo2
        box[1, 0], box[1, 1], box[1, 2] = hi0, hi1, hi2
        return worst ** 0.5


def _arrays(mesh, mats: F64, morph: F64 | None) -> tuple:
    """A flat-view mesh's arrays as the kernel takes them (contiguous float64 / int64)."""
    v = mesh.positions.shape[0]
    deltas = [tg["POSITION"] if "POSITION" in tg else np.zeros((v, 3)) for tg in mesh.targets]
    d = np.ascontiguousarray(np.array(deltas, np.float64).reshape(len(deltas), v, 3))
    mw = np.zeros((mats.shape[0], 0)) if morph is None else morph
    return (np.ascontiguousarray(mesh.positions, np.float64), d,
            np.ascontiguousarray(mesh.joints, np.int64),
            np.ascontiguousarray(mesh.weights, np.float64),
            np.ascontiguousarray(mats[..., :3, :].transpose(1, 0, 2, 3), np.float64),
            np.ascontiguousarray(mw[:, :d.shape[0]], np.float64))


def worst_and_box(mesh_a, mats_a: F64, morph_a: F64 | None, mesh_b, mats_b: F64,
                  morph_b: F64 | None) -> tuple[float, F64]:
    """The largest distance of any vertex between flat-view mesh ``mesh_a`` posed by skinning
    matrices ``mats_a`` (F, J, 4, 4) and morph weights ``morph_a`` (F, T) or None, and
    ``mesh_b`` posed by ``mats_b``, ``morph_b`` (the same vertices), and the (2, 3) box (low,
    high) of ``mesh_a``'s posed vertices (empty: +inf, -inf)."""
    box = np.array([[np.inf] * 3, [-np.inf] * 3])
    if not mesh_a.positions.size or not mats_a.shape[0]:
        return 0.0, box
    worst = _kernel(*_arrays(mesh_a, mats_a, morph_a), *_arrays(mesh_b, mats_b, morph_b), box)
    return float(worst), box
