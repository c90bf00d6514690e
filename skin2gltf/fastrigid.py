"""Dual quaternion (DQS) and centre-of-rotation (CoR) bakes on a fused kernel, as LBS's.

The methods are those of :mod:`skin2gltf.deformers` (read its docstring for the formulas, the
hemisphere rule and the handling of non-rigid skinning matrices); this module computes the same
results for every vertex and frame of a bake in one compiled pass, float32 like the output.

Split of the work:

* **Per frame and joint** (J F entries, small): the skinning matrices are split into
  rotations, translations and (when any is not rigid) stretches as
  :func:`skin2gltf.deformers.rigid_parts` splits them for the numpy deformers, chunk by chunk
  (:func:`rigid_parts` here: the same test, compiled). A joint's components are then laid
  out ``m[b, j, c, f]`` (frame block ``b`` of ``w`` frames, joint ``j``, component ``c``,
  frame ``f``), float32: DQS takes the rotation
  quaternion and the dual part ``0.5 (t, 0) q`` (8 components), CoR the rotation quaternion and
  the 3x4 skinning matrix (16); either adds the 9 entries of the stretch ``S`` when there is one.
* **Per frame block and (pivot, joint) pair** (a few hundred pairs in a character, 4096 in
  the benchmark's random skin): whether the joint's quaternion is in the other hemisphere from
  the pivot's (the vertex's heaviest influence's joint), a bit a frame
  (:func:`_hemisphere_source`, before the kernel). The sign depends on the pair and the frame,
  not on the vertex: computed per vertex, it cost a second loop over the influences with 4
  loads and 4 multiply-adds each (DQS positions took 1.3x the time). :class:`RigidBlender`
  numbers the pairs its mesh uses (``pairs``, one per influence).
* **Per vertex and frame, in the kernel**: the signed blend of the vertex's quaternions (each
  weight negated in the lanes whose bit is set), its normalisation,
  the blended stretch of the rest point and the inverse transposed one of the rest normal
  (``adj(S_b) n`` with the sign of ``det S_b``: the direction of ``S_b^-T n``, which is all a
  renormalised normal needs), the rigid motion, the normal's rotation and renormalisation; for
  CoR also the LBS of the vertex's centre (its ``A c + t`` blended with the weights), and plain
  LBS for a vertex without a centre.

Everything else is :mod:`skin2gltf.fastskin`'s: tiles of :data:`~skin2gltf.fastskin.TILE`
vertices in groups of :data:`~skin2gltf.fastskin.GROUP` (fewer for a small mesh:
:func:`group_size`) split between the threads (``numba.prange``), a frame block's results of a
tile transposed in registers into rows of ``out[f, v0:v1, :]`` and streamed (non-temporal
stores for outputs over :data:`~skin2gltf.fastskin.STREAM_BYTES`), and the vector width ``w``
(:data:`~skin2gltf.fastskin.FRAME_BLOCK`, ``SKIN2GLTF_SIMD_WIDTH``), one compiled kernel per width.
The per-vertex code is LLVM IR written through numba intrinsics on ``<w x float>`` vectors (one
lane a frame; ``_Vec``), as fastskin's inner loops are: numba's auto-vectoriser left the same
arithmetic written as loops over the block's frames scalar (it cannot rule out that the scratch
arrays alias the joint data), 30 times slower. A vertex's blends are loop-carried vectors that
LLVM keeps in registers; the rotation uses ``k = 2 / |q|^2`` of the unnormalised blend (one
division, no square root), and the joint data's rigid split is compiled too
(:func:`rigid_parts`).

Each kernel is compiled for the parts of its bake (with or without normals, with or without
stretches, and for each influence count up to :data:`UNROLLED`, its influence loops unrolled;
:data:`_kernels` holds those asked for, :func:`_kernel`), so that no register is held and no
branch taken for a part it lacks (CoR 0.8-0.9x the time of one kernel branching on flags; the
unrolled loops 0.8x CoR's positions time, 0.95x DQS's). The joint data start on a 64-byte
boundary (:func:`_aligned_empty`).

Measured on one thread in CPU time (``time.process_time``, best of 5 to 9, a 2-core AVX2 KVM
machine, Zen 3, shared: load 2 to 6), the target case (100k vertices, 4 influences, 64 joints,
240 frames), against the LBS kernel's 50-57 ms (100-120 ms with normals): DQS 71-86 ms,
1.4-1.55x (133-145 ms, 1.2-1.35x with normals), CoR 91-113 ms, 1.75-1.9x (133-140 ms,
1.2-1.35x); before this session's changes DQS 1.8-2.1x, CoR 2.2-2.7x. On 2 threads
(``bench/bench_bake.py --methods-only``, load about 3) DQS 1.3x LBS's time (1.07x with normals),
CoR 1.6x (1.25x). CesiumMan's whole bake (1,000 frames, sampling and forward kinematics
included; one thread) DQS 1.6-1.7x (1.53-1.58x with normals; before 1.9-2.0x and 1.66-1.68x),
CoR 1.7-1.85x (1.60-1.62x; before 2.1x and 1.71x). Where CoR's time goes (one thread, one
process, parts of the kernel left out): 18 ms writing the rows, 38 ms the LBS of the centres (12
multiply-adds an influence and frame block against the quaternion blend's 4), about 40 ms the
quaternions' blend, the signs and the rotation. Tried and dropped: the LBS of the centres by
fastskin's joint-grouped runs into the tile's accumulators before the vertex pass (the runs took
44 ms there, the vertex pass 49: 1.03x the fused kernel's time); the squared norm as a sum tree,
``(p + c) + k t`` for CoR's sum, and the sign bits broadcast from memory (each within 2%, some
changing bits); a 32-bit sign mask a frame instead of a bit (one ``xor`` with a memory operand,
but a table 32 times the size: 1.4x DQS's time, 1.7x CoR's); tiles of 64 vertices (slower).
Before: finishing 16 vertices' blends in a second pass (1.2x the time), two vertices in one
block (1.1-1.6x: spills). Since: DQS's point motion with two cross products instead of three
(``_dqs_codegen``), 80-82 ms of one-thread CPU against 84-88 ms, alternating the two.

Precision: float32 throughout (inputs rounded once from float64), products fused; each output
is within a few float32 ulps of the scene's scale of the float64 numpy deformers
(``tests/test_fastrigid_*.py`` pins it), not bit-identical to them. A vertex whose rest normal
has a length under about 1e-19 gets a zero normal (the squares underflow in float32).

Without numba (or with ``SKIN2GLTF_NO_NUMBA=1``), :meth:`RigidBlender.into` calls the numpy
deformers and rounds their result.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import deformers
from .dtypes import F32, F64
from .errors import Skin2GltfError
from .fastskin import (
    GROUP,
    STREAM_BYTES,
    TILE,
    WIDTHS,
    check_into,
    checked_skin,
    numba,
)

#: Per-joint components of the rigid motion, by method (the stretch adds :data:`STRETCH`).
COMPONENTS = {"dqs": 8, "cor": 16}
#: Components of a stretch ``S`` (row-major 3x3).
STRETCH = 9
#: Kernel mode of each method.
MODES = {"dqs": 0, "cor": 1}

if numba is not None:
    from llvmlite import ir
    from numba.core import cgutils
    from numba.extending import intrinsic

    from .fastskin import (
        _F32,
        _I32,
        _I64,
        _aligned_scratch,
        _compile_for_width,
        _data,
        _fence,
        _fill,
        _i64,
        _prefetch_write,
        _splat,
        _vptr,
        _write_row,
    )

    class _Vec:  # pragma: no cover - runs inside numba's compiler
        """Arithmetic on ``<w x float>`` vectors (frames of a block) for the codegen below."""

        def __init__(self, builder, w: int) -> None:
            self.b, self.w = builder, w
            self.ty = ir.VectorType(_F32, w)
            self.sb = ir.Constant(_I64, _sign_bytes(w))
            mod = builder.module
            f3 = ir.FunctionType(self.ty, [self.ty] * 3)
            self._fma = cgutils.get_or_insert_function(mod, f3, f"llvm.fma.v{w}f32")
            f1 = ir.FunctionType(self.ty, [self.ty])
            self._sqrt = cgutils.get_or_insert_function(mod, f1, f"llvm.sqrt.v{w}f32")

        def flip(self, x, bits, o):
            """``x`` negated in the lanes ``f`` whose bit ``f`` is set in the bytes at
            ``bits[o:]`` (the sign bit flipped: exactly ``-x``)."""
            b, nb = self.b, 8 * _sign_bytes(self.w)
            word = b.load(b.bitcast(b.gep(bits, [o]), ir.IntType(nb).as_pointer()), align=1)
            vi = ir.VectorType(_I32, self.w)
            lanes = _splat(b, vi, b.zext(word, _I32))
            top = b.shl(lanes, ir.Constant(vi, [31 - f for f in range(self.w)]))
            mask = b.and_(top, ir.Constant(vi, [-(1 << 31)] * self.w))
            return b.bitcast(b.xor(b.bitcast(x, vi), mask), self.ty)

        def load(self, base, idx):
            return self.b.load(_vptr(self.b, self.ty, base, idx), align=4)

        def loads(self, base, idx, n: int):
            """``n`` vectors at ``base[idx + c w]``, ``c < n``."""
            return [self.load(base, self.b.add(idx, ir.Constant(_I64, c * self.w)))
                    for c in range(n)]

        def stores(self, vs, base, idx) -> None:
            for c, v in enumerate(vs):
                ptr = _vptr(self.b, self.ty, base, self.b.add(idx, ir.Constant(_I64, c * self.w)))
                self.b.store(v, ptr, align=4)

        def splat(self, s):
            return _splat(self.b, self.ty, s)

        def const(self, x: float):
            return _fill(self.ty, x)

        def add(self, a, b):
            return self.b.fadd(a, b)

        def sub(self, a, b):
            return self.b.fsub(a, b)

        def mul(self, a, b):
            return self.b.fmul(a, b)

        def fma(self, a, b, c):
            return self.b.call(self._fma, [a, b, c])

        def dot(self, a, b):
            acc = self.mul(a[0], b[0])
            for x, y in zip(a[1:], b[1:], strict=True):
                acc = self.fma(x, y, acc)
            return acc

        def cross(self, a, b):
            """``a x b``, each component one product and one fused multiply-subtract."""
            return [self.fma(a[(i + 1) % 3], b[(i + 2) % 3],
                             self.b.fneg(self.mul(a[(i + 2) % 3], b[(i + 1) % 3])))
                    for i in range(3)]

        def select(self, cond, a, b):
            return [self.b.select(cond, x, y) for x, y in zip(a, b, strict=True)]

        def turn(self, q, k, v):
            """``v + k (w (u x v) + u x (u x v))``, ``q = (u, w)``: ``v`` rotated by ``q`` when
            ``k = 2 / |q|^2`` (no square root: the rotation of the normalised ``q``)."""
            uv = self.cross(q[:3], v)
            uuv = self.cross(q[:3], uv)
            return [self.fma(k, self.fma(q[3], uv[i], uuv[i]), v[i]) for i in range(3)]

        def turn_factor(self, q):
            """``2 / |q|^2``, 0 where ``q = 0`` (no turn), and whether ``q != 0``."""
            n2 = self.dot(q, q)
            live = self.b.fcmp_ordered(">", n2, self.const(0.0))
            k = self.b.fdiv(self.const(2.0), n2)
            return self.b.select(live, k, self.const(0.0)), live

        def unit(self, v):
            """``v / |v|``; zero stays zero."""
            n2 = self.dot(v, v)
            live = self.b.fcmp_ordered(">", n2, self.const(0.0))
            inv = self.b.fdiv(self.const(1.0), self.b.call(self._sqrt, [n2]))
            inv = self.b.select(live, inv, self.const(1.0))
            return [self.mul(x, inv) for x in v]

        def matvec(self, m9, v):
            return [self.fma(m9[3 * r + 2], v[2], self.fma(m9[3 * r + 1], v[1],
                                                         self.mul(m9[3 * r], v[0])))
                    for r in range(3)]

        def adjugate_times(self, s9, n):
            """``sign(det S) adj(S) n`` for a symmetric 3x3 ``S`` (row-major): the direction of
            ``S^-T n``."""
            a, b, c, d, e, g, h, i, j = s9
            pairs = [(e, j, g, i), (g, h, d, j), (d, i, e, h), (c, i, b, j), (a, j, c, h),
                     (b, h, a, i), (b, g, c, e), (c, d, a, g), (a, e, b, d)]
            cof = [self.sub(self.mul(x, y), self.mul(z, u)) for x, y, z, u in pairs]
            det = self.dot([a, b, c], cof[:3])
            neg = self.b.fcmp_ordered("<", det, self.const(0.0))
            sign = self.b.select(neg, self.const(-1.0), self.const(1.0))
            # adj(S) = cof(S)^T; S symmetric, so cof(S) is too: rows or columns alike.
            return [self.mul(sign, self.dot([cof[r], cof[3 + r], cof[6 + r]], n)) for r in range(3)]

    class _Cell:  # pragma: no cover - compiler
        """Vectors in allocas (promoted to registers by LLVM): loop-carried accumulators."""

        def __init__(self, vec: _Vec, values) -> None:
            self.v = vec
            self.slots = [cgutils.alloca_once(vec.b, vec.ty) for _ in values]
            self.set(values)

        def get(self):
            return [self.v.b.load(s) for s in self.slots]

        def set(self, values) -> None:
            for s, x in zip(self.slots, values, strict=True):
                self.v.b.store(x, s)

    def _influences(vec, args, body, signed: bool = False) -> None:  # pragma: no cover
        """``body(base, wt, i)`` for each influence ``i`` of the vertex: ``base`` the offset of
        its joint's block in ``m``, ``wt`` its weight broadcast; with ``signed``, ``body(base,
        wt, s, i)``, ``s`` the weight times the hemisphere sign of the vertex's (pivot, joint)
        pair in this frame block (a vector of +-1 from the table ``sg``: the weight or its
        negation, bit for bit)."""
        b = vec.b
        j_, w_, pr_, sg, so, row, count, mo, js = args

        def one(c) -> None:
            i = b.add(row, c)
            j = _i64(b, b.load(b.gep(j_, [i])))
            wt = vec.splat(b.load(b.gep(w_, [i])))
            base = b.add(mo, b.mul(j, js))
            if signed:
                pair = _i64(b, b.load(b.gep(pr_, [i])))
                body(base, wt, vec.flip(wt, sg, b.add(so, b.mul(pair, vec.sb))), c)
            else:
                body(base, wt, c)

        if isinstance(count, ir.Constant):  # unrolled
            for c in range(count.constant):
                one(ir.Constant(_I64, c))
            return
        with cgutils.for_range(b, count) as loop:
            one(loop.index)

    def _unpack(context, builder, sig, args, k):  # pragma: no cover - compiler
        """The vertex intrinsic's arguments: its outputs, the joint data ``m`` and the vertex's
        influences (``_influences``' tuple; ``k``, if not 0, their count), its point, centre and
        normal (scalars)."""
        t = sig.args
        acc, nacc, sg, m, jn, wt, pr = (_data(context, builder, t[i], args[i])
                                        for i in (0, 1, 3, 5, 8, 9, 10))
        a0, so, mo, js, row, count = (_i64(builder, args[i]) for i in (2, 4, 6, 7, 11, 12))
        if k:  # the count known: loops unrolled
            count = ir.Constant(_I64, k)
        pts = [args[13 + i] for i in range(3)]
        cen = [args[16 + i] for i in range(3)]
        nrm = [args[19 + i] for i in range(3)]
        return acc, nacc, a0, m, (jn, wt, pr, sg, so, row, count, mo, js), pts, cen, nrm

    def _stretch_sum(vec, m, sb, so):  # pragma: no cover - compiler
        """A loop body adding ``w S`` (components ``so..so+8``) to ``sb``."""
        b = vec.b

        def body(base, wt, _):
            s9 = vec.loads(m, b.add(base, ir.Constant(_I64, so * vec.w)), 9)
            sb.set([vec.fma(wt, x, y) for x, y in zip(s9, sb.get(), strict=True)])

        return body

    def _stretched(vec, sb, pts, nrm, stretch, normals):  # pragma: no cover - compiler
        """The point and normal (scalars) as vectors, or with ``stretch`` under the blended
        stretch ``S_b`` (point) and ``sign(det) adj(S_b)`` (normal)."""
        ps = [vec.splat(x) for x in pts]
        ns = [vec.splat(x) for x in nrm]
        if stretch:
            s9 = sb.get()
            ps = vec.matvec(s9, ps)
            if normals:
                ns = vec.adjugate_times(s9, ns)
        return ps, ns

    def _signed(vec, m, inf, n: int, extras=()):  # pragma: no cover - compiler
        """``sum_k s_k m_(j_k, c)``, ``c < n``, with ``s_k = -w_k`` where joint ``k``'s
        quaternion is in the other hemisphere from the pivot joint's, else ``w_k`` (the sign
        from the table: :func:`_hemisphere_source`); the loop bodies ``extras`` (base, wt, k)
        run in the same loop, with the unsigned weight."""
        acc = _Cell(vec, [vec.const(0.0)] * n)

        def body(base, wt, s, k):
            q = vec.loads(m, base, n)
            acc.set([vec.fma(s, x, y) for x, y in zip(q, acc.get(), strict=True)])
            for extra in extras:
                extra(base, wt, k)

        _influences(vec, inf, body, signed=True)
        return acc.get()

    def _lbs_sum(vec, m, lc, ln, c, nrm, lbs_normals):  # pragma: no cover - compiler
        """A loop body adding ``w (A c + t)`` to ``lc`` (and ``w A n`` to ``ln``), the 3x4
        skinning matrix at components 4-15."""
        b = vec.b

        def body(base, wt, _):
            rows = vec.loads(m, b.add(base, ir.Constant(_I64, 4 * vec.w)), 12)
            got = lc.get()
            lc.set([vec.fma(wt, vec.fma(rows[4 * r + 2], c[2], vec.fma(
                rows[4 * r + 1], c[1], vec.fma(rows[4 * r], c[0], rows[4 * r + 3])
            )), got[r]) for r in range(3)])
            if lbs_normals:
                got = ln.get()
                ln.set([vec.fma(wt, vec.dot(rows[4 * r: 4 * r + 3], nrm), got[r])
                        for r in range(3)])

        return body

    def _vertex_intrinsic(w: int, method: str, normals: bool, stretch: bool, k: int):
        """The per-vertex codegen of ``method``: ``'dqs'``, ``'cor'`` (a vertex with a centre)
        or ``'lbs'`` (CoR's vertex without one), for frame blocks of ``w``, with or without
        normals and stretches: decided here, not by branches in the machine code, so that no
        register is held for a part the bake does not have; ``k`` influences a vertex
        (unrolled), or 0: the count the kernel passes."""

        @intrinsic
        def vertex(typingctx, acc, nacc, a0, sg, so, m, mo, js, joints, weights, pairs, row,
                   count, px, py, pz, cx, cy, cz, nx, ny, nz):  # pragma: no cover - compiler
            """One vertex's positions (and normals) of a frame block into ``acc`` (``nacc``) at
            ``a0``: ``w`` frames of x, then of y, then of z; its influences ``row`` to ``row +
            count`` of ``joints``, ``weights`` and ``pairs``, the block's signs at ``sg[so:]``
            and joint data at ``m[mo:]``, ``js`` floats a joint."""

            def codegen(context, builder, sig, args):
                acc_, nacc_, a0_, m_, inf, p, c, n = _unpack(context, builder, sig, args, k)
                vec = _Vec(builder, w)
                nv = [vec.splat(x) for x in n]
                if method == "dqs":
                    _dqs_codegen(vec, acc_, nacc_, a0_, m_, inf, p, n, normals, stretch)
                elif method == "cor":
                    _cor_codegen(vec, acc_, nacc_, a0_, m_, inf, p, c, n, normals, stretch)
                else:
                    lc = _Cell(vec, [vec.const(0.0)] * 3)
                    ln = _Cell(vec, [vec.const(0.0)] * 3)
                    cv = [vec.splat(x) for x in c]
                    _influences(vec, inf, _lbs_sum(vec, m_, lc, ln, cv, nv, normals))
                    if normals:
                        vec.stores(vec.unit(ln.get()), nacc_, a0_)
                    vec.stores(lc.get(), acc_, a0_)
                return context.get_dummy_value()

            return numba.types.void(acc, nacc, a0, sg, so, m, mo, js, joints, weights, pairs,
                                    row, count, px, py, pz, cx, cy, cz, nx, ny, nz), codegen

        return vertex

    def _dqs_codegen(vec, acc, nacc, a0, m, inf, p, n, normals, stretch):  # pragma: no cover
        """DQS (deformers.dqs): blend, stretch, move; normals turned and renormalised.

        With the blend ``(u, w) + eps (u_e, w_e)`` unnormalised and ``k = 2 / (|u|^2 + w^2)``,
        the normalised blend's motion of ``p`` is ``p + k (w (u x p) + u x (u x p) + w u_e -
        w_e u + u x u_e)``: the rotation plus ``2 vec(e conj(q))`` of the normalised parts,
        computed as ``p + k (w d + u x d - w_e u)`` with ``d = u x p + u_e`` (two cross
        products instead of three)."""
        sb = _Cell(vec, [vec.const(0.0)] * 9) if stretch else None
        blend = _signed(vec, m, inf, 8, [_stretch_sum(vec, m, sb, 8)] if stretch else [])
        pt, ns = _stretched(vec, sb, p, n, stretch, normals)
        u, w, ue, we = blend[:3], blend[3], blend[4:7], blend[7]
        k, live = vec.turn_factor(blend[:4])  # all weights 0: LBS's origin
        d = [vec.add(x, y) for x, y in zip(vec.cross(u, pt), ue, strict=True)]
        ud = vec.cross(u, d)
        out = []
        for i in range(3):
            t = vec.fma(vec.b.fneg(we), u[i], vec.fma(w, d[i], ud[i]))
            out.append(vec.fma(k, t, pt[i]))
        vec.stores(vec.select(live, out, [vec.const(0.0)] * 3), acc, a0)
        if normals:
            vec.stores(vec.unit(vec.turn(blend[:4], k, ns)), nacc, a0)

    def _cor_codegen(vec, acc, nacc, a0, m, inf, d, c, n, normals,
                     stretch):  # pragma: no cover - compiler
        """CoR (deformers.cor) of a vertex with a centre: ``R S_b d + LBS(c)``, ``d = v - c``;
        normals turned by ``R`` (renormalised after a stretch, as the numpy deformer)."""
        lc = _Cell(vec, [vec.const(0.0)] * 3)
        cv = [vec.splat(x) for x in c]
        sb = _Cell(vec, [vec.const(0.0)] * 9) if stretch else None
        sums = [_lbs_sum(vec, m, lc, None, cv, None, False)]
        q = _signed(vec, m, inf, 4, sums + ([_stretch_sum(vec, m, sb, 16)] if stretch else []))
        k = vec.turn_factor(q)[0]  # all weights 0: no turn (the identity)
        ps, ns = _stretched(vec, sb, d, n, stretch, normals)
        turned = vec.turn(q, k, ps)
        vec.stores([vec.add(x, y) for x, y in zip(turned, lc.get(), strict=True)], acc, a0)
        if normals:
            nr = vec.turn(q, k, ns)
            vec.stores(vec.unit(nr) if stretch else nr, nacc, a0)

    _ZERO = np.float32(0.0)

    # Placeholders for the names each width binds (see fastskin._compile_for_width).
    _W = 0
    _transpose_rows = _dqs_vertex = _cor_vertex = _lbs_vertex = _write_tile = _sign = None
    _SB = 0

    def _write_tile_source(flat, acc, rows, b, nfr, nv, v0, n3, stream):  # pragma: no cover
        """A tile's frame block (``acc``: ``w`` frames of each of ``n3`` coordinates) into the
        rows ``flat[((b w + f) nv + v0) 3 :][: n3]``, ``f < nfr``."""
        rs = TILE * 3
        _transpose_rows(acc, rows, (n3 + _W - 1) // _W, rs)
        for f in range(nfr):
            _write_row(flat, ((b * _W + f) * nv + v0) * 3, rows, f * rs, n3, stream)

    def _sign_bytes(w: int) -> int:
        """Bytes of a (pair, frame block)'s signs in the table: a bit per frame."""
        return max(1, w // 8)

    def _sign_intrinsic(w: int):
        """Bit ``f`` of the ``_sign_bytes(w)`` bytes at ``sg[o:]``: whether the quaternions
        (components 0-3) of the joint at ``m[jo:]`` and of the pivot joint at ``m[ho:]`` have a
        negative dot product (``q_j . q_h``, the products fused in that order) in frame ``f``."""
        nbits = 8 * _sign_bytes(w)

        @intrinsic
        def sign(typingctx, sg, o, m, ho, jo):  # pragma: no cover - compiler
            def codegen(context, builder, sig, args):
                sg_, m_ = (_data(context, builder, sig.args[i], args[i]) for i in (0, 2))
                o, ho, jo = (_i64(builder, args[i]) for i in (1, 3, 4))
                vec = _Vec(builder, w)
                neg = builder.fcmp_ordered("<", vec.dot(vec.loads(m_, jo, 4), vec.loads(m_, ho, 4)),
                                           vec.const(0.0))
                bits = builder.zext(builder.bitcast(neg, ir.IntType(w)), ir.IntType(nbits))
                ptr = builder.bitcast(builder.gep(sg_, [o]), ir.IntType(nbits).as_pointer())
                builder.store(bits, ptr, align=1)
                return context.get_dummy_value()

            return numba.types.void(sg, o, m, ho, jo), codegen

        return sign

    def _hemisphere_source(m, heads, tails):  # pragma: no cover - compiled
        """The hemisphere signs of each (pivot ``heads[p]``, joint ``tails[p]``) pair in each
        frame block of ``m`` (bits: :func:`_sign_intrinsic`), block by block: the sign does not
        depend on the vertex, and a bit a frame keeps a block's table small beside the joint
        data in L1 (a float a frame, 128 kB a block for 4096 pairs, made CoR slower)."""
        nfb, nj, nc = m.shape[0], m.shape[1], m.shape[2]
        npairs = heads.shape[0]
        sg = np.empty(nfb * npairs * _SB, dtype=np.uint8)
        mflat = m.reshape(-1)
        js = nc * _W
        for i in numba.prange(nfb * npairs):
            b, q = i // npairs, i % npairs
            _sign(sg, i * _SB, mflat, (b * nj + heads[q]) * js, (b * nj + tails[q]) * js)
        return sg

    def _rigid_kernel_source(out, nout, joints, weights, pairs, sg, pts, cen, valid, nrm, m,
                             mode, stream, group):  # pragma: no cover - compiled
        """Every frame of ``out`` (and ``nout``) by DQS (``mode`` 0) or CoR (1), ``group``
        tiles a parallel work item; ``sg`` the hemisphere signs of each frame block's (pivot,
        joint) pairs (:func:`_hemisphere_source`), ``pairs`` each influence's pair."""
        nf, nv = out.shape[0], out.shape[1]
        nfb, nj, nc = m.shape[0], m.shape[1], m.shape[2]
        normals = nout.size > 0
        flat, nflat, mflat = out.reshape(-1), nout.reshape(-1), m.reshape(-1)
        jflat, wflat, pflat = joints.reshape(-1), weights.reshape(-1), pairs.reshape(-1)
        k = joints.shape[1]
        js = nc * _W  # floats per joint in a frame block
        sgb = sg.size // max(nfb, 1)  # bytes of signs per frame block
        ntiles = (nv + TILE - 1) // TILE
        for g in numba.prange((ntiles + group - 1) // group):
            acc = _aligned_scratch(TILE * 3 * _W)
            nacc = _aligned_scratch(TILE * 3 * _W if normals else 0)
            rows = np.empty(TILE * 3 * _W, dtype=np.float32)
            for b in range(nfb):
                nfr = min(_W, nf - b * _W)
                mo, so = b * nj * js, b * sgb
                for t in range(g * group, min(ntiles, (g + 1) * group)):
                    v0 = t * TILE
                    n = min(TILE, nv - v0)
                    if stream:  # as fastskin: the rows' shared last lines, fetched early
                        for f in range(nfr):
                            d1 = ((b * _W + f) * nv + v0) * 3 + n * 3 - 1
                            _prefetch_write(flat, d1)
                            if normals:
                                _prefetch_write(nflat, d1)
                    for i in range(n):
                        v = v0 + i
                        a0 = i * 3 * _W
                        # Scalars, not row views (a view costs two atomic reference counts).
                        px, py, pz = pts[v, 0], pts[v, 1], pts[v, 2]
                        nx, ny, nz = nrm[v, 0], nrm[v, 1], nrm[v, 2]
                        if mode == 0:
                            _dqs_vertex(acc, nacc, a0, sg, so, mflat, mo, js, jflat, wflat, pflat,
                                        v * k, k, px, py, pz, _ZERO, _ZERO, _ZERO, nx, ny, nz)
                        elif valid[v]:
                            _cor_vertex(acc, nacc, a0, sg, so, mflat, mo, js, jflat, wflat, pflat,
                                        v * k, k, px, py, pz, cen[v, 0], cen[v, 1], cen[v, 2],
                                        nx, ny, nz)
                        else:
                            _lbs_vertex(acc, nacc, a0, sg, so, mflat, mo, js, jflat, wflat, pflat,
                                        v * k, k, px, py, pz, cen[v, 0], cen[v, 1], cen[v, 2],
                                        nx, ny, nz)
                    _write_tile(flat, acc, rows, b, nfr, nv, v0, n * 3, stream)
                    if normals:
                        _write_tile(nflat, nacc, rows, b, nfr, nv, v0, n * 3, stream)
            _fence()

    #: Influence counts up to this get a kernel of their own, its influence loops unrolled.
    UNROLLED = 8

    def _width_kernel(w: int, normals: bool, stretch: bool, k: int):
        """The kernel of width ``w``, with its per-vertex codegen (with or without normals and
        stretches; for ``k`` influences a vertex, unrolled, or any number when ``k`` is 0) and
        row writer; compiled on first use."""
        names = {f"_{m}_vertex": _vertex_intrinsic(w, m, normals, stretch, k)
                 for m in ("dqs", "cor", "lbs")}
        names["_write_tile"] = _compile_for_width(_write_tile_source, w, parallel=False)
        tag = "_n" * normals + "_s" * stretch + f"_k{k}"
        return _compile_for_width(_rigid_kernel_source, w, names, tag=tag)

    #: The kernel of each width, normals, stretches and influence count (0: any) that has been
    #: asked for (:func:`_kernel`).
    _kernels: dict = {}

    def _kernel(w: int, normals: bool, stretch: bool, k: int):
        key = (w, normals, stretch, k if k <= UNROLLED else 0)
        if key not in _kernels:
            _kernels[key] = _width_kernel(*key)
        return _kernels[key]
    #: The hemisphere signs' table of each width.
    _hemispheres = {w: _compile_for_width(_hemisphere_source, w, {
        "_sign": _sign_intrinsic(w), "_SB": _sign_bytes(w)}) for w in WIDTHS}

    @numba.njit(cache=True, nogil=True)
    def _rigid_quats(s, tol):  # pragma: no cover - compiled
        """``(True, q)``: the (F, J, 4) quaternions of skinning matrices (F, J, 4, 4) that are all
        rigid to ``tol`` (``|A^T A - I|`` and ``|det A - 1|``, NaN not), by
        :func:`skin2gltf.quat.quat_from_matrix`'s formulas (Shepperd's, ``w >= 0``); ``(False,
        _)`` as soon as one is not. About 30 times as fast as the numpy split of a bake's chunk."""
        q = np.empty((s.shape[0], s.shape[1], 4))
        for f in range(s.shape[0]):
            for j in range(s.shape[1]):
                a = s[f, j]
                for r in range(3):
                    for c in range(3):
                        g = a[0, r] * a[0, c] + a[1, r] * a[1, c] + a[2, r] * a[2, c]
                        if not abs(g - (1.0 if r == c else 0.0)) <= tol:
                            return False, q
                det = (a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1])
                       - a[0, 1] * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
                       + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]))
                if not abs(det - 1.0) <= tol:
                    return False, q
                _shepperd(a, q[f, j])
        return True, q

    @numba.njit(cache=True, nogil=True)
    def _shepperd(a, out):  # pragma: no cover - compiled
        """``out`` (4,) = the unit quaternion (``w >= 0``) of the rotation ``a[:3, :3]``."""
        tr = a[0, 0] + a[1, 1] + a[2, 2]
        k, best = 0, a[0, 0]
        for i in (1, 2):
            if a[i, i] > best:
                k, best = i, a[i, i]
        if tr > best:
            k = 3
        if k == 3:
            s = 2.0 * np.sqrt(1.0 + tr)
            out[0], out[1] = (a[2, 1] - a[1, 2]) / s, (a[0, 2] - a[2, 0]) / s
            out[2], out[3] = (a[1, 0] - a[0, 1]) / s, 0.25 * s
        else:
            i, j, m = k, (k + 1) % 3, (k + 2) % 3
            s = 2.0 * np.sqrt(max(1.0 + a[i, i] - a[j, j] - a[m, m], 0.0))
            out[i], out[j] = 0.25 * s, (a[j, i] + a[i, j]) / s
            out[m], out[3] = (a[m, i] + a[i, m]) / s, (a[m, j] - a[j, m]) / s
        n = np.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
        sign = -1.0 if out[3] < 0.0 else 1.0
        for c in range(4):
            out[c] = sign * out[c] / n


    @numba.njit(cache=True, nogil=True)
    def _det3(a):  # pragma: no cover - compiled
        return (a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1])
                - a[0, 1] * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
                + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]))

    @numba.njit(cache=True, nogil=True)
    def _polar_rotation(r):  # pragma: no cover - compiled
        """``r`` (3, 3, det > 0) replaced by its polar rotation: Newton's ``R <- (R + R^-T) / 2``
        (Higham 1986; quadratic convergence), one step past a change of 1e-14. False if it
        does not converge."""
        nxt = np.empty((3, 3))
        done = False
        for _ in range(80):
            d = _det3(r)
            if not d > 0.0:
                return False
            for i in range(3):
                for k in range(3):
                    i1, i2, k1, k2 = (i + 1) % 3, (i + 2) % 3, (k + 1) % 3, (k + 2) % 3
                    cof = r[i1, k1] * r[i2, k2] - r[i1, k2] * r[i2, k1]
                    nxt[i, k] = 0.5 * (r[i, k] + cof / d)
            change = np.abs(nxt - r).max()
            r[:, :] = nxt
            if done:
                return True
            done = change <= 1e-14
        return False

    @numba.njit(cache=True, nogil=True)
    def _polar_parts(s):  # pragma: no cover - compiled
        """``(True, q, stretch)``: the rotations (quaternions, ``w >= 0``) and symmetric
        stretches ``S = R^T A`` (F, J, 3, 3) of skinning matrices with ``det A > 0``, the polar
        decomposition ``A = R S`` that deformers.rigid_parts takes by SVD; ``(False, ...)``
        when a matrix has ``det A <= 0`` (numpy then puts the mirror into ``S``) or Newton's
        iteration does not converge."""
        q = np.empty((s.shape[0], s.shape[1], 4))
        st = np.empty((s.shape[0], s.shape[1], 3, 3))
        r = np.empty((3, 3))
        for f in range(s.shape[0]):
            for j in range(s.shape[1]):
                a = s[f, j, :3, :3]
                r[:, :] = a
                if not _polar_rotation(r):
                    return False, q, st
                for i in range(3):
                    for k in range(3):
                        st[f, j, i, k] = r[0, i] * a[0, k] + r[1, i] * a[1, k] + r[2, i] * a[2, k]
                for i in range(3):
                    for k in range(i + 1, 3):
                        st[f, j, i, k] = st[f, j, k, i] = 0.5 * (st[f, j, i, k] + st[f, j, k, i])
                _shepperd(r, q[f, j])
        return True, q, st


def rigid_parts(skin_mats: F64) -> tuple[F64, F64, F64 | None]:
    """:func:`skin2gltf.deformers.rigid_parts` (the same split, the same rigidity test),
    compiled: the rigid case exactly as numpy's (the same quaternions, bit for bit), the polar
    split of matrices without a mirror by Newton's iteration (to 1e-15 of numpy's SVD), a
    mirror by numpy."""
    if numba is not None:
        ok, q = _rigid_quats(skin_mats, deformers.RIGID_TOLERANCE)
        if ok:
            return q, skin_mats[..., :3, 3].copy(), None
        ok, q, stretch = _polar_parts(skin_mats)
        if ok:
            return q, skin_mats[..., :3, 3].copy(), stretch
    return deformers.rigid_parts(skin_mats)


class RigidBlender:
    """One mesh's (or several concatenated meshes') skin, prepared for DQS or CoR bakes.

    Parameters
    ----------
    method : ``'dqs'`` or ``'cor'``.
    positions : (V, 3) rest positions.
    joints : (V, K) int skin joint indices; weights : (V, K).
    normals : optional (V, 3) rest normals.
    centres : CoR only: ``(centers (V, 3), valid (V,) bool)`` from
        :func:`skin2gltf.deformers.mesh_cor_centers` (a vertex without a centre is skinned by
        LBS).
    """

    def __init__(self, method: str, positions: ArrayLike, joints: ArrayLike,
                 weights: ArrayLike, normals: ArrayLike | None = None,
                 centres: tuple[ArrayLike, ArrayLike] | None = None) -> None:
        if method not in MODES:
            raise Skin2GltfError(f"skinning: no fused kernel for method {method!r}")
        if (method == "cor") != (centres is not None):
            raise Skin2GltfError("skinning: CoR takes centres, and only CoR")
        self.method = method
        p, j, w, self.joint_count_needed = checked_skin(positions, joints, weights)
        v = self.vertex_count = p.shape[0]
        self.positions, self.joints64, self.weights64 = p, j.astype(np.int64), w
        self.normals = None if normals is None else np.asarray(normals, np.float64).reshape(v, 3)
        self.centres = None
        if centres is not None:
            c = np.asarray(centres[0], dtype=np.float64).reshape(v, 3)
            self.centres = c, np.asarray(centres[1], dtype=bool).reshape(v)
        self._prepare()

    def _prepare(self) -> None:
        """The kernel's per-vertex input, float32 (int32 indices)."""
        p, j, w = self.positions, self.joints64, self.weights64
        v = self.vertex_count
        self.joints = np.ascontiguousarray(j, dtype=np.int32)
        self.weights = np.ascontiguousarray(w, dtype=np.float32)
        slot = deformers.pivots(w)
        pivot = j[np.arange(v), slot] if j.shape[1] else np.zeros(v, np.int64)
        # Each influence's (pivot, joint) pair, numbered: the kernel's hemisphere signs are a
        # table of the pairs the mesh uses, frame block by frame block.
        nj = max(self.joint_count_needed, 1)
        used, pair = np.unique(pivot[:, None] * nj + j, return_inverse=True)
        self.pairs = np.ascontiguousarray(pair.reshape(j.shape), dtype=np.int32)
        self.heads, self.tails = (used // nj).astype(np.int64), (used % nj).astype(np.int64)
        self.nrm = np.zeros((v, 3), np.float32) if self.normals is None else \
            self.normals.astype(np.float32)
        if self.centres is None:
            self.pts, self.cen = p.astype(np.float32), np.zeros((0, 3), np.float32)
            self.valid = np.zeros(0, np.uint8)
            return
        c, ok = self.centres
        # A vertex without a centre is LBS of its rest point: the kernel's "centre" is the
        # point itself, and its offset from the centre 0.
        self.cen = np.where(ok[:, None], c, p).astype(np.float32)
        self.pts = np.where(ok[:, None], p - c, 0.0).astype(np.float32)
        self.valid = ok.astype(np.uint8)

    def joint_blocks(self, skin_mats: ArrayLike, width: int) -> tuple[F32, bool]:
        """(ceil(F / w), J, C, w) float32 per-joint components of the frames' skinning
        matrices (module docstring), and whether they carry stretches."""
        s = np.ascontiguousarray(skin_mats, dtype=np.float64)
        q, t, stretch = rigid_parts(s)
        f, nj = s.shape[0], s.shape[1]
        parts = [q, deformers.dual_parts(q, t) if self.method == "dqs"
                 else s[:, :, :3, :].reshape(f, nj, 12)]
        if stretch is not None:
            parts.append(stretch.reshape(f, nj, STRETCH))
        comps = np.concatenate(parts, axis=-1)
        nfb = -(-f // width)
        m = np.zeros((nfb * width, nj, comps.shape[-1]), dtype=np.float32)
        m[:f] = comps
        blocks = _aligned_empty((nfb, nj, comps.shape[-1], width))
        blocks[:] = m.reshape(nfb, width, nj, -1).transpose(0, 2, 3, 1)
        return blocks, stretch is not None

    def into(self, out: np.ndarray, skin_mats: ArrayLike, normals_out: np.ndarray | None = None,
             *, kernel: str | None = None, width: int | None = None) -> None:
        """Write skinned positions (and normals) of every frame into preallocated arrays.

        Parameters
        ----------
        out : (F, V, 3) float32 C-contiguous, written in place.
        skin_mats : (F, J, 4, 4) skinning matrices, any float dtype.
        normals_out : (F, V, 3) float32 for the skinned normals; needs rest normals.
        kernel : ``'numba'`` or ``'numpy'`` (the numpy deformer, rounded); None picks
            :func:`skin2gltf.fastskin.backend`.
        width : frames per vector, one of :data:`~skin2gltf.fastskin.WIDTHS`; None is
            :data:`~skin2gltf.fastskin.FRAME_BLOCK`.
        """
        got = check_into(self, skin_mats, out, normals_out, self.normals is not None, kernel, width)
        if got is None:  # nothing to bake, or baked by numpy
            return
        s, width = got
        nout = np.empty((0, 0, 3), np.float32) if normals_out is None else normals_out
        m, stretch = self.joint_blocks(s, width)
        stream = out.nbytes + nout.nbytes >= STREAM_BYTES
        sg = _hemispheres[width](m, self.heads, self.tails)
        bake = _kernel(width, normals_out is not None, stretch, self.joints.shape[1])
        bake(out, nout, self.joints, self.weights, self.pairs, sg, self.pts, self.cen,
             self.valid, self.nrm, m, MODES[self.method], stream, group_size(self.vertex_count))

    def _numpy_into(self, out: np.ndarray, s: np.ndarray, normals_out: np.ndarray | None) -> None:
        row = deformers.DEFORMERS[self.method]
        n0 = None if normals_out is None else self.normals
        res = row.skin(self.positions, self.joints64, self.weights64, s.astype(np.float64), n0,
                       self.centres)
        if normals_out is None:
            out[:] = res
        else:
            out[:], normals_out[:] = res


def _aligned_empty(shape: tuple[int, ...]) -> F32:
    """A C-contiguous float32 array starting on a 64-byte boundary: the kernels read the joint
    data as vectors, and a large numpy array starts 16 bytes into a page, so that half of the
    32-byte loads crossed a cache line (on one thread of the AVX2 machine, in one process, CoR
    took 1.2x the CPU time with the data 16 bytes off, DQS 1.05x)."""
    n = int(np.prod(shape))
    raw = np.empty(n + 16, dtype=np.float32)
    o = (-raw.ctypes.data % 64) // 4
    return raw[o:o + n].reshape(shape)


def group_size(vertices: int) -> int:
    """Tiles a parallel work item: :data:`~skin2gltf.fastskin.GROUP` (long rows for DRAM),
    fewer when that leaves the threads unequal shares (numba splits the items in equal runs):
    the items a multiple of the thread count. Unlike LBS's, these kernels are bound by their
    arithmetic, so a thread with 16 tiles of 26 would take 1.6 times the other's time."""
    tiles = -(-vertices // TILE)
    threads = numba.get_num_threads() if numba is not None else 1
    items = threads * -(-tiles // (threads * GROUP))
    return max(1, -(-tiles // max(items, 1)))


def centres_of(meshes: list, sigma: float, cache) -> tuple[F64, NDArray[np.bool_]]:
    """The CoR centres of meshes concatenated (each looked up in or stored to ``cache`` by
    :func:`skin2gltf.deformers.mesh_cor_centers`, as the numpy deformer does)."""
    got = [deformers.mesh_cor_centers(m, sigma, cache) for m in meshes]
    if not got:
        return np.zeros((0, 3)), np.zeros(0, dtype=bool)
    return np.concatenate([c for c, _ in got]), np.concatenate([ok for _, ok in got])
