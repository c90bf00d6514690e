"""End to end: the cylinder GLB as three.js and Babylon.js play it equals `skin2gltf bake`.

three.js (GLTFLoader + AnimationMixer, run in Node) and Babylon.js (its glTF loader in a
NullEngine) are the independent consumers: what they compute is what a viewer shows.
"""

import numpy as np
import pytest
from click.testing import CliRunner
from helpers.arrays import read_npz
from helpers.oracles import ENGINES, assert_valid, replay

from skin2gltf.cli import cli

L = 4.0
KEYS = np.arange(7.0)  # pingpong of 4 keys, 1 s apart: 0 1 2 3 2 1 0


@pytest.fixture(scope="module", params=[(w, e) for w in ("linear", "rigid") for e in ENGINES],
                ids=lambda p: "-".join(p))
def cylinder_files(request, tmp_path_factory):
    weights, engine = request.param
    d = tmp_path_factory.mktemp(weights)
    glb, npz = d / "cylinder.glb", d / "cylinder.npz"
    r = CliRunner().invoke(cli, ["cylinder", "-o", str(glb), "--weights", weights])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["bake", str(glb), "-o", str(npz), "--fps", "4"])
    assert r.exit_code == 0, r.output
    bake = read_npz(npz)
    times = bake["times"]
    three = replay(glb, times, engine=engine)
    return weights, glb, bake, three


def test_validator_clean(cylinder_files):
    assert_valid(cylinder_files[1])


def test_three_replay_equals_bake_at_every_key_and_between(cylinder_files):
    _, _, bake, three = cylinder_files
    times = bake["times"]
    assert len(times) >= 8 and set(KEYS) <= set(times.tolist())
    assert np.allclose(three["times"], times)
    ours = bake["positions"].astype(np.float64)
    theirs = three["meshes"][0]["positions"]
    assert theirs.shape == ours.shape
    lo, hi = ours.min(axis=(0, 1)), ours.max(axis=(0, 1))
    diag = np.linalg.norm(hi - lo)
    err = np.abs(theirs - ours).max()
    assert err <= 1e-5 * diag, f"three.js and bake differ by {err:.3g} (diag {diag:.3g})"
    # And the clip does move the mesh (a replay of the rest pose would pass trivially).
    assert np.abs(theirs[12] - theirs[0]).max() > 1.0


def _at(three, t):
    i = int(np.argmin(np.abs(three["times"] - t)))
    assert abs(three["times"][i] - t) < 1e-9
    return three["meshes"][0]["positions"][i]


def test_geometric_truths_of_the_bend_as_three_sees_it(cylinder_files):
    weights, _, _, three = cylinder_files
    rest = _at(three, 0.0)
    bent = _at(three, 3.0)  # the 90 degree key
    # The rest mesh stands upright (Y-up) from 0 to L.
    assert rest[:, 1].min() == pytest.approx(0, abs=1e-6)
    assert rest[:, 1].max() == pytest.approx(L, abs=1e-6)
    top = np.isclose(rest[:, 1], L) & (np.hypot(rest[:, 0], rest[:, 2]) < 1e-6)
    bottom = rest[:, 1] < 1e-6
    assert top.sum() == 1  # the centre of the top cap
    if weights == "rigid":
        # Everything below L/2 stays still; the upper half turns rigidly about joint 1 at
        # (0, L/2, 0): the tip ends at (0, L/2, L/2), pointing along +z.
        lower = rest[:, 1] < L / 2 - 1e-9
        assert np.abs(bent[lower] - rest[lower]).max() < 1e-6
        assert np.allclose(bent[top][0], [0, L / 2, L / 2], atol=1e-5)
        upper = ~lower
        d_rest = np.linalg.norm(rest[upper] - [0, L / 2, 0], axis=1)
        d_bent = np.linalg.norm(bent[upper] - [0, L / 2, 0], axis=1)
        assert np.allclose(d_rest, d_bent, atol=1e-5)
    else:
        # The base ring (weight 1 on joint 0) stays still; the tip blends W1 = 1 on joint 1
        # so it also ends at (0, L/2, L/2); the middle ring is pulled in (LBS pinching).
        assert np.abs(bent[bottom] - rest[bottom]).max() < 1e-6
        assert np.allclose(bent[top][0], [0, L / 2, L / 2], atol=1e-5)
    # The bend is about x: no vertex moves sideways.
    assert np.abs(bent[:, 0] - rest[:, 0]).max() < 1e-5
    # 30 and 60 degree keys, forward (t=1, 2) and backward (t=5, 4), match: pingpong.
    assert np.allclose(_at(three, 1.0), _at(three, 5.0), atol=1e-6)
    assert np.allclose(_at(three, 2.0), _at(three, 4.0), atol=1e-6)
    assert np.allclose(_at(three, 6.0), rest, atol=1e-6)
    tip_30 = _at(three, 1.0)[top][0]
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    assert np.allclose(tip_30, [0, L / 2 + L / 2 * c, L / 2 * s], atol=1e-5)
