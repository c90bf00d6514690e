"""gltf_read: accessor formats named in refusals, JSON pointers and nesting, sparse accessors,
inverse bind matrices, and triangles from strips and fans: exact refusals and values.

Each file is built here from the glTF 2.0 specification (a JSON object and one base64
buffer), so nothing in it comes from skin2gltf's own writer. Expected messages are written out
by hand (they are the product's contract: ``<file>: <JSON pointer>: <what is wrong>``);
expected arrays are closed forms (the inverse of a translation and a diagonal scale).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers.gltf_build import FLOAT, SHORT, TRIANGLE, UBYTE, USHORT, Gltf, refusal
from helpers.gltf_docs import Doc

from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.io.gltf_read import read_gltf
from skin2gltf.io.gltf_write import write_gltf

ASSET = '"asset": {"version": "2.0"}'


def text_refusal(tmp_path: Path, text: str) -> str:
    path = tmp_path / "a.gltf"
    path.write_bytes(text.encode("utf-8"))
    return refusal(path)


def triangle(g: Gltf, position: int) -> None:
    g.js["nodes"] = [{"mesh": 0}]
    g.js["meshes"] = [{"primitives": [{"attributes": {"POSITION": position}}]}]


# ---- accessor formats named in the refusal --------------------------------------------------

def test_a_normalized_byte_position_without_quantization_is_named_normalized(tmp_path):
    g = Gltf()
    triangle(g, g.accessor(np.zeros((3, 3)), UBYTE, "VEC3", normalized=True))
    assert refusal(g.save(tmp_path / "a.gltf")) == (
        "/meshes/0/primitives/0/attributes/POSITION: accessor 0 is UNSIGNED_BYTE normalized "
        "VEC3; expected VEC3 of FLOAT")


def test_a_plain_short_position_without_quantization_is_named_without_normalized(tmp_path):
    g = Gltf()
    triangle(g, g.accessor(np.zeros((3, 3)), SHORT, "VEC3"))
    assert refusal(g.save(tmp_path / "a.gltf")) == (
        "/meshes/0/primitives/0/attributes/POSITION: accessor 0 is SHORT VEC3; expected VEC3 "
        "of FLOAT")


# ---- JSON pointers and the JSON checks ------------------------------------------------------

def test_keys_holding_tilde_and_slash_are_escaped_in_the_pointer(tmp_path):
    # RFC 6901: "~" is written "~0" and "/" is written "~1", "~" first (so "~1" is "~01").
    text = f'{{{ASSET}, "extras": {{"a/b~c": {{"x~1/y": NaN}}}}}}'
    assert text_refusal(tmp_path, text) == \
        "/extras/a~1b~0c/x~01~1y: the number NaN is out of range"


def test_a_key_with_a_lone_surrogate_is_refused_at_its_object(tmp_path):
    text = f'{{{ASSET}, "extras": {{"ok": 1, "\\ud800": 2}}}}'
    assert text_refusal(tmp_path, text) == \
        "/extras: a key is not valid Unicode (it holds a lone surrogate)"


@pytest.mark.parametrize(("digits", "shown"), [
    (21, "123456789012345678901"),
    (24, "123456789012345678901234"),
    (25, "123456789012...(25 characters)"),
])
def test_a_long_integer_is_shown_whole_up_to_24_characters(tmp_path, digits, shown):
    number = ("1234567890" * 3)[:digits]
    text = f'{{{ASSET}, "extras": {{"n": {number}}}}}'
    assert text_refusal(tmp_path, text) == f"/extras/n: the number {shown} is out of range"


def test_65_levels_are_read_when_the_json_is_walked_for_an_escaped_surrogate_pair(tmp_path):
    """An escaped surrogate pair (a valid emoji) makes the reader walk the whole tree; a
    container at a path of 64 keys (65 levels with the root) is still allowed."""
    deep = "[" * 63 + "]" * 63  # /extras/d is at a path of 2, its innermost list at 64
    text = f'{{{ASSET}, "extras": {{"s": "\\ud83d\\ude00", "d": {deep}}}}}'
    path = tmp_path / "a.gltf"
    path.write_text(text)
    assert read_gltf(path).skeleton.names == []
    assert text_refusal(tmp_path, text.replace(deep, "[" + deep + "]")) == (
        "/extras/d" + "/0" * 62 + ": nested deeper than 64 levels")


def test_too_deep_nesting_right_after_a_digit_is_refused_in_one_line(tmp_path):
    """Not valid JSON (a list straight after the number 5, 66 levels down): the nesting is
    still refused with a message, not a crash, although the placeholder that stands for the
    too-deep list there merges with the digit into one number."""
    text = "[" * 65 + "5[" + "]" * 66
    assert text_refusal(tmp_path, text).endswith(": nested deeper than 64 levels")


def test_nesting_after_a_string_ending_in_escaped_backslashes_is_found(tmp_path):
    """A string ending in four backslashes (two escaped ones): its closing quote is real, so
    the list after it is outside any string and its nesting counts."""
    text = f'{{{ASSET}, "extras": {{"s": "a\\\\\\\\", "d": {"[" * 70}{"]" * 70}}}}}'
    assert '\\\\\\\\"' in text
    assert text_refusal(tmp_path, text) == "/extras/d" + "/0" * 62 + \
        ": nested deeper than 64 levels"


def test_an_unreadable_path_is_named_with_the_reason(tmp_path):
    for path, reason in ((tmp_path / "none" / "a.gltf", "No such file or directory"),
                         (tmp_path, "Is a directory")):
        with pytest.raises(Skin2GltfError) as info:
            read_gltf(path)
        assert str(info.value) == f"{path}: cannot read: {reason}"


def test_nesting_after_an_integer_past_python_s_digit_limit_is_found_before_later_numbers(
        tmp_path):
    """The text before the too-deep list holds an integer of 5,000 digits (beyond int()'s
    4,300): it is parsed as the file is, so the refusal names the nesting, which comes first
    in the file, and not the NaN after it."""
    text = f'{{{ASSET}, "extras": [{"7" * 5000}, {"[" * 70}{"]" * 70}, NaN]}}'
    assert text_refusal(tmp_path, text) == "/extras/1" + "/0" * 62 + \
        ": nested deeper than 64 levels"


# ---- sparse accessors -------------------------------------------------------------------------

def sparse_triangle(g: Gltf, indices: np.ndarray, values: np.ndarray, ctype: int,
                    index_view: dict | None = None, value_offset: int = 0) -> dict:
    """A triangle whose POSITION accessor (no buffer view: zeros) has a sparse part."""
    iv = g.view(np.asarray(indices).tobytes(), **(index_view or {}))
    pad = np.full(value_offset // 4, 99.0, "<f4").tobytes()  # data before the values
    vv = g.view(pad + np.asarray(values, "<f4").tobytes())
    sparse = {"count": len(indices), "indices": {"bufferView": iv, "componentType": ctype},
              "values": {"bufferView": vv, "byteOffset": value_offset}}
    g.js["accessors"].append({"componentType": FLOAT, "count": 3, "type": "VEC3",
                              "sparse": sparse})
    triangle(g, len(g.js["accessors"]) - 1)
    return sparse


def test_sparse_unsigned_byte_indices_and_offset_values_are_applied(tmp_path):
    g = Gltf()
    g.view(np.full(5, 7, "<u4").tobytes())  # something before: the views start past byte 0
    sparse_triangle(g, np.array([1, 2], "u1"), [[1, 0, 0], [0, 1, 0]], UBYTE,
                    value_offset=12)
    rig = read_gltf(g.save(tmp_path / "a.gltf"))
    np.testing.assert_array_equal(rig.meshes[0].positions, TRIANGLE)


def test_sparse_short_indices_are_refused_naming_the_three_allowed(tmp_path):
    g = Gltf()
    sparse_triangle(g, np.array([1, 2], "<i2"), [[1, 0, 0], [0, 1, 0]], SHORT)
    assert refusal(g.save(tmp_path / "a.gltf")) == (
        "/accessors/0/sparse/indices/componentType: 5122 is not UNSIGNED_BYTE, UNSIGNED_SHORT "
        "or UNSIGNED_INT")


def test_a_sparse_part_in_a_strided_view_is_refused(tmp_path):
    g = Gltf()
    sparse_triangle(g, np.array([1, 2, 0, 0], "<u2"), [[1, 0, 0], [0, 1, 0]], USHORT,
                    index_view={"byteStride": 4})
    g.js["accessors"][0]["sparse"]["count"] = 2
    assert refusal(g.save(tmp_path / "a.gltf")) == (
        "/bufferViews/0/byteStride: a sparse accessor's buffer view must not have byteStride")


@pytest.mark.parametrize(("view_at", "offset"), [(1, 0), (0, 1)])
def test_misaligned_sparse_indices_are_refused(tmp_path, view_at, offset):
    """Two-byte indices must start on an even byte of the buffer, and at an even offset in
    their view."""
    g = Gltf()
    sparse = sparse_triangle(g, np.array([1, 2, 0], "<u2"), [[1, 0, 0], [0, 1, 0]], USHORT,
                             index_view={"at": view_at} if view_at else None)
    sparse["indices"]["byteOffset"] = offset
    assert refusal(g.save(tmp_path / "a.gltf")) == (
        f"/accessors/0/sparse/indices/byteOffset: {offset} is not a multiple of the 2-byte "
        "component")


# ---- inverse bind matrices recomputed from the rest pose -----------------------------------

def skin_of_roots(tmp_path: Path, nodes: list[dict]) -> Path:
    """Root nodes, all joints of one skin whose inverse bind matrices are all zero (so their
    last row is not 0 0 0 1: every one is recomputed)."""
    g = Gltf()
    g.js["nodes"] = nodes
    ibm = g.accessor(np.zeros((len(nodes), 16)), FLOAT, "MAT4")
    g.js["skins"] = [{"joints": list(range(len(nodes))), "inverseBindMatrices": ibm}]
    return g.save(tmp_path / "s.gltf")


def inverse_of(t, s) -> np.ndarray:
    """The inverse of translate(t) @ scale(s), in closed form."""
    m = np.diag([*(1.0 / np.asarray(s, float)), 1.0])
    m[:3, 3] = -np.asarray(t, float) / np.asarray(s, float)
    return m


UNRECOVERABLE = ("/skins/0/inverseBindMatrices: broke glTF's rule and cannot be recomputed "
                 "from the rest pose: a joint's rest transform is singular or its inverse is "
                 "beyond ±1e+12")


@pytest.mark.parametrize("trs", [
    [([0, 0, 0], [1.6e-4] * 3)],  # det 4.1e-12: above 1e-12 (size 1)
    [([0, 0, 0], [1e4] * 3), ([0, 0, 0], [1e-3] * 3)],  # each joint's own size
    [([1e3, -1e3, 1e3], [1e-3] * 3)],  # the size is the linear part's, not the translation's
    [([0, 0, 0], [5e-7, 1e3, 1e3])],  # det 0.5 against 1e-12 * 1e3**3
    [([-1e12, 0, 0], [1, 1, 1])],  # an inverse translation of exactly 1e12 is within bounds
], ids=["small", "per-joint", "translated", "flat", "at-bound"])
def test_broken_inverse_binds_are_recomputed_from_the_rest_pose(tmp_path, trs):
    path = skin_of_roots(tmp_path, [{"translation": t, "scale": s} for t, s in trs])
    rig = read_gltf(path)
    expected = np.stack([inverse_of(t, s) for t, s in trs])
    np.testing.assert_allclose(rig.skins[0].inverse_binds, expected, rtol=1e-12, atol=0)
    assert any(f"{len(trs)} inverse bind matri" in r for r in rig.repairs), rig.repairs


@pytest.mark.parametrize("scale", [
    [1e-5] * 3,  # det 1e-15 <= 1e-12
    [1e-10, 1e3, 1e3],  # det 1e-4 <= 1e-12 * 1e3**3
    [0, 1, 1],
], ids=["small", "flat", "zero"])
def test_inverse_binds_of_a_singular_rest_pose_are_refused(tmp_path, scale):
    path = skin_of_roots(tmp_path, [{"translation": [1, 2, 3], "scale": scale}])
    assert refusal(path) == UNRECOVERABLE


def test_a_rest_pose_whose_determinant_is_exactly_at_the_threshold_is_singular(tmp_path):
    """``|det| <= 1e-12 * size**3`` is singular, the bound itself included. The scale is one
    whose determinant numpy computes as exactly 1e-12 * 8**3 (found by search; numpy's det is
    not exact even for a diagonal matrix, so this is checked first and skipped elsewhere)."""
    a = 8.000000000000011e-12
    if np.abs(np.linalg.det(np.diag([a, 8.0, 8.0]))) != 1e-12 * 8.0**3:
        pytest.skip("this LAPACK rounds the determinant otherwise")
    path = skin_of_roots(tmp_path, [{"translation": [1, 2, 3], "scale": [a, 8, 8]}])
    assert refusal(path) == UNRECOVERABLE


def test_inverse_binds_whose_recomputed_inverse_is_too_large_are_refused(tmp_path):
    path = skin_of_roots(tmp_path, [{"translation": [1e12, 0, 0], "scale": [0.5, 1, 1]}])
    assert refusal(path) == UNRECOVERABLE


# ---- morph weight channels --------------------------------------------------------------------

def test_a_weights_channel_with_the_wrong_number_of_values_is_refused(tmp_path):
    g = Gltf()
    pos = g.accessor(TRIANGLE, FLOAT, "VEC3")
    d0 = g.accessor(np.full((3, 3), 0.5), FLOAT, "VEC3")
    d1 = g.accessor(np.full((3, 3), -0.5), FLOAT, "VEC3")
    g.js["nodes"] = [{"mesh": 0}]
    g.js["meshes"] = [{"primitives": [{"attributes": {"POSITION": pos},
                                       "targets": [{"POSITION": d0}, {"POSITION": d1}]}]}]
    times = g.accessor([[0.0], [1.0], [2.0]], FLOAT, "SCALAR", min=[0.0], max=[2.0])
    values = g.accessor(np.zeros((5, 1)), FLOAT, "SCALAR")  # 3 keys x 2 targets = 6
    g.js["animations"] = [{"samplers": [{"input": times, "output": values}],
                           "channels": [{"sampler": 0, "target": {"node": 0,
                                                                  "path": "weights"}}]}]
    assert refusal(g.save(tmp_path / "a.gltf")) == (
        "/animations/0/samplers/0/output: expected 6 weights for 3 key times and 2 morph "
        "targets")


# ---- which inverse bind matrices break glTF's rule ------------------------------------------

def skin_with_binds(tmp_path: Path, binds: list[np.ndarray]) -> Path:
    """Root joints translated by (1, 2, 3), (2, 4, 6), ...; one skin with ``binds`` (4x4,
    row-major here, written column-major as glTF says)."""
    g = Gltf()
    g.js["nodes"] = [{"translation": [k + 1.0, 2 * (k + 1.0), 3 * (k + 1.0)]}
                     for k in range(len(binds))]
    ibm = g.accessor(np.stack([b.T.reshape(16) for b in binds]), FLOAT, "MAT4")
    g.js["skins"] = [{"joints": list(range(len(binds))), "inverseBindMatrices": ibm}]
    return g.save(tmp_path / "s.gltf")


def with_last_row(m: np.ndarray, row) -> np.ndarray:
    m = m.copy()
    m[3] = row
    return m


def recomputed(k: int) -> np.ndarray:
    return inverse_of([k + 1.0, 2 * (k + 1.0), 3 * (k + 1.0)], [1, 1, 1])


EYE = np.eye(4)
D100 = np.diag([100.0, 100.0, 100.0, 1.0])
T4 = np.eye(4)
T4[:3, 3] = [1e4, -1e4, 1e4]


@pytest.mark.parametrize(("binds", "kept"), [
    ([with_last_row(EYE, [0, 0, 0, 1 + 1.5e-5])], [False]),  # off by more than 1e-5 * 1
    ([with_last_row(EYE, [0, 0, 0, 1 + 2**-18])], [True]),  # 3.8e-6: within float32 noise
    ([with_last_row(EYE, [1.5e-5, 0, 0, 1])], [False]),  # any column of the last row
    ([with_last_row(EYE, [0, 0, -1.5e-5, 1])], [False]),
    ([with_last_row(D100, [0, 0, 0, 1 + 2**-12])], [True]),  # 2.4e-4 < 1e-5 * 100
    ([with_last_row(D100, [0, 0, 0, 1 + 2**-9])], [False]),  # 2e-3 > 1e-5 * 100
    ([D100, with_last_row(EYE, [0, 0, 0, 1 + 2**-12])], [True, False]),  # each its own size
    ([with_last_row(EYE, [0, 0, 0, 1.5]), EYE], [False, True]),  # each its own last row
    ([with_last_row(T4, [0, 0, 0, 1 + 2**-12])], [False]),  # size: not the translation's
    ([np.diag([3125.0, 3125, 3125, 1 + 2**-5])], [True]),  # off by 1e-5 * 3125 exactly: kept
    ([np.diag([2**-17, 2**-17, 2**-17, 1.0])], [True]),  # det 1.4e-16, a uniform scale: kept
    ([np.diag([2**-41, 2**-41, 2**-41, 1.0])], [False]),  # least singular value <= 1e-12
    ([np.diag([2**-12, 2**-12, 2**-12, 1.0])], [True]),  # det 1.5e-11: invertible
    ([np.diag([2**-20, 2**7, 2**7, 1.0])], [True]),  # det 0.016 > 1e-12 * 128**3
    ([np.diag([2**-30, 2**10, 2**10, 1.0])], [False]),  # det 0.001 <= 1e-12 * 2**30
    ([np.diag([2**-24, 2**10, 2**10, 1.0])], [True]),  # det 0.06 > 1e-12 * 2**30
    ([T4 @ np.diag([2**-10, 2**-10, 2**-10, 1.0])], [True]),  # det 9e-10, translated by 1e4
], ids=["w-off", "w-noise", "x-off", "z-off", "scaled-noise", "scaled-off", "per-joint",
        "per-joint-row", "translated", "at-threshold", "tiny", "vanishing", "small", "flat",
        "flat-singular", "flat-invertible", "small-translated"])
def test_inverse_binds_are_kept_unless_they_break_glTF_s_rule(tmp_path, binds, kept):
    """Kept ones end in exactly 0 0 0 1: float noise in the last row is repaired (said first)."""
    rig = read_gltf(skin_with_binds(tmp_path, binds))
    near = 0
    for k, (given, keep) in enumerate(zip(binds, kept, strict=True)):
        f32 = given.astype(np.float32).astype(np.float64)
        if keep:
            near += not np.array_equal(f32[3], [0, 0, 0, 1])
            f32[3] = [0, 0, 0, 1]
        np.testing.assert_array_equal(rig.skins[0].inverse_binds[k],
                                      f32 if keep else recomputed(k), err_msg=str(k))
    bad = kept.count(False)
    assert rig.repairs == ([f"{near} inverse bind matri{'x' if near == 1 else 'ces'} ended in a "
                            "last row within 1e-05 of 0 0 0 1 but not exactly it (float "
                            "rounding, such as 0.99999994 for 1) and now end in exactly 0 0 0 1"]
                           if near else []) + (
        [f"{bad} inverse bind matri{'x' if bad == 1 else 'ces'} broke glTF's "
         "rule (last row not 0 0 0 1, or singular) and "
         f"{'was' if bad == 1 else 'were'} recomputed from the rest pose"] if bad else [])


# ---- strips and fans, as the specification (3.7.2.1) lists their triangles -------------------

def spec_triangles(mode: int, v: list[int]) -> list[tuple[int, int, int]]:
    if mode == 4:
        return [tuple(v[i:i + 3]) for i in range(0, len(v), 3)]
    if mode == 5:  # strip: the winding flips every other triangle
        return [(v[i], v[i + 1], v[i + 2]) if i % 2 == 0 else (v[i + 1], v[i], v[i + 2])
                for i in range(len(v) - 2)]
    return [(v[0], v[i + 1], v[i + 2]) for i in range(len(v) - 2)]  # fan


FIVE = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 2, 0], [1, 2, 0]]


@pytest.mark.parametrize("mode", [4, 5, 6])
@pytest.mark.parametrize("indices", [None, [5, 3, 4, 1, 2, 0], [2, 0, 1, 3, 5, 4, 1, 5, 0]],
                         ids=["none", "six", "nine"])
def test_triangles_strips_and_fans(tmp_path, mode, indices):
    g = Gltf()
    g.js["nodes"] = [{"mesh": 0}]
    prim = {"attributes": {"POSITION": g.accessor(FIVE, FLOAT, "VEC3")}, "mode": mode}
    if indices is not None:
        prim["indices"] = g.accessor(np.array(indices)[:, None], USHORT, "SCALAR")
    g.js["meshes"] = [{"primitives": [prim]}]
    faces = read_gltf(g.save(tmp_path / "a.gltf")).meshes[0].faces
    assert faces.dtype == np.int64
    assert list(map(tuple, faces.tolist())) == spec_triangles(
        mode, list(range(6)) if indices is None else indices)


@pytest.mark.parametrize("top", [5, 6])
def test_an_index_must_be_below_the_vertex_count(tmp_path, top):
    g = Gltf()
    g.js["nodes"] = [{"mesh": 0}]
    g.js["meshes"] = [{"primitives": [{
        "attributes": {"POSITION": g.accessor(FIVE, FLOAT, "VEC3")},
        "indices": g.accessor(np.array([0, 1, top])[:, None], USHORT, "SCALAR")}]}]
    path = g.save(tmp_path / "a.gltf")
    if top < 6:
        assert read_gltf(path).meshes[0].faces.tolist() == [[0, 1, 5]]
    else:
        assert refusal(path) == \
            "/meshes/0/primitives/0/indices: an index is not below the vertex count 6"


@pytest.mark.parametrize("mode", [5, 6])
def test_a_strip_or_fan_of_two_vertices_has_no_triangles(tmp_path, mode):
    g = Gltf()
    g.js["nodes"] = [{"mesh": 0}]
    g.js["meshes"] = [{"primitives": [{
        "attributes": {"POSITION": g.accessor(FIVE[:2], FLOAT, "VEC3")}, "mode": mode}]}]
    assert read_gltf(g.save(tmp_path / "a.gltf")).meshes[0].faces.shape == (0, 3)


def test_float_indices_are_refused_naming_the_index_formats(tmp_path):
    g = Gltf()
    g.js["nodes"] = [{"mesh": 0}]
    g.js["meshes"] = [{"primitives": [{
        "attributes": {"POSITION": g.accessor(TRIANGLE, FLOAT, "VEC3")},
        "indices": g.accessor([[0.0], [1.0], [2.0]], FLOAT, "SCALAR")}]}]
    assert refusal(g.save(tmp_path / "a.gltf")) == (
        "/meshes/0/primitives/0/indices: accessor 1 is FLOAT SCALAR; expected SCALAR of "
        "UNSIGNED_BYTE, UNSIGNED_SHORT, UNSIGNED_INT")


# ---- strips and fans keep the winding the specification gives --------------------------

def _spec_triangles(mode: int, idx: list[int]) -> list[tuple[int, int, int]]:
    """glTF 2.0, 3.7.2.1: strip p_i = {v_i, v_(i+(1+i%2)), v_(i+(2-i%2))}; fan
    p_i = {v_(i+1), v_(i+2), v_0}."""
    n = len(idx) - 2
    if mode == 5:
        return [(idx[i], idx[i + 1 + i % 2], idx[i + 2 - i % 2]) for i in range(n)]
    return [(idx[i + 1], idx[i + 2], idx[0]) for i in range(n)]


def _same_winding(a, b) -> bool:
    rotations = {tuple(b[k:] + b[:k]) for k in range(3)}
    return tuple(a) in rotations


@pytest.mark.parametrize("mode", [5, 6])
def test_strips_and_fans_decode_with_the_spec_winding(mode, tmp_path):
    src = tmp_path / "base.gltf"
    write_gltf(cylinder(weights="linear", segments=8, rings=5), src, embed=True)
    d = Doc(src)
    prim = d.js["meshes"][0]["primitives"][0]
    idx = [0, 1, 9, 10, 18, 17, 25, 26, 3]
    prim["mode"] = mode
    prim["indices"] = d.add(np.array(idx, "<u2"), "SCALAR", 5123, target=34963)
    faces = read_gltf(d.save(tmp_path / f"mode{mode}.gltf")).meshes[0].faces.tolist()
    spec = _spec_triangles(mode, idx)
    assert len(faces) == len(spec)
    assert all(_same_winding(list(f), list(s)) for f, s in zip(faces, spec, strict=True))
