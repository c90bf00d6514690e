"""The GLB container the glTF writer frames (glTF 2.0 specification, section 4.4), the output
names it accepts, and the data its errors carry."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest

from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.io.gltf_document import GltfDocument
from skin2gltf.io.gltf_json import json_entries
from skin2gltf.io.gltf_write import build_document, glb_frame, gltf_suffix, write_gltf
from skin2gltf.rig import Rig, Skeleton

JSON_CHUNK, BIN_CHUNK = 0x4E4F534A, 0x004E4942  # "JSON" and "BIN\0" read as uint32 LE


def chunks(blob: bytes) -> list[tuple[int, bytes]]:
    """The chunks of a GLB, its 12-byte header checked against the specification."""
    magic, version, length = struct.unpack_from("<III", blob, 0)
    assert (magic, version, length) == (0x46546C67, 2, len(blob))
    out, at = [], 12
    while at < len(blob):
        size, kind = struct.unpack_from("<II", blob, at)
        assert size % 4 == 0
        out.append((kind, blob[at + 8:at + 8 + size]))
        at += 8 + size
    assert at == len(blob)
    return out


def test_a_written_glb_is_a_json_chunk_padded_with_spaces_then_the_buffer(tmp_path):
    out = tmp_path / "c.glb"
    write_gltf(cylinder(segments=6, rings=3), out)
    (k0, js), (k1, data) = chunks(out.read_bytes())
    assert (k0, k1) == (JSON_CHUNK, BIN_CHUNK)
    text = js.rstrip(b" ")
    assert len(js) - len(text) < 4
    doc = json.loads(text)
    assert doc["buffers"] == [{"byteLength": len(data)}]
    # Every buffer view lies in the BIN chunk, and the chunk ends at the last one, padded.
    end = max(v["byteOffset"] + v["byteLength"] for v in doc["bufferViews"])
    assert end <= len(data) < end + 4 and data[end:] == b"\0" * (len(data) - end)


def test_glb_frame_pads_the_json_with_spaces_and_the_data_with_zeros():
    js = json.dumps({"extras": "ü"}, ensure_ascii=False).encode()  # 16 bytes, one of them 2
    data = b"\x01\x02\x03\x04\x05"
    head, bin_head, pad = glb_frame(js, len(data))
    blob = head + bin_head + data + pad
    (k0, c0), (k1, c1) = chunks(blob)
    assert (k0, k1) == (JSON_CHUNK, BIN_CHUNK)
    assert c0 == js  # already a multiple of 4
    assert c1 == data + b"\0\0\0"
    head, bin_head, pad = glb_frame(b'{"a":1}', 0)  # 7 bytes of JSON, no data
    assert bin_head == pad == b""
    assert chunks(head) == [(JSON_CHUNK, b'{"a":1} ')]


def test_a_rig_without_data_makes_a_glb_without_a_bin_chunk(tmp_path):
    sk = Skeleton(["root"], [-1], np.zeros((1, 3)), np.array([[0.0, 0.0, 0.0, 1.0]]))
    out = tmp_path / "n.glb"
    write_gltf(Rig("n", sk, [], [], []), out)
    ((kind, js),) = chunks(out.read_bytes())
    assert kind == JSON_CHUNK and "buffers" not in json.loads(js)


def test_a_glb_past_4_gib_is_refused_with_its_size():
    with pytest.raises(Skin2GltfError) as e:
        glb_frame(b"{}", 2**32)
    # 12 header + 8 + 4 JSON chunk + 8 + 2**32 BIN chunk
    assert str(e.value) == ("a GLB holds at most 4,294,967,295 bytes; this one would take "
                            "4,294,967,328 (write .gltf instead)")


@pytest.mark.parametrize(("name", "embed", "suffix"), [
    ("a.glb", False, ".glb"), ("a.GLTF", True, ".gltf"), ("a.gltf", False, ".gltf"),
])
def test_gltf_suffix_takes_glb_and_gltf_in_any_case(name, embed, suffix):
    assert gltf_suffix(Path(name), embed) == suffix


def test_gltf_suffix_refuses_other_names_and_an_embedded_glb():
    with pytest.raises(Skin2GltfError) as e:
        gltf_suffix(Path("a.obj"), False)
    assert str(e.value) == "a.obj: output must end in .glb or .gltf"
    with pytest.raises(Skin2GltfError) as e:
        gltf_suffix(Path("a.bin"), False, "a vertex-animation glTF")
    assert str(e.value) == "a.bin: a vertex-animation glTF must end in .glb or .gltf"
    with pytest.raises(Skin2GltfError) as e:
        gltf_suffix(Path("a.GLB"), True)
    assert str(e.value) == "a.GLB: --embed applies to .gltf output only"


@pytest.mark.parametrize("count", [0, 9])
def test_max_influences_out_of_range_is_an_error_of_that_option(count):
    with pytest.raises(Skin2GltfError) as e:
        build_document(cylinder(segments=6, rings=3), max_influences=count)
    assert (e.value.option, e.value.where) == ("max_influences", None)
    assert str(e.value) == f"--max-influences: {count} is not between 1 and 8"


def test_a_document_error_names_the_file_and_pointer_as_its_place(tmp_path):
    path = tmp_path / "a.gltf"
    path.write_text('{"asset": {"version": "2.0"}, "nodes": [{"mesh": 3}]}')
    e = GltfDocument(path).fail("/nodes/0/mesh", "3 is not a valid meshes index")
    assert (e.where, e.message, e.option) == (f"{path}: /nodes/0/mesh",
                                              "3 is not a valid meshes index", None)
    assert str(e) == f"{path}: /nodes/0/mesh: 3 is not a valid meshes index"


def test_json_entries_walks_every_object_outside_extras_last_child_first():
    value = {"a": {"b": 1}, "extras": {"x": {"extensions": {}}},
             "c": [{"d": 2}, {"e": {"extensions": {"E": {}}}}]}
    assert [k for k, _ in json_entries(value)] == ["a", "c", "e", "extensions", "E", "d", "b"]
