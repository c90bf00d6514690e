"""Linear blend skinning of many frames at once, at memory speed.

LBS is linear in the skinning matrices, so a whole bake is one product::

    out[f, v] = sum_k w_vk S_(j_vk)(f) [p_v; 1]

The kernel precomputes ``a_vk = w_vk [p_v; 1]`` (float32) and lays the skinning matrices out as
``m[j, r, f]`` (row-major 3x4 entry ``r`` of joint ``j``, frames contiguous), then for each vertex
accumulates ``sum_k m[j_vk, :, f] a_vk`` with the frame loop innermost, so the compiler vectorises
over frames, and stores the vertex's frames into the ``(F, V, 3)`` output. Vertices are split into
tiles of :data:`TILE` that run in parallel. On the benchmark (100k vertices, 4 influences, 240
frames) this is bound by arithmetic at about 3.5x the time of merely writing the output.

Precision: matrices, ``a_vk`` and the sums are float32, like the output. The forward error of a
sum of ``4K + 1`` float32 products is at most about ``(4K + 2) eps32`` times the sum of the
terms' magnitudes (``eps32 = 2**-24``), i.e. a few float32 ulps of the scene's scale, which is the
precision the float32 output stores anyway. Accumulating in float64 would halve the SIMD width for
no visible gain.

numba (the optional ``fast`` dependency) compiles the kernel (``cache=True``, so once per machine).
This module imports numba, so import it only where a bake needs it. Without numba, or with
``SKIN2GLTF_NO_NUMBA=1`` set before the import, a frame-by-frame numpy implementation gives the
same result to float32 precision at the speed of a plain numpy bake (some 70x slower).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import Skin2GltfError

F32 = NDArray[np.float32]

#: Vertices per parallel work item of the compiled kernel.
TILE = 128


try:
    if os.environ.get("SKIN2GLTF_NO_NUMBA"):
        raise ImportError("disabled by SKIN2GLTF_NO_NUMBA")
    import numba
except ImportError:
    numba = None

if numba is not None:
    # Only FMA contraction: no reassociation (results do not depend on the vector width) and no
    # nnan/ninf (a NaN in the input comes out as NaN, not as undefined behaviour).
    _jit = numba.njit(
        parallel=True,
        fastmath={"contract"},
        error_model="numpy",
        cache=True,
        nogil=True,
    )

    # Why the loops look like this (each choice measured on the 100k x 240 benchmark):
    # * x, y and z are separate allocations and every coordinate has its own frame loop, so LLVM
    #   needs few run-time alias checks and vectorises every frame loop; one fused loop over
    #   x, y, z stayed scalar and took 2.5x as long.
    # * Influences go two at a time: the accumulators are read and written half as often
    #   (10% faster); four at a time spills registers and is slower.
    # * Only each vertex's non-zero influences are visited (``nnz``), the first pass assigns.
    # * Blocking frames so that the matrices stay in L2 was slower: the frame loops get short,
    #   and the kernel is bound by arithmetic, not by the cache (1 or 256 joints: same speed).

    @_jit
    def _positions_kernel(out, a, jidx, nnz, m, tile):  # pragma: no cover - compiled
        nf = m.shape[2]
        nv = a.shape[0]
        ntiles = (nv + tile - 1) // tile
        for t in numba.prange(ntiles):
            v0 = t * tile
            v1 = min(v0 + tile, nv)
            x = np.empty(nf, dtype=np.float32)
            y = np.empty(nf, dtype=np.float32)
            z = np.empty(nf, dtype=np.float32)
            acc = (x, y, z)
            for v in range(v0, v1):
                n = nnz[v]
                if n == 0:
                    x[:] = 0.0
                    y[:] = 0.0
                    z[:] = 0.0
                k = 0
                while k < n:
                    ma = m[jidx[v, k]]
                    a0, a1, a2, a3 = a[v, k, 0], a[v, k, 1], a[v, k, 2], a[v, k, 3]
                    if k + 1 < n:
                        mb = m[jidx[v, k + 1]]
                        b0, b1, b2, b3 = (
                            a[v, k + 1, 0],
                            a[v, k + 1, 1],
                            a[v, k + 1, 2],
                            a[v, k + 1, 3],
                        )
                        for c in range(3):
                            xc = acc[c]
                            p0, p1, p2, p3 = ma[4 * c], ma[4 * c + 1], ma[4 * c + 2], ma[4 * c + 3]
                            q0, q1, q2, q3 = mb[4 * c], mb[4 * c + 1], mb[4 * c + 2], mb[4 * c + 3]
                            if k == 0:
                                for f in range(nf):
                                    xc[f] = (
                                        p0[f] * a0
                                        + p1[f] * a1
                                        + p2[f] * a2
                                        + p3[f] * a3
                                        + q0[f] * b0
                                        + q1[f] * b1
                                        + q2[f] * b2
                                        + q3[f] * b3
                                    )
                            else:
                                for f in range(nf):
                                    xc[f] += (
                                        p0[f] * a0
                                        + p1[f] * a1
                                        + p2[f] * a2
                                        + p3[f] * a3
                                        + q0[f] * b0
                                        + q1[f] * b1
                                        + q2[f] * b2
                                        + q3[f] * b3
                                    )
                        k += 2
                    else:
                        for c in range(3):
                            xc = acc[c]
                            p0, p1, p2, p3 = ma[4 * c], ma[4 * c + 1], ma[4 * c + 2], ma[4 * c + 3]
                            if k == 0:
                                for f in range(nf):
                                    xc[f] = p0[f] * a0 + p1[f] * a1 + p2[f] * a2 + p3[f] * a3
                            else:
                                for f in range(nf):
                                    xc[f] += p0[f] * a0 + p1[f] * a1 + p2[f] * a2 + p3[f] * a3
                        k += 1
                for f in range(nf):
                    out[f, v, 0] = x[f]
                    out[f, v, 1] = y[f]
                    out[f, v, 2] = z[f]

    @_jit
    def _normals_kernel(out, nout, a, b, jidx, nnz, m, tile):  # pragma: no cover - compiled
        nf = m.shape[2]
        nv = a.shape[0]
        ntiles = (nv + tile - 1) // tile
        for t in numba.prange(ntiles):
            v0 = t * tile
            v1 = min(v0 + tile, nv)
            x = np.empty(nf, dtype=np.float32)
            y = np.empty(nf, dtype=np.float32)
            z = np.empty(nf, dtype=np.float32)
            nx = np.empty(nf, dtype=np.float32)
            ny = np.empty(nf, dtype=np.float32)
            nz = np.empty(nf, dtype=np.float32)
            acc = (x, y, z)
            nacc = (nx, ny, nz)
            for v in range(v0, v1):
                n = nnz[v]
                if n == 0:
                    for arr in (x, y, z, nx, ny, nz):
                        arr[:] = 0.0
                k = 0
                while k < n:
                    ma = m[jidx[v, k]]
                    a0, a1, a2, a3 = a[v, k, 0], a[v, k, 1], a[v, k, 2], a[v, k, 3]
                    e0, e1, e2 = b[v, k, 0], b[v, k, 1], b[v, k, 2]
                    if k + 1 < n:
                        mb = m[jidx[v, k + 1]]
                        b0, b1, b2, b3 = (
                            a[v, k + 1, 0],
                            a[v, k + 1, 1],
                            a[v, k + 1, 2],
                            a[v, k + 1, 3],
                        )
                        g0, g1, g2 = b[v, k + 1, 0], b[v, k + 1, 1], b[v, k + 1, 2]
                        for c in range(3):
                            xc = acc[c]
                            nc = nacc[c]
                            p0, p1, p2, p3 = ma[4 * c], ma[4 * c + 1], ma[4 * c + 2], ma[4 * c + 3]
                            q0, q1, q2, q3 = mb[4 * c], mb[4 * c + 1], mb[4 * c + 2], mb[4 * c + 3]
                            if k == 0:
                                for f in range(nf):
                                    xc[f] = (
                                        p0[f] * a0
                                        + p1[f] * a1
                                        + p2[f] * a2
                                        + p3[f] * a3
                                        + q0[f] * b0
                                        + q1[f] * b1
                                        + q2[f] * b2
                                        + q3[f] * b3
                                    )
                                for f in range(nf):
                                    nc[f] = (
                                        p0[f] * e0
                                        + p1[f] * e1
                                        + p2[f] * e2
                                        + q0[f] * g0
                                        + q1[f] * g1
                                        + q2[f] * g2
                                    )
                            else:
                                for f in range(nf):
                                    xc[f] += (
                                        p0[f] * a0
                                        + p1[f] * a1
                                        + p2[f] * a2
                                        + p3[f] * a3
                                        + q0[f] * b0
                                        + q1[f] * b1
                                        + q2[f] * b2
                                        + q3[f] * b3
                                    )
                                for f in range(nf):
                                    nc[f] += (
                                        p0[f] * e0
                                        + p1[f] * e1
                                        + p2[f] * e2
                                        + q0[f] * g0
                                        + q1[f] * g1
                                        + q2[f] * g2
                                    )
                        k += 2
                    else:
                        for c in range(3):
                            xc = acc[c]
                            nc = nacc[c]
                            p0, p1, p2, p3 = ma[4 * c], ma[4 * c + 1], ma[4 * c + 2], ma[4 * c + 3]
                            if k == 0:
                                for f in range(nf):
                                    xc[f] = p0[f] * a0 + p1[f] * a1 + p2[f] * a2 + p3[f] * a3
                                for f in range(nf):
                                    nc[f] = p0[f] * e0 + p1[f] * e1 + p2[f] * e2
                            else:
                                for f in range(nf):
                                    xc[f] += p0[f] * a0 + p1[f] * a1 + p2[f] * a2 + p3[f] * a3
                                for f in range(nf):
                                    nc[f] += p0[f] * e0 + p1[f] * e1 + p2[f] * e2
                        k += 1
                for f in range(nf):
                    s = nx[f] * nx[f] + ny[f] * ny[f] + nz[f] * nz[f]
                    inv = np.float32(1.0) / np.sqrt(s) if s > 0.0 else np.float32(1.0)
                    out[f, v, 0] = x[f]
                    out[f, v, 1] = y[f]
                    out[f, v, 2] = z[f]
                    nout[f, v, 0] = nx[f] * inv
                    nout[f, v, 1] = ny[f] * inv
                    nout[f, v, 2] = nz[f] * inv


def backend() -> str:
    """``'numba'`` when the compiled kernel is available, else ``'numpy'``."""
    return "numpy" if numba is None else "numba"


def thread_count() -> int:
    """Threads the compiled kernel runs on (numba's ``NUMBA_NUM_THREADS``), 1 for numpy."""
    return 1 if numba is None else int(numba.get_num_threads())


class Blender:
    """One mesh's (or several concatenated meshes') skin, prepared for many bakes.

    Parameters
    ----------
    positions : (V, 3) rest positions.
    joints : (V, K) int skin joint indices; weights : (V, K).
    normals : optional (V, 3) rest normals.
    """

    def __init__(
        self,
        positions: ArrayLike,
        joints: ArrayLike,
        weights: ArrayLike,
        normals: ArrayLike | None = None,
    ) -> None:
        p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        v = p.shape[0]
        w = np.asarray(weights, dtype=np.float64).reshape(v, -1)
        j = np.asarray(joints).reshape(v, -1)
        if j.shape != w.shape:
            raise Skin2GltfError(
                f"skinning: joints {j.shape} and weights {w.shape} differ in shape"
            )
        self.vertex_count = v
        self.joint_count_needed = int(j.max()) + 1 if j.size else 0
        if j.size and j.min() < 0:
            raise Skin2GltfError("skinning: a joint index is negative")
        zero = w == 0.0
        if zero.any():
            # Non-zero influences first (stable), so the kernel visits only the first nnz[v].
            order = np.argsort(zero, axis=1, kind="stable")
            j = np.take_along_axis(j, order, axis=1)
            w = np.take_along_axis(w, order, axis=1)
        self.nnz = (w.shape[1] - zero.sum(axis=1)).astype(np.int32)
        self.joints = np.ascontiguousarray(j, dtype=np.int32)
        # a[v, k] = w_vk [p_v; 1]: the weight folded into the homogeneous rest point, rounded
        # to float32 once.
        self.a = np.empty((v, w.shape[1], 4), dtype=np.float32)
        np.multiply(w[..., None], p[:, None, :], out=self.a[..., :3])
        self.a[..., 3] = w
        self.rest = p.astype(np.float32)  # for the numpy fallback
        self.n: F32 | None = None
        self.b: F32 | None = None
        if normals is not None:
            n = np.asarray(normals, dtype=np.float64).reshape(v, 3)
            self.n = n.astype(np.float32)
            self.b = np.empty((v, w.shape[1], 3), dtype=np.float32)
            np.multiply(w[..., None], n[:, None, :], out=self.b)

    def _matrices(self, skin_mats: ArrayLike) -> F32:
        """(J, 12, F) float32 from (F, J, 4, 4) or (F, J, 3, 4) skinning matrices."""
        s = np.asarray(skin_mats)
        if s.ndim != 4 or s.shape[2] not in (3, 4) or s.shape[3] != 4:
            raise Skin2GltfError(f"skinning: matrices of shape {s.shape}, not (F, J, 4, 4)")
        if s.shape[1] < self.joint_count_needed:
            raise Skin2GltfError(
                f"skinning: {s.shape[1]} matrices for joint index {self.joint_count_needed - 1}"
            )
        f, nj = s.shape[0], s.shape[1]
        m = s[:, :, :3, :].reshape(f, nj, 12).transpose(1, 2, 0)
        return np.ascontiguousarray(m, dtype=np.float32)

    def into(
        self,
        out: np.ndarray,
        skin_mats: ArrayLike,
        normals_out: np.ndarray | None = None,
        *,
        kernel: str | None = None,
    ) -> None:
        """Write skinned positions (and normals) of every frame into preallocated arrays.

        Parameters
        ----------
        out : (F, V, 3) float32 C-contiguous, written in place.
        skin_mats : (F, J, 4, 4) (or (F, J, 3, 4)) skinning matrices, any float dtype.
        normals_out : (F, V, 3) float32 for blended, renormalised normals; needs rest normals.
        kernel : ``'numba'`` or ``'numpy'``; None picks :func:`backend`.
        """
        m = self._matrices(skin_mats)
        shape = (m.shape[2], self.vertex_count, 3)
        _check_out(out, shape, "out")
        if normals_out is not None:
            if self.b is None:
                raise Skin2GltfError("skinning: normals_out given but no rest normals")
            _check_out(normals_out, shape, "normals_out")
        if shape[0] == 0 or shape[1] == 0:
            return
        kernel = kernel or backend()
        if kernel not in ("numba", "numpy"):
            raise Skin2GltfError(f"skinning: unknown kernel {kernel!r}")
        if kernel == "numpy":
            self._numpy_into(out, m, normals_out)
        elif numba is None:
            raise Skin2GltfError("skinning: the numba backend needs numba (pip install numba)")
        elif normals_out is None:
            _positions_kernel(out, self.a, self.joints, self.nnz, m, TILE)
        else:
            _normals_kernel(out, normals_out, self.a, self.b, self.joints, self.nnz, m, TILE)

    def _numpy_into(self, out: np.ndarray, m: F32, normals_out: np.ndarray | None) -> None:
        # Frame by frame (gather, apply, weigh), so a frame's result does not depend on the
        # chunk of frames it is computed in; about as fast as a plain numpy bake.
        nf = m.shape[2]
        mf = np.ascontiguousarray(m.transpose(2, 0, 1)).reshape(nf, -1, 3, 4)  # (F, J, 3, 4)
        w = self.a[..., 3]
        ph = np.empty((self.vertex_count, 4), dtype=np.float32)
        ph[:, :3] = self.rest
        ph[:, 3] = 1.0
        for f in range(nf):
            g = mf[f][self.joints]  # (V, K, 3, 4)
            out[f] = np.einsum("vk,vki->vi", w, np.einsum("vkij,vj->vki", g, ph))
            if normals_out is not None:
                n = np.einsum("vk,vki->vi", w, np.einsum("vkij,vj->vki", g[..., :3], self.n))
                norm = np.sqrt((n * n).sum(axis=-1, keepdims=True))
                normals_out[f] = n / np.where(norm > 0.0, norm, np.float32(1.0))


def _check_out(arr: Any, shape: tuple[int, int, int], label: str) -> None:
    if not isinstance(arr, np.ndarray) or arr.dtype != np.float32 or arr.shape != shape:
        got = getattr(arr, "shape", None), getattr(arr, "dtype", None)
        raise Skin2GltfError(f"skinning: {label} must be float32 {shape}, not {got}")
    if not arr.flags.c_contiguous or not arr.flags.writeable:
        raise Skin2GltfError(f"skinning: {label} must be a writeable C-contiguous array")


def lbs_into(
    out: np.ndarray,
    positions: ArrayLike,
    joints: ArrayLike,
    weights: ArrayLike,
    skin_mats: ArrayLike,
    normals_in: ArrayLike | None = None,
    normals_out: np.ndarray | None = None,
) -> None:
    """Linear blend skinning of all frames into a preallocated float32 array.

    Same result as :func:`skin2gltf.skinning.linear_blend` to float32 precision (see the module
    docstring), computed in place and without float64 temporaries.

    Parameters
    ----------
    out : (F, V, 3) float32 C-contiguous output, frame-major.
    positions : (V, 3) rest positions.
    joints : (V, K) int skin joint indices; weights : (V, K).
    skin_mats : (F, J, 4, 4) or (F, J, 3, 4) skinning matrices.
    normals_in : optional (V, 3) rest normals; normals_out : (F, V, 3) float32 receives the
        normals blended by the matrices' linear parts and renormalised (zero stays zero).
    """
    if (normals_in is None) != (normals_out is None):
        raise Skin2GltfError("skinning: give both normals_in and normals_out, or neither")
    Blender(positions, joints, weights, normals_in).into(out, skin_mats, normals_out)
