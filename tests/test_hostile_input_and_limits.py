"""Regression tests for the seven classes of input the fuzzer found getting past the one
error (issue #12), each with a minimal file, seen from the command line: exactly one
``Error:`` line on stderr (no traceback, no numpy warning), exit 2, no file left behind; and
the resource limits, their message and ``--allow-large``."""

from __future__ import annotations

import json
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from skin2gltf.cli import cli
from skin2gltf.errors import Skin2GltfError

ASSET = '"asset": {"version": "2.0"}'


def convert(tmp_path: Path, name: str, files: dict[str, str | bytes], *extra: str):
    """Write ``files`` into a fresh folder, convert ``name``; return (result, folder)."""
    folder = tmp_path / "in"
    folder.mkdir(parents=True)
    for n, data in files.items():
        (folder / n).write_bytes(data.encode("utf-8", "surrogatepass")
                                 if isinstance(data, str) else data)
    before = sorted(p.name for p in folder.iterdir())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")  # pytest would otherwise keep them from stderr
        r = CliRunner().invoke(cli, ["convert", str(folder / name), "-o",
                                     str(folder / "out.glb"), *extra])
    assert not caught, [str(w.message) for w in caught]
    if r.exit_code != 0:
        assert sorted(p.name for p in folder.iterdir()) == before, "a file was left behind"
    return r, folder


def one_error(r, folder: Path) -> str:
    """The message of the one ``Error:`` line, which is all stderr holds; exit status 2."""
    assert r.exit_code == 2, (r.exit_code, r.stderr, r.exception)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), r.stderr
    return lines[0][len("Error: "):].replace(str(folder) + "/", "")


# ---- 1. integers of thousands of digits --------------------------------------------------

def test_an_integer_of_thousands_of_digits_is_refused_at_its_pointer(tmp_path):
    text = f'{{{ASSET}, "scene": 0, "nodes": [{{"mesh": {"9" * 5000}}}]}}'
    msg = one_error(*convert(tmp_path, "a.gltf", {"a.gltf": text}))
    assert msg == "a.gltf: /nodes/0/mesh: the number 999999999999...(5000 characters) is out of " \
        "range"


def test_a_long_integer_in_passed_through_extras_is_refused_too(tmp_path):
    text = f'{{{ASSET}, "extras": {{"a": [1, {"1" * 30}]}}}}'
    assert one_error(*convert(tmp_path, "a.gltf", {"a.gltf": text})) == \
        f"a.gltf: /extras/a/1: the number {'1' * 12}...(30 characters) is out of range"


def test_nan_and_1e999_literals_are_refused_at_their_pointer(tmp_path):
    for k, lit in enumerate(("NaN", "1e999", "-Infinity")):
        text = f'{{{ASSET}, "materials": [{{"alphaCutoff": {lit}}}]}}'
        assert one_error(*convert(tmp_path / str(k), "a.gltf", {"a.gltf": text})) == \
            f"a.gltf: /materials/0/alphaCutoff: the number {lit} is out of range"


def test_extras_nested_900_deep_are_refused_before_copying_them_recurses_too_deep(tmp_path):
    text = f'{{{ASSET}, "materials": [{{"extras": {"[" * 900}{"]" * 900}}}]}}'
    msg = one_error(*convert(tmp_path, "a.gltf", {"a.gltf": text}))
    assert msg.startswith("a.gltf: /materials/0/extras/0/0/") and \
        msg.endswith(": nested deeper than 64 levels"), msg


def test_thousands_of_objects_nested_past_64_are_refused_before_parsing_them(tmp_path,
                                                                             monkeypatch):
    """3,000 nodes each carrying 600 levels of extras (10 MB): refused at the first, without
    building the 1.8 million objects (which took seconds) only to refuse them."""
    from skin2gltf.io import gltf_read

    deep = '{"a":' * 600 + "1" + "}" * 600
    text = f'{{{ASSET}, "nodes": [' + ", ".join([f'{{"extras": {deep}}}'] * 3000) + "]}"
    parsed = []
    loads = json.loads
    monkeypatch.setattr(gltf_read.json, "loads", lambda s, **k: parsed.append(len(s)) or
                        loads(s, **k))
    msg = one_error(*convert(tmp_path, "a.gltf", {"a.gltf": text}))
    assert msg == "a.gltf: /nodes/0/extras" + "/a" * 61 + ": nested deeper than 64 levels"
    assert max(parsed) < 1000 < len(text)  # only the text before the 66th level was parsed


def test_nesting_past_64_after_an_integer_of_20000_digits_is_refused_at_its_pointer(tmp_path):
    """The pointer comes from parsing the text before the nesting, which holds the integer:
    it is read as the whole file is, not handed to int() (found by a fuzz campaign)."""
    text = f'{{{ASSET}, "extras": [{"9" * 20000}, {"[" * 70}{"]" * 70}]}}'
    assert one_error(*convert(tmp_path, "a.gltf", {"a.gltf": text})) == \
        "a.gltf: /extras/1" + "/0" * 62 + ": nested deeper than 64 levels"


@pytest.mark.parametrize(("text", "offset"), [
    # Brackets in strings, escaped quotes among them, are no nesting.
    ('{"s": "' + "[" * 100 + '", "t": "\\"' + "{" * 100 + '"}', None),
    # An escaped backslash ends its string: the brackets after it nest.
    ('{"s": "\\\\", "d": ' + "[" * 70 + "]" * 70 + "}", 17 + 64),
    ('[' * 65 + ']' * 65, None),  # 65 levels: a path of 64, the most allowed
    ('[' * 66 + ']' * 66, 65),
])
def test_nesting_is_counted_outside_strings_only(text, offset):
    from skin2gltf.io.gltf_json import _first_too_deep

    found = _first_too_deep(text.encode())
    assert (found and found[0]) == offset, (found, text[:40])
    if offset is not None:
        assert text[offset] in "[{"


@pytest.mark.parametrize("where", ["meshes", "textures"])
def test_extensions_that_are_not_an_object_are_refused_at_their_pointer(tmp_path, where):
    js = {"asset": {"version": "2.0"}, "nodes": [{"mesh": 0}],
          "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
          "accessors": [{"componentType": 5126, "count": 3, "type": "VEC3"}],
          "textures": [{}]}
    target = js["meshes"][0]["primitives"][0] if where == "meshes" else js["textures"][0]
    target["extensions"] = 1
    pointer = "/meshes/0/primitives/0" if where == "meshes" else "/textures/0"
    assert one_error(*convert(tmp_path, "a.gltf", {"a.gltf": json.dumps(js)})) == \
        f"a.gltf: {pointer}/extensions: expected an object"


def test_a_draco_position_of_four_components_is_refused_at_its_pointer(tmp_path):
    pytest.importorskip("DracoPy")
    from helpers import fuzz

    seed = fuzz._draco_seed(tmp_path / "seed")
    js, binary = fuzz._glb_parts(seed.files["draco.glb"])
    ext = js["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]
    ext["attributes"]["POSITION"] = ext["attributes"]["WEIGHTS_0"]  # a VEC4 attribute
    msg = one_error(*convert(tmp_path, "d.glb", {"d.glb": fuzz._glb_bytes(js, binary)}))
    assert msg == ("d.glb: /meshes/0/primitives/0/extensions/KHR_draco_mesh_compression/"
                   "attributes/POSITION: the Draco attribute has 4 components; POSITION takes 3")


# ---- 2. URIs with %00 or lone surrogates --------------------------------------------------

@pytest.mark.parametrize(("uri", "what"), [
    ("a%00b.png", "'a%00b.png' holds a NUL or control character"),
    ("%ED%A0%80.png", "'%ED%A0%80.png' is not UTF-8 once percent-decoded"),
    ("%ff.png", "'%ff.png' is not UTF-8 once percent-decoded"),
    ("..%2F..%2Fx.png", "'..%2F..%2Fx.png' leaves the file's folder"),
    ("%2Fetc%2Fpasswd", "'%2Fetc%2Fpasswd': only relative paths and data: URIs are read"),
    ("x" * 2000, f"'{'x' * 80}' is too long"),
])
def test_bad_image_uris_are_refused_before_the_file_system_sees_them(tmp_path, uri, what):
    text = json.dumps({"asset": {"version": "2.0"}, "images": [{"uri": uri}]})
    assert one_error(*convert(tmp_path, "a.gltf", {"a.gltf": text})) == \
        f"a.gltf: /images/0/uri: {what}"


def test_a_lone_surrogate_in_a_buffer_uri_is_refused(tmp_path):
    text = (f'{{{ASSET}, "buffers": [{{"uri": "\\ud800.bin", "byteLength": 4}}], '
            '"bufferViews": [{"buffer": 0, "byteLength": 4}], "accessors": [{"bufferView": 0, '
            '"componentType": 5126, "count": 1, "type": "SCALAR"}]}')
    assert one_error(*convert(tmp_path, "a.gltf", {"a.gltf": text})) == \
        "a.gltf: /buffers/0/uri: is not valid Unicode (it holds a lone surrogate)"


@pytest.mark.parametrize(("name", "what"), [
    (".", "'.': names a folder, not a file"),
    ("a\x00.png", "'a\\x00.png': holds a NUL or control character"),
    ("../x.png", "'../x.png': only files in the OBJ's folder are read"),
])
def test_bad_texture_paths_in_an_mtl_are_refused_at_their_line(tmp_path, name, what):
    obj = "mtllib a.mtl\nusemtl m\n" + TRI + "vt 0 0\nsk 0 1\nsk 0 1\nsk 0 1\nf 1/1 2/1 3/1\n"
    mtl = f"newmtl m\nKd 1 1 1\nmap_Kd {name}\n"
    assert one_error(*convert(tmp_path, "a.obj", {"a.obj": obj, "a.skeleton": SKEL,
                                                  "a.mtl": mtl})) == f"a.mtl:3: {what}"


def test_a_buffer_byte_length_of_2_to_the_64_is_not_read_as_such(tmp_path):
    text = json.dumps({"asset": {"version": "2.0"}, "nodes": [{"mesh": 0}],
                       "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
                       "buffers": [{"uri": "a.bin", "byteLength": 2**64}],
                       "bufferViews": [{"buffer": 0, "byteLength": 12}],
                       "accessors": [{"bufferView": 0, "componentType": 5126, "count": 1,
                                      "type": "VEC3"}]})
    assert one_error(*convert(tmp_path, "a.gltf", {"a.gltf": text, "a.bin": b"\0" * 16})) == \
        "a.gltf: /buffers/0: holds 16 bytes, fewer than byteLength 18446744073709551616"


# ---- 3. finite but huge values that overflow later ---------------------------------------

def test_a_node_matrix_with_scale_1e200_is_refused_at_its_pointer(tmp_path):
    m = [1e200, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    text = json.dumps({"asset": {"version": "2.0"}, "nodes": [{"matrix": m}]})
    assert one_error(*convert(tmp_path, "a.gltf", {"a.gltf": text})) == \
        "a.gltf: /nodes/0/matrix: a value 1e+200 is beyond ±1e+12, the bound on coordinates, " \
        "scales and weights"


def test_scales_within_the_bound_that_compose_beyond_it_are_refused(tmp_path):
    nodes = [{"scale": [1e10] * 3, "children": [1]}, {"scale": [1e10] * 3, "children": [2]},
             {"translation": [1.0, 0.0, 0.0]}]
    text = json.dumps({"asset": {"version": "2.0"}, "nodes": nodes})
    assert one_error(*convert(tmp_path, "a.gltf", {"a.gltf": text})) == \
        "a.gltf: /nodes/1: its transform and its ancestors' compose to a world transform " \
        "beyond ±1e+12"


# ---- 4. and 5. huge values in the course formats -----------------------------------------

SKEL = "-1 0 0 0 0 0 0 1\n0 0 1 0 0 0 0 1\n"
TRI = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"


def test_sk_weights_of_1e308_are_refused_at_their_line(tmp_path):
    obj = TRI + "sk 0 1\nsk 0 1e308 1 1e308\nsk 1 1\nf 1 2 3\n"
    assert one_error(*convert(tmp_path, "a.obj", {"a.obj": obj, "a.skeleton": SKEL})) == \
        "a.obj:5: sk: weight of joint 0: '1e308' is beyond ±1e+12, the bound on coordinates, " \
        "scales and weights"


def test_a_vertex_at_minus_1e308_without_sk_lines_is_refused_at_its_line(tmp_path):
    obj = "v 0 0 0\nv -1e308 0 0\nv 0 1 0\nf 1 2 3\n"
    assert one_error(*convert(tmp_path, "a.obj", {"a.obj": obj, "a.skeleton": SKEL})) == \
        "a.obj:2: v: x: '-1e308' is beyond ±1e+12, the bound on coordinates, scales and weights"


def test_a_joint_at_1e154_is_refused_at_its_line(tmp_path):
    skel = "-1 0 0 0 0 0 0 1\n0 0 1e154 0 0 0 0 1\n"
    msg = one_error(*convert(tmp_path, "a.obj", {"a.obj": TRI + "f 1 2 3\n",
                                                 "a.skeleton": skel}))
    assert msg.startswith("a.skeleton:2: ") and "'1e154' is beyond ±1e+12" in msg, msg


def test_course_translations_within_the_bound_that_add_up_beyond_it_are_refused(tmp_path):
    skel = "-1 0 0 0 0 0 0 1\n0 0 9e11 0 0 0 0 1\n1 0 9e11 0 0 0 0 1\n"
    assert one_error(*convert(tmp_path, "a.obj", {"a.obj": TRI + "f 1 2 3\n",
                                                  "a.skeleton": skel})) == \
        "a.skeleton: joint 2 ('joint_2'): its rest transform composes to a world transform " \
        "beyond ±1e+12"


def test_an_animated_pose_beyond_the_bound_is_one_error_when_baked(tmp_path):
    """Each key is within the bound, the chain of two scaled nodes is not."""
    keys = struct.pack("<2f", 0.0, 1.0) + struct.pack("<6f", 1, 1, 1, 1e7, 1e7, 1e7)
    js = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
          "nodes": [{"children": [1]}, {"children": [2]}, {"mesh": 0}],
          "meshes": [{"primitives": [{"attributes": {"POSITION": 2}}]}],
          "buffers": [{"byteLength": 68}],
          "bufferViews": [{"buffer": 0, "byteLength": 8}, {"buffer": 0, "byteOffset": 8,
                                                           "byteLength": 24},
                          {"buffer": 0, "byteOffset": 32, "byteLength": 36}],
          "accessors": [{"bufferView": 0, "componentType": 5126, "count": 2, "type": "SCALAR",
                         "min": [0], "max": [1]},
                        {"bufferView": 1, "componentType": 5126, "count": 2, "type": "VEC3"},
                        {"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC3"}],
          "animations": [{"samplers": [{"input": 0, "output": 1}] * 2,
                          "channels": [{"sampler": k, "target": {"node": k, "path": "scale"}}
                                       for k in (0, 1)]}]}
    data = keys + struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "a.glb").write_bytes(_glb(js, data))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = CliRunner().invoke(cli, ["bake", str(folder / "a.glb"), "-o",
                                     str(folder / "a.npz"), "--fps", "4"])
    assert not caught, [str(w.message) for w in caught]
    assert one_error(r, folder) == "clip 0: node 1 moves to a world transform " \
        "beyond ±1e+12"
    assert sorted(p.name for p in folder.iterdir()) == ["a.glb"]


# ---- 6. decompression bombs and the limits -----------------------------------------------

def _unbacked(count: int, copies: int = 1) -> str:
    """A glTF whose POSITION accessor has no bufferView (all zeros, as the spec allows)."""
    return json.dumps({
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}] * copies}],
        "accessors": [{"componentType": 5126, "count": count, "type": "VEC3",
                       "min": [0, 0, 0], "max": [0, 0, 0]}]})


def test_a_2kb_file_asking_for_gigabytes_is_refused_before_allocating(tmp_path):
    msg = one_error(*convert(tmp_path, "a.gltf", {"a.gltf": _unbacked(3 * 2**22)}))
    assert msg.startswith("a.gltf: /accessors/0/count: ") and "decompression bomb" in msg
    assert "--allow-large" in msg


def test_one_primitive_repeated_300_times_is_counted_each_time(tmp_path):
    msg = one_error(*convert(tmp_path, "a.gltf", {"a.gltf": _unbacked(3 * 2**10, 300)}))
    # Decoded once, charged again for every further instance, at its pointer.
    assert msg.startswith("a.gltf: /meshes/0/primitives/137: ") and \
        "over 1,000 times their size" in msg, msg


def test_one_primitive_listed_3000_times_is_decoded_once_and_its_data_written_once(
        tmp_path, monkeypatch):
    """Each instance is its own primitive in the output (its own material), all sharing the
    accessors of the first: not 3,000 copies of the data (an 11 MB file from 280 KB, and a
    second of CPU, in a fuzz campaign)."""
    from helpers.oracles import assert_valid

    from skin2gltf.generate import cylinder
    from skin2gltf.io import gltf_read
    from skin2gltf.io.gltf_write import write_gltf

    write_gltf(cylinder(segments=8, rings=5), tmp_path / "one.gltf", embed=True)
    js = json.loads((tmp_path / "one.gltf").read_text())
    prim = js["meshes"][0]["primitives"][0]
    js["materials"] = [{"name": "a"}, {"name": "b"}]
    js["meshes"][0]["primitives"] = [dict(prim, material=k % 2) for k in range(3000)]
    decoded = []
    accessor = gltf_read.GltfDocument.accessor
    monkeypatch.setattr(gltf_read.GltfDocument, "accessor",
                        lambda self, i, *a: decoded.append(i) or accessor(self, i, *a))
    r, folder = convert(tmp_path, "many.gltf", {"many.gltf": json.dumps(js)})
    assert r.exit_code == 0, r.stderr
    assert decoded.count(prim["attributes"]["POSITION"]) == 1
    out = folder / "out.glb"
    n = struct.unpack_from("<I", out.read_bytes(), 12)[0]
    written = json.loads(out.read_bytes()[20:20 + n])
    prims = written["meshes"][0]["primitives"]
    assert len(prims) == 3000 and [p["material"] for p in prims[:4]] == [0, 1, 0, 1]
    assert len({json.dumps(p["attributes"]) for p in prims}) == 1
    assert len(written["accessors"]) == len(js["accessors"])
    assert out.stat().st_size < 2 * len(json.dumps(js))
    assert_valid(out)


@pytest.mark.parametrize("backed", [False, True])
def test_decoding_an_accessor_takes_no_more_memory_than_its_decoded_array(tmp_path, backed):
    """The limits charge an accessor its float64 size; decoding it must not take more (a
    copy in float32 first, temporaries of its size in the checks: a 445 KB file's 384 MB
    array, within the limits, once needed 1 GB and ran out of memory in a fuzz campaign)."""
    import tracemalloc

    from skin2gltf.io.gltf_document import FLOAT_ONLY, GltfDocument
    from skin2gltf.limits import UNLIMITED

    count = 1 << 20
    acc = {"componentType": 5126, "count": count, "type": "VEC3"}
    js = {"asset": {"version": "2.0"}, "accessors": [acc]}
    binary = b""
    if backed:
        binary = np.linspace(-1.0, 1.0, 3 * count, dtype="<f4").tobytes()
        js["buffers"] = [{"byteLength": len(binary)}]
        js["bufferViews"] = [{"buffer": 0, "byteLength": len(binary)}]
        acc["bufferView"] = 0
    (tmp_path / "a.glb").write_bytes(_glb(js, binary))
    doc = GltfDocument(tmp_path / "a.glb", UNLIMITED)
    tracemalloc.start()
    try:
        out = doc.accessor(0, "/x", ("VEC3",), FLOAT_ONLY)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert out.shape == (count, 3) and out.dtype == np.float64
    assert peak < 1.05 * out.nbytes, (peak, out.nbytes)


def test_reading_a_skinned_glb_takes_little_more_than_its_decoded_arrays(tmp_path):
    """What the limits charge (each accessor in float64) is what reading holds, and the peak
    on the way is not much more: joints are not turned to float64 and back, nor copied again
    to zero their unused slots or to join a single set (the peak was 2.05 times the charge)."""
    import tracemalloc

    from skin2gltf import limits
    from skin2gltf.generate import cylinder
    from skin2gltf.io import gltf_document, gltf_read
    from skin2gltf.io.gltf_write import write_gltf

    write_gltf(cylinder(segments=200, rings=200), tmp_path / "c.glb")
    budgets = []

    class Recording(limits.Budget):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            budgets.append(self)

    old = gltf_document.Budget
    gltf_document.Budget = Recording
    tracemalloc.start()
    try:
        rig = gltf_read.read_gltf(tmp_path / "c.glb")
        held, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
        gltf_document.Budget = old
    charged = budgets[0].used["decoded_bytes"]
    assert rig.meshes[0].positions.shape[0] > 40_000
    assert held < 1.1 * charged and peak < 1.7 * charged, (held / charged, peak / charged)


def test_a_glb_or_bin_is_written_part_after_part_not_joined_first(tmp_path, monkeypatch):
    """Joining the buffer's parts (and then the GLB's chunks) held two more copies of the
    buffer while writing; only an embedded buffer (base64 in the JSON) is joined."""
    from skin2gltf.generate import cylinder
    from skin2gltf.io import gltf_write

    rig = cylinder(segments=8, rings=5)
    gltf_write.write_gltf(rig, tmp_path / "joined.glb")
    gltf_write.write_gltf(rig, tmp_path / "joined.gltf")

    def joined(self):
        raise AssertionError("the buffer was joined")

    monkeypatch.setattr(gltf_write.BufferBuilder, "data", joined)
    gltf_write.write_gltf(rig, tmp_path / "parts.glb")
    gltf_write.write_gltf(rig, tmp_path / "parts.gltf")
    assert (tmp_path / "parts.glb").read_bytes() == (tmp_path / "joined.glb").read_bytes()
    (parts,), (joined_bin,) = tmp_path.glob("parts.*.bin"), tmp_path.glob("joined.*.bin")
    assert parts.read_bytes() == joined_bin.read_bytes()
    with pytest.raises(AssertionError, match="joined"):
        gltf_write.write_gltf(rig, tmp_path / "embedded.gltf", embed=True)


def test_an_animation_output_of_the_wrong_count_is_refused_before_it_is_decoded(
        tmp_path, monkeypatch):
    """A buffer-less output of 2^24 VEC3 for 2 key times: refused from its count, never
    allocated (384 MB, the fuzz campaign's out-of-memory case)."""
    from skin2gltf.io import gltf_read

    keys = struct.pack("<2f", 0.0, 1.0)
    js = {"asset": {"version": "2.0"}, "nodes": [{}], "buffers": [{"byteLength": 8}],
          "bufferViews": [{"buffer": 0, "byteLength": 8}],
          "accessors": [{"bufferView": 0, "componentType": 5126, "count": 2, "type": "SCALAR",
                         "min": [0], "max": [1]},
                        {"componentType": 5126, "count": 1 << 24, "type": "VEC3"}],
          "animations": [{"samplers": [{"input": 0, "output": 1}],
                          "channels": [{"sampler": 0, "target": {"node": 0,
                                                                 "path": "translation"}}]}]}
    decoded = []
    accessor = gltf_read.GltfDocument.accessor
    monkeypatch.setattr(gltf_read.GltfDocument, "accessor",
                        lambda self, i, *a: decoded.append(i) or accessor(self, i, *a))
    msg = one_error(*convert(tmp_path, "a.glb", {"a.glb": _glb(js, keys)}, "--allow-large"))
    assert msg == "a.glb: /animations/0/samplers/0/output: expected 2 VEC3 values for 2 key " \
        "times"
    assert decoded == [0]


def test_running_out_of_memory_is_one_error_naming_the_file(tmp_path, monkeypatch):
    """The last line of defence, for an input within the limits that this machine cannot
    hold: our one line, exit 2, no output, not a MemoryError's traceback."""
    from skin2gltf.io import gltf_write

    def exhausted(*args, **kwargs):
        raise MemoryError("Unable to allocate 384. MiB for an array with shape (16777216, 3)")

    monkeypatch.setattr(gltf_write, "built_document", exhausted)
    text = json.dumps({"asset": {"version": "2.0"}, "nodes": [{}]})
    r, folder = convert(tmp_path, "a.gltf", {"a.gltf": text})
    assert one_error(r, folder) == (
        "a.gltf: out of memory (Unable to allocate 384. MiB for an array with shape "
        "(16777216, 3)); it is within the input limits (see 'Limits' in the README), but "
        "needs more memory than this machine gives")


def test_allow_large_reads_what_the_limits_refuse(tmp_path):
    files = {"a.gltf": _unbacked(3 * 2**14)}  # 1.2 MB decoded from 300 bytes
    one_error(*convert(tmp_path / "1", "a.gltf", files))
    r, folder = convert(tmp_path / "2", "a.gltf", files, "--allow-large")
    assert r.exit_code == 0, r.stderr
    assert (folder / "out.glb").exists()


def test_a_limit_error_says_which_limit_and_by_how_much():
    from skin2gltf import limits

    budget = limits.Budget(limits.Limits(vertices=1000))
    budget.charge("vertices", 600, "a.glb: /meshes/0/primitives/0")
    with pytest.raises(Skin2GltfError) as e:
        budget.charge("vertices", 600, "a.glb: /meshes/0/primitives/1")
    assert str(e.value) == ("a.glb: /meshes/0/primitives/1: 1,200 vertices in all is more "
                            "than the limit of 1,000 (by 200); --allow-large reads it anyway")
    limits.Budget(limits.UNLIMITED).charge("vertices", 10**12, "x")


def test_a_course_rig_beyond_a_limit_is_refused(tmp_path, monkeypatch):
    from skin2gltf import limits

    monkeypatch.setattr(limits, "DEFAULT", limits.Limits(triangles=1))
    obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nsk 0 1\nsk 0 1\nsk 0 1\nsk 0 1\nf 1 2 3 4\n"
    msg = one_error(*convert(tmp_path, "a.obj", {"a.obj": obj, "a.skeleton": SKEL}))
    assert msg == ("a.obj: 2 triangles in all is more than the limit of 1 (by 1); "
                   "--allow-large reads it anyway")


def test_the_bench_memory_cylinder_is_within_the_default_limits(tmp_path, monkeypatch):
    """``make bench-memory`` converts and bakes a 1,000,000-vertex cylinder (segments=1000,
    rings=1000, no caps): what reading its GLB costs grows linearly with the vertices, so a
    10,000-vertex one, scaled by 100, shows the limits' arithmetic."""
    from skin2gltf import limits
    from skin2gltf.generate import cylinder
    from skin2gltf.io import gltf_document, gltf_read
    from skin2gltf.io.gltf_write import write_gltf

    seen = []

    class Recording(limits.Budget):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            seen.append(self)

    monkeypatch.setattr(gltf_document, "Budget", Recording)
    rig = cylinder(segments=100, rings=100, caps=False)
    out = tmp_path / "c.glb"
    write_gltf(rig, out)
    small = gltf_read.read_gltf(out)
    assert sum(m.positions.shape[0] for m in small.meshes) == 10_000
    used, input_bytes = seen[0].used, seen[0].input_bytes
    d = limits.DEFAULT
    assert used["vertices"] * 100 <= d.vertices
    assert used["triangles"] * 100 <= d.triangles
    assert used["decoded_bytes"] * 100 <= d.decoded_bytes
    assert used["decoded_bytes"] <= d.expansion * input_bytes
    big = cylinder(segments=1000, rings=3, caps=False)  # the bench's ring size, few rings
    limits.check_rig_limits(big, d, "cylinder")


# ---- 7. numpy warnings before the Error: line --------------------------------------------

def _glb(js: dict, binary: bytes) -> bytes:
    """A GLB from its JSON and binary chunk (the fuzzer's own framing, written with struct)."""
    from helpers.fuzz import _glb_bytes

    return _glb_bytes(js, binary)


def test_a_signalling_nan_in_a_buffer_is_one_error_without_a_warning(tmp_path):
    data = struct.pack("<3I", 0x7F800001, 0, 0)  # a float32 signalling NaN
    js = {"asset": {"version": "2.0"}, "nodes": [{"mesh": 0}],
          "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
          "buffers": [{"byteLength": 12}], "bufferViews": [{"buffer": 0, "byteLength": 12}],
          "accessors": [{"bufferView": 0, "componentType": 5126, "count": 1, "type": "VEC3"}]}
    with np.errstate(invalid="warn"):  # numpy's default, as the command line has it
        msg = one_error(*convert(tmp_path, "a.glb", {"a.glb": _glb(js, data)}))
    assert msg == "a.glb: /accessors/0: holds NaN or infinity"


def test_key_times_that_do_not_increase_bake_without_a_warning(tmp_path):
    """They break glTF's rule but are read (inspect lists them); evaluating them must not
    divide 0 by 0."""
    data = (struct.pack("<2f", 0.0, 0.0) + struct.pack("<6f", 0, 0, 0, 1, 1, 1)
            + struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0))
    js = {"asset": {"version": "2.0"}, "nodes": [{"mesh": 0}],
          "meshes": [{"primitives": [{"attributes": {"POSITION": 2}}]}],
          "buffers": [{"byteLength": 68}],
          "bufferViews": [{"buffer": 0, "byteLength": 8},
                          {"buffer": 0, "byteOffset": 8, "byteLength": 24},
                          {"buffer": 0, "byteOffset": 32, "byteLength": 36}],
          "accessors": [{"bufferView": 0, "componentType": 5126, "count": 2, "type": "SCALAR"},
                        {"bufferView": 1, "componentType": 5126, "count": 2, "type": "VEC3"},
                        {"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC3"}],
          "animations": [{"samplers": [{"input": 0, "output": 1}],
                          "channels": [{"sampler": 0, "target": {"node": 0,
                                                                 "path": "translation"}}]}]}
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "a.glb").write_bytes(_glb(js, data))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = CliRunner().invoke(cli, ["bake", str(folder / "a.glb"), "-o",
                                     str(folder / "a.npz")])
    assert not caught, [str(w.message) for w in caught]
    assert r.exit_code == 0, r.stderr


def test_a_position_of_1e30_in_a_buffer_is_refused_at_its_accessor(tmp_path):
    data = struct.pack("<3f", 1e30, 0.0, 0.0)
    js = {"asset": {"version": "2.0"}, "nodes": [{"mesh": 0}],
          "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
          "buffers": [{"byteLength": 12}], "bufferViews": [{"buffer": 0, "byteLength": 12}],
          "accessors": [{"bufferView": 0, "componentType": 5126, "count": 1, "type": "VEC3"}]}
    msg = one_error(*convert(tmp_path, "a.glb", {"a.glb": _glb(js, data)}))
    assert msg.startswith("a.glb: /accessors/0: a value 1e+30 is beyond ±1e+12"), msg


def test_a_small_file_with_a_far_key_time_is_not_baked_to_hundreds_of_megabytes(tmp_path):
    from click.testing import CliRunner
    from helpers.gltf_docs import Doc

    from skin2gltf.cli import cli
    from skin2gltf.generate import cylinder
    from skin2gltf.io.gltf_write import write_gltf
    from skin2gltf.limits import DEFAULT, check_bake_size

    src = tmp_path / "base.gltf"
    write_gltf(cylinder(segments=8, rings=5), src, embed=True)
    d = Doc(src)
    sampler = d.js["animations"][0]["samplers"][0]
    times = d.accessor(sampler["input"]).reshape(-1).astype("<f4").copy()
    times[-1] = 18000.0  # one key five hours away: 540,001 frames at 30 fps
    sampler["input"] = d.add(times, "SCALAR", 5126, minmax=True)
    far = d.save(tmp_path / "far.gltf")
    out = tmp_path / "far.pc2"
    r = CliRunner().invoke(cli, ["bake", str(far), "-o", str(out)])
    assert r.exit_code == 2 and r.stderr.count("\n") == 1, r.output
    assert "frames of" in r.stderr and "--allow-large bakes it anyway" in r.stderr
    assert not out.exists()
    # The 1,000,000-vertex, 1,000-frame bake of make bench-memory, from its ~50 MB GLB, passes.
    check_bake_size(1000, 1_000_000, 50_000_000, DEFAULT, "cylinder.glb")
