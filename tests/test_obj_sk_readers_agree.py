"""The OBJ reader's two paths agree: a file read a keyword at a time with numpy gives exactly
(to the bit) what the line-by-line reader gives, and a file at fault is refused with the line
reader's message for its first fault in file order."""

from __future__ import annotations

import math
import random
from pathlib import Path

import numpy as np
import pytest
from helpers import fuzz

from skin2gltf.errors import Skin2GltfError
from skin2gltf.io import obj_sk
from skin2gltf.io.text import read_text, split_lines

ROOT = Path(__file__).resolve().parents[1]
ARRAYS = ("positions", "faces", "normals", "uvs", "joints", "weights", "face_materials")


def difference(a: obj_sk.ObjData, b: obj_sk.ObjData) -> str | None:
    """The first field in which two reads differ (arrays bit for bit), or None."""
    for f in ARRAYS:
        x, y = getattr(a, f), getattr(b, f)
        if (x is None) != (y is None) or x is not None and (
                x.shape != y.shape or x.dtype != y.dtype or x.tobytes() != y.tobytes()):
            return f
    for f in ("notes", "material_names", "mtllibs"):
        if getattr(a, f) != getattr(b, f):
            return f
    return None


def read(parse, *args) -> obj_sk.ObjData | str:
    """What ``parse(*args)`` gives: the data, or the message it refuses the file with."""
    try:
        return parse(*args)
    except Skin2GltfError as e:
        return str(e)


def both(text: str, joint_count: int | None) -> tuple[obj_sk.ObjData | str,
                                                       obj_sk.ObjData | str, bool]:
    """(parse_obj's read of ``text``, the line reader's, whether numpy decided alone)."""
    alone = not obj_sk._UNICODE_SPACE.search(text)
    if alone:
        try:
            obj_sk._parse_regular(text, "a.obj", joint_count)
        except obj_sk._Irregular:
            alone = False
        except Skin2GltfError:
            pass
    return (read(obj_sk.parse_obj, text, "a.obj", joint_count),
            read(obj_sk._parse_lines, split_lines(text), "a.obj", joint_count), alone)


def same(a: obj_sk.ObjData | str, b: obj_sk.ObjData | str) -> str | None:
    """None when two reads agree (the same data to the bit, or the same message)."""
    if isinstance(a, str) or isinstance(b, str):
        return None if a == b else f"{a!r} != {b!r}"[:400]
    return difference(a, b)


def _number(rng: random.Random) -> str:
    c = rng.random()
    if c < 0.15:
        return rng.choice(["0", "1", "-0", "0.0", "-0.0", "5", "+2", "1e-3", "1E2", ".5", "5.",
                           "-.25", "007"])
    if c < 0.2:
        return repr(rng.uniform(-1e12, 1e12))
    return repr(rng.uniform(-2.0, 2.0)) if c < 0.8 else f"{rng.uniform(-10, 10):.3f}"


def _normal(rng: random.Random) -> list[float]:
    """Unit to rounding (as writers leave them), a few ulps to a few hundred off unit (at
    the reader's tolerance of 8 ulps), or any length."""
    x = [rng.gauss(0.0, 1.0) for _ in range(3)]
    if rng.random() < 0.7:
        n = math.sqrt(sum(c * c for c in x))
        off = 1.0 + rng.choice([0, 0, 1, 3, 6, 8, 9, 12, 300]) * 2.0**-52
        x = [c / n * off for c in x]
    return x


def random_obj(rng: random.Random) -> str:
    """A valid OBJ with what files hold: v with w or colours, vt of 1 to 3 components, unit
    and non-unit normals, sk lines of 1 to 6 pairs (zero padding, repeated joints, sums off
    1), triangles and polygons in one corner form with negative indices, comments, usemtl and
    mtllib, odd whitespace (tabs, vertical tab, form feed, \\x1c), CRLF."""
    def gap() -> str:
        return rng.choice([" "] * 8 + ["  ", "\t", " \t ", "\x0b", "\x1c", "\x0c"])

    nv, nvt, nvn = rng.randint(3, 30), rng.choice([0, rng.randint(1, 30)]), rng.choice(
        [0, rng.randint(1, 30)])
    v_width, t_width, pairs = rng.choice([3, 3, 4, 6]), rng.choice([2, 2, 1, 3]), rng.choice(
        [0, 1, 2, 6, 6])
    has_vt, has_vn = nvt > 0 and rng.random() < 0.8, nvn > 0 and rng.random() < 0.8
    mats = ["a", "b b", "c"] if rng.random() < 0.3 else []
    lines = ["# a comment"] if rng.random() < 0.3 else []
    if mats:
        lines.append("mtllib x.mtl  # the library")
    lines += ["v" + "".join(gap() + _number(rng) for _ in range(v_width)) for _ in range(nv)]
    lines += ["vt" + "".join(gap() + _number(rng) for _ in range(t_width)) for _ in range(nvt)]
    lines += ["vn" + "".join(gap() + repr(c) for c in _normal(rng)) for _ in range(nvn)]
    for _ in range(nv if pairs else 0):
        weights = ["1", "0.5", "0.25", "0", repr(rng.random())]
        sk = [(str(rng.randrange(5)), rng.choice(weights)) for _ in range(rng.randint(1, pairs))]
        if all(w == "0" for _, w in sk):
            sk[0] = ("1", "1")
        sk += [("0", "0")] * (pairs - len(sk))
        lines.append("sk " + gap().join(j + gap() + w for j, w in sk))
    for _ in range(rng.randint(1, 20)):
        if mats and rng.random() < 0.3:
            lines.append("usemtl " + rng.choice(mats))
        corners = []
        for _ in range(rng.choice([3, 3, 3, 4, 5])):
            vi = rng.randint(1, nv)
            c = str(vi if rng.random() < 0.8 else vi - nv - 1)
            if has_vt or has_vn:
                c += "/" + (str(rng.randint(1, nvt)) if has_vt else "")
                c += "/" + str(rng.randint(-nvn, -1)) if has_vn else ""
            corners.append(c)
        lines.append("f" + "".join(gap() + c for c in corners))
    if rng.random() < 0.2:
        lines.insert(rng.randrange(len(lines)), rng.choice(["o thing", "", "   ", "s off"]))
    end = "\r\n" if rng.random() < 0.2 else "\n"
    return end.join(lines) + end


# Blocks of cases, each quick, so that mutation testing (which leaves out tests of over 3 s)
# runs them all.
@pytest.mark.parametrize("block", range(10))
def test_random_valid_objs_read_the_same_by_both_paths_and_by_numpy(block):
    for i in range(block * 40, block * 40 + 40):
        rng = random.Random(i)
        text, joint_count = random_obj(rng), rng.choice((None, 5))
        vectorised, lines, alone = both(text, joint_count)
        assert not isinstance(lines, str), (i, lines, text)
        assert alone, (i, text)  # every one of them is read by numpy alone
        assert same(vectorised, lines) is None, (i, same(vectorised, lines), text)


def test_mangled_objs_are_read_or_refused_the_same_by_both_paths():
    """The fuzzer's line edits (bad tokens, a token too many, 1e308, BOM, CRLF, binary junk)
    of the course cylinder and the monster: parse_obj reads what the line reader reads, to
    the bit, and refuses what it refuses with the same message (the first fault in file
    order), numpy deciding alone for most of them."""
    texts = [_course_cylinder_obj(), (ROOT / "fixtures" / "monster.obj").read_bytes()]
    read_ = refused = alone_ = 0
    for i in range(500):
        rng = random.Random(i)
        data = texts[0] if i % 50 else texts[1]
        for _ in range(rng.choice((1, 1, 2, 3))):
            data = fuzz.mutate_lines(data, rng, "x.obj")
        try:
            text = data.decode("utf-8").removeprefix("\ufeff")
        except UnicodeDecodeError:
            continue
        vectorised, lines, alone = both(text, rng.choice((None, 3)))
        assert same(vectorised, lines) is None, (i, same(vectorised, lines))
        refused += isinstance(lines, str)
        read_ += not isinstance(lines, str)
        alone_ += alone
    assert read_ > 50 and refused > 200 and alone_ > 0.9 * (read_ + refused), (
        read_, refused, alone_)


def test_a_mangled_monster_is_refused_by_numpy_in_the_line_readers_words(monkeypatch):
    """A fault at the end of a 4.6 MB file (a face index one too many, a doubled sk line)
    is found and worded without reading the file line by line."""
    text = (ROOT / "fixtures" / "monster.obj").read_text()
    lines = text.split("\n")
    last_f = max(i for i, ln in enumerate(lines) if ln.startswith("f "))
    first_sk = next(i for i, ln in enumerate(lines) if ln.startswith("sk "))
    cases = ["\n".join(lines[:last_f] + [lines[last_f].replace("15144/", "15145/", 1)]
                       + lines[last_f + 1:]),
             "\n".join(lines[:first_sk] + [lines[first_sk]] + lines[first_sk:]),
             text.replace("\nsk 9 1.0", "\nsk 9 -1.0", 1)]
    expected = [read(obj_sk._parse_lines, split_lines(t), "a.obj", 40) for t in cases]
    assert all(isinstance(e, str) for e in expected), expected
    monkeypatch.setattr(obj_sk, "_parse_lines", lambda *a: pytest.fail("read line by line"))
    assert [read(obj_sk.parse_obj, t, "a.obj", 40) for t in cases] == expected


TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


@pytest.mark.parametrize("text", [
    TRIANGLE.replace("v 1 0 0", "v 1\x00 0 0"),  # numpy would read b"1\0" as 1
    TRIANGLE.replace("v 1 0 0", "v 1 0 0\x00"),
    TRIANGLE.replace("v 1 0 0", "v 1_0 0 0"),  # float() takes it, no file format does
    TRIANGLE.replace("f 1 2 3", "f 1 2 3_0"),
    TRIANGLE.replace("f 1 2 3", "f 1 2 \u0663"),  # int() takes an Arabic-Indic 3
    TRIANGLE.replace("v 1 0 0", "v 1\x850 0"),  # NEL: whitespace to str.split
    TRIANGLE.replace("v 1 0 0", "v 1\x1f0 0"),  # ASCII unit separator: whitespace too
    TRIANGLE.replace("v 1 0 0", "v 1 0 0 # a\x00comment"),
    TRIANGLE.replace("f 1 2 3", "f 1 2 +3"),
    TRIANGLE.replace("f 1 2 3", "f 1 2 -1"),
    TRIANGLE.replace("f 1 2 3", "f 1 2 -0"),
    TRIANGLE.replace("f 1 2 3", "f 1 2 4"),
    TRIANGLE.replace("f 1 2 3", "f 1 2 " + "9" * 19),
    TRIANGLE.replace("v 1 0 0", "v " + "1" * 41 + " 0 0"),  # long: read line by line
    TRIANGLE.replace("v 1 0 0", "v 1e12 0 0"),
    TRIANGLE.replace("v 1 0 0", "v 1.0000000000001e12 0 0"),
    TRIANGLE.replace("v 1 0 0", "v nan 0 0"),
    TRIANGLE + "sk 0 1\nsk 0 1\nsk 0 1 1 1\n",
    TRIANGLE + "sk 0 1 0 0\nsk 1 0.5 1 0.5\nsk 0 0 2 2\n",
    TRIANGLE + "sk 0 1\nsk 0 1\n",
    TRIANGLE + "sk 0 1\nsk 0 1\nsk 0 -0.0\n",
    "#\n" + TRIANGLE + "usemtl\n",
    TRIANGLE.replace("v 0 0 0", "v 0 0").replace("v 1 0 0", "v x 0 0"),  # two faults: line 1
    TRIANGLE.replace("v 0 0 0", "v 0 0 0 0 0"),  # five fields
    TRIANGLE.replace("v 0 0 0", "v 0 0").replace("v 1 0 0", "v 1 0"),  # two: line 1
    TRIANGLE.replace("f 1 2 3", "f 1 2 9\nv x 0 0\nsk 0 -1"),  # the face first
    TRIANGLE.replace("f 1 2 3", "vn 0 0 0\nf 1//1 2//1 3//1"),  # a zero-length normal
    TRIANGLE.replace("f 1 2 3", "vn 0 0 1\nf 1//1 2//1 3/1/1"),  # mixed corner forms
    TRIANGLE.replace("f 1 2 3", "f 1 2 3/"),
    TRIANGLE.replace("v 1 0 0", "v \u0661_\u0660 0 0"),  # float() takes it: no file format
    TRIANGLE.replace("v 1 0 0", "v \u0661\u0660 0 0"),  # float() takes it: so do we
    TRIANGLE.replace("v 1 0 0", "v 1\u00a00 0"),  # a space beyond ASCII: line by line
])
def test_edge_tokens_read_alike_or_are_left_to_the_line_reader(text):
    vectorised, lines, _ = both(text, 3)
    assert same(vectorised, lines) is None


@pytest.mark.parametrize("index", ["660.1542835235595703", "9" * 19, "-" + "9" * 30])
def test_a_long_face_index_is_refused_by_numpy_alone(index):
    """Over 18 digits is beyond any line count, and a long token that is no integer is no
    index: neither needs the line reader (a doubled 8 MB monster took 0.9 s that way)."""
    vectorised, lines, alone = both(TRIANGLE.replace("f 1 2 3", f"f 1 2 {index}"), 3)
    assert alone and isinstance(lines, str) and vectorised == lines


def _course_cylinder_obj() -> bytes:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        fuzz._course_cylinder(Path(d))
        return (Path(d) / "cyl.obj").read_bytes()


@pytest.mark.parametrize("strip", [False, True])
def test_the_monster_is_read_by_numpy_as_the_line_reader_reads_it(strip):
    text = read_text(ROOT / "fixtures" / "monster.obj")
    if strip:  # without sk lines, as bone heat gets it
        text = "\n".join(ln for ln in text.split("\n") if not ln.startswith("sk "))
    vectorised, lines, alone = both(text, 40)
    assert alone and not isinstance(lines, str)
    assert difference(vectorised, lines) is None


def test_a_vertex_of_seventeen_pairs_keeps_every_weight():
    """More sk pairs than numpy's columns (16) leave the line to the line reader, which
    keeps all seventeen."""
    sk = "sk " + " ".join(f"{j} 0.0625" for j in range(16)) + " 16 0"  # the 17th: weight 0
    sk17 = "sk " + " ".join(f"{j} 0.05" for j in range(17)) + " 17 0.15"
    text = TRIANGLE.replace("f 1 2 3", f"{sk}\n{sk17}\nsk 0 1\nf 1 2 3")
    data = obj_sk.parse_obj(text, "a.obj")
    assert data.joints.shape[1] == 18
    assert data.joints[1].tolist() == list(range(18))
    assert data.weights[1].tolist() == [0.05] * 17 + [0.15]
    assert data.joints[0, :16].tolist() == list(range(16))
    assert data.weights[0].tolist() == [0.0625] * 16 + [0.0, 0.0]


def test_a_normal_that_only_looks_unit_to_cubes_is_made_unit():
    """(1, -0.5, 0.5) is 1.2247 long: read, it is scaled to unit length."""
    text = "vn 1 -0.5 0.5\n" + TRIANGLE.replace("f 1 2 3", "f 1//1 2//1 3//1")
    data = obj_sk.parse_obj(text, "a.obj")
    expected = [1 / math.sqrt(1.5), -0.5 / math.sqrt(1.5), 0.5 / math.sqrt(1.5)]
    assert data.normals.tolist() == [expected] * 3


def test_a_seventeen_digit_joint_index_is_read_exactly():
    """With no joint count to check against, a joint index is kept as the integer it is
    (float64 would round 12345678901234567 to ...568)."""
    text = TRIANGLE.replace("f 1 2 3", "sk 12345678901234567 1\nsk -0 1\nsk +9 1\nf 1 2 3")
    data = obj_sk.parse_obj(text, "a.obj")
    assert data.joints[:, 0].tolist() == [12345678901234567, 0, 9]


def test_signed_face_indices_and_sk_lines_are_read_by_numpy_alone(monkeypatch):
    text = ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"
            "sk 0 0.5 1 0.5\nsk +1 1\nsk 0 2\n"  # the last renormalised
            "f +1/1/1 -2/-1/-1 3/+1/1\n")
    monkeypatch.setattr(obj_sk, "_parse_lines", lambda *a: pytest.fail("read line by line"))
    data = obj_sk.parse_obj(text, "a.obj", 2)
    assert data.joints.tolist() == [[0, 1], [1, 0], [0, 0]]
    assert data.weights.tolist() == [[0.5, 0.5], [1, 0], [1, 0]]


def test_first_use_of_corners_whose_key_would_wrap():
    """Spans of 2**32 for vt and vn: one int64 key per corner would wrap (2 * 2**64), so
    rows that differ only in v must still be told apart."""
    big = 2**32 - 2
    corners = np.array([[0, 5, 5], [-1, 5, 5], [0, big, big], [0, 5, 5]], dtype=np.int64)
    rows, ids = obj_sk._first_use(corners)
    first: dict = {}
    expected_ids = [first.setdefault(tuple(c), len(first)) for c in corners.tolist()]
    assert rows.tolist() == [list(c) for c in first] and ids.tolist() == expected_ids
