"""glTF 2.0 / GLB reader into the rig model: the whole scene, not only what skins.

Reads what Blender, FBX2glTF, three.js, Sketchfab, glTF-Transform and the Khronos samples
write: every node (TRS or matrix, names, cameras, extras), every skin (with or without
inverse bind matrices), every mesh with all its primitives, skinned or rigid (a mesh on a
node under a joint moves with it), morph targets and their ``weights`` channels,
JOINTS_n/WEIGHTS_n (float or normalised integers), quantized attributes
(``KHR_mesh_quantization``), Draco-compressed primitives (``KHR_draco_mesh_compression``,
decoded with DracoPy), meshopt-compressed buffer views (``EXT_meshopt_compression``, decoded
with meshoptimizer's decoder: gltfpack's output), STEP/LINEAR/CUBICSPLINE samplers, and the
look: materials, textures, samplers and images (bytes untouched), with the material and
texture extensions that are plain JSON. Skinned mesh nodes may be anywhere in the hierarchy
(their own transforms are ignored, as the glTF specification says).

The file is opened, parsed and decoded by :class:`~skin2gltf.io.gltf_document.GltfDocument`
(the morph-target cache reader uses it too); this module gathers the rig from it, part by
part: the node hierarchy, the skins, the look, the meshes (each primitive read by
:mod:`skin2gltf.io.gltf_primitive`) and the animations. Bad input raises
:class:`Skin2GltfError` ``"<file>: <JSON pointer>: <what is wrong>"``.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np

from .. import transforms
from ..errors import Skin2GltfError
from ..limits import DEFAULT, MAX_MAGNITUDE, Limits, first_beyond
from ..rig import (
    INTERPOLATIONS,
    NEAR_AFFINE,
    PATH_WIDTH,
    Animation,
    Channel,
    Image,
    Mesh,
    MeshInfo,
    Rig,
    Scene,
    Skeleton,
    Skin,
    near_affine,
    with_exact_last_rows,
)
from ..skinning import rest_world
from .gltf_document import ANY_NORM, FLOAT_ONLY, IGNORABLE_PREFIXES, GltfDocument, is_int
from .gltf_primitive import primitive_material, read_primitive
from .gltf_rules import KNOWN_PLACES

#: Extensions of the look that the output keeps (the decoded ones are written decoded).
KEPT_PREFIXES = IGNORABLE_PREFIXES
KEPT_EXTENSIONS = frozenset({"KHR_lights_punctual", "KHR_xmp_json_ld", "KHR_xmp",
                             "EXT_lights_image_based", "KHR_materials_variants"})


def _numbers(doc: GltfDocument, pointer: str, value: Any, n: int) -> np.ndarray:
    # A node's few numbers are checked in Python first: numpy's per-call cost, paid for each
    # of a million nodes, is what made large hierarchies slow. Anything doubtful takes the
    # checked road below, which names what is wrong.
    try:
        if (isinstance(value, list) and len(value) == n
                and all(type(x) is float or type(x) is int for x in value)
                and all(-MAX_MAGNITUDE <= x <= MAX_MAGNITUDE for x in value)):
            return np.array(value, dtype=np.float64)
    except OverflowError:
        pass
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)):
        raise doc.fail(pointer, f"expected {n} numbers")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except OverflowError:
        arr = np.full(n, np.inf)
    if not np.all(np.isfinite(arr)):
        raise doc.fail(pointer, f"expected {n} finite numbers")
    return doc.bounded(arr, pointer)


def _local_trs(doc: GltfDocument, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pointer = f"/nodes/{i}"
    node = doc.at(pointer)
    if "matrix" in node:
        m = _numbers(doc, f"{pointer}/matrix", node["matrix"], 16).reshape(4, 4).T
        t, r, s = transforms.trs_from_matrix(m)
        size = max(1.0, float(np.abs(m[:3, :3]).max()))
        projects = np.abs(m[3] - [0.0, 0.0, 0.0, 1.0]).max() > 1e-6
        # With a zero scale the rotation is not recoverable, and not needed either.
        if projects or np.abs(s).min() > 1e-9 * size and np.abs(
            transforms.matrix_from_trs(t, r, s)[:3, :3] - m[:3, :3]
        ).max() > 1e-3 * size:
            raise doc.fail(f"{pointer}/matrix", "is not a translation, rotation and scale (it "
                           "shears or projects)")
        return t, r, s
    out = []
    for key, default in (("translation", [0, 0, 0]), ("rotation", [0, 0, 0, 1]),
                         ("scale", [1, 1, 1])):
        out.append(_numbers(doc, f"{pointer}/{key}", node.get(key, default), len(default)))
    return out[0], out[1], out[2]

def _check_acyclic(doc: GltfDocument, parent: list[int]) -> None:
    state = [0] * len(parent)  # 0 unseen, 1 on the current path up, 2 reaches a root
    for i in range(len(parent)):
        path = []
        j = i
        while j >= 0 and state[j] == 0:
            state[j] = 1
            path.append(j)
            j = parent[j]
        if j >= 0 and state[j] == 1:
            raise doc.fail(f"/nodes/{j}/children", f"child {path[-1]} is also an ancestor of "
                           f"node {j}: the node hierarchy has a cycle")
        for p in path:
            state[p] = 2


def _skin_joints(doc: GltfDocument, s: int, node_count: int) -> list[int]:
    sp = f"/skins/{s}"
    joints = doc.get(sp, "joints", list)
    if not joints:
        raise doc.fail(f"{sp}/joints", "is empty")
    doc.charge("joints", len(joints), f"{sp}/joints")
    seen: dict[int, int] = {}
    for k, j in enumerate(joints):
        doc.check_index(f"{sp}/joints/{k}", j, node_count, "nodes")
        if j in seen:
            raise doc.fail(f"{sp}/joints/{k}", f"node {j} is already joint {seen[j]}")
        seen[j] = k
    return joints


def _inverse_binds(doc: GltfDocument, s: int, n: int) -> np.ndarray | None:
    """(n, 4, 4) inverse bind matrices of skin ``s``, None when it has none."""
    sp = f"/skins/{s}"
    i = doc.index(sp, "inverseBindMatrices", "accessors", required=False)
    if i is None:
        return None
    where = f"{sp}/inverseBindMatrices"
    m = doc.accessor(i, where, ("MAT4",), FLOAT_ONLY)
    if m.shape[0] < n:
        raise doc.fail(where, f"accessor {i} holds {m.shape[0]} MAT4 for {n} joints")
    return np.swapaxes(m[:n].reshape(-1, 4, 4), 1, 2)  # glTF is column-major


def _invalid_binds(ibm: np.ndarray) -> np.ndarray:
    """(J,) True where an inverse bind matrix breaks glTF's rule: its last row is not
    0 0 0 1 (the validator's ACCESSOR_INVALID_IBM), or it cannot be inverted.

    Singular is judged by the least singular value of the 3x3 part against the greatest (or
    1, whichever is more), not by the determinant: a quantized mesh's dequantization scale
    (``KHR_mesh_quantization`` puts it in the inverse bind matrices, such as 1e-5 for 16-bit
    positions) makes the determinant 1e-15 of a matrix a float inverts exactly."""
    size = np.maximum(1.0, np.abs(ibm[:, :3, :3]).max(axis=(1, 2)))
    last = np.abs(ibm[:, 3] - [0.0, 0.0, 0.0, 1.0]).max(axis=1) > 1e-5 * size
    sv = np.linalg.svd(ibm[:, :3, :3], compute_uv=False)
    return last | (sv[:, -1] <= 1e-12 * np.maximum(1.0, sv[:, 0]))


def _node_order(doc: GltfDocument, parent: list[int]) -> list[int]:
    """Every node, parents before children: roots in file order, each tree depth first."""
    order: list[int] = []
    stack = [n for n in range(len(parent)) if parent[n] < 0][::-1]
    while stack:
        n = stack.pop()
        order.append(n)
        stack.extend(reversed(doc.get(f"/nodes/{n}", "children", list)))
    return order


_NODE_PASS = ("camera", "extras", "extensions", "weights")


def read_gltf(path: str | Path, limits: Limits = DEFAULT, allow_outside: bool = False) -> Rig:
    """Read a ``.gltf`` or ``.glb`` into a :class:`Rig` (already Y-up, as glTF is).

    Everything a viewer shows is kept: every node (parents before children; names, cameras
    and extras carried in :attr:`Rig.scene`), every skin, every primitive of every mesh
    (skinned by its node's skin, or rigid on its node), morph targets and ``weights``
    channels, materials, textures, samplers and images. What cannot be kept (animation
    pointers, points and lines) is said in ``rig.notes``; what breaks a glTF rule and is
    repaired (inverse bind matrices, unnormalised weights) in ``rig.repairs``.

    What the file asks for is counted against ``limits`` (:mod:`skin2gltf.limits`) before it
    is allocated, and every number is checked to be finite and within ±1e12. External buffers
    and images are read only if they are regular files whose real path (symbolic links
    resolved) is inside the file's folder; ``allow_outside`` lets links lead elsewhere.
    """
    path = Path(path)
    doc = GltfDocument(path, limits, allow_outside)
    parent = _parents(doc)
    notes: list[str] = []
    repairs: list[str] = []
    order = _node_order(doc, parent)
    ours = {g_i: k for k, g_i in enumerate(order)}
    skeleton = _skeleton(doc, order, ours, parent)
    _check_rest_world(doc, skeleton, order)
    skins = _skins(doc, skeleton, ours, repairs)
    scene = _look(doc)
    scene.nodes = _node_props(doc, order, ours, len(scene.cameras))
    meshes, morph_counts = _meshes(doc, ours, skins, len(scene.materials), notes, repairs)
    if not meshes and not skins:
        notes.append("no meshes and no skins: a skeleton or a scene of empty nodes")
    _renormalise_weights(meshes, repairs)

    animations = [_animation(doc, ai, ours, morph_counts, notes)
                  for ai in range(len(doc.array("animations")))]
    rig = Rig(path.stem, skeleton, skins, meshes, animations, notes, scene=scene,
              repairs=repairs)
    _keep_extensions(rig)
    return rig


def _parents(doc: GltfDocument) -> list[int]:
    """The parent of every glTF node (-1 for a root), from the nodes' ``children``: each
    child named once, the hierarchy without a cycle."""
    nodes = doc.array("nodes")
    n_nodes = len(nodes)
    doc.charge("nodes", n_nodes, "/nodes")
    parent = [-1] * n_nodes
    for i in range(n_nodes):
        doc.at(f"/nodes/{i}")
        for k, c in enumerate(doc.get(f"/nodes/{i}", "children", list)):
            doc.check_index(f"/nodes/{i}/children/{k}", c, n_nodes, "nodes")
            if parent[c] >= 0:
                raise doc.fail(f"/nodes/{c}", "has more than one parent")
            parent[c] = i
    _check_acyclic(doc, parent)
    return parent


def _skeleton(doc: GltfDocument, order: list[int], ours: dict[int, int],
              parent: list[int]) -> Skeleton:
    """Every node as a :class:`Skeleton` node, in ``order`` (``ours`` maps a glTF node to its
    place there): its name and rest transform."""
    nodes = doc.array("nodes")
    trs = [_local_trs(doc, n) for n in order]
    names = [str(nodes[n]["name"]) if isinstance(nodes[n].get("name"), str) else ""
             for n in order]
    return Skeleton(
        names=names,
        parents=[ours[parent[n]] if parent[n] >= 0 else -1 for n in order],
        translations=[t for t, _, _ in trs],
        rotations=[r for _, r, _ in trs],
        scales=[s for _, _, s in trs],
    )


def _node_props(doc: GltfDocument, order: list[int], ours: dict[int, int],
                cameras: int) -> dict[int, dict]:
    """What the output carries of each node beyond its transform (its camera, checked to be
    one of the ``cameras``, extras, extensions, morph weights), by our node index."""
    nodes = doc.array("nodes")
    props = {ours[n]: {k: nodes[n][k] for k in _NODE_PASS if k in nodes[n]}
             for n in range(len(nodes)) if any(k in nodes[n] for k in _NODE_PASS)}
    for n, kept in props.items():
        if "camera" in kept:
            doc.check_index(f"/nodes/{order[n]}/camera", kept["camera"], cameras, "cameras")
    return props


def _meshes(doc: GltfDocument, ours: dict[int, int], skins: list[Skin], materials: int,
            notes: list[str], repairs: list[str]) -> tuple[list[Mesh], dict[int, int]]:
    """Every primitive of every mesh a node places, as a :class:`Mesh` on that node (skinned by
    the node's skin, if any), in node order; and the number of morph targets of each node
    (by our index) whose mesh has them."""
    nodes = doc.array("nodes")
    meshes: list[Mesh] = []
    morph_counts: dict[int, int] = {}
    decoded = _PrimitiveCache(doc, notes, repairs)
    for i in range(len(nodes)):
        node = nodes[i]
        if "mesh" not in node:
            if "skin" in node:
                doc.index(f"/nodes/{i}", "skin", "skins")
                notes.append(f"/nodes/{i}: has a skin but no mesh; the skin is kept")
            continue
        mi = doc.index(f"/nodes/{i}", "mesh", "meshes")
        si = doc.index(f"/nodes/{i}", "skin", "skins", required=False)
        mp = f"/meshes/{mi}"
        prims = doc.get(mp, "primitives", list)
        if not prims:
            raise doc.fail(f"{mp}/primitives", "is empty")
        weights = _default_weights(doc, i, mi)
        base = str(doc.at(mp).get("name") or node.get("name") or f"mesh_{mi}")
        joint_count = None if si is None else skins[si].joints.shape[0]
        for pi in range(len(prims)):
            pp = f"{mp}/primitives/{pi}"
            m = decoded(pp, base if len(prims) == 1 else f"{base}_{pi}", joint_count)
            if m is None:
                continue
            m.skin, m.node, m.group = si, ours[i], mi
            if m.material is not None:
                doc.check_index(f"{pp}/material", m.material, materials, "materials")
            if m.targets:
                m.morph_weights = _fit_weights(weights, len(m.targets))
                morph_counts[ours[i]] = max(morph_counts.get(ours[i], 0), len(m.targets))
            meshes.append(m)
    return meshes, morph_counts


def extension_kept(name: str, kind: str) -> bool:
    """Whether an extension object ``name`` on an object of ``kind`` (``root``, ``scene``,
    ``node``, ``material``, ``textureInfo``, ``texture``, ``primitive``, ...) is carried over:
    an extension of the look or metadata this tool keeps, at a place glTF allows it."""
    if name not in KEPT_EXTENSIONS and not name.startswith(KEPT_PREFIXES):
        return False
    places = KNOWN_PLACES.get(name)
    if places is None and name.startswith("KHR_materials_"):
        places = {"material"}
    return places is None or kind in places


def _kept_json(value: Any, kind: str, dropped: dict[str, set[str]]) -> Any:
    """``value`` (a glTF object of ``kind``) with only the extension objects that
    :func:`extension_kept` keeps, at every depth (``extras`` untouched); what is left out is
    added to ``dropped`` (extension name -> kinds of object it stood on)."""
    if isinstance(value, list):
        return [_kept_json(v, "other", dropped) for v in value]
    if not isinstance(value, dict):
        return value
    out = {}
    for key, v in value.items():
        if key == "extras":
            out[key] = v
        elif key == "extensions" and isinstance(v, dict):
            ext = {}
            for name, obj in v.items():
                if extension_kept(name, kind):
                    ext[name] = _kept_json(obj, "other", dropped)
                else:
                    dropped.setdefault(name, set()).add(kind)
            if ext:
                out[key] = ext
        else:
            inner = "textureInfo" if key.endswith("Texture") and isinstance(v, dict) else "other"
            out[key] = _kept_json(v, inner, dropped)
    return out


def _keep_extensions(rig: Rig) -> None:
    """Leave out of ``rig`` the extension objects the output would not declare (an extension
    it does not carry over, such as the draft ``KHR_lights`` of 3ds Max exports, or one at a
    place glTF does not allow): written undeclared, each is a validator error
    (UNDECLARED_EXTENSION). One note per extension says what was dropped and where."""
    sc = rig.scene
    dropped: dict[str, set[str]] = {}
    root = sc.extras.get("root_extensions")
    scene_extras = {k: v for k, v in sc.extras.items() if k != "root_extensions"}
    sc.extras = _kept_json(scene_extras, "scene", dropped)
    if root:
        kept_root = _kept_json({"extensions": root}, "root", dropped).get("extensions")
        if kept_root:
            sc.extras["root_extensions"] = kept_root
    sc.nodes = {j: _kept_json(props, "node", dropped) for j, props in sc.nodes.items()}
    for key, kind in (("materials", "material"), ("textures", "texture"),
                      ("samplers", "sampler"), ("cameras", "camera")):
        setattr(sc, key, [_kept_json(o, kind, dropped) for o in getattr(sc, key)])
    for items, kind in ((sc.images, "image"), (sc.meshes, "mesh"), (rig.meshes, "primitive"),
                        (rig.skins, "skin"), (rig.animations, "animation")):
        for item in items:
            item.extras = _kept_json(item.extras, kind, dropped)
    for name in sorted(dropped):
        where = ", ".join(sorted(k if k != "other" else "nested objects" for k in dropped[name]))
        rig.notes.append(f"extension {name} is not carried over: its objects on the {where} "
                         "are left out")


class _PrimitiveCache:
    """Decodes each primitive once, however many nodes place its mesh (or however often a
    mesh lists it, under whatever name): every further instance is a shallow copy sharing the
    arrays, renamed, charged to the limits again (it is written again) and given the notes and
    repairs again."""

    def __init__(self, doc: GltfDocument, notes: list[str], repairs: list[str]) -> None:
        self.doc, self.notes, self.repairs = doc, notes, repairs
        self.seen: dict[tuple, tuple[str, Mesh | None, dict[str, int], list[str], list[str]]] = {}

    def __call__(self, pp: str, name: str, joint_count: int | None) -> Mesh | None:
        doc = self.doc
        prim = doc.at(pp)
        # The material is the instance's own; everything else makes the arrays.
        key = (json.dumps({k: v for k, v in prim.items() if k != "material"}, sort_keys=True,
                          default=str), joint_count)
        if key in self.seen:
            first, mesh, cost, notes, repairs = self.seen[key]
            for kind, amount in cost.items():
                doc.charge(kind, amount, pp)
            self.notes.extend(n.replace(first, pp) for n in notes)
            self.repairs.extend(n.replace(first, pp) for n in repairs)
            if mesh is None:
                return None
            again = copy.copy(mesh)
            again.name, again.material = name, primitive_material(doc, pp, prim)
            return again
        before = dict(doc.budget.used)
        n_notes, n_repairs = len(self.notes), len(self.repairs)
        mesh = read_primitive(doc, pp, name, joint_count, self.notes, self.repairs)
        cost = {k: v - before[k] for k, v in doc.budget.used.items() if v != before[k]}
        self.seen[key] = (pp, mesh, cost, self.notes[n_notes:], self.repairs[n_repairs:])
        return copy.copy(mesh)


def _check_rest_world(doc: GltfDocument, skeleton: Skeleton, order: list[int]) -> None:
    """Refuse a hierarchy whose rest-pose world transforms compose beyond ±1e12 (each local
    transform is within it, but a chain of large scales multiplies)."""
    if not order:
        return
    with np.errstate(all="ignore"):
        k = first_beyond(rest_world(skeleton))
    if k is not None:
        raise doc.fail(f"/nodes/{order[k]}", "its transform and its ancestors' compose to a "
                       f"world transform beyond ±{MAX_MAGNITUDE:g}")


def _repaired_binds(doc: GltfDocument, world: np.ndarray, where: str) -> np.ndarray:
    """Inverse bind matrices recomputed from rest world transforms (J, 4, 4), refused when a
    world transform is singular (a zero scale) or its inverse goes beyond ±1e12."""
    size = np.maximum(1.0, np.abs(world[:, :3, :3]).max(axis=(1, 2)))
    with np.errstate(all="ignore"):
        singular = np.abs(np.linalg.det(world[:, :3, :3])) <= 1e-12 * size**3
        if not np.any(singular):
            ibm = transforms.invert(world)
            if np.all(np.abs(ibm) <= MAX_MAGNITUDE):
                return ibm
    raise doc.fail(where, "broke glTF's rule and cannot be recomputed from the rest pose: a "
                   f"joint's rest transform is singular or its inverse is beyond "
                   f"±{MAX_MAGNITUDE:g}")


def _default_weights(doc: GltfDocument, node: int, mesh: int) -> list[float] | None:
    for pointer, obj in ((f"/nodes/{node}", doc.at(f"/nodes/{node}")),
                         (f"/meshes/{mesh}", doc.at(f"/meshes/{mesh}"))):
        if "weights" in obj:
            w = obj["weights"]
            if not isinstance(w, list):
                raise doc.fail(f"{pointer}/weights", "expected an array of numbers")
            if not w:  # glTF asks for at least one (and the bound check needs one)
                raise doc.fail(f"{pointer}/weights", "is empty")
            return _numbers(doc, f"{pointer}/weights", w, len(w)).tolist()
    return None


def _fit_weights(weights: list[float] | None, n: int) -> np.ndarray:
    out = np.zeros(n)
    if weights:
        k = min(n, len(weights))
        out[:k] = weights[:k]
    return out


def _skins(doc: GltfDocument, skeleton: Skeleton, ours: dict[int, int],
           repairs: list[str]) -> list[Skin]:

    world = None
    out = []
    bad_total = near_total = 0
    for s in range(len(doc.array("skins"))):
        sp = f"/skins/{s}"
        obj = doc.at(sp)
        joints = _skin_joints(doc, s, len(ours))
        ibm = _inverse_binds(doc, s, len(joints))
        if ibm is None:
            ibm = np.tile(np.eye(4), (len(joints), 1, 1))
        near = near_affine(ibm)
        if np.any(near):
            ibm = with_exact_last_rows(ibm)
            near_total += int(near.sum())
        bad = _invalid_binds(ibm)
        if np.any(bad):
            if world is None:
                world = rest_world(skeleton)
            ibm = ibm.copy()
            ibm[bad] = _repaired_binds(doc, world[[ours[j] for j in np.asarray(joints)[bad]]],
                                       f"{sp}/inverseBindMatrices")
            bad_total += int(bad.sum())
        root = doc.index(sp, "skeleton", "nodes", required=False)
        extras = {k: obj[k] for k in ("extras", "extensions") if k in obj}
        name = obj.get("name") if isinstance(obj.get("name"), str) else None
        out.append(Skin([ours[j] for j in joints], ibm, name=name,
                        root=None if root is None else ours[root], extras=extras))
    if near_total:
        repairs.append(f"{near_total} inverse bind matri{'x' if near_total == 1 else 'ces'} "
                       f"ended in a last row within {NEAR_AFFINE:g} of 0 0 0 1 but not exactly "
                       "it (float rounding, such as 0.99999994 for 1) and now end in exactly "
                       "0 0 0 1")
    if bad_total:
        repairs.append(f"{bad_total} inverse bind matri{'x' if bad_total == 1 else 'ces'} "
                       "broke glTF's rule (last row not 0 0 0 1, or singular) and "
                       f"{'was' if bad_total == 1 else 'were'} recomputed from the rest pose")
    return out


def _renormalise_weights(meshes: list[Mesh], repairs: list[str]) -> None:
    """Scale every skinned vertex's weights to sum 1, as viewers do on loading (three.js's
    ``normalizeSkinWeights``), so that bake, preview and quality show what a viewer shows; one
    repair line counts the vertices that were off by more than the validator allows."""
    off = 0
    parts = 0
    for m in meshes:
        if m.skin is None or m.weights.shape[1] == 0:
            continue
        s = m.weights.sum(axis=1)
        k = int(np.count_nonzero((np.abs(s - 1.0) > 2e-3) & (s > 0.0)))
        if k:
            off += k
            parts += 1
        if np.any(np.abs(s - 1.0) > 1e-7):
            m.weights = m.weights / np.where(s > 0.0, s, 1.0)[:, None]
    if off:
        repairs.append(f"weights of {off:,} vertices in {parts} primitive"
                       f"{'' if parts == 1 else 's'} did not sum to 1 and are renormalised")


_MIME = {b"\x89PNG": "image/png", b"\xff\xd8\xff": "image/jpeg", b"RIFF": "image/webp",
         b"\xabKTX": "image/ktx2"}


def _sniff_mime(data: bytes) -> str | None:
    for magic, mime in _MIME.items():
        if data.startswith(magic):
            return mime
    return None


def _look(doc: GltfDocument) -> Scene:
    """Materials, textures, samplers, images and cameras, checked where they point."""
    scene = Scene()
    materials = doc.array("materials")
    textures = doc.array("textures")
    samplers = doc.array("samplers")
    images = doc.array("images")
    for key, items in (("materials", materials), ("textures", textures),
                       ("samplers", samplers), ("cameras", doc.array("cameras"))):
        for k in range(len(items)):
            doc.at(f"/{key}/{k}")
        setattr(scene, key, copy.deepcopy(items))
    for k, t in enumerate(textures):
        for key, n, what in (("source", len(images), "images"),
                             ("sampler", len(samplers), "samplers")):
            if key in t:
                doc.check_index(f"/textures/{k}/{key}", t[key], n, what)
        for name, ext in doc.get(f"/textures/{k}", "extensions", dict).items():
            if isinstance(ext, dict) and "source" in ext:
                doc.check_index(f"/textures/{k}/extensions/{name}/source", ext["source"],
                                len(images), "images")
    for k, m in enumerate(materials):
        _check_texture_refs(doc, f"/materials/{k}", m, len(textures))
    scene.images = [_image(doc, k) for k in range(len(images))]
    scene.meshes = []
    for mi, mesh in enumerate(doc.array("meshes")):
        doc.at(f"/meshes/{mi}")
        extras = {k: copy.deepcopy(mesh[k]) for k in ("extras", "extensions") if k in mesh}
        w = mesh.get("weights")
        scene.meshes.append(MeshInfo(mesh.get("name") if isinstance(mesh.get("name"), str)
                                     else None,
                                     list(w) if isinstance(w, list) else None, extras))
    scenes = doc.array("scenes")
    si = doc.js.get("scene", 0 if scenes else None)
    if si is not None:
        si = doc.check_index("/scene", si, len(scenes), "scenes")
        sc = doc.at(f"/scenes/{si}")
        scene.name = sc.get("name") if isinstance(sc.get("name"), str) else None
        scene.extras = {k: copy.deepcopy(sc[k]) for k in ("extras", "extensions") if k in sc}
    root_ext = doc.js.get("extensions")
    if isinstance(root_ext, dict):
        # Filtered with every other extension object (_keep_extensions).
        scene.extras["root_extensions"] = copy.deepcopy(root_ext)
    for key in ("extensionsUsed", "extensionsRequired"):
        kept = [n for n in doc.array(key) if isinstance(n, str)
                and (n in KEPT_EXTENSIONS or n.startswith(KEPT_PREFIXES))]
        setattr(scene, "extensions_used" if key == "extensionsUsed" else
                "extensions_required", kept)
    return scene


def _check_texture_refs(doc: GltfDocument, pointer: str, obj: Any, n: int) -> None:
    """Every ``{"index": i, ...}`` texture reference below ``obj`` names a texture."""
    if isinstance(obj, dict):
        for key, value in obj.items():
            where = f"{pointer}/{key}"
            if key.endswith("Texture") and isinstance(value, dict):
                doc.check_index(f"{where}/index", value.get("index"), n, "textures")
            _check_texture_refs(doc, where, value, n)
    elif isinstance(obj, list):
        for k, value in enumerate(obj):
            _check_texture_refs(doc, f"{pointer}/{k}", value, n)


def _image(doc: GltfDocument, k: int) -> Image:
    ip = f"/images/{k}"
    img = doc.at(ip)
    mime = img.get("mimeType")
    if mime is not None and not isinstance(mime, str):
        raise doc.fail(f"{ip}/mimeType", "expected a string")
    if "bufferView" in img:
        buf, off, length, _ = doc.view(doc.index(ip, "bufferView", "bufferViews"))
        data = bytes(buf[off: off + length])
    elif isinstance(img.get("uri"), str):
        data, uri_mime = doc.uri_data(ip, img["uri"])
        mime = mime or uri_mime
    else:
        raise doc.fail(ip, "has neither a bufferView nor a uri")
    mime = mime or _sniff_mime(data)
    if not mime:
        raise doc.fail(ip, "has no mimeType and is not a PNG, JPEG, WebP or KTX2 image")
    extras = {key: img[key] for key in ("extras", "extensions") if key in img}
    name = img.get("name") if isinstance(img.get("name"), str) else None
    return Image(data, mime, name, extras)


def _wrong_weights(doc: GltfDocument, spp: str, n: int, keys: int,
                   targets: int) -> Skin2GltfError:
    return doc.fail(f"{spp}/output", f"expected {n} weights for {keys} key times and "
                    f"{targets} morph targets")

def _animation(doc: GltfDocument, ai: int, ours: dict[int, int], morph_counts: dict[int, int],
               notes: list[str]) -> Animation:
    """Animation ``ai``: a :class:`Channel` for each channel that animates a node's transform,
    or the morph weights of a node whose mesh has targets (``morph_counts``, by our node
    index); the channels this tool cannot carry (extensions' targets, weights of a mesh
    without targets) are noted and skipped."""
    ap = f"/animations/{ai}"
    anim = doc.at(ap)
    samplers = doc.get(ap, "samplers", list)
    for s_i in range(len(samplers)):
        doc.at(f"{ap}/samplers/{s_i}")
    channels = []
    animated: dict[tuple[int, str], int] = {}
    for ci in range(len(doc.get(ap, "channels", list))):
        cp = f"{ap}/channels/{ci}"
        target = _channel_target(doc, cp, len(samplers), notes)
        if target is None:
            continue
        node, tpath, s_i = target
        if (node, tpath) in animated:
            raise doc.fail(f"{cp}/target", f"{tpath} of node {node} is already animated by "
                           f"channel {animated[node, tpath]}")
        animated[node, tpath] = ci
        if tpath == "weights" and ours[node] not in morph_counts:
            notes.append(f"{cp}: animates the morph weights of node {node}, whose mesh has "
                         "no morph targets; skipped")
            continue
        spp = f"{ap}/samplers/{s_i}"
        interp = doc.get(spp, "interpolation", str, "LINEAR")
        if interp not in INTERPOLATIONS:
            raise doc.fail(f"{spp}/interpolation", f"{interp!r} is not one of "
                           f"{', '.join(INTERPOLATIONS)}")
        times, values = _keys(doc, spp, tpath, interp, morph_counts.get(ours[node], 0))
        try:
            channels.append(Channel(ours[node], tpath, times, values, interp))
        except Skin2GltfError as e:
            raise e.within(doc.place(spp)) from None
    extras = {k: anim[k] for k in ("extras", "extensions") if k in anim}
    name = anim.get("name") if isinstance(anim.get("name"), str) else None
    return Animation(name, channels, extras)


def _channel_target(doc: GltfDocument, cp: str, samplers: int,
                    notes: list[str]) -> tuple[int, str, int] | None:
    """The glTF node, the path and the sampler index of the channel at ``cp``; None for a
    target of an extension's (``KHR_animation_pointer``), which is noted."""
    ch = doc.at(cp)
    tp = f"{cp}/target"
    target = doc.get(cp, "target", dict)
    tpath = target.get("path")
    if not isinstance(tpath, str) or tpath not in (*PATH_WIDTH, "weights", "pointer"):
        raise doc.fail(f"{tp}/path", f"{tpath!r} is not an animation path")
    # Without a node the target is an extension's (KHR_animation_pointer).
    node = doc.index(tp, "node", "nodes", required=False)
    s_i = doc.check_index(f"{cp}/sampler", ch.get("sampler"), samplers, "sampler")
    if node is None or tpath == "pointer":
        notes.append(f"{cp}: targets {tpath} through an extension; skipped")
        return None
    return node, tpath, s_i


def _keys(doc: GltfDocument, spp: str, tpath: str, interp: str,
          targets: int) -> tuple[np.ndarray, np.ndarray]:
    """The key times (K,) and values of the sampler at ``spp`` for a channel of ``tpath``:
    (K', 3 or 4) vectors, or (K', ``targets``) morph weights, where K' is K, or 3 K for
    CUBICSPLINE (in-tangent, value, out-tangent; weights then (K, 3, targets))."""
    in_i = doc.index(spp, "input", "accessors")
    n_keys = doc.at(f"/accessors/{in_i}").get("count")
    if is_int(n_keys):
        doc.charge("keys", n_keys, f"{spp}/input")
    times = doc.accessor(in_i, f"{spp}/input", ("SCALAR",), FLOAT_ONLY).reshape(-1)
    per_key = 3 if interp == "CUBICSPLINE" else 1
    out_i = doc.index(spp, "output", "accessors")
    # The output's count is checked before it is decoded: it is known from the key times,
    # and a wrong one (a buffer-less accessor of millions of values) is not allocated.
    n_out = doc.at(f"/accessors/{out_i}").get("count")
    if tpath == "weights":
        n_t = targets
        if is_int(n_out) and n_out != per_key * times.size * n_t:
            raise _wrong_weights(doc, spp, per_key * times.size * n_t, times.size, n_t)
        values = doc.accessor(out_i, f"{spp}/output", ("SCALAR",),
                              FLOAT_ONLY | ANY_NORM).reshape(-1)
        if values.size != per_key * times.size * n_t:
            raise _wrong_weights(doc, spp, per_key * times.size * n_t, times.size, n_t)
        return times, values.reshape((times.size, 3, n_t) if per_key == 3
                                     else (times.size, n_t))
    width = PATH_WIDTH[tpath]
    vec = "VEC4" if width == 4 else "VEC3"
    formats = FLOAT_ONLY | ANY_NORM if tpath == "rotation" else FLOAT_ONLY
    wrong = doc.fail(f"{spp}/output", f"expected {per_key * times.size} {vec} values "
                     f"for {times.size} key times")
    if is_int(n_out) and n_out != per_key * times.size:
        raise wrong
    values = doc.accessor(out_i, f"{spp}/output", (vec,), formats)
    if values.shape[0] != per_key * times.size:
        raise wrong
    return times, values
