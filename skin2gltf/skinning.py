"""Evaluating a rig: keyframe sampling, forward kinematics, bind inverses and skinning.

Pure numpy, no I/O. Matrices act on column vectors; quaternions are xyzw; float64.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import quat, transforms
from .dtypes import F64
from .errors import Skin2GltfError
from .geometry import vertex_normals
from .limits import MAX_MAGNITUDE, first_beyond
from .rig import PATH_WIDTH, Animation, Channel, Mesh, Rig, Skeleton, Skin, levels


def forward_kinematics(parents: ArrayLike, local: ArrayLike) -> F64:
    """Global frames ``G_j = G_parent(j) L_j`` of a whole skeleton.

    Parameters
    ----------
    parents : (N,) int, -1 for roots, parents before children.
    local : (..., N, 4, 4) ``parent_from_joint`` matrices.

    Returns
    -------
    (..., N, 4, 4) ``world_from_joint`` matrices.
    """
    parents = np.asarray(parents, dtype=np.int64)
    local = np.asarray(local, dtype=np.float64)
    world = np.empty_like(local)
    # One product per depth, over all the nodes at that depth: linear in the nodes, and as
    # many numpy calls as the tree is deep (not one per node). A depth holding one node (a
    # chain) is indexed plainly, which is cheaper than gathering.
    par = parents.tolist()
    for level in levels(parents):
        if level.size == 1:
            j = int(level[0])
            p = par[j]
            world[..., j, :, :] = local[..., j, :, :] if p < 0 else (
                world[..., p, :, :] @ local[..., j, :, :])
            continue
        p = parents[level]
        if p[0] < 0:  # depth 0: the roots
            world[..., level, :, :] = local[..., level, :, :]
        else:
            world[..., level, :, :] = world[..., p, :, :] @ local[..., level, :, :]
    return world


def forward_kinematics_rigid(
    parents: ArrayLike, q_local: ArrayLike, t_local: ArrayLike
) -> tuple[F64, F64]:
    """Forward kinematics on rigid frames: ``q_j = q_p q_j``, ``t_j = q_p t_j + t_p``.

    ``q_local`` (..., N, 4) xyzw and ``t_local`` (..., N, 3); returns world ``(q, t)``.
    """
    q = np.array(q_local, dtype=np.float64)
    t = np.array(t_local, dtype=np.float64)
    parents = np.asarray(parents, dtype=np.int64)
    for level in levels(parents)[1:]:  # by depth, as forward_kinematics; roots stay as they are
        p = parents[level]
        if level.size == 1:
            level, p = int(level[0]), int(p[0])
        q[..., level, :], t[..., level, :] = transforms.compose_rigid(
            q[..., p, :], t[..., p, :], q[..., level, :], t[..., level, :]
        )
    return q, t


def rest_world(skeleton: Skeleton) -> F64:
    """(N, 4, 4) world frames of the skeleton at rest."""
    local = transforms.matrix_from_trs(skeleton.translations, skeleton.rotations, skeleton.scales)
    return forward_kinematics(skeleton.parents, local)


def bind_inverses(skeleton: Skeleton) -> F64:
    """Inverse bind matrices ``B_j^-1`` (N, 4, 4) of every node at rest."""
    return transforms.invert(rest_world(skeleton))


def _segment(times: F64, t: F64) -> tuple[NDArray[np.int64], F64]:
    """Key index ``i`` with ``times[i] <= t < times[i+1]`` (clamped) and fraction in [0, 1]."""
    k = times.shape[0]
    if k == 1:
        return np.zeros(t.shape, dtype=np.int64), np.zeros(t.shape)
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, k - 2)
    dt = times[i + 1] - times[i]
    # Key times that break glTF's rule (equal, decreasing) are read so that inspect can list
    # them; a zero-length segment then gives fraction 0 rather than 0/0.
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.clip(np.where(dt > 0.0, (t - times[i]) / dt, 0.0), 0.0, 1.0)
    return i, u


def sample_channel(channel: Channel, t: ArrayLike) -> F64:
    """Values of one channel at times ``t`` (F,): (F, C).

    Before the first key the first value holds, after the last key the last (glTF clamps).
    LINEAR rotations use shortest-path slerp; CUBICSPLINE follows the glTF Hermite formula with
    tangents scaled by the key interval, and its rotations are normalised.
    """
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    times = channel.times
    i, u = _segment(times, t)
    v = channel.values
    if channel.interpolation == "STEP":
        out = v[np.where(t >= times[-1], times.shape[0] - 1, i)]
        return out
    if times.shape[0] == 1:
        return np.repeat((v[:, 1] if channel.interpolation == "CUBICSPLINE" else v), t.size, 0)
    if channel.interpolation == "CUBICSPLINE":
        dt = (times[i + 1] - times[i])[:, None]
        uu = u[:, None]
        u2, u3 = uu * uu, uu * uu * uu
        p0, m0 = v[i, 1], v[i, 2] * dt
        p1, m1 = v[i + 1, 1], v[i + 1, 0] * dt
        out = (
            (2 * u3 - 3 * u2 + 1) * p0
            + (u3 - 2 * u2 + uu) * m0
            + (-2 * u3 + 3 * u2) * p1
            + (u3 - u2) * m1
        )
        if channel.path == "rotation":
            out = quat.normalize(out)
        return out
    if channel.path == "rotation":
        return quat.slerp(v[i], v[i + 1], u)
    return v[i] + u[:, None] * (v[i + 1] - v[i])


def sample_local(
    skeleton: Skeleton, animation: Animation | None, t: ArrayLike
) -> tuple[F64, F64, F64]:
    """Local translations (F, N, 3), xyzw rotations (F, N, 4) and scales (F, N, 3) at times t.

    Nodes a clip does not animate keep their rest transform.
    """
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    f = t.shape[0]
    tr = np.repeat(skeleton.translations[None], f, axis=0)
    rot = np.repeat(skeleton.rotations[None], f, axis=0)
    sc = np.repeat(skeleton.scales[None], f, axis=0)
    target = {"translation": tr, "rotation": rot, "scale": sc}
    if animation is not None:
        for c in animation.channels:
            if c.path in PATH_WIDTH:
                target[c.path][:, c.node] = sample_channel(c, t)
    return tr, rot, sc


def morph_weights(rig: Rig, animation: Animation | None, t: ArrayLike) -> list[F64 | None]:
    """Morph weights (F, T) of every mesh at times ``t`` (F,), None for a mesh without targets.

    A ``weights`` channel on the mesh's node drives it; otherwise the mesh's rest weights
    hold. A channel with fewer or more weights than the mesh has targets is cut or padded
    with zeros, as viewers do.
    """
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    driven: dict[int, F64] = {}
    if animation is not None:
        for c in animation.channels:
            if c.path == "weights":
                driven[c.node] = sample_channel(c, t)
    out: list[F64 | None] = []
    for m in rig.meshes:
        n = len(m.targets)
        if n == 0:
            out.append(None)
            continue
        w = driven.get(m.node) if m.node is not None else None
        if w is None:
            out.append(np.repeat(m.morph_weights[None], t.shape[0], axis=0))
            continue
        fitted = np.zeros((t.shape[0], n))
        k = min(n, w.shape[1])
        fitted[:, :k] = w[:, :k]
        out.append(fitted)
    return out


def morphed(mesh: Mesh, weights: F64 | None) -> tuple[F64, F64 | None]:
    """Positions and normals (F, V, 3) of ``mesh`` with morph ``weights`` (F, T) applied.

    Normals get the weighted NORMAL deltas and are renormalised (None if the mesh has none).
    """
    w = np.zeros((1, 0)) if weights is None else np.asarray(weights, dtype=np.float64)
    p = mesh.positions[None] + _blend_targets(mesh, w, "POSITION")
    n = None
    if mesh.normals is not None:
        n = mesh.normals[None] + _blend_targets(mesh, w, "NORMAL")
        length = np.linalg.norm(n, axis=-1, keepdims=True)
        n = n / np.where(length > 0.0, length, 1.0)
    return p, n


def _blend_targets(mesh: Mesh, w: F64, key: str) -> F64:
    deltas = [(k, tg[key]) for k, tg in enumerate(mesh.targets) if key in tg]
    if not deltas or w.shape[1] == 0:
        return np.zeros((max(w.shape[0], 1), 1, 1))
    idx = [k for k, _ in deltas]
    return np.einsum("ft,tvc->fvc", w[:, idx], np.stack([d for _, d in deltas]))


def world_matrices(skeleton: Skeleton, animation: Animation | None, t: ArrayLike) -> F64:
    """(F, N, 4, 4) ``world_from_joint`` of every node at times ``t`` (F,).

    Raises ``Skin2GltfError`` when a pose composes a world transform beyond ±1e12 (the
    bound of :mod:`skin2gltf.limits`; every local value is within it, but chains multiply),
    instead of letting the arithmetic overflow.
    """
    tr, rot, sc = sample_local(skeleton, animation, t)
    with np.errstate(over="ignore", invalid="ignore"):
        world = forward_kinematics(skeleton.parents, transforms.matrix_from_trs(tr, rot, sc))
    node = first_beyond(world) if world.size else None
    if node is not None:
        clip = animation.title if animation is not None else "the rest pose"
        named = f" ({skeleton.names[node]!r})" if skeleton.names[node] else ""
        raise Skin2GltfError(f"{clip}: node {node}{named} moves to a world "
                             f"transform beyond ±{MAX_MAGNITUDE:g}")
    return world


def with_normals(rig: Rig) -> Rig:
    """The rig with every mesh's normals: its own, or area-weighted vertex normals of its
    rest triangles where it has none (the one fallback every evaluation uses)."""
    if all(m.normals is not None for m in rig.meshes):
        return rig
    meshes = [m if m.normals is not None else
              replace(m, normals=vertex_normals(m.positions, m.faces)) for m in rig.meshes]
    return replace(rig, meshes=meshes)


def flat_view(rig: Rig) -> Rig:
    """The rig as the evaluators want it: one skin, the palette, deforming every mesh.

    The palette lists every skin's joints in turn, then one slot per node that carries a
    rigid mesh (with an identity inverse bind, so that slot's skinning matrix is the node's
    world frame). Mesh joints are renumbered into the palette and a rigid mesh becomes
    bound to its node's slot with weight 1: ``G_n p`` is exactly what the glTF rule moves it
    by. A rig with one skin and no rigid mesh is returned as it is.
    """
    if len(rig.skins) == 1 and all(m.skin == 0 for m in rig.meshes):
        return rig
    offsets, nodes, binds = [], [], []
    total = 0
    for s in rig.skins:
        offsets.append(total)
        nodes.append(s.joints)
        binds.append(s.inverse_binds)
        total += s.joints.shape[0]
    slot: dict[int, int] = {}
    for m in rig.meshes:
        if m.skin is None and m.node not in slot:
            slot[m.node] = total + len(slot)
    if slot:
        nodes.append(np.array(list(slot), dtype=np.int64))
        binds.append(np.tile(np.eye(4), (len(slot), 1, 1)))
    meshes = []
    for m in rig.meshes:
        v = m.positions.shape[0]
        if m.skin is None:
            j = np.full((v, 1), slot[m.node], dtype=np.int64)
            w = np.ones((v, 1))
        else:
            j = np.where(m.weights != 0.0, m.joints + offsets[m.skin], 0)
            w = m.weights
        meshes.append(replace(m, joints=j, weights=w, skin=0))
    palette = Skin(np.concatenate(nodes) if nodes else np.zeros(0, np.int64),
                   np.concatenate(binds) if binds else np.zeros((0, 4, 4)), name="palette")
    return replace(rig, skins=[palette], meshes=meshes)


def skinning_matrices(rig: Rig, world: ArrayLike) -> F64:
    """Skinning matrices ``S_j = G_j B_j^-1`` (F, J, 4, 4) from node world frames (F, N, 4, 4).

    ``rig`` is a flat view (:func:`flat_view`): one skin whose joints are the palette.
    """
    world = np.asarray(world, dtype=np.float64)
    if len(rig.skins) != 1:
        raise Skin2GltfError("skinning_matrices needs the rig's flat view (one skin)")
    skin = rig.skins[0]
    return world[..., skin.joints, :, :] @ skin.inverse_binds


def linear_blend(
    positions: ArrayLike,
    joints: ArrayLike,
    weights: ArrayLike,
    skin_mats: ArrayLike,
    normals: ArrayLike | None = None,
    budget_bytes: int = 4 * 2**20,
) -> F64 | tuple[F64, F64]:
    """Linear blend skinning ``p(t) = sum_k w_k S_(j_k)(t) p0`` for all vertices and frames.

    Parameters
    ----------
    positions : (V, 3) rest positions.
    joints : (V, K) int skin joint indices; weights : (V, K).
    skin_mats : (F, J, 4, 4) skinning matrices.
    normals : optional (V, 3) rest normals, blended by the same matrices and renormalised.
    budget_bytes : temporary memory per block of vertices; the output itself is extra.
        Blocks that stay in the cache: the monster's 58 frames pose 5 times as fast in 4 MB
        blocks as in 256 MB ones.

    Returns
    -------
    (F, V, 3) float64 positions, or ``(positions, normals)`` when normals are given.

    A block of vertices that few joints move (the usual case: a mesh's neighbouring vertices
    share their joints), posed at three frames or more (:data:`_PRODUCT_MIN_FRAMES`), is one
    matrix product, every frame's matrices of those joints
    ``(3F, 4U)`` times the block's weighted rest positions laid out by joint ``(4U, B)``
    (:func:`_blend_by_product`, 5 times as fast on the monster's 48 framing poses as
    gathering each vertex's matrices); a block that many joints move, or matrices that are
    not finite (whose zero-weighted products would not be zero), gather each vertex's
    matrices and blend them (:func:`_blend_gathered`). Either way a value is the sum of its
    own influences' products (and exact zeros), to float64 rounding; how the matrix library
    orders a product's sums depends on the block's shape, so the last bits may change with
    the frames posed at once.
    """
    p0 = np.asarray(positions, dtype=np.float64)
    idx = np.asarray(joints, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    s = np.asarray(skin_mats, dtype=np.float64)[:, :, :3, :]  # (F, J, 3, 4)
    n0 = None if normals is None else np.asarray(normals, dtype=np.float64)
    f, v = s.shape[0], p0.shape[0]
    k = idx.shape[1]
    out = np.empty((f, v, 3))
    nout = None if n0 is None else np.empty((f, v, 3))
    most = _PRODUCT_JOINTS_PER_INFLUENCE * max(k, 1)  # joints a product block may have
    # The product's block within the budget: its (3F, B) result and the (U, 4, B) rest points
    # laid out by joint, a vertex at a time, and the block's (F, 3, U, 4) matrices once (the
    # normals' likewise); the gather's: its (F, B, K + 2, 3, 4) matrices.
    u_most = min(s.shape[1], most)
    twice = 1 if n0 is None else 2
    room = max(int(budget_bytes) // 2, int(budget_bytes) - f * u_most * 96 * twice)
    block = max(1, room // max(1, (f * 24 + u_most * 32) * twice))
    gathered = max(1, int(budget_bytes) // max(1, f * (k + 2) * 96))
    product = f >= _PRODUCT_MIN_FRAMES
    for a in range(0, v, block):
        b = min(a + block, v)
        used = np.unique(idx[a:b]) if product else None
        mats = s[:, used] if used is not None and used.size <= most else None
        if mats is not None and np.isfinite(mats).all():
            _blend_by_product(np.ascontiguousarray(mats.transpose(0, 2, 1, 3)), used,
                              p0[a:b], idx[a:b], w[a:b], out[:, a:b],
                              None if n0 is None else (n0[a:b], nout[:, a:b]))
        else:
            for c in range(a, b, gathered):
                d = min(c + gathered, b)
                _blend_gathered(s, p0[c:d], idx[c:d], w[c:d], out[:, c:d],
                                None if n0 is None else (n0[c:d], nout[:, c:d]))
        if nout is not None:
            part = nout[:, a:b]
            norm = np.linalg.norm(part, axis=-1, keepdims=True)
            np.divide(part, np.where(norm == 0.0, 1.0, norm), out=part)
    return out if n0 is None else (out, nout)


#: A block of vertices is blended by one product (:func:`_blend_by_product`) while the joints
#: that move it number at most this many times the influences a vertex has: the product does
#: ``12 U`` multiply-adds a vertex and frame against the gather's ``12 K``, at about a
#: fourteenth of the cost each (measured on the monster: 2.4 ns against 34 ns), so this keeps
#: a margin of about two.
_PRODUCT_JOINTS_PER_INFLUENCE = 8
#: Fewer frames than this are gathered: laying a block's rest points out by joint costs the
#: same for one frame as for many (20k vertices, 60 joints, with normals: 9 ms against 5 for
#: one frame, even at two, 15 against 22 at four).
_PRODUCT_MIN_FRAMES = 3


def _blend_by_product(mats: F64, used: NDArray, p0: F64, idx: NDArray, w: F64, out: F64,
                      normals: tuple[F64, F64] | None) -> None:
    """:func:`linear_blend` of one block of B vertices into ``out`` (F, B, 3) (and the
    unnormalised normals into ``normals[1]``): ``used`` the sorted joints the block's
    influences name, ``mats`` (F, 3, U, 4) their matrices' rows."""
    f, nb, u = mats.shape[0], p0.shape[0], used.size
    slot = np.searchsorted(used, idx)  # each influence's joint among those used
    at = (slot * nb + np.arange(nb)[:, None]).reshape(-1)  # its place in a (U, B) plane
    flat_w = w.reshape(-1)

    def laid_out(values: F64 | None, width: int) -> F64:  # (U, width, B): sum of w * value
        planes = np.empty((u, width, nb))
        for c in range(width):
            term = flat_w if values is None or c == 3 else (w * values[:, c:c + 1]).reshape(-1)
            planes[:, c] = np.bincount(at, term, minlength=u * nb).reshape(u, nb)
        return planes

    moved = mats.reshape(f * 3, u * 4) @ laid_out(p0, 4).reshape(u * 4, nb)
    out[...] = moved.reshape(f, 3, nb).transpose(0, 2, 1)
    if normals is not None:
        n0, nout = normals
        turned = mats[..., :3].reshape(f * 3, u * 3) @ laid_out(n0, 3).reshape(u * 3, nb)
        nout[...] = turned.reshape(f, 3, nb).transpose(0, 2, 1)


def _blend_gathered(s: F64, p0: F64, idx: NDArray, w: F64, out: F64,
                    normals: tuple[F64, F64] | None) -> None:
    """:func:`linear_blend` of one block into ``out`` by gathering each vertex's matrices
    from ``s`` (F, J, 3, 4) and blending them (one 3x4 per vertex and frame, applied once)."""
    blended = np.einsum("vk,fvkij->fvij", w, s[:, idx])
    out[...] = np.einsum("fvij,vj->fvi", blended[..., :3], p0) + blended[..., 3]
    if normals is not None:
        normals[1][...] = np.einsum("fvij,vj->fvi", blended[..., :3], normals[0])


def limit_influences(joints: ArrayLike, weights: ArrayLike, count: int) -> tuple[NDArray, F64]:
    """Keep each vertex's ``count`` heaviest influences, renormalised to sum 1.

    Parameters
    ----------
    joints : (V, K) int; weights : (V, K).
    count : influences to keep.

    Returns
    -------
    joints (V, count) int64 and weights (V, count) float64, heaviest first; slots beyond a
    vertex's influences hold joint 0 with weight 0. Ties keep the lower joint index first.
    """
    j = np.asarray(joints, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    v, k = w.shape
    if k < count:
        j = np.concatenate([j, np.zeros((v, count - k), dtype=np.int64)], axis=1)
        w = np.concatenate([w, np.zeros((v, count - k))], axis=1)
    order = np.lexsort((j, -w), axis=1)[:, :count] if v else np.zeros((0, count), np.int64)
    j = np.take_along_axis(j, order, axis=1)
    w = np.take_along_axis(w, order, axis=1)
    total = w.sum(axis=1, keepdims=True)
    w = w / np.where(total == 0.0, 1.0, total)
    j = np.where(w > 0.0, j, 0)
    return j, w


def with_max_influences(rig: Rig, count: int) -> Rig:
    """The rig with each vertex limited to its ``count`` heaviest joints, renormalised.

    This is what a viewer sees of a glTF written with ``--max-influences count``.
    """
    meshes = []
    for m in rig.meshes:
        if m.skin is None:
            meshes.append(m)
            continue
        j, w = limit_influences(m.joints, m.weights, count)
        meshes.append(replace(m, joints=j, weights=w))
    return replace(rig, meshes=meshes)


def weight_colors(joints: ArrayLike, weights: ArrayLike) -> F64:
    """Per-vertex colours (V, 3) in [0, 1] that show the weights: the course's equation 17.

    A vertex with at least two joints of nonzero weight: red is the weight of the lower joint
    index, green the weight of the higher one, blue 0. With more than two, the two heaviest
    are taken (ties: the lower joint index) and then put in joint-index order; their weights
    are shown as they are, not renormalised, so a vertex with further influences is darker.
    A vertex bound to a single joint is (0, 0, 1); one with no weight at all (0, 0, 0).
    Joint indices are skin joint indices, as in ``joints``.
    """
    j = np.asarray(joints, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    v = w.shape[0]
    if w.ndim != 2 or w.shape[1] < 2:  # pad to two slots (an unused slot has weight 0)
        w = np.column_stack([w.reshape(v, -1), np.zeros((v, 2))])
        j = np.column_stack([j.reshape(v, -1), np.zeros((v, 2), dtype=np.int64)])
    order = np.lexsort((j, -w), axis=1)[:, :2] if v else np.zeros((0, 2), np.int64)
    j2 = np.take_along_axis(j, order, axis=1)
    w2 = np.take_along_axis(w, order, axis=1)
    swap = j2[:, 1] < j2[:, 0]
    low = np.where(swap, w2[:, 1], w2[:, 0])
    high = np.where(swap, w2[:, 0], w2[:, 1])
    count = np.count_nonzero(w > 0.0, axis=1)
    out = np.column_stack([low, high, np.zeros(v)])
    out[count == 1] = (0.0, 0.0, 1.0)
    out[count == 0] = 0.0
    return np.clip(out, 0.0, 1.0)
