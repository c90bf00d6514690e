"""Course-format rigs for the tests: small rigs written as text files, an evaluation of such
files with a few lines of numpy and scipy (FK, slerp between keys, bind inverses, the heaviest
influences), and the table of malformed course files every reader must refuse."""

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from skin2gltf.io.animations import read_animations
from skin2gltf.io.obj_sk import read_obj
from skin2gltf.io.skeleton import read_skeleton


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


TREE = [-1, 0, 0, 1, 1, 2, 2, 3, 4, 5, 6, 0, 11, 12]

# ---- malformed course files: (id, reader, file name, contents, line, message) ---------------

SKEL2 = "-1 0 0 0 0 0 0 1\n0 0 1 0 0 0 0 1\n"
TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
SK3 = "sk 0 1\nsk 0 1\nsk 1 1\n"


def _skeleton(path: Path) -> object:
    return read_skeleton(path)


def _animations(path: Path) -> object:
    return read_animations(path, 2)


def _obj(path: Path) -> object:
    return read_obj(path, joint_count=2)


# fmt: off
BAD = [
    # (id, reader, file name, contents, line, message)
    ("skel-fields", _skeleton, "m.skeleton", "-1 0 0 0 0 0 1\n", 1,
     "expected 8 fields 'parent px py pz qx qy qz qw', found 7"),
    ("skel-fields-more", _skeleton, "m.skeleton", SKEL2 + "1 0 0 0 0 0 0 1 1\n", 3,
     "expected 8 fields 'parent px py pz qx qy qz qw', found 9"),
    ("skel-number", _skeleton, "m.skeleton", SKEL2 + "1 0 zero 0 0 0 0 1\n", 3,
     "py: 'zero' is not a number"),
    ("skel-nan", _skeleton, "m.skeleton", "# c\n-1 nan 0 0 0 0 0 1\n", 2,
     "px: 'nan' is not a finite number"),
    ("skel-inf", _skeleton, "m.skeleton", "-1 0 0 0 0 0 0 -inf\n", 1,
     "qw: '-inf' is not a finite number"),
    ("skel-parent-int", _skeleton, "m.skeleton", "-1.0 0 0 0 0 0 0 1\n", 1,
     "parent: '-1.0' is not an integer"),
    ("skel-parent-after", _skeleton, "monster.skeleton",
     "\n".join(["-1 0 0 0 0 0 0 1"] + ["0 0 1 0 0 0 0 1"] * 2) + "\n# x\n7 0 0 0 0 0 0 1\n", 5,
     "parent 7 of joint 3 is not defined before it"),
    ("skel-parent-self", _skeleton, "m.skeleton", SKEL2 + "2 0 0 0 0 0 0 1\n", 3,
     "parent 2 of joint 2 is not defined before it"),
    ("skel-parent-negative", _skeleton, "m.skeleton", SKEL2 + "-2 0 0 0 0 0 0 1\n", 3,
     "parent -2 of joint 2 is not a joint (a root has parent -1)"),
    ("skel-zero-quat", _skeleton, "m.skeleton", SKEL2 + "1 0 0 0 0 0 0 0.0\n", 3,
     "zero-length quaternion 0 0 0 0.0"),
    ("skel-empty", _skeleton, "m.skeleton", "# nothing\n\n", 2, "end of file: no joints"),
    ("skel-utf8", _skeleton, "m.skeleton", b"-1 0 0 0 0 0 0 1 # ok\n0 0 0 0 0 0 0 1 # \xff\n",
     2, "not UTF-8 text (byte 0xff)"),
    ("anim-utf8-bom", _animations, "m.animations", b"\xef\xbb\xbf# x\n\n# \xc3\n", 3,
     "not UTF-8 text (byte 0xc3)"),
    ("anim-fields", _animations, "m.animations", "0 0 0 0 0 0 1\n0 0 0 0 0 1\n", 2,
     "expected 7 fields 'px py pz qx qy qz qw', found 6"),
    ("anim-number", _animations, "m.animations", "0 0 0 0 0 0 1\n0 0 0 0 0 0 x\n", 2,
     "qw: 'x' is not a number"),
    ("anim-nan", _animations, "m.animations", "0 NaN 0 0 0 0 1\n", 1,
     "py: 'NaN' is not a finite number"),
    ("anim-zero-quat", _animations, "m.animations", "0 0 0 0 0 0 0\n", 1,
     "zero-length quaternion 0 0 0 0"),
    ("anim-multiple", _animations, "m.animations", "0 0 0 0 0 0 1\n" * 3 + "# end\n", 4,
     "end of file: 3 pose lines are not a multiple of the 2 joints (keyframe 2 has only 1)"),
    ("anim-empty", _animations, "m.animations", "", 1, "end of file: no keyframes"),
    ("obj-v-fields", _obj, "m.obj", "v 0 0\n", 1,
     "v: expected 3 coordinates 'x y z' (or 'x y z w', 'x y z r g b'), found 2 fields"),
    ("obj-v-number", _obj, "m.obj", "v 0 0 1,5\n", 1, "v: z: '1,5' is not a number"),
    ("obj-vt-inf", _obj, "m.obj", "vt 0 inf\n", 1, "vt: v: 'inf' is not a finite number"),
    ("obj-vn-fields", _obj, "m.obj", "vn 0 1\n", 1,
     "vn: expected 3 components 'x y z', found 2 fields"),
    ("obj-vn-zero", _obj, "m.obj", "vn 0 0 -0\n", 1, "vn: zero-length normal"),
    ("obj-vn-number", _obj, "m.obj", "vn 1e 0 1\n", 1, "vn: x: '1e' is not a number"),
    ("obj-f-corners", _obj, "m.obj", TRI + "f 1 2\n", 4,
     "f: a face needs at least 3 corners, found 2"),
    ("obj-f-range", _obj, "m.obj", TRI + "f 1 2 4\nv 0 0 1\n", 4,
     "f: vertex index 4 is out of range (3 v lines so far)"),
    ("obj-f-negative-range", _obj, "m.obj", TRI + "f -1 -2 -4\n", 4,
     "f: vertex index -4 is out of range (3 v lines so far)"),
    ("obj-f-zero", _obj, "m.obj", TRI + "f 0 1 2\n", 4,
     "f: vertex index 0 is not valid (indices start at 1)"),
    ("obj-f-vt-range", _obj, "m.obj", TRI + "vt 0 0\nf 1/1 2/1 3/2\n", 5,
     "f: texture index 2 is out of range (1 vt line so far)"),
    ("obj-f-vn-range", _obj, "m.obj", TRI + "f 1//1 2//1 3//1\n", 4,
     "f: normal index 1 is out of range (0 vn lines so far)"),
    ("obj-f-corner", _obj, "m.obj", TRI + "f 1 2 3/\n", 4,
     "f: corner '3/' is not v, v/vt, v//vn or v/vt/vn"),
    ("obj-f-corners-slash", _obj, "m.obj", TRI + "f 1/ 2/ 3/\n", 4,
     "f: corner '1/' is not v, v/vt, v//vn or v/vt/vn"),
    ("obj-vn-zero-first", _obj, "m.obj", "vn 0 0 1\nvn 0 0 0\n" + TRI + "f 1 2 9\n", 2,
     "vn: zero-length normal"),
    ("obj-f-int", _obj, "m.obj", TRI + "f 1 2 3.0\n", 4,
     "f: vertex index: '3.0' is not an integer"),
    ("obj-f-mixed", _obj, "m.obj", TRI + "vn 0 0 1\nf 1//1 2//1 3//1\n\nf 1 2 3\n", 7,
     "f: corner '1' is v but the faces before it (from line 5) are v//vn; "
     "glTF needs the same attributes on every vertex"),
    ("obj-no-faces", _obj, "m.obj", TRI + SK3, 6, "end of file: no faces (f lines)"),
    ("obj-sk-odd", _obj, "m.obj", TRI + "sk 0 1 1\n", 4,
     "sk: expected 'joint weight' pairs, found 3 fields"),
    ("obj-sk-empty", _obj, "m.obj", TRI + "sk\n", 4, "sk: no 'joint weight' pairs"),
    ("obj-sk-joint-int", _obj, "m.obj", TRI + "sk a 1\n", 4, "sk: joint: 'a' is not an integer"),
    ("obj-sk-joint-range", _obj, "m.obj", TRI + "sk 0 0.5 2 0.5\n", 4,
     "sk: joint 2 is out of range 0..1"),
    ("obj-sk-joint-negative", _obj, "m.obj", TRI + "sk -1 1\n", 4,
     "sk: joint -1 is out of range 0..1"),
    ("obj-sk-weight-negative", _obj, "m.obj", TRI + "sk 0 1.5 1 -0.5\n", 4,
     "sk: weight -0.5 of joint 1 is negative"),
    ("obj-sk-weight-nan", _obj, "m.obj", TRI + "sk 0 nan\n", 4,
     "sk: weight of joint 0: 'nan' is not a finite number"),
    ("obj-sk-sum-zero", _obj, "m.obj", TRI + "sk 0 0 1 0 0 0 0 0 0 0 0 0\n", 4,
     "sk: the weights sum to 0"),
    ("obj-sk-surplus", _obj, "m.obj", TRI + SK3 + "f 1 2 3\nsk 0 1\nsk 0 1\n", 8,
     "sk line 4 has no v line (5 sk lines for 3 v lines)"),
    ("obj-sk-missing", _obj, "m.obj", TRI + "sk 0 1\nsk 0 1\nf 1 2 3\n# end\n", 7,
     "end of file: 2 sk lines for 3 v lines"),
    ("obj-utf8", _obj, "m.obj", b"v 0 0 0\r\nusemtl \xe9t\xe9\r\n", 2,
     "not UTF-8 text (byte 0xe9)"),
]
# fmt: on
