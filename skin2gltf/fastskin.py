"""Linear blend skinning of many frames at once, at the speed of writing the result.

LBS is linear in the skinning matrices, so a whole bake is one sparse product::

    out[f, v] = sum_k S_(j_vk)(f) a_vk,      a_vk = w_vk [p_v; 1]

How the compiled kernel computes it (each choice measured on the 100k-vertex x 4-influence x
64-joint x 240-frame benchmark, ``make bench``; the figures below are for the 16-lane kernel on an
AVX-512 machine unless they say otherwise):

* **Frames in blocks of w, one SIMD register.** The matrices are laid out ``m[b, j, r, f]``
  (frame block ``b``, joint ``j``, row-major 3x4 entry ``r``, ``w`` frames ``f``), so one entry
  of one joint over a block of frames is one vector, and ``a_vk`` is broadcast. The width ``w``
  (:data:`FRAME_BLOCK`) is that of the machine's registers, read from the CPU features numba
  compiles for (:func:`target_features`: ``NUMBA_CPU_FEATURES`` / ``NUMBA_CPU_NAME`` when set, as
  numba reads them): 16 lanes (64 bytes) with AVX-512F, 8 (32 bytes) with AVX2, 4 (16 bytes,
  SSE or NEON) elsewhere (:func:`choose_width`); ``SKIN2GLTF_SIMD_WIDTH=4|8|16`` overrides it,
  and :meth:`Blender.into` takes ``width=``. A vector wider than the registers is split by
  LLVM (correct, slower). Every width computes each output element as the same chain of FMAs,
  so all give the same positions, bit for bit. One compiled function per width
  (``_kernel_source_16``, ``_kernel_source_8``, ...): numba's cache is keyed by a function's
  name and bytecode, not by the globals (width, intrinsics) frozen into it.
* **Influences grouped by joint.** :class:`Blender` sorts each tile's (vertex, influence) pairs
  by joint once; the kernel loads a joint's 12 matrix vectors into registers once per tile and
  block, then every pair of that joint costs 12 fused multiply-adds on registers and one load
  and store of its vertex's accumulators, which stay in L1. Loading the matrix entries for every
  pair instead (one matrix load per FMA) took about twice as long. A pair's FMAs go column by
  column (``r`` outer, ``x, y, z`` inner: each accumulator's chain is the same), so that its
  three accumulators, one broadcast and the 12 matrix vectors fit in the 16 ymm registers of
  AVX2 (row by row, LLVM kept 9 matrix vectors in registers and read 3 from the stack).
* **Explicit vectors.** The inner loops are LLVM IR written through numba intrinsics
  (``<w x float>``, ``llvm.fma``), because numba's auto-vectoriser left the 16-frame loops
  scalar (possible aliasing between accumulators and matrices). At 8 lanes a joint's 12 matrix
  vectors take 12 of the 16 ymm registers; LLVM keeps 9 there and reads 3 from the stack as FMA
  operands, and the pair loop runs at the two-FMAs-a-cycle peak (2.3 ns a pair, 5.1 G 8-lane
  FMAs/s on one core of the AVX2 machine below).
* **A vertex's first pair stores.** Each (tile, joint) run lists first the pairs that are their
  vertex's first in the tile (in run order), then the others (:func:`_first_pairs`; no
  vertex's chain changes order): the first start their chains from zero in registers and store,
  the others load and add, so the accumulators are not zeroed (only a tile with an unweighted
  vertex is, whose sums must be zero, not an earlier tile's).
* **Transpose in registers, stream the rows.** The accumulators of a tile (frames innermost) are
  transposed w x w at a time in registers into rows of ``out[f, v0:v1, :]``, which are written
  with non-temporal stores, one 64-byte cache line at a time (one store at 16 lanes, two at 8).
  When every frame row of a block starts at the same place in a cache line (``3 V`` a multiple
  of 16 floats, the output 16-byte aligned, a whole tile and frame block: the usual case), the
  ``16 / w`` transposed blocks of each whole line go from registers straight to memory
  (:func:`_stream_tile`; a block may start mid-block of ``w``: the transpose's inputs are any
  ``w`` consecutive accumulators) and the rows' ends, which share lines with the neighbouring
  tiles, take ordinary stores; otherwise the rows go through a scratch buffer (``_write_row``).
  The output is the only large memory traffic, and ordinary stores
  first read every cache line they write (read for ownership): the same kernel with ordinary
  stores took 1.5-2x as long, as did numba's own plain fill of the array. A row's last cache
  line, shared with the next tile, takes ordinary stores; it is prefetched for writing before
  the tile's FMAs, so those stores do not hold up the streaming ones behind them (4-7%).
* Tiles of :data:`TILE` vertices run in parallel (numba's static split). Normals (blended by the
  linear parts, then renormalised) are computed in the same pass from the same matrix
  registers.
* Tried and dropped: writing block ``b - 1``'s rows a few at a time between block ``b``'s joints,
  to overlap the streaming with the FMAs, took 1.5-2x as long (stores leave the core in order,
  so the accumulators' ordinary stores queued behind the streaming ones); tiles of 64 or 256
  vertices; a shorter FMA dependency chain (no change: the loop is not latency-bound); one loop
  per thread that claims tiles from the others' shares when its own are done (for a busy
  machine, where a static split waits for its slowest thread): 2-3x slower at 10k vertices on
  2 threads, for reasons not found in the time available.

On an AVX2-only machine (Zen 3), measured on one thread in CPU time (``time.process_time``,
which other jobs' load disturbs least): with 1, 2 and 4 influences the target case takes 32,
39 and 54 ms, so a pair costs about 5 cycles (the 12 FMAs at the two-a-cycle peak take 6: the
pair loop is at the peak) and the rest, about 32 ms, is the writes (17 ms for ``fill`` alone),
the transposes, the zeroing of the accumulators and the runs' set-up, which do not overlap with
the FMAs. Tiles of 256 vertices (runs of a joint twice as long) took 0.9-1.0x the time for
positions but 1.07x with normals (two tiles' accumulators then overflow L1), 512 no better:
tiles stay 128. Tried at 8 lanes and dropped: vertex by vertex (each vertex's pairs, sorted
by joint, into accumulators held in registers, three vertices interleaved, the matrices read
from L1 as FMA operands): Zen 3 loads two 256-bit vectors a cycle, and a pair then loads 12
matrix vectors and 4 broadcasts (8 cycles against the FMAs' 6; 1 load and 4 in-register
broadcasts: 7), and a frame block's 64 joints (24 kB) share L1 with the tile's accumulators and
rows: 1.1-1.4x the time for positions, about the same with normals.

Before that, on the same machine (2-core AMD EPYC, KVM; load average 1.1-1.9 from other jobs,
three ``make bench`` runs, widths taking turns): the 8-lane kernel took 0.78-0.91x the time of
the 16-lane one (which LLVM splits in halves, spilling matrix vectors). Target case 50-60 ms,
2.2-3.1x the floor (16 lanes: 55-71 ms, 2.4-3.7x); with normals 104-137 ms, 2.2-3.2x (16 lanes
2.5-4.0x); 1M vertices on 2 threads 440-477 ms, 2.5-2.7x (16 lanes 3.0-3.4x). That is short of
the 1.3x / 1.5x / 1.8x aimed at: the FMAs (48 a vertex and frame, 14 ms for the target case at
the two cores' peak) and the streaming of the output do not overlap, as they do on AVX-512 where
the FMAs take half the instructions; on one thread the kernel's time is that of its FMAs plus
that of its writes. Tried at 8 lanes and dropped: writing the previous tile's rows a line or a
few at a time between this tile's joints (1.3x the CPU time, as at 16 lanes); the 12-bit
``rsqrt`` estimate and a Newton step for normals (within the noise, about 4%); tiles of 256 to
1024 vertices (no clear change). The AVX-512 figures above were measured before the widths were
split and could not be measured again: there is no AVX-512 machine here; the 16-lane kernel's
code is unchanged.

Then (Zen 3, one thread, CPU time, the best of 12-30 runs of each variant taking turns in one
process; load average 3.7-6.8 from other jobs): writing whole lines from registers instead of
through the ``rows`` scratch (3 loads and 3 stores less a vertex and block) took 49.4 ms against
54.6 (0.90x); the first pairs storing instead of zeroing and adding took it to 46.5-47.8 ms
(0.86x of before, normals 96 ms against 113, 0.85x); the rows' ends (the lines shared with
the neighbouring tiles, 16 floats a row at numpy's usual offset) written from transposed
registers too, whole blocks then 4-lane pieces (:func:`_piece_intrinsic`), instead of element
by element: 43.3 ms against 45.1 (0.96x; the ends left unwritten, to see what they cost, saved
3.4 ms of 45); 1M vertices 426 ms against 531 (0.80x; on 2 threads, wall clock, 463 against
572). Tried and dropped: one loop a run with the first pairs' sums chosen by a select instead of
two loops (one more loop exit to mispredict): 44.2 ms against 43.8, no gain. The output's
``np.empty`` is 16 bytes past
a line (numpy's large allocations), so the direct path had to take rows at any 16-byte offset:
restricted to 64-byte aligned rows it ran only for outputs aligned by hand (0.86x there, no
change for the benchmark's). Without the writes (all else kept) the kernel took 48.7 of 53 ms
and without the pairs 17.7 ms: on one thread the streaming overlaps the FMAs well; the rest is
the pair loop (about 7 cycles a pair at 2.45 GHz against the FMAs' 6) and the per-run set-up.

Precision: matrices, ``a_vk`` and the sums are float32, like the output; products are fused
(one rounding each). The forward error of a sum of ``4K`` float32 FMAs is at most about
``(4K + 2) eps32`` times the sum of the terms' magnitudes (``eps32 = 2**-24``), i.e. a few
float32 ulps of the scene's scale, the precision the float32 output stores anyway (on the
benchmark about 1e-7 of the bounding-box diagonal; ``tests/test_fastskin.py`` pins it). No
reassociation beyond that, no nnan/ninf: a NaN in the input comes out as NaN.

numba (the optional ``fast`` dependency) compiles the kernel (``cache=True``, so once per machine).
This module imports numba, so import it only where a bake needs it. Without numba, or with
``SKIN2GLTF_NO_NUMBA=1`` set before the import, a frame-by-frame numpy implementation gives the
same result to float32 precision at the speed of a plain numpy bake (some 100x slower).
"""

from __future__ import annotations

import os
import types
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .dtypes import F32
from .errors import Skin2GltfError

#: Vertices per parallel work item of the compiled kernel (a multiple of every width).
TILE = 128
#: Tiles per parallel work item, baked frame block by frame block.
GROUP = 16
#: Outputs smaller than this (bytes, about an L2 cache) use ordinary stores, as they may still be
#: in cache when they are read; larger ones are streamed (ordinary stores cost 2-4x as much).
STREAM_BYTES = 1 << 20
#: The kernel's vector widths (float32 lanes = frames per block): AVX-512, AVX2, anything else.
WIDTHS = (16, 8, 4)
#: Environment variable that overrides the width chosen from the CPU (tests, benchmarks).
WIDTH_ENV = "SKIN2GLTF_SIMD_WIDTH"


def choose_width(features: str) -> int:
    """Frames per vector for an LLVM feature string such as ``'+avx2,+fma,-avx512f'``.

    16 (one 512-bit register) with AVX-512F, 8 (one 256-bit register) with AVX2, else 4 (one
    128-bit register: SSE, NEON), the widest that the machine holds in one register, so that
    LLVM does not split the vectors and a joint's 12 matrix vectors fit in the register file.
    """
    on = {f.strip()[1:] for f in features.split(",") if f.strip().startswith("+")}
    if "avx512f" in on:
        return 16
    if "avx2" in on:
        return 8
    return 4


def _width_override() -> int | None:
    value = os.environ.get(WIDTH_ENV, "").strip()
    if not value:
        return None
    if value not in {str(w) for w in WIDTHS}:
        raise Skin2GltfError(f"{WIDTH_ENV}={value!r}: must be one of {', '.join(map(str, WIDTHS))}")
    return int(value)


try:
    if os.environ.get("SKIN2GLTF_NO_NUMBA"):
        raise ImportError("disabled by SKIN2GLTF_NO_NUMBA")
    import numba
except ImportError:
    numba = None


def target_features() -> str:
    """The LLVM feature string numba compiles for, as numba reads it.

    ``NUMBA_CPU_FEATURES`` when set (numba makes it empty for ``NUMBA_CPU_NAME=generic``),
    else this machine's features (without AVX when ``NUMBA_ENABLE_AVX=0``); ``''`` without numba.
    """
    if numba is None:
        return ""
    if numba.config.CPU_FEATURES is not None:
        return str(numba.config.CPU_FEATURES)
    from numba.core.codegen import get_host_cpu_features

    return str(get_host_cpu_features())


#: Frames per vector of the compiled kernel unless a bake asks for another:
#: ``$SKIN2GLTF_SIMD_WIDTH`` if set, else :func:`choose_width` of :func:`target_features`.
FRAME_BLOCK = _width_override() or choose_width(target_features())

if numba is not None:
    from llvmlite import ir
    from numba.core import cgutils
    from numba.extending import intrinsic

    _F32 = ir.FloatType()
    _I32 = ir.IntType(32)
    _I64 = ir.IntType(64)
    #: LLVM features the kernels compile for (decides the rsqrt14 path).
    _FEATURES = {f[1:] for f in target_features().split(",") if f.startswith("+")}

    def _data(context, builder, ty, val):  # pragma: no cover - runs inside numba's compiler
        return context.make_array(ty)(context, builder, val).data

    def _i64(builder, v):  # pragma: no cover - compiler
        return builder.sext(v, _I64) if v.type.width < 64 else v

    def _vptr(builder, vty, base, idx):  # pragma: no cover - compiler
        return builder.bitcast(builder.gep(base, [idx]), vty.as_pointer())

    def _at(builder, vty, base, idx, const):  # pragma: no cover - compiler
        return _vptr(builder, vty, base, builder.add(idx, ir.Constant(_I64, const)))

    def _lanes(values):  # pragma: no cover - compiler
        values = list(values)
        return ir.Constant(ir.VectorType(_I32, len(values)), values)

    def _splat(builder, vty, s):  # pragma: no cover - compiler
        v = builder.insert_element(ir.Constant(vty, ir.Undefined), s, ir.Constant(_I32, 0))
        return builder.shuffle_vector(v, ir.Constant(vty, ir.Undefined), _lanes([0] * vty.count))

    def _fill(vty, x):  # pragma: no cover - compiler
        return ir.Constant(vty, [x] * vty.count)

    @intrinsic
    def _address(typingctx, arr, idx):  # pragma: no cover - compiler
        """Byte address of ``arr[idx]`` (1-D array)."""

        def codegen(context, builder, sig, args):
            ptr = builder.gep(_data(context, builder, sig.args[0], args[0]), [args[1]])
            return builder.ptrtoint(ptr, _I64)

        return numba.types.uintp(arr, idx), codegen

    _LINE = ir.VectorType(_F32, 16)  # one 64-byte cache line

    @intrinsic
    def _stream16(typingctx, dst, i, src, j):  # pragma: no cover - compiler
        """``dst[i:i+16] = src[j:j+16]``, one cache line of non-temporal stores (one 64-byte
        store with AVX-512, two 32-byte ones with AVX2); ``&dst[i]`` 64-byte aligned."""

        def codegen(context, builder, sig, args):
            d = _data(context, builder, sig.args[0], args[0])
            s = _data(context, builder, sig.args[2], args[2])
            v = builder.load(_vptr(builder, _LINE, s, args[3]), align=4)
            st = builder.store(v, _vptr(builder, _LINE, d, args[1]), align=64)
            st.set_metadata("nontemporal", builder.module.add_metadata([ir.Constant(_I32, 1)]))
            return context.get_dummy_value()

        return numba.types.void(dst, i, src, j), codegen

    @intrinsic
    def _prefetch_write(typingctx, arr, i):  # pragma: no cover - compiler
        """Starts fetching the cache line of ``arr[i]`` for writing (``prefetchw``)."""

        def codegen(context, builder, sig, args):
            ptr = builder.gep(_data(context, builder, sig.args[0], args[0]), [args[1]])
            i8p = ir.IntType(8).as_pointer()
            fty = ir.FunctionType(ir.VoidType(), [i8p, _I32, _I32, _I32])
            fn = cgutils.get_or_insert_function(builder.module, fty, "llvm.prefetch.p0i8")
            consts = [ir.Constant(_I32, c) for c in (1, 3, 1)]  # write, keep in cache, data
            builder.call(fn, [builder.bitcast(ptr, i8p), *consts])
            return context.get_dummy_value()

        return numba.types.void(arr, i), codegen

    @intrinsic
    def _fence(typingctx):  # pragma: no cover - compiler
        """Orders this thread's non-temporal stores before anything it does next."""

        def codegen(context, builder, sig, args):
            builder.fence("seq_cst")
            return context.get_dummy_value()

        return numba.types.void(), codegen

    def _broadcasts(builder, vty, base, q, n):  # pragma: no cover - compiler
        """``base[n q + i]`` for i < n, each broadcast to a vector."""
        qn = builder.mul(q, ir.Constant(_I64, n))
        ptrs = [builder.gep(base, [builder.add(qn, ir.Constant(_I64, i))]) for i in range(n)]
        return [_splat(builder, vty, builder.load(p)) for p in ptrs]

    def _pair(builder, fma, mv, ptrs, src, n, first=False):  # pragma: no cover - compiler
        """``*ptrs[c] += sum_(r<n) mv[4c + r] src[r]`` for c = x, y, z, one chain of FMAs per
        ``c`` in the order r = 0, 1, ...; column by column (``r`` outer), so that the three
        accumulators, one broadcast and the 12 matrix vectors fit in 16 registers. ``first``:
        the chains start from zero, not from ``*ptrs`` (the vertex's first pair in its tile)."""
        vty = mv[0].type
        if first:
            v = [_fill(vty, 0.0)] * 3
        else:
            v = [builder.load(p, align=4 * vty.count) for p in ptrs]
        for r in range(n):
            a = _splat(builder, vty, builder.load(builder.gep(src, [ir.Constant(_I64, r)])))
            v = [builder.call(fma, [mv[4 * c + r], a, v[c]]) for c in range(3)]
        for p, x in zip(ptrs, v, strict=True):
            builder.store(x, p, align=4 * vty.count)

    def _run_intrinsic(w: int, with_normals: bool):
        vty = ir.VectorType(_F32, w)

        @intrinsic
        def run(typingctx, acc, nacc, row, pa, pb, q0, qm, q1, m, mo):  # pragma: no cover
            """Pairs ``q0 <= q < q1`` of one joint, whose 12 vectors are ``m[mo : mo + 12 w]``.

            ``acc[row[q] + w c : +w] += sum_r m_(4c + r) pa[4q + r]`` for c = x, y, z; with
            normals also ``nacc[...] += sum_(r<3) m_(4c + r) pb[3q + r]``. The pairs before
            ``qm`` are their vertices' first: their sums are stored, not added.
            """

            def codegen(context, builder, sig, args):
                t = sig.args
                acc_, nacc_, row_, pa_, pb_, m_ = (
                    _data(context, builder, t[i], args[i]) for i in (0, 1, 2, 3, 4, 8)
                )
                fty = ir.FunctionType(vty, [vty, vty, vty])
                fma = cgutils.get_or_insert_function(builder.module, fty, f"llvm.fma.v{w}f32")
                mo = _i64(builder, args[9])
                mv = [builder.load(_at(builder, vty, m_, mo, w * i), align=4) for i in range(12)]
                bounds = [_i64(builder, args[i]) for i in (5, 6, 7)]
                one = ir.Constant(_I64, 1)
                for first, start, stop in ((True, *bounds[:2]), (False, *bounds[1:])):
                    with cgutils.for_range_slice(builder, start, stop, one, inc=True) as (q, _):
                        r0 = _i64(builder, builder.load(builder.gep(row_, [q])))
                        _pair(builder, fma, mv,
                              [_at(builder, vty, acc_, r0, w * c) for c in range(3)],
                              builder.gep(pa_, [builder.mul(q, ir.Constant(_I64, 4))]), 4, first)
                        if with_normals:
                            _pair(builder, fma, mv,
                                  [_at(builder, vty, nacc_, r0, w * c) for c in range(3)],
                                  builder.gep(pb_, [builder.mul(q, ir.Constant(_I64, 3))]), 3,
                                  first)
                return context.get_dummy_value()

            return numba.types.void(acc, nacc, row, pa, pb, q0, qm, q1, m, mo), codegen

        return run

    def _transpose(builder, r):  # pragma: no cover - compiler
        """w vectors of w lanes, transposed: log2(w) rounds of swapping off-diagonal blocks."""
        r = list(r)
        w = len(r)
        b = w // 2
        while b:
            lo = _lanes(i if not i & b else w + i - b for i in range(w))
            hi = _lanes(i + b if not i & b else w + i for i in range(w))
            new = list(r)
            for i in range(w):
                if not i & b:
                    new[i] = builder.shuffle_vector(r[i], r[i + b], lo)
                    new[i + b] = builder.shuffle_vector(r[i], r[i + b], hi)
            r = new
            b //= 2
        return r

    def _transpose_intrinsic(w: int):
        vty = ir.VectorType(_F32, w)

        @intrinsic
        def transpose_rows(typingctx, acc, rows, nblk, stride):  # pragma: no cover - compiler
            """``rows[f * stride + e] = acc[w e + f]`` for ``e < w nblk``, ``f < w``."""

            def codegen(context, builder, sig, args):
                acc_ = _data(context, builder, sig.args[0], args[0])
                rows_ = _data(context, builder, sig.args[1], args[1])
                stride = _i64(builder, args[3])
                with cgutils.for_range(builder, _i64(builder, args[2])) as loop:
                    e0 = builder.mul(loop.index, ir.Constant(_I64, w))
                    base = builder.mul(e0, ir.Constant(_I64, w))
                    r = [
                        builder.load(_at(builder, vty, acc_, base, w * i), align=4 * w)
                        for i in range(w)
                    ]
                    for f, vec in enumerate(_transpose(builder, r)):
                        off = builder.add(builder.mul(ir.Constant(_I64, f), stride), e0)
                        builder.store(vec, _vptr(builder, vty, rows_, off), align=4)
                return context.get_dummy_value()

            return numba.types.void(acc, rows, nblk, stride), codegen

        return transpose_rows

    def _stream_tile_intrinsic(w: int):
        vty = ir.VectorType(_F32, w)
        k = max(1, 16 // w)  # blocks per 64-byte cache line of a row

        @intrinsic
        def stream_tile(typingctx, acc, dst, d0, stride, e1, nlines):  # pragma: no cover
            """``dst[d0 + f stride + e] = acc[w e + f]`` for ``e1 <= e < e1 + 16 nlines``,
            ``f < w``: ``nlines`` whole cache lines of each row (``&dst[d0 + f stride + e1]``
            64-byte aligned), transposed in registers (the ``k`` blocks of ``w`` elements of a
            line together) and written with non-temporal stores, one line after the other."""

            def codegen(context, builder, sig, args):
                acc_ = _data(context, builder, sig.args[0], args[0])
                dst_ = _data(context, builder, sig.args[1], args[1])
                d0, stride = _i64(builder, args[2]), _i64(builder, args[3])
                nt = builder.module.add_metadata([ir.Constant(_I32, 1)])
                with cgutils.for_range(builder, _i64(builder, args[5])) as loop:
                    e0 = builder.add(_i64(builder, args[4]),
                                     builder.mul(loop.index, ir.Constant(_I64, 16)))
                    base = builder.mul(e0, ir.Constant(_I64, w))
                    cols = [
                        _transpose(builder, [
                            builder.load(_at(builder, vty, acc_, base, w * (j * w + i)),
                                         align=4 * w)
                            for i in range(w)
                        ])
                        for j in range(k)
                    ]
                    line = builder.add(d0, e0)
                    for f in range(w):
                        off = builder.add(line, builder.mul(ir.Constant(_I64, f), stride))
                        for j in range(k):
                            st = builder.store(cols[j][f], _at(builder, vty, dst_, off, j * w),
                                               align=4 * w)
                            st.set_metadata("nontemporal", nt)
                return context.get_dummy_value()

            return numba.types.void(acc, dst, d0, stride, e1, nlines), codegen

        return stream_tile

    def _piece_intrinsic(w: int):
        vty = ir.VectorType(_F32, w)
        shapes = [(lo, n) for lo in range(0, w, 4) for n in range(4, w - lo + 1, 4)]

        @intrinsic
        def store_piece(typingctx, acc, dst, d0, stride, e, lo, n):  # pragma: no cover
            """``dst[d0 + f stride + e + i] = acc[w (e + i) + f]`` for ``lo <= i < lo + n``,
            ``f < w``, ordinary stores: the ``w`` accumulators from ``e`` transposed in
            registers; ``lo`` and ``n`` multiples of 4, ``lo + n <= w``."""

            def codegen(context, builder, sig, args):
                acc_ = _data(context, builder, sig.args[0], args[0])
                dst_ = _data(context, builder, sig.args[1], args[1])
                d0, stride, e, lo_, n_ = (_i64(builder, a) for a in (*args[2:4], *args[4:7]))
                base = builder.mul(e, ir.Constant(_I64, w))
                cols = _transpose(builder, [
                    builder.load(_at(builder, vty, acc_, base, w * i), align=4 * w)
                    for i in range(w)
                ])
                start = builder.add(d0, e)
                for lo, n in shapes:
                    hit = builder.and_(builder.icmp_signed("==", lo_, ir.Constant(_I64, lo)),
                                       builder.icmp_signed("==", n_, ir.Constant(_I64, n)))
                    pty = ir.VectorType(_F32, n)
                    with builder.if_then(hit):
                        for f in range(w):
                            off = builder.add(start, builder.mul(ir.Constant(_I64, f), stride))
                            piece = builder.shuffle_vector(cols[f], ir.Constant(vty, ir.Undefined),
                                                           _lanes(range(lo, lo + n)))
                            builder.store(piece, _at(builder, pty, dst_, off, lo), align=4)
                return context.get_dummy_value()

            return numba.types.void(acc, dst, d0, stride, e, lo, n), codegen

        return store_piece

    def _inverse_sqrt(builder, s, sqrt):  # pragma: no cover - compiler
        """``1 / sqrt(s)``: with AVX-512 (16 lanes), the 14-bit estimate and one Newton step
        (about 1 ulp; the normals bake took 13% less CPU time than with a square root and a
        division)."""
        vty = s.type
        if not (vty.count == 16 and "avx512f" in _FEATURES):
            return builder.fdiv(_fill(vty, 1.0), builder.call(sqrt, [s]))
        fty = ir.FunctionType(vty, [vty, vty, ir.IntType(16)])
        est = cgutils.get_or_insert_function(builder.module, fty, "llvm.x86.avx512.rsqrt14.ps.512")
        y = builder.call(est, [s, _fill(vty, 0.0), ir.Constant(ir.IntType(16), -1)])
        # y (1.5 - 0.5 s y^2): the error squares, 2**-28 from 2**-14.
        half_s = builder.fmul(s, _fill(vty, 0.5))
        t = builder.fmul(half_s, builder.fmul(y, y))
        return builder.fmul(y, builder.fsub(_fill(vty, 1.5), t))

    def _normalize_intrinsic(w: int):
        vty = ir.VectorType(_F32, w)

        @intrinsic
        def normalize(typingctx, nacc, count):  # pragma: no cover - compiler
            """Each vertex's (x, y, z) vectors of w frames scaled to unit length; zero stays
            zero."""

            def codegen(context, builder, sig, args):
                nacc_ = _data(context, builder, sig.args[0], args[0])
                fty = ir.FunctionType(vty, [vty])
                sqrt = cgutils.get_or_insert_function(builder.module, fty, f"llvm.sqrt.v{w}f32")
                one, zero = _fill(vty, 1.0), _fill(vty, 0.0)
                with cgutils.for_range(builder, _i64(builder, args[1])) as loop:
                    base = builder.mul(loop.index, ir.Constant(_I64, 3 * w))
                    ptrs = [_at(builder, vty, nacc_, base, w * c) for c in range(3)]
                    v = [builder.load(p, align=4 * w) for p in ptrs]
                    s = builder.fmul(v[0], v[0])
                    s = builder.fadd(s, builder.fmul(v[1], v[1]))
                    s = builder.fadd(s, builder.fmul(v[2], v[2]))
                    inv = _inverse_sqrt(builder, s, sqrt)
                    inv = builder.select(builder.fcmp_ordered(">", s, zero), inv, one)
                    for p, x in zip(ptrs, v, strict=True):
                        builder.store(builder.fmul(x, inv), p, align=4 * w)
                return context.get_dummy_value()

            return numba.types.void(nacc, count), codegen

        return normalize

    _flags = {"fastmath": {"contract"}, "error_model": "numpy", "cache": True, "nogil": True}

    @numba.njit(**_flags)
    def _aligned_scratch(n):  # pragma: no cover - compiled
        """``n`` float32 starting on a 64-byte boundary, zeroed."""
        raw = np.zeros(n + 16, dtype=np.float32)
        o = ((64 - _address(raw, 0) % 64) % 64) // 4
        return raw[o : o + n]

    @numba.njit(**_flags)
    def _write_row(dst, d0, src, s0, n, stream):  # pragma: no cover - compiled
        """``dst[d0 : d0 + n] = src[s0 : s0 + n]``, whole cache lines with streaming stores."""
        addr = _address(dst, d0)
        h = n if (not stream or addr % 4 != 0) else min(n, ((64 - addr % 64) % 64) // 4)
        for i in range(h):
            dst[d0 + i] = src[s0 + i]
        i = h
        while i + 16 <= n:
            _stream16(dst, d0 + i, src, s0 + i)
            i += 16
        while i < n:
            dst[d0 + i] = src[s0 + i]
            i += 1

    # The kernel's Python source, compiled once per width (_kernels below) with that width's
    # _W and intrinsics as its globals. numba freezes globals into the machine code, but its
    # cache is keyed by the function's name and bytecode, not by its globals: one function (and
    # one cache file) per width keeps a kernel compiled for one width from being loaded for
    # another. The names below are placeholders, for the reader and the linter.
    _W = 0
    _run_positions = _run_normals = _transpose_rows = _normalize = None
    _stream_tile = _stream_lines = _store_piece = None

    def _stream_lines_source(dst, d0, stride, acc, n):  # pragma: no cover - compiled
        """``dst[d0 + f stride + e] = acc[_W e + f]`` for ``e < n``, ``f < _W``: the rows'
        whole cache lines streamed (:func:`_stream_tile`), their shared ends (in the lines of
        the neighbouring tiles) with ordinary stores; ``&dst[d0]`` 16-byte aligned, ``n`` a
        multiple of 16 and at least ``_W + 16``."""
        e1 = ((64 - _address(dst, d0) % 64) % 64) // 4
        nlines = (n - e1) // 16
        e2 = e1 + 16 * nlines
        e = 0  # the head: whole blocks, then the first lanes of the next
        while e + _W <= e1:
            _store_piece(acc, dst, d0, stride, e, 0, _W)
            e += _W
        if e < e1:
            _store_piece(acc, dst, d0, stride, e, 0, e1 - e)
        e = e2  # the tail: whole blocks, then the last lanes of the tile's last block
        while e + _W <= n:
            _store_piece(acc, dst, d0, stride, e, 0, _W)
            e += _W
        if e < n:
            _store_piece(acc, dst, d0, stride, n - _W, e - (n - _W), n - e)
        _stream_tile(acc, dst, d0, stride, e1, nlines)

    def _kernel_source(  # pragma: no cover - compiled
        out, nout, tiles, runs, run_first, run_joint, covered, row, pa, pb, m, stream
    ):
        nf, nv = out.shape[0], out.shape[1]
        nfb, nj = m.shape[0], m.shape[1]
        normals = nout.size > 0
        flat = out.reshape(-1)
        nflat = nout.reshape(-1)
        mflat = m.reshape(-1)
        rs = TILE * 3  # accumulator rows per tile: x, y, z of each vertex
        ntiles = tiles.shape[0] - 1
        # Groups of GROUP tiles, block by block: each of a block's frame rows is then written
        # as one run of GROUP tiles (24 kB), not GROUP scattered pieces, which suits DRAM pages
        # and the TLB; a group's pairs (about 160 kB) stay in L2 across its blocks.
        for g in numba.prange((ntiles + GROUP - 1) // GROUP):
            acc = _aligned_scratch(rs * _W)
            nacc = _aligned_scratch(rs * _W if normals else 0)
            rows = np.empty(_W * rs, dtype=np.float32)
            for b in range(nfb):
                nfr = min(_W, nf - b * _W)
                for t in range(g * GROUP, min(ntiles, (g + 1) * GROUP)):
                    v0 = t * TILE
                    n3 = min(TILE, nv - v0) * 3
                    nblk = (n3 + _W - 1) // _W
                    if not covered[t]:  # a vertex without pairs: its sums stay zero
                        acc[: nblk * _W * _W] = 0.0
                        if normals:
                            nacc[: nblk * _W * _W] = 0.0
                    d00 = (b * _W * nv + v0) * 3
                    # Every row of the block starts at the same place in a cache line: its
                    # whole lines go from registers to memory (no scratch), the ends apart.
                    direct = (stream and nfr == _W and n3 == rs and (nv * 3) % 16 == 0
                              and _address(flat, d00) % 16 == 0
                              and (not normals or _address(nflat, d00) % 16 == 0))
                    if stream:
                        # The rows' last cache lines are shared with the next tile and written
                        # with ordinary stores; fetched now, they do not stall the stores later.
                        for f in range(nfr):
                            d1 = ((b * _W + f) * nv + v0) * 3 + n3 - 1
                            _prefetch_write(flat, d1)
                            if normals:
                                _prefetch_write(nflat, d1)
                    for r in range(tiles[t], tiles[t + 1]):
                        mo = (b * nj + run_joint[r]) * 12 * _W
                        q0, qm, q1 = runs[r], run_first[r], runs[r + 1]
                        if normals:
                            _run_normals(acc, nacc, row, pa, pb, q0, qm, q1, mflat, mo)
                        else:
                            _run_positions(acc, nacc, row, pa, pb, q0, qm, q1, mflat, mo)
                    if direct:
                        _stream_lines(flat, d00, nv * 3, acc, n3)
                        if normals:
                            _normalize(nacc, n3 // 3)
                            _stream_lines(nflat, d00, nv * 3, nacc, n3)
                        continue
                    _transpose_rows(acc, rows, nblk, rs)
                    for f in range(nfr):
                        _write_row(flat, ((b * _W + f) * nv + v0) * 3, rows, f * rs, n3, stream)
                    if normals:
                        _normalize(nacc, n3 // 3)
                        _transpose_rows(nacc, rows, nblk, rs)
                        for f in range(nfr):
                            d0 = ((b * _W + f) * nv + v0) * 3
                            _write_row(nflat, d0, rows, f * rs, n3, stream)
            _fence()

    def _compile_for_width(fn, w: int, extra: dict | None = None, parallel: bool = True,
                           tag: str = ""):
        """``fn`` as a numba function named ``<name>_<w><tag>`` whose globals bind ``_W``, the
        intrinsics of width ``w`` and the names of ``extra`` (other functions of that width:
        :mod:`skin2gltf.fastrigid`'s kernels are built the same way; ``tag`` names a variant
        of ``extra``, as numba's cache knows a function by its name)."""
        names = {
            "_W": w,
            "_run_positions": _run_intrinsic(w, False),
            "_run_normals": _run_intrinsic(w, True),
            "_transpose_rows": _transpose_intrinsic(w),
            "_normalize": _normalize_intrinsic(w),
            "_stream_tile": _stream_tile_intrinsic(w),
            "_store_piece": _piece_intrinsic(w),
            **(extra or {}),
        }
        name = f"{fn.__name__}_{w}{tag}"
        code = fn.__code__.replace(co_name=name, co_qualname=name)
        f = types.FunctionType(code, {**fn.__globals__, **names}, name)
        f.__qualname__ = name
        return numba.njit(parallel=parallel, **_flags)(f)

    #: The compiled kernel of each width (numba compiles, or loads from its cache, on first use).
    _kernels = {
        w: _compile_for_width(_kernel_source, w, {
            "_stream_lines": _compile_for_width(_stream_lines_source, w, parallel=False)})
        for w in WIDTHS
    }

    @numba.njit(**_flags)
    def _group_pairs(joints, weights, nj):  # pragma: no cover - compiled
        """Counting sort of the non-zero (vertex, influence) pairs by (tile, joint)."""
        nv, k = joints.shape
        ntiles = (nv + TILE - 1) // TILE
        count = np.zeros(ntiles * nj + 1, dtype=np.int64)
        for v in range(nv):
            for i in range(k):
                if weights[v, i] != 0.0:
                    count[(v // TILE) * nj + joints[v, i] + 1] += 1
        start = np.cumsum(count)
        npairs = start[-1]
        fill = start[:-1].copy()
        vid = np.empty(npairs, dtype=np.int64)
        inf = np.empty(npairs, dtype=np.int64)
        for v in range(nv):
            for i in range(k):
                if weights[v, i] != 0.0:
                    key = (v // TILE) * nj + joints[v, i]
                    vid[fill[key]] = v
                    inf[fill[key]] = i
                    fill[key] += 1
        used = np.flatnonzero(count[1:])  # the non-empty (tile, joint) runs, in order
        runs = np.empty(used.size + 1, dtype=np.int64)
        runs[:-1] = start[used]
        runs[-1] = npairs
        run_joint = (used % nj).astype(np.int64)
        tiles = np.searchsorted(used // nj, np.arange(ntiles + 1)).astype(np.int64)
        run_first, covered = _first_pairs(vid, inf, runs, tiles, nv)
        return vid, inf, runs, run_first, run_joint, tiles, covered

    @numba.njit(**_flags)
    def _first_pairs(vid, inf, runs, tiles, nv):  # pragma: no cover - compiled
        """Each run's pairs reordered (in place) so that those that are their vertex's first in
        the tile (in run order) come first, in order, then the others, in order: no vertex's
        chain of pairs changes order. Returns where each run's others start, and whether each
        tile's every vertex has a pair (else its sums must start from zero)."""
        seen = np.zeros(nv, dtype=np.bool_)
        nruns = runs.size - 1
        run_first = np.empty(nruns, dtype=np.int64)
        ntiles = tiles.size - 1
        covered = np.zeros(ntiles, dtype=np.bool_)
        tv, ti = np.empty_like(vid), np.empty_like(inf)
        for t in range(ntiles):
            hit = 0
            for r in range(tiles[t], tiles[t + 1]):
                q0, q1 = runs[r], runs[r + 1]
                a, z = q0, 0
                for q in range(q0, q1):
                    v = vid[q]
                    if not seen[v]:
                        seen[v] = True
                        hit += 1
                        vid[a], inf[a] = v, inf[q]
                        a += 1
                    else:
                        tv[z], ti[z] = v, inf[q]
                        z += 1
                run_first[r] = a
                vid[a : a + z], inf[a : a + z] = tv[:z], ti[:z]
            covered[t] = hit == min(TILE, nv - t * TILE)
        return run_first, covered


def backend() -> str:
    """``'numba'`` when the compiled kernel is available, else ``'numpy'``."""
    return "numpy" if numba is None else "numba"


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
        p, j, w, self.joint_count_needed = checked_skin(positions, joints, weights)
        v = self.vertex_count = p.shape[0]
        self.joints = np.ascontiguousarray(j, dtype=np.int32)
        self.weights = w.astype(np.float32)
        self.rest = p.astype(np.float32)
        self.n: F32 | None = None
        n = None
        if normals is not None:
            n = np.asarray(normals, dtype=np.float64).reshape(v, 3)
            self.n = n.astype(np.float32)
        if numba is not None:
            self._pairs(p, w, n)

    def _pairs(self, p: np.ndarray, w: np.ndarray, n: np.ndarray | None) -> None:
        """The compiled kernel's input: non-zero pairs grouped by tile and joint."""
        nj = max(self.joint_count_needed, 1)
        vid, inf, self.runs, self.run_first, self.run_joint, self.tiles, self.covered = (
            _group_pairs(self.joints, w, nj)
        )
        ww = w[vid, inf]
        # a = w [p; 1] and b = w n, rounded to float32 once.
        self.pa = np.empty((vid.size, 4), dtype=np.float32)
        np.multiply(ww[:, None], p[vid], out=self.pa[:, :3])
        self.pa[:, 3] = ww
        self.pa = self.pa.reshape(-1)
        self.pb = np.zeros(0 if n is None else 3 * vid.size, dtype=np.float32)
        if n is not None:
            self.pb[:] = (ww[:, None] * n[vid]).reshape(-1)
        # The vertex's (x, y, z) accumulators in its tile's scratch; rows() scales by the width.
        self._slot = ((vid % TILE) * 3).astype(np.int32)
        self._rows: dict[int, np.ndarray] = {}

    def rows(self, width: int) -> np.ndarray:
        """Offset of each pair's x accumulator in its tile's scratch of ``width``-frame vectors."""
        if width not in self._rows:
            self._rows[width] = self._slot * np.int32(width)
        return self._rows[width]

    @staticmethod
    def _blocks(s: np.ndarray, width: int) -> F32:
        """(ceil(F / w), J, 12, w) float32: blocks of w frames of the 3x4 entries, zero-padded."""
        f, nj = s.shape[0], s.shape[1]
        nfb = -(-f // width)
        m = np.zeros((nfb * width, nj, 12), dtype=np.float32)
        m[:f] = s[:, :, :3, :].reshape(f, nj, 12)
        return np.ascontiguousarray(m.reshape(nfb, width, nj, 12).transpose(0, 2, 3, 1))

    def into(
        self,
        out: np.ndarray,
        skin_mats: ArrayLike,
        normals_out: np.ndarray | None = None,
        *,
        kernel: str | None = None,
        width: int | None = None,
    ) -> None:
        """Write skinned positions (and normals) of every frame into preallocated arrays.

        Parameters
        ----------
        out : (F, V, 3) float32 C-contiguous, written in place.
        skin_mats : (F, J, 4, 4) (or (F, J, 3, 4)) skinning matrices, any float dtype.
        normals_out : (F, V, 3) float32 for blended, renormalised normals; needs rest normals.
        kernel : ``'numba'`` or ``'numpy'``; None picks :func:`backend`.
        width : frames per vector of the numba kernel, one of :data:`WIDTHS`; None is
            :data:`FRAME_BLOCK`. Every width gives the same positions, bit for bit.
        """
        got = check_into(self, skin_mats, out, normals_out, self.n is not None, kernel, width,
                         rows=(3, 4))
        if got is None:  # nothing to bake, or baked by numpy
            return
        s, width = got
        nout = np.empty((0, 0, 3), np.float32) if normals_out is None else normals_out
        stream = out.nbytes + nout.nbytes >= STREAM_BYTES
        m = self._blocks(s, width)
        row = self.rows(width)
        _kernels[width](
            out, nout, self.tiles, self.runs, self.run_first, self.run_joint, self.covered, row,
            self.pa, self.pb, m, stream,
        )

    def _numpy_into(self, out: np.ndarray, s: np.ndarray, normals_out: np.ndarray | None) -> None:
        # Frame by frame (gather, apply, weigh), so a frame's result does not depend on the
        # chunk of frames it is computed in; about as fast as a plain numpy bake.
        mf = s[:, :, :3, :].astype(np.float32)  # (F, J, 3, 4)
        w = self.weights
        ph = np.empty((self.vertex_count, 4), dtype=np.float32)
        ph[:, :3] = self.rest
        ph[:, 3] = 1.0
        for f in range(mf.shape[0]):
            g = mf[f][self.joints]  # (V, K, 3, 4)
            out[f] = np.einsum("vk,vki->vi", w, np.einsum("vkij,vj->vki", g, ph))
            if normals_out is not None:
                n = np.einsum("vk,vki->vi", w, np.einsum("vkij,vj->vki", g[..., :3], self.n))
                norm = np.sqrt((n * n).sum(axis=-1, keepdims=True))
                normals_out[f] = n / np.where(norm > 0.0, norm, np.float32(1.0))


def checked_skin(positions: ArrayLike, joints: ArrayLike, weights: ArrayLike
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Rest points (V, 3) and weights (V, K) as float64, joints (V, K), checked; and how many
    skinning matrices they need (the largest joint index + 1)."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    v = p.shape[0]
    w = np.asarray(weights, dtype=np.float64).reshape(v, -1)
    j = np.asarray(joints).reshape(v, -1)
    if j.shape != w.shape:
        raise Skin2GltfError(f"skinning: joints {j.shape} and weights {w.shape} differ in shape")
    needed = int(j.max()) + 1 if j.size else 0
    if j.size and j.min() < 0:
        raise Skin2GltfError("skinning: a joint index is negative")
    return p, j, w, needed


def chosen_kernel(kernel: str | None, width: int | None) -> tuple[str, int]:
    """``kernel`` (``'numba'``, ``'numpy'``; None: :func:`backend`) and ``width`` (one of
    :data:`WIDTHS`; None: :data:`FRAME_BLOCK`), checked."""
    kernel = kernel or backend()
    if kernel not in ("numba", "numpy"):
        raise Skin2GltfError(f"skinning: unknown kernel {kernel!r}")
    width = FRAME_BLOCK if width is None else width
    if width not in WIDTHS:
        raise Skin2GltfError(f"skinning: vector width {width!r}, not one of {WIDTHS}")
    if kernel == "numba" and numba is None:
        raise Skin2GltfError("skinning: the numba backend needs numba (pip install numba)")
    return kernel, width


def check_into(skin: Any, skin_mats: ArrayLike, out: Any, normals_out: Any, rest_normals: bool,
               kernel: str | None, width: int | None, rows: tuple[int, ...] = (4,)
               ) -> tuple[np.ndarray, int] | None:
    """The start of a fused kernel's ``into``: checks the skinning matrices (F, J, r, 4), r in
    ``rows``, enough of them for ``skin.joint_count_needed``, the outputs (F, V, 3) float32
    (normals only with ``rest_normals``) and :func:`chosen_kernel`. Returns the matrices as an
    array and the width, or None when there is nothing left to do: no frame or vertex, or the
    numpy kernel (``skin._numpy_into(out, matrices, normals_out)``) has baked it."""
    s = np.asarray(skin_mats)
    if s.ndim != 4 or s.shape[2] not in rows or s.shape[3] != 4:
        raise Skin2GltfError(f"skinning: matrices of shape {s.shape}, not (F, J, 4, 4)")
    if s.shape[1] < skin.joint_count_needed:
        raise Skin2GltfError(
            f"skinning: {s.shape[1]} matrices for joint index {skin.joint_count_needed - 1}"
        )
    shape = (s.shape[0], skin.vertex_count, 3)
    _check_out(out, shape, "out")
    if normals_out is not None:
        if not rest_normals:
            raise Skin2GltfError("skinning: normals_out given but no rest normals")
        _check_out(normals_out, shape, "normals_out")
    if shape[0] == 0 or shape[1] == 0:
        return None
    kernel, width = chosen_kernel(kernel, width)
    if kernel == "numpy":
        skin._numpy_into(out, s, normals_out)
        return None
    return s, width


def _check_out(arr: Any, shape: tuple[int, int, int], label: str) -> None:
    if not isinstance(arr, np.ndarray) or arr.dtype != np.float32 or arr.shape != shape:
        got = getattr(arr, "shape", None), getattr(arr, "dtype", None)
        raise Skin2GltfError(f"skinning: {label} must be float32 {shape}, not {got}")
    if not arr.flags.c_contiguous or not arr.flags.writeable:
        raise Skin2GltfError(f"skinning: {label} must be a writeable C-contiguous array")
