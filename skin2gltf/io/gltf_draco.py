"""Draco-compressed glTF primitives (``KHR_draco_mesh_compression``), decoded with DracoPy.

The extension points at a buffer view holding one Draco mesh and maps each glTF attribute
to a Draco attribute id. Decoded values replace the accessors' (which carry only count,
type and component type); normalised integer attributes are normalised as glTF says.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .gltf_document import GltfDocument

_EXT = "KHR_draco_mesh_compression"


def decode_draco(doc: GltfDocument, pp: str, attrs: dict[str, Any]) -> dict[Any, np.ndarray]:
    """Decode the Draco mesh of primitive ``pp``.

    Returns a dict: each compressed attribute by glTF name ((V, C) float64, or int64 for
    ``JOINTS_n``), and ``"faces"`` (T, 3) int64. Raises :class:`Skin2GltfError` naming the
    extension's JSON pointer when the data cannot be decoded.
    """
    ep = f"{pp}/extensions/{_EXT}"
    doc.at(ep)
    mapping = doc.get(ep, "attributes", dict)
    buf, off, length, _ = doc.view(doc.index(ep, "bufferView", "bufferViews"))
    try:
        import DracoPy
    except ImportError:  # pragma: no cover - a dependency
        raise doc.fail(ep, "DracoPy is not installed: pip install DracoPy") from None
    try:
        mesh = DracoPy.decode(bytes(buf[off : off + length]))
    except Exception as e:  # DracoPy raises its own and ValueError types
        raise doc.fail(ep, f"cannot decode the Draco data ({e})") from None
    faces = getattr(mesh, "faces", None)
    if faces is None or np.asarray(faces).size == 0:
        raise doc.fail(ep, "the Draco data is a point cloud, not a triangle mesh")
    out: dict[Any, np.ndarray] = {}
    count = None
    for key, uid in mapping.items():
        if key not in attrs:
            raise doc.fail(f"{ep}/attributes/{key}", "is not an attribute of the primitive")
        if not isinstance(uid, int) or isinstance(uid, bool):
            raise doc.fail(f"{ep}/attributes/{key}", f"{uid!r} is not a Draco attribute id")
        att = mesh.get_attribute_by_unique_id(uid)
        if att is None:
            raise doc.fail(f"{ep}/attributes/{key}", f"the Draco data has no attribute {uid}")
        data = np.asarray(att["data"])
        if data.ndim == 1:
            data = data[:, None]
        acc = doc.at(f"/accessors/{attrs[key]}")
        normalized = acc.get("normalized", False) is True
        if key.startswith("JOINTS_"):
            value = data.astype(np.int64)
        elif data.dtype.kind in "iu" and normalized:
            value = np.maximum(data.astype(np.float64) / float(np.iinfo(data.dtype).max), -1.0)
        else:
            value = data.astype(np.float64)
        if not np.all(np.isfinite(value)):
            raise doc.fail(f"{ep}/attributes/{key}", "holds NaN or infinity")
        if count is not None and value.shape[0] != count:
            raise doc.fail(f"{ep}/attributes/{key}", f"{value.shape[0]} values for {count} "
                           "vertices")
        count = value.shape[0]
        out[key] = value
    if "POSITION" not in out:
        raise doc.fail(f"{ep}/attributes", "has no POSITION")
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if f.size and (f.min() < 0 or f.max() >= count):
        raise doc.fail(ep, "a Draco face index is out of range")
    out["faces"] = f
    return out
