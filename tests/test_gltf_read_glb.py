"""gltf_read: GLB containers read as the glTF 2.0 specification lays them out (a 12-byte
header, then chunks of a 4-byte length, a 4-byte type and the data), built byte by byte here."""

from __future__ import annotations

import json
import struct

import numpy as np
from helpers.gltf_build import FLOAT, TRIANGLE, Gltf, refusal

from skin2gltf.io.gltf_read import read_gltf


def chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack("<I4s", len(data), kind) + data


def glb(*chunks: bytes, length: int | None = None, tail: bytes = b"") -> bytes:
    body = b"".join(chunks)
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body) if length is None else length) + \
        body + tail


def triangle_json(positions_in_bin: bool = True) -> tuple[bytes, bytes]:
    """A rigid triangle whose one buffer is the GLB's BIN chunk; (JSON chunk data, BIN data)."""
    g = Gltf()
    g.js["nodes"] = [{"mesh": 0}]
    g.js["meshes"] = [{"primitives": [{"attributes": {
        "POSITION": g.accessor(TRIANGLE, FLOAT, "VEC3")}}]}]
    g.js["buffers"] = [{"byteLength": len(g.data)}]
    text = json.dumps(g.js).encode()
    return text + b" " * (-len(text) % 4), bytes(g.data)


def test_a_glb_reads_its_first_json_and_first_bin_chunk_and_skips_others(tmp_path):
    text, data = triangle_json()
    other = json.dumps({"asset": {"version": "1.0"}}).encode()
    path = tmp_path / "a.glb"
    path.write_bytes(glb(chunk(b"XTRA", b"1234"), chunk(b"JSON", text),
                         chunk(b"BIN\0", data), chunk(b"JSON", other),
                         chunk(b"BIN\0", b"\xff" * len(data))))
    np.testing.assert_array_equal(read_gltf(path).meshes[0].positions, TRIANGLE)


def test_bytes_past_the_glb_length_are_not_read(tmp_path):
    text, data = triangle_json()
    inside = glb(chunk(b"JSON", text), chunk(b"BIN\0", data))
    path = tmp_path / "a.glb"
    path.write_bytes(glb(chunk(b"JSON", text), chunk(b"BIN\0", data), length=len(inside),
                         tail=chunk(b"BIN\0", data)))
    np.testing.assert_array_equal(read_gltf(path).meshes[0].positions, TRIANGLE)
    # the BIN chunk itself past the length: there is none
    path.write_bytes(glb(chunk(b"JSON", text), length=12 + 8 + len(text),
                         tail=chunk(b"BIN\0", data)))
    assert refusal(path) == "/buffers/0: has no uri and there is no GLB binary chunk"


def test_an_empty_bin_chunk_at_the_very_end_is_read_as_empty(tmp_path):
    text, data = triangle_json()
    path = tmp_path / "a.glb"
    path.write_bytes(glb(chunk(b"JSON", text), chunk(b"BIN\0", b"")))
    assert refusal(path) == f"/buffers/0: holds 0 bytes, fewer than byteLength {len(data)}"


def test_a_chunk_that_ends_exactly_at_the_glb_length_is_read(tmp_path):
    text, data = triangle_json()
    path = tmp_path / "a.glb"
    body = glb(chunk(b"JSON", text), chunk(b"BIN\0", data))
    path.write_bytes(body + b"\0" * 3)  # the file may be longer than the GLB
    np.testing.assert_array_equal(read_gltf(path).meshes[0].positions, TRIANGLE)


def test_a_glb_of_exactly_20_bytes_is_not_truncated(tmp_path):
    path = tmp_path / "a.glb"
    path.write_bytes(glb(chunk(b"XTRA", b"")))
    assert refusal(path) == "GLB has no JSON chunk"
    path.write_bytes(path.read_bytes()[:19])
    assert refusal(path) == "truncated GLB header"


def test_a_glb_length_equal_to_the_file_size_is_accepted_and_one_more_is_not(tmp_path):
    text, data = triangle_json()
    full = glb(chunk(b"JSON", text), chunk(b"BIN\0", data))
    path = tmp_path / "a.glb"
    path.write_bytes(full[:8] + struct.pack("<I", len(full) + 1) + full[12:])
    assert refusal(path) == f"GLB length {len(full) + 1} is past the end of the file"
    chunked = full[:-4]  # the BIN chunk says 36 bytes, 32 are left
    path.write_bytes(chunked[:8] + struct.pack("<I", len(chunked)) + chunked[12:])
    assert refusal(path) == "GLB chunk b'BIN\\x00' runs past the file end"


def test_a_glb_length_of_4_gib_is_past_the_end_of_the_file(tmp_path):
    """The length is an unsigned 32-bit integer: 0xFFFFFFFF is 4,294,967,295, not -1."""
    text, data = triangle_json()
    full = glb(chunk(b"JSON", text), chunk(b"BIN\0", data))
    path = tmp_path / "a.glb"
    path.write_bytes(full[:8] + b"\xff\xff\xff\xff" + full[12:])
    assert refusal(path) == "GLB length 4294967295 is past the end of the file"


def test_a_chunk_length_of_4_gib_runs_past_the_file_end(tmp_path):
    """Chunk lengths are unsigned too: 0xFFFFFFFF is no step back."""
    text, _ = triangle_json()
    path = tmp_path / "a.glb"
    path.write_bytes(glb(struct.pack("<I4s", 0xFFFFFFFF, b"JSON") + text))
    assert refusal(path) == "GLB chunk b'JSON' runs past the file end"
