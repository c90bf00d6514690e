"""``convert --compress``: a rig made small for delivery within one error budget, checked end to
end. Above the core: it joins key reduction and quantization (:mod:`skin2gltf.simplify`,
:mod:`skin2gltf.compress`) to the compressed glTF writer (:mod:`skin2gltf.io.gltf_compress`), as
``bake`` joins evaluation to the cache writers.

The budget, ``tolerance`` x each clip's bounding-box diagonal, bounds the worst distance of any
vertex from where the **input** puts it, over every clip, as a viewer plays the written file:

1. the keys are simplified (as ``--simplify`` does) within half of it, against the input, and
   a clip's channels put on shared key times where that saves bytes
   (:func:`skin2gltf.quantized.shared_key_times`: they play alike);
2. the geometry takes what the keys leave (their measured error off the budget, at least half):
   the fewest position bits and the smaller weight type whose measured error fits
   (:func:`skin2gltf.compress.choose_geometry`);
3. the file as a viewer decodes it (dequantized geometry, keys through their filters) is
   measured against the input (:func:`skin2gltf.compress.delivery_errors`); should it be over
   (the two errors add at worst), the keys' filters are left out, then keys and geometry are
   made again within half the budgets, then a quarter (:data:`TRIES`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from .compress import DeliveryError, choose_geometry, delivery_errors
from .errors import Skin2GltfError
from .io.gltf_compress import Encoding, compressed_document, decoded_keys, part_bytes
from .io.gltf_write import build_document, json_bytes, write_document
from .quantized import dequantized, shared_key_times
from .rig import Rig
from .simplify import simplify_rig
from .skinning import with_max_influences
from .workers import blas_on_one_thread, parallel_map

DEFAULT_TOLERANCE = 1e-4
#: What is tried, in turn, until the file is within the budget: (key filters, share of the
#: budget): the filters, then none (float32 translations and scales, int16 rotations), then
#: keys and geometry within half the budget, then a quarter.
TRIES = ((True, 1.0), (False, 1.0), (False, 0.5), (False, 0.25))
#: The part of what the keys leave of the budget that the geometry takes (the rest is margin:
#: the geometry is chosen on the input's clips, the check is on the simplified ones).
GEOMETRY_SHARE = 0.85
PARTS = ("geometry", "keys", "images", "json")


@dataclass
class Delivery:
    """A rig made ready to write compressed, and what it cost.

    rig : the rig to write (simplified keys); encoding : how it is stored.
    errors : per clip, the worst vertex error of the file as decoded against the input.
    before, after : bytes per part (:data:`PARTS`) of the plain and the compressed file.
    seconds : time taken by each step (keys, geometry, check, encode).
    """

    rig: Rig
    encoding: Encoding
    tolerance: float
    errors: list[DeliveryError]
    before: dict[str, int] = field(default_factory=dict)
    after: dict[str, int] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    document: tuple | None = None

    @property
    def worst(self) -> DeliveryError | None:
        """The clip with the largest relative error."""
        return max(self.errors, key=lambda e: e.relative, default=None)


def _simplified(rig: Rig, source: Rig, tolerance: float, max_influences: int) -> tuple[Rig, float]:
    """The rig's clips simplified within ``tolerance`` against ``source``'s (in parallel, as
    ``--simplify`` does: the result is the same), and the worst relative error measured."""
    if not rig.animations:
        return rig, 0.0
    out, reports = simplify_rig(rig, tolerance, max_influences, reference=source,
                                map_clips=parallel_map)
    worst = max((r.measured / r.diagonal for r in reports if r.diagonal > 0), default=0.0)
    return out, worst


def prepare(rig: Rig, tolerance: float = DEFAULT_TOLERANCE, max_influences: int = 4,
            source: Rig | None = None) -> Delivery:
    """Keys, geometry and encoding for writing ``rig`` compressed within ``tolerance`` (see
    the module); ``source`` is the input the error is measured against (default ``rig``, e.g.
    the rig before ``--resample``)."""
    if not math.isfinite(tolerance) or tolerance <= 0:
        raise Skin2GltfError(f"{tolerance} is not a positive tolerance", option="tolerance")
    source = rig if source is None else source
    # The products measured here are small and many: OpenBLAS's threads would only take turns
    # with the key workers (and with any other load), each waiting out the others' turns; on
    # one thread each product takes a third to a half of the time on two busy CPUs, with the
    # same result (see :func:`skin2gltf.workers.one_blas_thread`).
    with blas_on_one_thread():
        return _prepared(rig, source, tolerance, max_influences)


def _prepared(rig: Rig, source: Rig, tolerance: float, max_influences: int) -> Delivery:
    reference = with_max_influences(source, max_influences)
    seconds = {"keys": 0.0, "geometry": 0.0, "check": 0.0}
    made: dict[float, tuple] = {}
    best: tuple | None = None
    for filters, shrink in TRIES:
        if shrink not in made:
            t0 = time.perf_counter()
            try:
                simple, key_error = _simplified(rig, source, 0.5 * shrink * tolerance,
                                                max_influences)
            except Skin2GltfError as e:
                if best is not None:  # a retry's smaller share is refused: keep the best
                    break
                raise Skin2GltfError(f"{e.message} (the keys take half of the tolerance)",
                                     option="tolerance", where=e.where) from None
            # A clip's channels on shared key times where that saves bytes (they play alike):
            # checked and written so.
            simple = shared_key_times(simple)
            t1 = time.perf_counter()
            geometry, _ = choose_geometry(reference,
                                          GEOMETRY_SHARE * shrink * (tolerance - key_error))
            seconds["keys"] += t1 - t0
            seconds["geometry"] += time.perf_counter() - t1
            made[shrink] = simple, geometry
        simple, geometry = made[shrink]
        t2 = time.perf_counter()
        encoding = Encoding(geometry) if filters else Encoding(geometry, rotation_bits=None,
                                                               exp_bits=None)
        shown = with_max_influences(simple, max_influences)
        errors = delivery_errors(reference, decoded_keys(dequantized(shown, geometry), encoding))
        seconds["check"] += time.perf_counter() - t2
        worst = max((e.relative for e in errors), default=0.0)
        if best is None or worst < best[0]:
            best = (worst, simple, encoding, errors)
        if worst <= tolerance:
            break
    worst, simple, encoding, errors = best
    if worst > tolerance:
        off = max(errors, key=lambda e: e.relative)
        raise Skin2GltfError(f"{off.clip} stays {worst:.3g} of the diagonal off the "
                             f"input at the finest encoding tried, over {tolerance:g}: raise it",
                             option="tolerance")
    return Delivery(simple, encoding, tolerance, errors, seconds=seconds)


def compressed(rig: Rig, tolerance: float = DEFAULT_TOLERANCE, max_influences: int = 4,
               color_weights: bool = False, source: Rig | None = None) -> Delivery:
    """:func:`prepare` then :func:`encode`: ``rig`` ready for :func:`write`, within
    ``tolerance`` of ``source`` (default ``rig``) or refused (a ``Skin2GltfError`` naming
    ``--tolerance``)."""
    source = rig if source is None else source
    return encode(prepare(rig, tolerance, max_influences, source), source, max_influences,
                  color_weights)


def encode(delivery: Delivery, source: Rig, max_influences: int = 4,
           color_weights: bool = False) -> Delivery:
    """The compressed document of ``delivery`` made (kept for :func:`write`), with the bytes per
    part of it and of the plain file of ``source``."""
    t0 = time.perf_counter()
    doc, blob = compressed_document(delivery.rig, delivery.encoding, max_influences,
                                    color_weights)
    after = part_bytes(doc, len(json_bytes(doc)))
    plain, _ = build_document(source, color_weights=color_weights, max_influences=max_influences)
    before = part_bytes(plain, len(json_bytes(plain)))
    seconds = dict(delivery.seconds, encode=time.perf_counter() - t0)
    return replace(delivery, before=before, after=after, seconds=seconds, document=(doc, blob))


def write(delivery: Delivery, path: Path, embed: bool = False) -> list[Path]:
    """Write the document :func:`encode` made as ``path`` (.glb or .gltf)."""
    doc, blob = delivery.document
    return write_document(doc, blob, Path(path), embed)



def _sizes(before: dict[str, int], after: dict[str, int]) -> str:
    names = {"geometry": "geometry", "keys": "keys", "images": "images", "json": "JSON"}
    return ", ".join(f"{names[p]} {before.get(p, 0):,} -> {after.get(p, 0):,}" for p in PARTS)


def report_lines(delivery: Delivery) -> list[str]:
    """What ``convert --compress`` says: one summary line (bytes per part before, as the plain
    writer writes the input, and after; the worst clip's error), then, indented (for ``-v``),
    one line per clip and the time each step took."""
    g = delivery.encoding.geometry
    bits = sorted({grid.bits for grid in g.grids.values()})
    shown = f"{bits[0]} to {bits[-1]}" if len(bits) > 1 else str(bits[0]) if bits else "float"
    worst = delivery.worst
    where = f" ({worst.clip})" if worst is not None and len(delivery.errors) > 1 else ""
    error = worst.relative if worst is not None else 0.0
    lines = [f"compressed: bytes {_sizes(delivery.before, delivery.after)}; worst vertex error "
             f"{error:.3g} x diagonal against the input{where}, within "
             f"{delivery.tolerance:g}; positions "
             f"{shown} bits, weights {g.weight_bits} bits"]
    for e in delivery.errors:
        lines.append(f"  {e.clip}: worst vertex error {e.worst:.3g} m = {e.relative:.3g} x "
                     f"diagonal against the input (measured at {e.times:,} times)")
    lines.append("  time: " + ", ".join(f"{k} {v:.2f} s" for k, v in delivery.seconds.items()))
    return lines
