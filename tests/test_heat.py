"""Bone heat weights: validity, smoothness and symmetry on the cylinder, fallback, monster."""

import time
from dataclasses import replace

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from skin2gltf import heat, playback, skinning
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.geometry import unique_edges
from skin2gltf.monster import INFLUENCES, monster


@pytest.fixture(scope="module")
def cyl():
    rig = cylinder(radius=0.5, length=4.0, segments=24, rings=17, caps=True)
    return rig, heat.rig_heat_weights(rig)


def joint_weight(mesh, j: int) -> np.ndarray:
    return np.where(mesh.joints == j, mesh.weights, 0.0).sum(axis=1)


def test_rig_bones_follow_the_parent():
    rig = cylinder()
    heads, tails, joint = heat.rig_bones(rig)
    assert np.allclose(heads, [[0, 0, 0], [0, 2, 0]], atol=1e-12)
    assert np.allclose(tails, [[0, 2, 0], [0, 4, 0]], atol=1e-12)
    # Joint 2 is a leaf on the cap's centre: its ray leaves the cylinder at once, no bone.
    assert joint.tolist() == [0, 1]


def test_weights_are_valid(cyl):
    _, hot = cyl
    m = hot.meshes[0]
    assert m.joints.shape == m.weights.shape == (m.positions.shape[0], 4)
    assert np.all(m.weights >= 0.0)
    assert np.allclose(m.weights.sum(axis=1), 1.0, atol=1e-12)
    assert set(np.unique(m.joints[m.weights > 0])) == {0, 1}
    assert np.all(np.diff(m.weights, axis=1) <= 0)  # heaviest first
    assert "bone heat" in hot.notes[-1]


def test_smooth_symmetric_falloff_around_the_joint(cyl):
    rig, hot = cyl
    m = hot.meshes[0]
    p = m.positions
    side = np.abs(np.hypot(p[:, 0], p[:, 2]) - 0.5) < 1e-9
    w1 = joint_weight(m, 1)
    heights = np.unique(np.round(p[side, 1], 9))
    rings = [side & np.isclose(p[:, 1], y) for y in heights]
    # Axis symmetric: one weight per ring.
    for r in rings:
        assert np.ptp(w1[r]) < 1e-9
    prof = np.array([w1[r].mean() for r in rings])
    # Smooth, monotonic falloff from joint 0's end to joint 1's, half-half at the joint,
    # mirror symmetric about it.
    assert np.all(np.diff(prof) > 0)
    assert prof[len(prof) // 2] == pytest.approx(0.5, abs=1e-9)
    assert np.allclose(prof + prof[::-1], 1.0, atol=1e-9)
    assert prof[0] < 0.05 and prof[-1] > 0.95
    # No kink: second differences are small next to the jump across the joint.
    assert np.max(np.abs(np.diff(prof, 2))) < 0.5 * np.max(np.diff(prof))


def test_isolated_pieces_fall_back_to_the_nearest_bone():
    rig = cylinder(rings=9, segments=12)
    m = rig.meshes[0]
    # A closed box floating beside the upper bone, outside the cylinder, and a lone vertex
    # near the lower bone that no triangle uses.
    box = np.array([[x, y, z] for x in (2.0, 2.4) for y in (2.9, 3.3) for z in (-0.2, 0.2)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    v0 = m.positions.shape[0]
    pos = np.vstack([m.positions, box, [[0.0, 0.7, 3.0]]])
    faces = np.vstack([m.faces, tris + v0])
    heads, tails, joint = heat.rig_bones(rig)
    j, w = heat.heat_weights(pos, faces, heads, tails, joint)
    assert np.all(j[v0:v0 + 8, 0] == 1) and np.all(w[v0:v0 + 8, 0] == 1.0)
    assert j[-1, 0] == 0 and w[-1, 0] == 1.0
    # The cylinder itself is unaffected by the extra pieces.
    j_ref, w_ref = heat.heat_weights(m.positions, m.faces, heads, tails, joint)
    for k in (0, 1):
        got = np.where(j[:v0] == k, w[:v0], 0).sum(axis=1)
        assert np.allclose(got, np.where(j_ref == k, w_ref, 0).sum(axis=1), atol=1e-9)


def test_bones_outside_the_surface_carry_no_heat():
    rig = cylinder(rings=9, segments=12)
    m = rig.meshes[0]
    heads, tails, joint = heat.rig_bones(rig)
    # A bone along the outside of the cylinder, closer to the near side than the axis is.
    heads = np.vstack([heads, [[0.7, 0.0, 0.0]]])
    tails = np.vstack([tails, [[0.7, 4.0, 0.0]]])
    joint = np.append(joint, 2)
    j, w = heat.heat_weights(m.positions, m.faces, heads, tails, joint)
    assert not np.any((j == 2) & (w > 0))
    j, w = heat.heat_weights(m.positions, m.faces, heads, tails, joint, visibility=False)
    assert np.any((j == 2) & (w > 0.5))


def test_without_visibility_and_errors():
    rig = cylinder(rings=9, segments=12)
    m = rig.meshes[0]
    heads, tails, joint = heat.rig_bones(rig)
    j, w = heat.heat_weights(m.positions, m.faces, heads, tails, joint, max_influences=2,
                             visibility=False)
    assert j.shape == (m.positions.shape[0], 2) and np.allclose(w.sum(axis=1), 1)
    with pytest.raises(Skin2GltfError, match="max_influences"):
        heat.heat_weights(m.positions, m.faces, heads, tails, joint, max_influences=0)
    with pytest.raises(Skin2GltfError, match="bone"):
        heat.heat_weights(m.positions, m.faces, heads[:0], tails[:0], joint[:0])


def worst_edges(rig) -> tuple[float, float]:
    """(largest, smallest) posed / rest edge length over the walk at 12 fps."""
    anim = rig.animations[0]
    t = playback.sample_times(anim.duration, 12)
    s = skinning.skinning_matrices(rig, skinning.world_matrices(rig.skeleton, anim, t))
    m = rig.meshes[0]
    e = unique_edges(m.faces)
    rest = np.linalg.norm(m.positions[e[:, 1]] - m.positions[e[:, 0]], axis=1)
    p = skinning.linear_blend(m.positions, m.joints, m.weights, s)
    r = np.linalg.norm(p[:, e[:, 1]] - p[:, e[:, 0]], axis=-1) / rest
    return float(r.max()), float(r.min())


def limited(rig, mesh, k: int):
    j, w = skinning.limit_influences(mesh.joints, mesh.weights, k)
    return replace(rig, meshes=[replace(mesh, joints=j, weights=w)])


# The longest edge of the walk (posed over rest length, at 12 fps) with heat weights before
# visibility was a ray test (0483ff6, samples along the segment tested against the nearest
# vertex's normal), by the six and four heaviest influences.
LONGEST_EDGE_BEFORE_RAYS = {INFLUENCES: 1.5736, 4: 1.9020}


def test_monster_heat_weights_stretch_no_worse_than_bundled():
    rig = monster()
    m = rig.meshes[0]
    hot = heat.rig_heat_weights(rig, max_influences=8)
    hm = hot.meshes[0]
    assert np.all(hm.weights >= 0) and np.allclose(hm.weights.sum(axis=1), 1, atol=1e-12)
    # Same influence budget on both sides: the bundled six, and four (glTF's JOINTS_0).
    for k in (INFLUENCES, 4):
        b, h = limited(rig, m, k), limited(rig, hm, k)
        b_max, b_min = worst_edges(b)
        h_max, h_min = worst_edges(h)
        # Worst stretch: the longest edge; and either way, max(longest, 1 / shortest).
        assert h_max <= 1.25 * b_max, (k, h_max, b_max)
        # As smooth as before visibility was cast as rays: within 10 %.
        assert h_max <= 1.10 * LONGEST_EDGE_BEFORE_RAYS[k], (k, h_max)
        assert max(h_max, 1 / h_min) <= 1.25 * max(b_max, 1 / b_min), (k, h_min, b_min)


# --------------------------------------------------------------------------- visibility, checked
# An independent segment test in plain numpy, over every triangle of the vertex's piece: no
# trimesh, no Embree, nothing of heat.py's. A segment crosses a triangle when its ends are on
# opposite sides of the triangle's plane and the line through it passes inside the triangle
# (three signed volumes of one sign); a point is inside a closed piece when a ray from it
# crosses the piece an odd number of times (cast along x after a fixed generic rotation, so
# that it meets no edge of the grid-built monster).

_TURN = np.linalg.qr(np.random.default_rng(7).normal(size=(3, 3)))[0]


def _vol(a, b, c, d):
    return np.einsum("ij,ij->i", b - a, np.cross(c - a, d - a))


def _crosses(o, q, tri, eps):
    """(S,) True where segment o-q (S, 3) crosses a triangle of tri (T, 3, 3) away from its
    ends (a triangle through an end, as those around the starting vertex, does not count)."""
    out = np.zeros(o.shape[0], dtype=bool)
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    for ch in np.array_split(np.arange(o.shape[0]), max(1, o.shape[0] // 256)):
        s_lo = np.minimum(o[ch], q[ch]) - eps
        s_hi = np.maximum(o[ch], q[ch]) + eps
        near = np.ones((ch.size, tri.shape[0]), dtype=bool)
        for k in range(3):
            near &= (hi[None, :, k] >= s_lo[:, k, None]) & (lo[None, :, k] <= s_hi[:, k, None])
        s, t = np.nonzero(near)
        s = ch[s]
        a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n, axis=1)[:, None]
        h_o = np.einsum("ij,ij->i", o[s] - a, n)
        h_q = np.einsum("ij,ij->i", q[s] - a, n)
        e = np.stack([_vol(o[s], q[s], a, b), _vol(o[s], q[s], b, c), _vol(o[s], q[s], c, a)])
        through = np.all(e >= 0, axis=0) | np.all(e <= 0, axis=0)
        hit = through & (h_o * h_q < 0) & (np.abs(h_o) > eps) & (np.abs(h_q) > eps)
        out[s[hit]] = True
    return out


def _inside(x, tri):
    """(P,) True where points (P, 3) are inside the closed triangles tri (T, 3, 3)."""
    x, tri = x @ _TURN, tri @ _TURN
    lo, hi = tri[:, :, 1:].min(axis=1), tri[:, :, 1:].max(axis=1)
    count = np.zeros(x.shape[0], dtype=np.int64)
    for ch in np.array_split(np.arange(x.shape[0]), max(1, x.shape[0] // 256)):
        near = np.ones((ch.size, tri.shape[0]), dtype=bool)
        for k in (0, 1):
            yz = x[ch, k + 1, None]
            near &= (lo[None, :, k] <= yz) & (yz <= hi[None, :, k])
        s, t = np.nonzero(near)
        a, b, c = (tri[t, k, 1:] - x[ch][s, 1:] for k in range(3))
        cross = np.stack([a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
                          b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0],
                          c[:, 0] * a[:, 1] - c[:, 1] * a[:, 0]])
        inside = np.all(cross > 0, axis=0) | np.all(cross < 0, axis=0)
        # Where the ray along +x meets the triangle's plane.
        p0 = tri[t, 0]
        n = np.cross(tri[t, 1] - p0, tri[t, 2] - p0)
        xs = p0[:, 0] - (n[:, 1] * (x[ch][s, 1] - p0[:, 1]) + n[:, 2] * (x[ch][s, 2] - p0[:, 2])) \
            / np.where(n[:, 0] == 0, 1.0, n[:, 0])
        ahead = inside & (n[:, 0] != 0) & (xs > x[ch][s, 0])
        np.add.at(count, ch[s[ahead]], 1)
    return count % 2 == 1


class _Pieces:
    """The monster welded by exact position, with its pieces and outward vertex normals."""

    def __init__(self, positions, faces):
        _, inv = np.unique(positions, axis=0, return_inverse=True)
        self.of = inv.reshape(-1)
        self.p = positions[np.unique(self.of, return_index=True)[1]]
        self.f = self.of[faces]
        v = self.p.shape[0]
        edges = coo_matrix((np.ones(self.f.size), (self.f.ravel(), self.f[:, [1, 2, 0]].ravel())),
                           (v, v))
        self.comp = connected_components(edges, directed=False)[1]
        self.face_comp = self.comp[self.f[:, 0]]
        fn = np.cross(self.p[self.f[:, 1]] - self.p[self.f[:, 0]],
                      self.p[self.f[:, 2]] - self.p[self.f[:, 0]])
        n = np.zeros_like(self.p)
        for k in range(3):
            np.add.at(n, self.f[:, k], fn)
        self.normals = n / np.linalg.norm(n, axis=1)[:, None]
        self.scale = float(np.linalg.norm(np.ptp(self.p, axis=0)))

    def sees(self, v, q, shift=0.0):
        """(S,) True where the segment from welded vertex v (S,), moved ``shift`` inward
        along its normal, to q (S, 3) stays inside the vertex's piece."""
        o = self.p[v] - shift * self.normals[v]
        out = np.zeros(v.size, dtype=bool)
        eps = 1e-9 * self.scale
        for c in np.unique(self.comp[v]):
            sel = np.flatnonzero(self.comp[v] == c)
            tri = self.p[self.f[self.face_comp == c]]
            clear = ~_crosses(o[sel], q[sel], tri, eps)
            out[sel] = clear & (_inside(0.5 * (o[sel] + q[sel]), tri)
                                | (np.linalg.norm(q[sel] - o[sel], axis=1) <= eps))
        return out


def _skeleton_bones(rig):
    """(heads, tails, joint) of the monster: each joint's segment from its parent, moving
    with the parent (every monster node is a skin joint, bound at rest)."""
    world = skinning.rest_world(rig.skeleton)[:, :3, 3]
    kids = np.flatnonzero(rig.skeleton.parents >= 0)
    parents = rig.skeleton.parents[kids]
    return world[parents], world[kids], parents


def _closest(p, a, b):
    t = np.clip(np.sum((p - a) * (b - a), axis=-1) / np.sum((b - a) ** 2, axis=-1), 0.0, 1.0)
    return a + t[..., None] * (b - a)


@pytest.fixture(scope="module")
def monster_sources():
    rig = monster()
    m = rig.meshes[0]
    heads, tails, joint = _skeleton_bones(rig)
    t0 = time.perf_counter()
    bone = heat.visible_bones(m.positions, m.faces, heads, tails)
    return rig, _Pieces(m.positions, m.faces), (heads, tails, joint), bone, \
        time.perf_counter() - t0


def test_monster_heat_comes_from_the_nearest_bone_a_ray_test_confirms(monster_sources):
    """Every vertex takes its heat from a bone it can see, and sees no nearer one (in the
    vertex's own piece; bones whose middle is outside the monster, the root's, not counted).
    Segments passing within 1e-4 of the size of the surface are let through either way."""
    rig, pc, (heads, tails, _), bone, _ = monster_sources
    first = np.unique(pc.of, return_index=True)[1]
    src = bone[first]  # one per welded vertex (the weld is exact: same position, same bone)
    assert np.array_equal(bone, src[pc.of])
    shift = 1e-4 * pc.scale
    mid = 0.5 * (heads + tails)
    inside_bone = np.zeros(heads.shape[0], dtype=bool)
    for c in np.unique(pc.comp):
        inside_bone |= _inside(mid, pc.p[pc.f[pc.face_comp == c]])
    assert 0 < np.count_nonzero(~inside_bone) <= 2  # the root's bone, from the ground
    dist = np.linalg.norm(pc.p[:, None] - _closest(pc.p[:, None], heads, tails), axis=-1)
    dist[:, ~inside_bone] = np.inf

    has = np.flatnonzero(src >= 0)
    q = _closest(pc.p[has], heads[src[has]], tails[src[has]])
    seen = pc.sees(has, q)
    seen[~seen] = pc.sees(has[~seen], q[~seen], shift)
    assert seen.all(), has[~seen]
    # Nearer bones (every bone, for vertices that see none) are hidden.
    d_src = np.where(src >= 0, dist[np.arange(src.size), np.maximum(src, 0)], np.inf)
    v, b = np.nonzero(dist < d_src[:, None] * (1 - 1e-9))
    q = _closest(pc.p[v], heads[b], tails[b])
    hidden = ~pc.sees(v, q)
    hidden[~hidden] = ~pc.sees(v[~hidden], q[~hidden], shift)
    assert hidden.all(), np.column_stack([v, b])[~hidden][:10]
    # The test has teeth: most vertices see a bone, some see none (eyes, teeth, claws) and
    # many a nearer bone is hidden.
    assert 0.6 * src.size < has.size < src.size
    assert v.size > 10 * (src.size - has.size)


def test_monster_leaf_joints_get_a_bone_inside_their_piece(monster_sources):
    """Jaw, tail tip and toes: a bone on from the joint along its parent's direction, no
    longer than the parent's bone, ending where it leaves the piece (midpoint inside)."""
    rig, pc, (heads, tails, _), _, _ = monster_sources
    h, t, j = heat.rig_bones(rig)
    n = heads.shape[0]
    assert np.allclose(h[:n], heads) and np.allclose(t[:n], tails)  # the parent bones first
    names = [rig.skeleton.names[k] for k in j[n:]]
    assert names == ["jaw", "tail_6", *(f"leg_{a}_{b}_toe" for a in ("front", "hind")
                                        for b in ("left", "right"))]
    world = skinning.rest_world(rig.skeleton)[:, :3, 3]
    leaf, par = j[n:], rig.skeleton.parents[j[n:]]
    along = world[leaf] - world[par]
    bone = t[n:] - h[n:]
    assert np.allclose(h[n:], world[leaf])
    assert np.allclose(np.cross(bone, along), 0.0, atol=1e-12)
    assert np.all(np.sum(bone * along, axis=1) > 0)
    length = np.linalg.norm(bone, axis=1)
    assert np.all(length <= np.linalg.norm(along, axis=1) * (1 + 1e-12))
    mid = 0.5 * (h[n:] + t[n:])
    inside = np.zeros(mid.shape[0], dtype=bool)
    for c in np.unique(pc.comp):
        inside |= _inside(mid, pc.p[pc.f[pc.face_comp == c]])
    assert inside.all()
    # The jaw now moves: its joint takes weight (none before, without a bone).
    hot = heat.rig_heat_weights(rig)
    assert np.count_nonzero(joint_weight(hot.meshes[0], j[n]) > 0.5) > 1000


def test_monster_heaviest_joint_has_a_bone_the_vertex_sees(monster_sources):
    """#14's done-when: every vertex that sees some bone has as its heaviest joint one with
    a bone it sees: the segment from the vertex to some point of that bone (its nearest
    point, else one of 17 along it, ends included) passes the independent test above.
    Vertices that see no bone (eyes, teeth, claws) are outside the claim: they move rigidly
    with one joint, the same over their piece."""
    rig, pc, (heads, tails, joint), bone, _ = monster_sources
    h, t, j = heat.rig_bones(rig)
    heads, tails = np.vstack([heads, h[heads.shape[0]:]]), np.vstack([tails, t[tails.shape[0]:]])
    joint = np.concatenate([joint, j[joint.shape[0]:]])  # + the leaf bones (checked above)
    hot = heat.rig_heat_weights(rig, max_influences=8).meshes[0]
    first = np.unique(pc.of, return_index=True)[1]
    jj, ww = hot.joints[first], hot.weights[first]
    src = heat.visible_bones(rig.meshes[0].positions, rig.meshes[0].faces, heads, tails)[first]
    has = np.flatnonzero(src >= 0)
    shift = 1e-4 * pc.scale

    def seen(v, q):
        ok = pc.sees(v, q)
        ok[~ok] = pc.sees(v[~ok], q[~ok], shift)
        return ok

    # (vertex, bone) pairs: each bone of the heaviest joint (of each joint tied exactly).
    top = np.zeros((first.size, rig.skeleton.parents.size), dtype=bool)
    heavy = ww == ww[:, :1]
    rows = np.nonzero(heavy)[0]
    top[rows, jj[heavy]] = True
    v, b = np.nonzero(top[has][:, joint])
    v = has[v]
    ok = np.zeros(first.size, dtype=bool)
    near = seen(v, _closest(pc.p[v], heads[b], tails[b]))
    ok[v[near]] = True
    for s in np.linspace(0.0, 1.0, 17):
        todo = ~ok[v]
        q = heads[b[todo]] + s * (tails[b[todo]] - heads[b[todo]])
        ok[v[todo][seen(v[todo], q)]] = True
    # Every one (at the paper's c = 1 one vertex by a hind leg misses: see heat.HEAT_C).
    failing = has[~ok[has]]
    assert failing.size == 0, (failing, [rig.skeleton.names[k] for k in jj[failing, 0]])
    # The nearest point alone (the paper's test, which picks the heat source) is not what
    # diffusion guarantees: some hundreds pass only through another point of the bone.
    only_near = np.zeros(first.size, dtype=bool)
    only_near[v[near]] = True
    assert 0 < np.count_nonzero(~only_near[has]) < 0.05 * has.size

    # The others: rigid, one joint per piece.
    none = np.flatnonzero(src < 0)
    assert none.size > 1000
    assert np.all(ww[none, 0] == 1.0)
    for c in np.unique(pc.comp[none]):
        assert np.unique(jj[none[pc.comp[none] == c], 0]).size == 1
