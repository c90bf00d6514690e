"""The fused DQS and CoR kernels (skin2gltf.fastrigid) against a float64 reference written here
from the papers' formulas, vertex by vertex, with scipy's rotations.

DQS (Kavan et al. 2008): each joint's motion as a unit dual quaternion ``q + eps 0.5 (t, 0) q``;
a vertex blends its joints' with its weights, each quaternion first brought into the hemisphere
of its heaviest joint's; the blend divided by the norm of its real part is the rigid motion
applied. CoR (Le and Hodgins 2016): the normalised blend of the same hemisphere-aligned
rotations, applied about the vertex's centre, plus the centre moved by LBS; LBS where a vertex
has no centre. Non-rigid matrices: each is split by polar decomposition (scipy.linalg.polar)
into a rotation and a stretch; the stretches blended with the weights act first (Kavan et al.
section 4.2), normals by the blend's inverse transpose; when every matrix of the bake is rigid,
no stretch at all (skin2gltf.deformers' rule). Both widths the machine runs natively (4 and 8)."""

import numpy as np
import pytest
from helpers.rigs import hard_rig
from scipy.linalg import polar
from scipy.spatial.transform import Rotation

from skin2gltf import fastrigid, fastskin
from skin2gltf.errors import Skin2GltfError

numba_only = pytest.mark.skipif(fastskin.backend() != "numba", reason="needs numba")
T = fastskin.TILE
V, F = T + 5, 19  # a short last tile; 19 frames: a short last block at every width
EPS32 = 2.0**-24


def hamilton(a, b):
    """xyzw product, from (a_w b_v + b_w a_v + a_v x b_v, a_w b_w - a_v . b_v)."""
    av, aw, bv, bw = a[:3], a[3], b[:3], b[3]
    return np.append(aw * bv + bw * av + np.cross(av, bv), aw * bw - av @ bv)


def split(mats):
    """Per (frame, joint): scipy quaternion of the polar rotation, translation, stretch; the
    stretches None when every matrix is a rotation."""
    f, j = mats.shape[:2]
    q, t, s = np.empty((f, j, 4)), mats[..., :3, 3], np.empty((f, j, 3, 3))
    for a in range(f):
        for b in range(j):
            u, s[a, b] = polar(mats[a, b, :3, :3])
            q[a, b] = Rotation.from_matrix(u).as_quat()
    rigid = np.allclose(s, np.eye(3), atol=1e-9)
    return q, t, None if rigid else s


def aligned(qs, ws):
    """Weights signed to bring each quaternion into the heaviest one's hemisphere."""
    pivot = qs[int(np.argmax(ws))]
    return np.array([-w if q @ pivot < 0 else w for q, w in zip(qs, ws, strict=True)])


def unit(x):
    n = np.linalg.norm(x)
    return x / n if n > 0 else x


def blends(method, f, v, q, t, s, joints, weights):
    """One vertex's blended stretch ``S_b`` (I when every matrix is rigid), hemisphere-aligned
    rotation blend and (DQS) dual blend at frame ``f``."""
    js, ws = joints[v], weights[v]
    sb = np.eye(3) if s is None else sum(w * s[f, j] for j, w in zip(js, ws, strict=True))
    sw = aligned(q[f, js], ws)
    real = sum(w * q[f, j] for j, w in zip(js, sw, strict=True))
    dual = np.zeros(4) if method != "dqs" else sum(
        w * 0.5 * hamilton(np.append(t[f, j], 0.0), q[f, j]) for j, w in zip(js, sw, strict=True))
    return sb, real, dual


def reference(method, p, n, joints, weights, mats, centres=None, valid=None):
    """(F, V, 3) positions and normals, float64: the blends vertex by vertex, then each frame's
    rotations applied by scipy."""
    q, t, s = split(mats)
    out, nout = np.empty((mats.shape[0], len(p), 3)), np.empty((mats.shape[0], len(p), 3))
    for f in range(mats.shape[0]):
        parts = [blends(method, f, v, q, t, s, joints, weights) for v in range(len(p))]
        sb = np.array([x[0] for x in parts])
        real, dual = np.array([x[1] for x in parts]), np.array([x[2] for x in parts])
        norm = np.linalg.norm(real, axis=1)
        live = norm > 0
        # No weight and stretches: S_b = 0, no normal (zero, as LBS's).
        nb = np.array([np.linalg.solve(m.T, x) if np.any(m) else 0.0 * x
                       for m, x in zip(sb, n, strict=True)])
        c0 = np.where(live[:, None], real / np.where(live, norm, 1.0)[:, None], [0, 0, 0, 1])
        rot = Rotation.from_quat(c0)
        if method == "dqs":
            ce = dual / np.where(live, norm, 1.0)[:, None]
            move = np.array([2.0 * hamilton(e, c * [-1, -1, -1, 1])[:3]
                             for e, c in zip(ce, c0, strict=True)])
            out[f] = np.where(live[:, None], rot.apply(np.einsum("vij,vj->vi", sb, p)) + move, 0)
            # A weightless vertex of a rigid bake: the zero quaternion turns nothing.
            nout[f] = [unit(x) for x in np.where(live[:, None], rot.apply(nb), nb)]
            continue
        lbs = np.array([sum(w * (mats[f, j] @ np.append(c, 1.0))[:3]
                            for j, w in zip(joints[v], weights[v], strict=True))
                        for v, c in enumerate(np.where(valid[:, None], centres, p))])
        offset = np.einsum("vij,vj->vi", sb, p - centres)
        out[f] = np.where(valid[:, None], rot.apply(offset) + lbs, lbs)
        turned = rot.apply(nb) if s is None else [unit(x) for x in rot.apply(nb)]
        m = np.einsum("vk,vkij->vij", weights, mats[f, joints][..., :3, :3])
        flat = [unit(x) for x in np.einsum("vij,vj->vi", m, n)]
        nout[f] = np.where(valid[:, None], turned, flat)
    return out, nout


def baked(method, rig, width):
    p, n, j, w, mats, centres, valid = rig
    skin = fastrigid.RigidBlender(method, p, j, w, n, (centres, valid) if method == "cor"
                                  else None)
    out = np.full((mats.shape[0], len(p), 3), np.nan, np.float32)
    nout = np.full_like(out, np.nan)
    skin.into(out, mats, nout, width=width)
    return out, nout


@pytest.fixture(scope="module", params=[False, True], ids=["rigid", "scaled"])
def rig(request):
    return hard_rig(26, V, F, scaled=request.param)


@pytest.fixture(scope="module")
def references(rig):
    p, n, j, w, mats, centres, valid = rig
    return {m: reference(m, p, n, j, w, mats, centres, valid) for m in ("dqs", "cor")}


def test_the_rig_has_what_the_kernel_must_handle(rig):
    p, n, j, w, mats, centres, valid = rig
    q = split(mats)[0]
    dots = np.einsum("fvkc,fvc->fvk", q[:, j], q[:, j[np.arange(V), np.argmax(w, axis=1)]])
    assert (dots < 0).mean() > 0.2  # antipodal pairs, in most frames
    assert (w == 0).any() and not np.allclose(w.sum(axis=1)[:-1], 1.0) and not w[-1].any()
    assert 0 < valid.sum() < V


@numba_only
@pytest.mark.parametrize("width", [4, 8])
@pytest.mark.parametrize("method", ["dqs", "cor"])
def test_kernel_matches_the_papers_formulas(rig, references, method, width):
    out, nout = baked(method, rig, width)
    ref, nref = references[method]
    scale = np.abs(ref).max()
    # float32 inputs and arithmetic: a few ulps of the scene's scale (measured: under 4).
    assert np.abs(out - ref).max() <= 16 * EPS32 * scale
    assert np.abs(nout - nref).max() <= 16 * EPS32


@numba_only
@pytest.mark.parametrize("method", ["dqs", "cor"])
def test_every_width_bakes_the_same_bits(rig, method):
    """Each lane computes its frame by the same operations whatever the width."""
    a = baked(method, rig, 4)
    b = baked(method, rig, 8)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


@numba_only
def test_positions_alone_are_the_same_as_with_normals(rig):
    p, n, j, w, mats, centres, valid = rig
    for method, cen in (("dqs", None), ("cor", (centres, valid))):
        out = np.full((F, V, 3), np.nan, np.float32)
        fastrigid.RigidBlender(method, p, j, w, None, cen).into(out, mats)
        assert np.array_equal(out, baked(method, rig, fastskin.FRAME_BLOCK)[0])


def test_numpy_kernel_is_the_numpy_deformer_rounded(rig, references):
    # Without the weightless last vertex: numpy's solve refuses its zero stretch blend.
    p, n, j, w, mats, centres, valid = (x[:-1] if x.ndim < 4 else x for x in rig)
    for method in ("dqs", "cor"):
        skin = fastrigid.RigidBlender(method, p, j, w, n, (centres, valid) if method == "cor"
                                      else None)
        out = np.empty((F, V - 1, 3), np.float32)
        nout = np.empty_like(out)
        skin.into(out, mats, nout, kernel="numpy")
        ref, nref = (x[:, :-1] for x in references[method])
        assert np.abs(out - ref).max() <= EPS32 * np.abs(ref).max()
        assert np.abs(nout - nref).max() <= 2 * EPS32


def test_bad_calls_are_refused(rig):
    p, n, j, w, mats, centres, valid = rig
    with pytest.raises(Skin2GltfError, match="CoR takes centres"):
        fastrigid.RigidBlender("dqs", p, j, w, n, (centres, valid))
    with pytest.raises(Skin2GltfError, match="no fused kernel"):
        fastrigid.RigidBlender("lbs", p, j, w, n)
    skin = fastrigid.RigidBlender("dqs", p, j, w)
    out = np.empty((F, V, 3), np.float32)
    with pytest.raises(Skin2GltfError, match="no rest normals"):
        skin.into(out, mats, np.empty_like(out))
    with pytest.raises(Skin2GltfError, match="vector width"):
        skin.into(out, mats, width=12)
    with pytest.raises(Skin2GltfError, match="matrices for joint index"):
        skin.into(out, mats[:, :2])
