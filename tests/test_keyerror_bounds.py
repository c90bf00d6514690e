"""The bounds that let keyerror.Poser skip posing vertices, against brute force.

Every vertex of random rigs (random affine skinning matrices, random weights, some negative or
not summing to 1, random morph targets and weights) is skinned here in float64, vertex by
vertex, with no skin2gltf function on the way (``tests/helpers/reference.py``'s ``lbs`` with
the morph deltas added first). The per-mesh bounds must hold on every case and be tight; the
largest distance and the bounding-box diagonal that Poser reports (posing only where a bound
says it matters) must equal the brute-force ones.
"""

import numpy as np
import pytest
from helpers.reference import lbs
from helpers.rigs import random_rig, star_rig

from skin2gltf import keyerror
from skin2gltf.rig import Animation, Channel, Mesh, Rig

CASES = range(24)


def _case(seed: int, targets: int = 0, positive: bool = True):
    """Rest points, joints, weights (V, I), skinning matrices of two poses (F, J, 4, 4), morph
    deltas (T, V, 3) and the two poses' morph weights (F, T)."""
    rng = np.random.default_rng(seed)
    v, i, j, f = int(rng.integers(1, 60)), int(rng.integers(1, 5)), int(rng.integers(1, 7)), 9
    p, _, joints, weights, mats = random_rig(rng, v, i, j, 2 * f, scale=rng.uniform(0.1, 3),
                                             offset=rng.normal())
    if not positive:
        weights = weights * rng.uniform(-0.3, 1.5, size=weights.shape)
    deltas = 0.3 * rng.normal(size=(targets, v, 3))
    morph = rng.uniform(-1, 1.5, size=(2 * f, targets))
    return p, joints, weights, mats[:f], mats[f:], deltas, morph[:f], morph[f:]


def _posed(p, joints, weights, mats, deltas, morph):
    """(F, V, 3) the reference: morph deltas, then linear blend skinning, vertex by vertex."""
    out = []
    for f in range(mats.shape[0]):
        q = p + np.einsum("t,tvc->vc", morph[f], deltas) if deltas.size else p
        out.append(lbs(q, joints, weights, mats[f : f + 1])[0])
    return np.stack(out)


def _hull(p, joints, weights, deltas):
    mesh = Mesh("m", p, np.zeros((0, 3), np.int64), joints, weights,
                targets=[{"POSITION": d} for d in deltas])
    on = weights != 0.0
    used, local = np.unique(joints[on], return_inverse=True)
    vid = np.broadcast_to(np.arange(p.shape[0])[:, None], joints.shape)[on]
    return keyerror._mesh_hull(mesh, on, vid, local.reshape(-1), used)


@pytest.mark.parametrize("targets", [0, 3])
@pytest.mark.parametrize("positive", [True, False])
@pytest.mark.parametrize("still", [False, True], ids=["moving", "only-morphs-differ"])
def test_the_error_bound_holds_and_is_tight_on_random_rigs(targets, positive, still):
    ratios = []
    for seed in CASES:
        p, joints, w, ma, mb, d, wa, wb = _case(seed, targets, positive)
        if still:  # the same joints, only the morph weights differ (or nothing at all)
            mb = ma
        hull = _hull(p, joints, w, d)
        true = np.linalg.norm(_posed(p, joints, w, ma, d, wa) - _posed(p, joints, w, mb, d, wb),
                              axis=2).max(axis=1)
        bound = np.sqrt(hull.error(ma[:, :, :3], mb[:, :, :3], wa if targets else None,
                                   wb if targets else None))
        assert np.all(bound >= true * (1 - 1e-12)), seed
        ratios.append(bound[true > 0] / true[true > 0])
    # Tight: without morph targets and with normalised weights, the bound is within 2x the
    # true largest distance at the median time (1.36x here), within 4x at every time.
    if not targets and positive and not still:
        ratios = np.concatenate(ratios)
        assert np.median(ratios) < 2.0 and ratios.max() < 4.0


@pytest.mark.parametrize("targets", [0, 2])
def test_the_box_bound_holds_every_vertex_on_random_rigs(targets):
    for seed in CASES:
        p, joints, w, ma, _, d, wa, _ = _case(seed, targets, True)
        w = w * np.random.default_rng(seed).uniform(0.9, 1.1, size=(w.shape[0], 1))
        hull = _hull(p, joints, w, d)
        posed = _posed(p, joints, w, ma, d, wa)
        lo, hi = hull.box(ma[:, :, :3], wa if targets else None)
        assert np.all(posed >= lo[:, None] - 1e-12) and np.all(posed <= hi[:, None] + 1e-12)
        # every side of the bound is the true side of some vertex's box to within the size of
        # the joints' boxes (a box bound, not a loose one)
        span = np.ptp(p, axis=0).max() * np.abs(ma[:, :, :3, :3]).max() * 3 + 1e-9
        assert np.all(hi - posed.max(axis=1) <= span) and np.all(posed.min(axis=1) - lo <= span)


def _rig_of(p, joints, w, d, ma, mb, wa, wb):
    """A rig whose two clips' skinning matrices are ``ma`` and ``mb``: Poser's _mats patched."""
    mesh = Mesh("m", p, np.zeros((0, 3), np.int64), joints, w, node=0,
                targets=[{"POSITION": x} for x in d], morph_weights=np.zeros(len(d)))
    rig = star_rig(int(max(joints.max() + 1, 2)), 1, vertices=4)
    rig = Rig("r", rig.skeleton, rig.skins[0], [mesh], [])
    times = np.arange(ma.shape[0], dtype=float)
    clips = [Animation(n, [Channel(0, "weights", times, x)] if d.size else [])
             for n, x in (("a", wa), ("b", wb))]
    return rig, clips


@pytest.mark.parametrize("targets", [0, 2])
def test_the_pruned_measurement_equals_posing_every_vertex(targets, monkeypatch):
    for seed in CASES:
        p, joints, w, ma, mb, d, wa, wb = _case(seed, targets, seed % 3 != 0)
        rig, (a, b) = _rig_of(p, joints, w, d, ma, mb, wa, wb)
        mats = {"a": ma[:, :, :3], "b": mb[:, :, :3]}
        monkeypatch.setattr(keyerror.Poser, "_mats", lambda self, clip, t, m=mats: m[clip.name])
        poser = keyerror.Poser(rig)
        times = np.arange(ma.shape[0], dtype=float)
        pa, pb = _posed(p, joints, w, ma, d, wa), _posed(p, joints, w, mb, d, wb)
        want = np.linalg.norm(pa - pb, axis=2).max()
        assert poser.worst(a, b, times) == pytest.approx(want, rel=1e-12, abs=1e-12), seed
        flat = pa.reshape(-1, 3)
        diagonal = np.linalg.norm(flat.max(axis=0) - flat.min(axis=0))
        assert poser.diagonal(a, times) == pytest.approx(diagonal, rel=1e-12, abs=1e-12), seed
