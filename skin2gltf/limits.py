"""How big and how far: the resource limits and the magnitude bound every reader enforces.

Readers count what an input asks for *before* they allocate it (a glTF accessor's ``count``
is a promise the reader checks against these limits, not an invitation to allocate), and
refuse an input that asks for more with a :class:`Skin2GltfError` that names the limit and by
how much it is exceeded. ``--allow-large`` lifts the limits (:data:`UNLIMITED`); it never
lifts the magnitude bound, which keeps the arithmetic finite.

The defaults are generous for production characters (a film-quality character has 100,000 to
2,000,000 vertices and a few hundred joints) and for the 1,000,000-vertex cylinder of
``make bench-memory``; they stop a 2 KB file from asking for gigabytes.

===================  ===============  =================================================
limit                default          counts
===================  ===============  =================================================
``vertices``         16,000,000       vertices of all primitives (each instance counted)
``triangles``        32,000,000       triangles of all primitives
``nodes``            1,000,000        nodes (joints and the others)
``joints``           1,000,000        joints of all skins
``keys``             20,000,000       key times of all animation channels
``morph_targets``    10,000           morph targets of all primitives
``decoded_bytes``    4 GiB            bytes of the arrays the reader decodes (float64)
``expansion``        1,000            decoded bytes per input byte, beyond 1 MiB decoded
``image_pixels``     67,108,864       pixels of one texture decoded (8192 x 8192)
``texture_bytes``    1 GiB            bytes of all textures decoded (RGBA, 4 a pixel)
``output_pixels``    268,435,456      pixels a preview renders: width x height x frames
                                      (x cells of a sheet, x deformers side by side)
===================  ===============  =================================================

A texture's size is read from its header before it is decoded, so a 7 KB PNG that claims
2^31 - 1 pixels a side is refused without allocating anything. A preview poses all its frames
at once (a still: 49, to frame the camera); what they hold (:func:`check_posed_bytes`) is held
to ``decoded_bytes`` too.

The magnitude bound :data:`MAX_MAGNITUDE` (1e12) applies to every number that reaches
geometry, a transform, a weight, a key time or key value: positions, translations, scales,
matrix entries, inverse bind matrices, weights and animation values beyond ±1e12 are refused
at the file's line or JSON pointer, and so are world transforms (at rest, in every sampled
pose, and the inverse bind matrices recomputed from them) that compose beyond it. 1e12 metres
is almost seven times the distance from the Earth to the Sun (and 1e9 m in millimetres), far
beyond any scene; yet a skinned vertex, a product of three such values (world transform,
inverse bind matrix, position; about 1e37 with the sums), stays inside float32 (3.4e38), the
type every output is written in, and far inside float64.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

from .errors import Skin2GltfError

#: No coordinate, scale, weight, key time or matrix entry read from a file may exceed this.
MAX_MAGNITUDE = 1e12

_NAMES = {
    "vertices": "vertices",
    "triangles": "triangles",
    "nodes": "nodes",
    "joints": "skin joints",
    "keys": "animation keys",
    "morph_targets": "morph targets",
    "decoded_bytes": "decoded bytes",
    "texture_bytes": "bytes of decoded textures",
}


@dataclass(frozen=True)
class Limits:
    """The most an input may ask for; see the module docstring for what each counts.

    ``None`` for a field means no limit. ``expansion`` is the most decoded bytes per input
    byte (applied once more than ``expansion_floor`` bytes are decoded).
    """

    vertices: int | None = 16_000_000
    triangles: int | None = 32_000_000
    nodes: int | None = 1_000_000
    joints: int | None = 1_000_000
    keys: int | None = 20_000_000
    morph_targets: int | None = 10_000
    decoded_bytes: int | None = 4 << 30
    expansion: float | None = 1000.0
    expansion_floor: int = 1 << 20
    image_pixels: int | None = 8192 * 8192
    texture_bytes: int | None = 1 << 30
    output_pixels: int | None = 1 << 28


DEFAULT = Limits()
UNLIMITED = Limits(None, None, None, None, None, None, None, None, image_pixels=None,
                   texture_bytes=None, output_pixels=None)


class LimitError(Skin2GltfError):
    """An input or an output beyond a resource limit (``--allow-large`` lifts it), as
    opposed to one that is broken: a caller that tolerates a broken texture (and draws the
    material without it) still stops at this."""


def limits_for(allow_large: bool) -> Limits:
    """:data:`UNLIMITED` with ``--allow-large``, else :data:`DEFAULT`."""
    return UNLIMITED if allow_large else DEFAULT


class Budget:
    """What an input has asked for so far, checked against :class:`Limits` as it grows.

    Parameters
    ----------
    limits : the limits to enforce.
    input_bytes : the size of the input files read so far (grows with :meth:`read`).
    """

    def __init__(self, limits: Limits = DEFAULT, input_bytes: int = 0) -> None:
        self.limits = limits
        self.input_bytes = int(input_bytes)
        self.used = dict.fromkeys(_NAMES, 0)

    def read(self, n: int) -> None:
        """``n`` more bytes of input were read (a buffer or an image file)."""
        self.input_bytes += int(n)

    def charge(self, kind: str, amount: int, where: str) -> None:
        """Count ``amount`` more of ``kind`` (a :class:`Limits` field) asked for at ``where``.

        Raises
        ------
        Skin2GltfError
            ``"<where>: <n> <what> in all is more than the limit of <m> (by <k>); ..."``
            before anything of that size is allocated.
        """
        total = self.used[kind] + int(amount)
        self.used[kind] = total
        limit = getattr(self.limits, kind)
        if limit is not None and total > limit:
            raise LimitError(f"{where}: {total:,} {_NAMES[kind]} in all is more than the "
                                 f"limit of {limit:,} (by {total - limit:,}); --allow-large "
                                 "reads it anyway")
        if kind == "decoded_bytes":
            self._check_expansion(where)

    def _check_expansion(self, where: str) -> None:
        ratio, total = self.limits.expansion, self.used["decoded_bytes"]
        if ratio is None or total <= self.limits.expansion_floor:
            return
        allowed = ratio * max(self.input_bytes, 1)
        if total > allowed:
            raise LimitError(
                f"{where}: {self.input_bytes:,} bytes of input expand to "
                f"{total:,} decoded bytes, over {ratio:,.0f} times their size (the limit is "
                f"{int(allowed):,}, exceeded by {total - int(allowed):,}); a decompression "
                "bomb? --allow-large reads it anyway")


#: Baked output below this is never refused, whatever the input's size.
BAKE_FLOOR = 256 << 20


def check_bake_size(frames: int, vertices: int, input_bytes: int, limits: Limits,
                    where: str, normals: bool = False) -> None:
    """Refuse a bake whose output (float32 positions, and normals) would be more than
    ``limits.expansion`` times the input's size and over :data:`BAKE_FLOOR` bytes: a small file
    with a far key time asks for gigabytes of frames. ``where`` names the input."""
    out = int(frames) * int(vertices) * 12 * (2 if normals else 1)
    ratio = limits.expansion
    if ratio is None or out <= BAKE_FLOOR or out <= ratio * max(int(input_bytes), 1):
        return
    raise Skin2GltfError(f"{where}: {frames:,} frames of {vertices:,} vertices bake to {out:,} "
                         f"bytes, over {ratio:,.0f} times the input's {input_bytes:,} bytes; "
                         "shorten --start/--end or lower --fps, or --allow-large bakes it anyway")


def check_image(width: int, height: int, budget: Budget, where: str) -> None:
    """Refuse, before it is decoded, a texture of ``width`` x ``height`` pixels (from its
    header) beyond ``image_pixels``, or one that takes the textures decoded so far (charged
    to ``budget``, RGBA: 4 bytes a pixel) beyond ``texture_bytes``; ``where`` names it."""
    pixels = int(width) * int(height)
    limit = budget.limits.image_pixels
    if limit is not None and pixels > limit:
        raise LimitError(f"{where}: {width:,} x {height:,} = {pixels:,} pixels is more than "
                         f"the limit of {limit:,} pixels a texture (by {pixels - limit:,}); "
                         "--allow-large decodes it anyway")
    budget.charge("texture_bytes", 4 * pixels, where)


def check_output_pixels(width: int, height: int, images: int, limits: Limits,
                        what: str) -> None:
    """Refuse a preview of ``images`` pictures (frames, or sheet cells, times deformers side
    by side) of ``width`` x ``height`` beyond ``output_pixels``, before anything is posed or
    rendered (every frame is held until the file is written); ``what`` says what was asked
    (the options), e.g. ``"--sheet 20x20 --size 2000x2000"``."""
    pixels = int(width) * int(height) * int(images)
    limit = limits.output_pixels
    if limit is not None and pixels > limit:
        raise LimitError(f"{what}: {images:,} x {width:,} x {height:,} = {pixels:,} pixels to "
                         f"render, more than the limit of {limit:,} (by {pixels - limit:,}); "
                         "--allow-large renders it anyway")


#: Bytes a preview holds at its peak per posed frame and vertex, and per frame and node (its
#: posed positions per mesh and joined, the blend's temporaries and the camera fit's points;
#: local, world and skinning matrices with the sampled TRS they come from; all float64), as
#: measured: 164,000 vertices over 48 frames peak at 0.74 GB, 100,000 nodes at 3.2 GB.
POSED_VERTEX_BYTES, POSED_NODE_BYTES = 96, 704


def check_posed_bytes(frames: int, vertices: int, nodes: int, limits: Limits,
                      where: str) -> None:
    """Refuse a preview that would pose ``frames`` frames (all held at once: a still is
    framed over 49) of ``vertices`` vertices and ``nodes`` nodes in more than
    ``decoded_bytes``; ``where`` names the input."""
    need = int(frames) * (int(vertices) * POSED_VERTEX_BYTES + int(nodes) * POSED_NODE_BYTES)
    limit = limits.decoded_bytes
    if limit is not None and need > limit:
        raise LimitError(f"{where}: posing {frames:,} frames of {nodes:,} nodes and "
                         f"{vertices:,} vertices takes about {need:,} bytes, more than the "
                         f"limit of {limit:,} (by {need - limit:,}); --allow-large poses it "
                         "anyway")


def check_magnitude(values: ArrayLike, where: str, what: str = "a value") -> None:
    """Raise ``Skin2GltfError("<where>: <what> ... beyond ±1e12")`` for a value too large.

    NaN and infinity are refused too (they compare as not within the bound).
    """
    a = np.asarray(values, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.abs(a) <= MAX_MAGNITUDE
    if not np.all(ok):
        bad = a.reshape(-1)[int(np.argmin(ok.reshape(-1)))]
        raise Skin2GltfError(f"{where}: {what} {float(bad):g} is beyond ±{MAX_MAGNITUDE:g}, the "
                             "bound on coordinates, scales and weights")


def check_rig_limits(rig: object, limits: Limits, where: str) -> None:
    """Check the counts of a rig already read (the course formats, whose size is bounded by
    their text) against ``limits``; ``where`` names the input in the message."""
    budget = Budget(replace(limits, decoded_bytes=None, expansion=None))
    meshes = getattr(rig, "meshes", [])
    budget.charge("nodes", len(rig.skeleton), where)  # type: ignore[attr-defined]
    budget.charge("joints", sum(s.joints.shape[0] for s in rig.skins), where)  # type: ignore
    budget.charge("vertices", sum(m.positions.shape[0] for m in meshes), where)
    budget.charge("triangles", sum(m.faces.shape[0] for m in meshes), where)
    budget.charge("morph_targets", sum(len(m.targets) for m in meshes), where)
    budget.charge("keys", sum(c.times.shape[0] for a in rig.animations  # type: ignore
                              for c in a.channels), where)


def first_beyond(world: np.ndarray) -> int | None:
    """The first node (last axis but two of ``world`` (..., N, 4, 4)) whose matrix holds a
    value beyond the bound (or NaN), over all leading axes; None when all are within."""
    with np.errstate(invalid="ignore"):
        ok = np.abs(world) <= MAX_MAGNITUDE
    ok = ok.all(axis=(-1, -2)).reshape(-1, world.shape[-3]).all(axis=0)
    return None if ok.all() else int(np.argmin(ok))

