"""A whole OBJ file read by both readers, and format_obj's text, against hand-worked values.

Each file is read as it is (the vectorised reader) and with a no-break space in a comment
(which sends it to the line-by-line reader): both must give the values worked out by hand
below from the module docstring's rules.
"""

from __future__ import annotations

import numpy as np
import pytest

from skin2gltf.errors import Skin2GltfError
from skin2gltf.io.obj_sk import format_obj, parse_obj
from skin2gltf.rig import Mesh

TEXT = """\
mtllib a.mtl
o thing
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 5 5 5
vt 0 0
vt 1 0
vt 1 1 0.5
vt 0.25
vn 0 0 2
s off
sk 0 1 0 0 0 0
sk 0 0.25 1 0.25 1 0.5
sk 2 2 0 0
sk 1 1
sk 0 1
usemtl red
f 1/1/1 2/2/1 3/3/1 4/4/1
usemtl blue
g part
f -5/-4/1 -3/-1/1 -2/-3/1
"""
LINE_READER = "# \u00a0 sends the file to the line reader\n"


@pytest.fixture(params=["numpy", "lines"])
def variant(request):
    return request.param


def read(text, variant, **kw):
    return parse_obj(text + (LINE_READER if variant == "lines" else ""), "m.obj", **kw)


def test_a_whole_file(variant):
    d = read(TEXT, variant)
    assert d.positions.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 0], [0, 1, 0],
                                    [0, 1, 0]]
    assert d.positions.dtype == np.float64 and d.faces.dtype == np.int64
    assert d.faces.tolist() == [[0, 1, 2], [0, 2, 4], [0, 3, 5]]
    assert d.uvs.tolist() == [[0, 1], [1, 1], [1, 0], [0.25, 1], [0.25, 1], [1, 1]]
    assert d.normals.tolist() == [[0, 0, 1]] * 6
    assert d.joints.dtype == np.int64 and d.weights.dtype == np.float64
    assert d.joints.tolist() == [[0, 0], [0, 1], [2, 0], [2, 0], [1, 0], [1, 0]]
    assert d.weights.tolist() == [[1, 0], [0.25, 0.75], [1, 0], [1, 0], [1, 0], [1, 0]]
    assert d.face_materials.tolist() == [0, 0, 1] and d.material_names == ["red", "blue"]
    assert d.mtllibs == [(1, "a.mtl")]
    assert d.notes == [
        "m.obj: fan-triangulated 1 face of more than 3 corners",
        "m.obj: dropped 1 v line no face uses",
        "m.obj: split 4 positions into 6 vertices (distinct v/vt/vn combinations)",
        "m.obj: renormalised the weights of 1 sk line",
    ]


def test_a_plain_file_has_no_notes_uvs_normals_or_materials(variant):
    d = read("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", variant)
    assert d.notes == [] and d.uvs is None and d.normals is None and d.joints is None
    assert d.weights is None and d.face_materials.tolist() == [-1]
    assert d.material_names == [] and d.mtllibs == []
    assert d.positions.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]]


def test_names_with_spaces_and_materials_used_again(variant):
    text = ("mtllib my lib.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nusemtl a b\nf 1 3 2\n"
            "usemtl c\nf 2 1 3\nusemtl a b\nf 3 2 1\nmtllib x.mtl\n")
    d = read(text, variant)
    assert d.mtllibs == [(1, "my lib.mtl"), (12, "x.mtl")]
    assert d.material_names == ["a b", "c"] and d.face_materials.tolist() == [-1, 0, 1, 0]


def test_joint_count_bounds_the_sk_joints(variant):
    assert read(TEXT, variant, joint_count=3).joints.max() == 2
    with pytest.raises(Skin2GltfError) as info:
        read(TEXT, variant, joint_count=2)
    assert str(info.value) == "m.obj:16: sk: joint 2 is out of range 0..1"
    with pytest.raises(Skin2GltfError) as info:
        read(TEXT.replace("sk 1 1", "sk -1 1"), variant)
    assert str(info.value) == "m.obj:17: sk: joint -1 is out of range 0 or more"


@pytest.mark.parametrize(("line", "message"), [
    ("sk 0 0.5 0 0.5", None),                        # one joint twice: 1 in all
    ("sk 0 0.3 1 0.3", "renormalised"),
    ("sk 0 1e400", "sk: weight of joint 0: '1e400' is not a finite number"),
    ("sk 0 1_0", "sk: weight of joint 0: '1_0' is not a number"),
    ("sk 1_0 1", "sk: joint: '1_0' is not an integer"),
    ("sk 0 -0.0 1 1", None),
    ("sk 0 0 1 0", "sk: the weights sum to 0"),
    ("sk", "sk: no 'joint weight' pairs"),
    ("sk a 1", "sk: joint: 'a' is not an integer"),
    ("sk 0 0.5 a 0.5", "sk: joint: 'a' is not an integer"),
    ("sk \u0661 1", "sk: joint: '\u0661' is not an integer"),
    ("sk 0 0.5 1 x", "sk: weight of joint 1: 'x' is not a number"),
    ("sk 0 1.5 1 -0.5", "sk: weight -0.5 of joint 1 is negative"),
    ("sk 0 1.5 1 0 2 -0.5", "sk: weight -0.5 of joint 2 is negative"),
])
def test_sk_lines(variant, line, message):
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nsk 2 1\nsk 2 1\n" + line + "\nf 1 2 3\n"
    if message is None or message == "renormalised":
        d = read(text, variant, joint_count=3)
        assert d.weights.sum(axis=1).tolist() == [1.0, 1.0, 1.0]
        assert d.notes == ([] if message is None else
                           ["m.obj: renormalised the weights of 1 sk line"])
        return
    with pytest.raises(Skin2GltfError) as info:
        read(text, variant, joint_count=3)
    assert str(info.value) == f"m.obj:6: {message}"


def test_renormalised_weights_are_divided_by_their_sum(variant):
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nsk 0 1\nsk 0 1\nsk 0 0.5 2 1.5\nf 1 2 3\n"
    d = read(text, variant)
    assert d.joints[2].tolist() == [0, 2] and d.weights[2].tolist() == [0.25, 0.75]


@pytest.mark.parametrize(("text", "line", "message"), [
    ("v 0 0 0\nvt 0 0 0 0\n", 2, "vt: expected 'u v' (or 'u', 'u v w'), found 4 fields"),
    ("v 0 0 0\nvt\n", 2, "vt: expected 'u v' (or 'u', 'u v w'), found 0 fields"),
    ("v 0 0 0 1 1\n", 1,
     "v: expected 3 coordinates 'x y z' (or 'x y z w', 'x y z r g b'), found 5 fields"),
    ("v 0 0 0 x\n", 1, "v: w: 'x' is not a number"),
    ("v 0 0 0 1 1 x\n", 1, "v: b: 'x' is not a number"),
    ("usemtl\n", 1, "usemtl: no material name"),
    ("mtllib\n", 1, "mtllib: no file name"),
    ("v 0 0 0\nf 1 1 1/2/3/4\n", 2, "f: corner '1/2/3/4' is not v, v/vt, v//vn or v/vt/vn"),
    ("v 0 0 0\nf 1 1 /1\n", 2, "f: corner '/1' is not v, v/vt, v//vn or v/vt/vn"),
    ("v 0 0 0\nf 1 1 1_0\n", 2, "f: vertex index: '1_0' is not an integer"),
    ("v 0 0 0\nf 1 1 -2\n", 2, "f: vertex index -2 is out of range (1 v line so far)"),
    ("v 0 0 0\nvt 0 0\nf 1/1 1/1 1/0\n", 3,
     "f: texture index 0 is not valid (indices start at 1)"),
    ("v 0 0 0\nf 1 1 2\n", 2, "f: vertex index 2 is out of range (1 v line so far)"),
    ("v 0 0 0\nf 1 1 x\n", 2, "f: vertex index: 'x' is not an integer"),
    ("v 0 0 0\nf 1 1 \u0661\n", 2, "f: vertex index: '\u0661' is not an integer"),
    ("v 0 0 0\nsk 0 1 1\n", 2, "sk: expected 'joint weight' pairs, found 3 fields"),
    ("v 0 0 0\nsk 0 1 1 1 2\n", 2, "sk: expected 'joint weight' pairs, found 5 fields"),
])
def test_faults_name_their_line(variant, text, line, message):
    with pytest.raises(Skin2GltfError) as info:
        read(text, variant)
    assert str(info.value) == f"m.obj:{line}: {message}"


@pytest.mark.parametrize(("text", "line", "message"), [
    ("", 1, "end of file: no faces (f lines)"),
    ("v 0 0 0\n\n\n", 3, "end of file: no faces (f lines)"),
    ("v 0 0 0\nv 0 0 0\nv 0 0 0", 3, "end of file: no faces (f lines)"),
    ("v 0 0 0\nv 0 0 0\nv 0 0 0\nsk 0 1\nf 1 2 3\n", 5, "end of file: 1 sk line for 3 v lines"),
])
def test_faults_at_the_end_of_the_file(text, line, message):
    # (the line reader's comment would add a line: these are read as they are)
    for suffix in ("", "# \u00a0" if text.endswith("\n") else None):
        if suffix is None:
            continue
        with pytest.raises(Skin2GltfError) as info:
            parse_obj(text + suffix, "m.obj")
        assert str(info.value) == f"m.obj:{line + (1 if suffix else 0)}: {message}"


def test_a_surplus_sk_line_is_named(variant):
    with pytest.raises(Skin2GltfError) as info:
        read("v 0 0 0\nsk 0 1\nf 1 1 1\nsk 0 1\nsk 0 1\n", variant)
    assert str(info.value) == "m.obj:4: sk line 2 has no v line (3 sk lines for 1 v line)"


# ---------------------------------------------------------------- format_obj


def mesh(**kw):
    name = kw.pop("name", "body")
    base = dict(positions=[[0, 0, 0], [1.5, 0, 0], [0, 1, -2]], faces=[[0, 1, 2]],
                joints=[[0, 3], [1, 0], [2, 1]], weights=[[1.0, 0.0], [0.25, 0.75], [0.5, 0.5]])
    base.update(kw)
    return Mesh(name, **base)


def test_format_obj_writes_every_attribute():
    text = format_obj(mesh(uvs=[[0, 0], [0.25, 1], [1, 0.5]],
                           normals=[[0, 0, 1], [0, 1, 0], [1, 0, 0]]))
    assert text == (
        "o body\n"
        "v 0.0 0.0 0.0\nv 1.5 0.0 0.0\nv 0.0 1.0 -2.0\n"
        "vt 0.0 1.0\nvt 0.25 0.0\nvt 1.0 0.5\n"
        "vn 0.0 0.0 1.0\nvn 0.0 1.0 0.0\nvn 1.0 0.0 0.0\n"
        "sk 0 1.0 0 0 0 0 0 0 0 0 0 0\n"
        "sk 1 0.25 0 0.75 0 0 0 0 0 0 0 0\n"
        "sk 2 0.5 1 0.5 0 0 0 0 0 0 0 0\n"
        "f 1/1/1 2/2/2 3/3/3\n"
    )


def test_format_obj_corner_forms_and_names():
    assert format_obj(mesh(name="")).endswith("f 1 2 3\n")
    assert not format_obj(mesh(name="")).startswith("o")
    for bad in ("a\nb", "a#b", "a\rb"):
        assert format_obj(mesh(name=bad)).startswith("v 0.0")
    assert format_obj(mesh(uvs=[[0, 0]] * 3)).endswith("f 1/1 2/2 3/3\n")
    assert format_obj(mesh(normals=[[0, 0, 1]] * 3)).endswith("f 1//1 2//2 3//3\n")


def test_format_obj_pads_past_six_pairs_only_when_needed():
    w = np.full((3, 7), 1 / 7)
    text = format_obj(mesh(joints=[list(range(7))] * 3, weights=w))
    sk = [ln for ln in text.splitlines() if ln.startswith("sk")]
    assert len(sk) == 3 and all(len(ln.split()) == 15 for ln in sk)


@pytest.mark.parametrize(("kw", "message"), [
    (dict(weights=[[1.0, 0.0], [1.5, -0.5], [1, 0]]), "mesh 'body': a weight is negative"),
    (dict(joints=[[0, 0], [-1, 0], [0, 0]]), "mesh 'body': a joint index is negative"),
    (dict(faces=np.zeros((0, 3))), "mesh 'body' has no faces"),
    (dict(weights=[[1.0, 0.0], [0, 0], [0, 0]]), "mesh 'body': vertex 1 has no weight"),
    (dict(positions=[[0, 0, 0], [np.nan, 0, 0], [0, 1, 0]]),
     "mesh 'body' positions: NaN or infinity cannot be written"),
    (dict(weights=[[1.0, 0.0], [np.inf, 0], [1, 0]]),
     "mesh 'body' weights: NaN or infinity cannot be written"),
    (dict(normals=[[0, 0, 1], [0, 0, np.nan], [0, 0, 1]]),
     "mesh 'body' normals: NaN or infinity cannot be written"),
    (dict(uvs=[[0, 0], [0, np.inf], [0, 0]]),
     "mesh 'body' uvs: NaN or infinity cannot be written"),
])
def test_format_obj_refusals(kw, message):
    with pytest.raises(Skin2GltfError) as info:
        format_obj(mesh(**kw))
    assert str(info.value) == message


def test_format_obj_ignores_the_joint_of_a_zero_weight():
    text = format_obj(mesh(joints=[[0, -5], [1, 0], [2, 1]]))
    assert "sk 0 1.0 0 0" in text


def test_what_format_obj_writes_reads_back(variant):
    m = mesh(uvs=[[0, 0], [0.25, 1], [1, 0.5]], normals=[[0, 0, 1], [0, 1, 0], [1, 0, 0]])
    d = read(format_obj(m), variant)
    assert d.positions.tolist() == m.positions.tolist() and d.faces.tolist() == [[0, 1, 2]]
    assert d.uvs.tolist() == m.uvs.tolist() and d.normals.tolist() == m.normals.tolist()
    assert d.joints.tolist() == [[0, 0], [1, 0], [2, 1]]
    assert d.weights.tolist() == [[1, 0], [0.25, 0.75], [0.5, 0.5]] and d.notes == []


def test_split_copies_of_a_v_follow_their_first_use(variant):
    # 50 v lines each used with vt 1 (in a shuffled order) and then with vt 2: every v gives
    # two vertices, its vt 1 copy first, whatever order the faces used them in
    rng = np.random.default_rng(5)
    order = rng.permutation(50) + 1
    text = "".join(f"v {k} 0 0\n" for k in range(50)) + "vt 0 0\nvt 1 0\n"
    text += "f " + " ".join(f"{k}/1" for k in order) + "\n"
    text += "f " + " ".join(f"{k}/2" for k in order[::-1]) + "\n"
    d = read(text, variant)
    assert d.positions[:, 0].tolist() == [k // 2 for k in range(100)]
    assert d.uvs.tolist() == [[0, 1], [1, 1]] * 50


@pytest.mark.parametrize(("corner", "uvs", "normals"), [
    ("{0}/{0}", True, False), ("{0}//{0}", False, True), ("{0}", False, False)])
def test_each_corner_form_gives_its_attributes_only(variant, corner, uvs, normals):
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\n" + "vt 0.5 0.25\n" * 3 + "vn 0 0 1\n" * 3
    text += "f " + " ".join(corner.format(k) for k in (1, 2, 3)) + "\n"
    d = read(text, variant)
    assert (d.uvs is not None) == uvs and (d.normals is not None) == normals
    if uvs:
        assert d.uvs.tolist() == [[0.5, 0.75]] * 3
    if normals:
        assert d.normals.tolist() == [[0, 0, 1]] * 3


def test_weights_within_the_unit_tolerance_are_kept_as_written(variant):
    # 1 + 8 eps is the tolerance itself: not renormalised; 1 + 10 eps is
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nsk 0 1.0000000000000018\nsk 0 1.0000000000000022\n"
    d = read(text + "sk 0 1\nf 1 2 3\n", variant)
    assert d.weights[:, 0].tolist() == [1.0000000000000018, 1.0, 1.0]
    assert d.notes == ["m.obj: renormalised the weights of 1 sk line"]
