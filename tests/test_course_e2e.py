"""Course files -> skinned glTF -> three.js equals an evaluation of the files written here.

Small rigs are built here as text files: deep chains, branching trees, six-pair `sk` lines with
unnormalised sums; the monster is the bundled fixture. The reference reads the files with a
few lines of numpy and evaluates them with scipy (FK, slerp between keys, bind inverses, the
heaviest four influences), so three.js judges the readers as well as the writer.
"""

import numpy as np
import pytest
from arrays import read_npz
from click.testing import CliRunner
from conftest import ROOT
from oracles import assert_valid, replay
from scipy.spatial.transform import Rotation, Slerp

from skin2gltf.cli import cli


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def write_rig(d, name, parents, keys=5, vertices=400, pairs=6, nonzero=4, seed=0):
    """Write NAME.obj/.skeleton/.animations with random but valid content."""
    rng = np.random.default_rng(seed)
    j = len(parents)
    t = rng.normal(scale=0.5, size=(j, 3))
    q = Rotation.random(j, random_state=seed).as_quat()
    lines = ["# a test skeleton"]
    for i, p in enumerate(parents):
        lines.append(f"{p} " + " ".join(repr(float(x)) for x in (*t[i], *q[i])) + f" # bone{i}")
    (d / f"{name}.skeleton").write_text("\n".join(lines) + "\n")
    anim = []
    for _k in range(keys):
        kq = Rotation.random(j, random_state=int(rng.integers(1 << 30))).as_quat()
        kt = t + rng.normal(scale=0.1, size=(j, 3))
        for i in range(j):
            anim.append(" ".join(repr(float(x)) for x in (*kt[i], *kq[i])))
    (d / f"{name}.animations").write_text("\n".join(anim) + "\n")
    pos = rng.normal(size=(vertices, 3))
    obj = [f"v {x!r} {y!r} {z!r}" for x, y, z in pos.tolist()]
    for _v in range(vertices):
        js = rng.choice(j, size=min(pairs, j), replace=False)
        ws = np.zeros(len(js))
        ws[:nonzero] = rng.uniform(0.2, 3.0, size=min(nonzero, len(js)))  # unnormalised
        pairs_text = (f"{a} {b!r}" for a, b in zip(js.tolist(), ws.tolist(), strict=True))
        obj.append("sk " + " ".join(pairs_text))
    tris = rng.integers(1, vertices + 1, size=(vertices, 3))
    distinct = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])
    tris = tris[distinct]
    obj += [f"f {a} {b} {c}" for a, b, c in tris.tolist()]
    (d / f"{name}.obj").write_text("\n".join(obj) + "\n")
    return d / f"{name}.obj"


def _numbers(path, width):
    rows = []
    for line in path.read_text().splitlines():
        data = line.split("#")[0].split()
        if data:
            rows.append([float(x) for x in data])
    assert all(len(r) == width for r in rows)
    return np.array(rows)


def _key_sequence(keys: int, playback: str) -> list[int]:
    if playback == "loop":
        return [*range(keys), 0]
    if playback == "pingpong":
        return [*range(keys), *range(keys - 2, -1, -1)]
    return list(range(keys))


def file_weights(obj, joints: int) -> tuple[np.ndarray, np.ndarray]:
    """The used vertices' positions (V, 3) and their weights (V, joints) summed per joint from
    the `sk` lines, read from the file's text."""
    v_rows, sk_rows, used = [], [], set()
    for line in obj.read_text().splitlines():
        f = line.split()
        if f and f[0] == "v":
            v_rows.append([float(x) for x in f[1:4]])
        elif f and f[0] == "sk":
            sk_rows.append(f[1:])
        elif f and f[0] == "f":
            used.update(int(c.split("/")[0]) - 1 for c in f[1:])
    keep = sorted(used)  # unused v lines are dropped; the rest keep their order
    w = np.zeros((len(keep), joints))
    for row, vi in enumerate(keep):
        pairs = sk_rows[vi]
        for a, b in zip(pairs[0::2], pairs[1::2], strict=True):
            w[row, int(a)] += float(b)
    return np.array(v_rows)[keep], w


def reference(obj, times, playback="loop", seconds_per_key=1.0, up="y", root_motion=None,
              influences=4):
    """(F, V, 3) positions of the course files at ``times``, independently of skin2gltf."""
    sk = _numbers(obj.with_suffix(".skeleton"), 8)
    parents = sk[:, 0].astype(int)
    n = parents.size
    anim = _numbers(obj.with_suffix(".animations"), 7).reshape(-1, n, 7)
    seq = _key_sequence(anim.shape[0], playback)
    pos, w = file_weights(obj, n)
    top = np.argsort(-w, axis=1, kind="stable")[:, :influences]
    wk = np.take_along_axis(w, top, axis=1)
    wk /= wk.sum(axis=1, keepdims=True)

    def world(trans, quats):
        out = np.zeros((n, 4, 4))
        for j in range(n):
            local = np.eye(4)
            local[:3, :3] = Rotation.from_quat(quats[j]).as_matrix()
            local[:3, 3] = trans[j]
            out[j] = local if parents[j] < 0 else out[parents[j]] @ local
        return out

    bind_inv = np.linalg.inv(world(sk[:, 1:4], sk[:, 4:8]))
    forward = (len(seq) - 1) * seconds_per_key if playback != "pingpong" else \
        (anim.shape[0] - 1) * seconds_per_key
    out = []
    for t in times:
        i = min(int(np.floor(t / seconds_per_key + 1e-9)), len(seq) - 2)
        u = float(np.clip(t / seconds_per_key - i, 0.0, 1.0))
        ka, kb = anim[seq[i]], anim[seq[i + 1]]
        trans = (1 - u) * ka[:, :3] + u * kb[:, :3]
        quats = np.array([Slerp([0, 1], Rotation.from_quat([ka[j, 3:], kb[j, 3:]]))(u).as_quat()
                          for j in range(n)])
        if root_motion is not None:
            phase = t / forward if t <= forward else 2.0 - t / forward
            trans[parents < 0] += np.asarray(root_motion) * phase
        s = world(trans, quats) @ bind_inv
        m = np.einsum("vk,vkij->vij", wk, s[top])
        p = np.einsum("vij,vj->vi", m[:, :3, :3], pos) + m[:, :3, 3]
        out.append(np.column_stack([p[:, 0], p[:, 2], -p[:, 1]]) if up == "z" else p)
    return np.array(out)


def compare(obj, out_glb, times, engine="three", **options):
    ours = reference(obj, times, **options)
    theirs = replay(out_glb, times, engine=engine)["meshes"][0]["positions"]
    assert ours.shape == theirs.shape
    diag = np.linalg.norm(ours.max(axis=(0, 1)) - ours.min(axis=(0, 1)))
    err = np.abs(ours - theirs).max()
    assert err <= 1e-5 * diag, f"three.js differs by {err:.3g} (diag {diag:.3g})"
    return ours, theirs


CHAIN = [-1] + list(range(15))  # 16 joints deep
TREE = [-1, 0, 0, 1, 1, 2, 2, 3, 4, 5, 6, 0, 11, 12]


@pytest.mark.parametrize("parents,playback,up", [(CHAIN, "loop", "y"), (TREE, "pingpong", "z"),
                                                 (TREE, "once", "y")])
def test_small_rigs_replay_like_our_evaluation(tmp_path, parents, playback, up, engine):
    obj = write_rig(tmp_path, "rig", parents, seed=len(parents))
    out = tmp_path / "rig.glb"
    r = run("convert", obj, "-o", out, "--playback", playback, "--up", up,
            "--seconds-per-key", "0.5")
    assert r.exit_code == 0, r.output
    assert_valid(out)
    keys = {"loop": 5, "pingpong": 8, "once": 4}[playback] * 0.5
    times = np.linspace(0, keys, 4 * int(keys / 0.5) + 1)  # every key and three between each
    compare(obj, out, times, engine, up=up, playback=playback, seconds_per_key=0.5)


def test_six_influences_keep_the_heaviest_four_and_eight_keeps_all(tmp_path, engine):
    obj = write_rig(tmp_path, "six", TREE, nonzero=6, seed=3)
    out4, out8 = tmp_path / "six4.glb", tmp_path / "six8.glb"
    assert run("convert", obj, "-o", out4, "--up", "y").exit_code == 0
    assert run("convert", obj, "-o", out8, "--max-influences", "8", "--up", "y").exit_code == 0
    assert_valid(out4)
    assert_valid(out8)
    times = np.linspace(0, 5, 11)
    compare(obj, out4, times, engine)
    if engine == "babylon":
        # Babylon reads JOINTS_1/WEIGHTS_1 too: it plays all six influences of the 8-file ...
        compare(obj, out8, times, engine, influences=8)
    else:
        # ... where three.js reads only JOINTS_0/WEIGHTS_0 (the heaviest four, not renormalised).
        all_six = reference(obj, times, influences=8)
        theirs = replay(out8, times)["meshes"][0]["positions"]
        assert np.abs(theirs - all_six).max() > 1e-3 * np.ptp(all_six, axis=(0, 1)).max()


def test_root_motion_walks_forward_then_back_in_three(tmp_path, engine):
    obj = write_rig(tmp_path, "walker", TREE, keys=4, seed=5)
    out = tmp_path / "walker.glb"
    r = run("convert", obj, "-o", out, "--playback", "pingpong", "--root-motion", "0,0,3",
            "--up", "y")
    assert r.exit_code == 0, r.output
    times = np.array([0.0, 1.5, 3.0, 4.5, 6.0])
    ours, theirs = compare(obj, out, times, engine, playback="pingpong", root_motion=[0, 0, 3])
    plain = tmp_path / "plain.glb"
    assert run("convert", obj, "-o", plain, "--playback", "pingpong", "--up", "y").exit_code == 0
    base = replay(plain, times, engine=engine)["meshes"][0]["positions"]
    shift = (theirs - base).mean(axis=1)
    assert np.allclose(shift, [[0, 0, 0], [0, 0, 1.5], [0, 0, 3], [0, 0, 1.5], [0, 0, 0]],
                       atol=1e-5)


MONSTER = ROOT / "fixtures" / "monster.obj"


def test_a_z_up_course_rig_stands_upright_with_no_option(tmp_path):
    """A pole along +z (the course's up) on a two-joint chain; three.js sees it along +y."""
    (tmp_path / "pole.skeleton").write_text("-1 0 0 0 0 0 0 1 # base\n0 0 0 1 0 0 0 1 # top\n")
    verts = [(x, y, z) for z in (0.0, 1.0, 2.0) for x, y in ((0.1, 0), (-0.1, 0.1), (0, -0.1))]
    obj = [f"v {x} {y} {z}\nsk 0 {1 - z / 2} 1 {z / 2}" for x, y, z in verts]
    obj += ["f 1 2 3", "f 4 5 6", "f 7 8 9"]
    (tmp_path / "pole.obj").write_text("\n".join(obj) + "\n")
    out = tmp_path / "pole.glb"
    r = run("convert", tmp_path / "pole.obj", "-o", out)
    assert r.exit_code == 0, r.output
    rest = replay(out, [0.0])["meshes"][0]["positions"][0]
    top = rest[[6, 7, 8]].mean(axis=0)
    assert np.allclose(top, [0, 2, 0], atol=1e-6)  # the tip is 2 m up, on +y
    assert np.allclose(rest[:, 1], np.repeat([0.0, 1.0, 2.0], 3), atol=1e-6)
    # The source's +y (the vertex at y = 0.1) is glTF's -z.
    assert rest[1, 2] == pytest.approx(-0.1, abs=1e-6)


def test_the_monster_replays_like_our_evaluation(tmp_path, engine):
    out = tmp_path / "monster.glb"
    r = run("convert", MONSTER, "-o", out, "--up", "y")
    assert r.exit_code == 0, r.output
    assert_valid(out)
    keys = len(_numbers(MONSTER.with_suffix(".animations"), 7)) // len(
        _numbers(MONSTER.with_suffix(".skeleton"), 8))
    times = np.linspace(0, keys, 2 * keys + 1)  # a loop: every key and the midpoints
    compare(MONSTER, out, times, engine)


def test_bake_with_max_influences_equals_three_playing_the_converted_file(tmp_path, engine):
    obj = write_rig(tmp_path, "six", TREE, nonzero=6, seed=11)
    glb, npz, full = tmp_path / "six.glb", tmp_path / "six.npz", tmp_path / "full.npz"
    assert run("convert", obj, "-o", glb, "--up", "y").exit_code == 0
    r = run("bake", obj, "-o", npz, "--fps", "2", "--max-influences", "4", "--up", "y")
    assert r.exit_code == 0, r.output
    assert run("bake", obj, "-o", full, "--fps", "2", "--up", "y").exit_code == 0
    baked = read_npz(npz)
    theirs = replay(glb, baked["times"], engine=engine)["meshes"][0]["positions"]
    ours = baked["positions"].astype(np.float64)
    diag = np.linalg.norm(ours.max(axis=(0, 1)) - ours.min(axis=(0, 1)))
    assert np.abs(ours - theirs).max() <= 1e-5 * diag
    assert np.abs(read_npz(full)["positions"] - ours).max() > 1e-3  # six influences differ
