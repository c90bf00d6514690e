"""A meshopt-compressed file that breaks EXT_meshopt_compression's rules, or whose compressed
bytes do not decode, is refused in one line naming the JSON pointer (exit status 2), before
anything of the decoded size is allocated. Each case edits gltfpack's Fox (-c) written as a
.gltf with its binary chunk beside it."""

from __future__ import annotations

import json

import pytest
from helpers.command import run
from helpers.delivery import glb_parts, have_gltfpack, run_gltfpack
from helpers.paths import HAVE_SAMPLES, SAMPLES

pytestmark = [
    pytest.mark.skipif(not HAVE_SAMPLES, reason="needs the samples in ../shared"),
    pytest.mark.skipif(not have_gltfpack(), reason="needs npm gltfpack in tests/js/node_modules"),
]

EP = "/bufferViews/1/extensions/EXT_meshopt_compression"


@pytest.fixture(scope="module")
def fox(tmp_path_factory):
    path = tmp_path_factory.mktemp("fox") / "fox.glb"
    run_gltfpack(SAMPLES / "Fox.glb", path, "c")
    return glb_parts(path)


def _ext(js):
    return js["bufferViews"][1]["extensions"]["EXT_meshopt_compression"]


def _garbled(js, data):
    start = _ext(js)["byteOffset"]
    return data[:start] + b"\x00" * _ext(js)["byteLength"] + data[start + _ext(js)["byteLength"]:]


CASES = {
    "undecodable": (lambda js, d: _garbled(js, d), f"{EP}: cannot decode the meshopt data"),
    "count": (lambda js, d: _ext(js).update(count=_ext(js)["count"] + 1),
              f"{EP}: count 435 times byteStride 8 is not the buffer view's byteLength 3472"),
    "mode": (lambda js, d: _ext(js).update(mode="STRIPS"),
             f"{EP}/mode: 'STRIPS' is not one of ATTRIBUTES, TRIANGLES, INDICES"),
    "filter": (lambda js, d: _ext(js).update(filter="QUATERNION", byteStride=4),
               f"{EP}/byteStride: 4 is not 8 (QUATERNION)"),
    "view-stride": (lambda js, d: _ext(js).update(byteStride=12),
                    f"{EP}/byteStride: 12 is not the buffer view's byteStride 8"),
    "stride": (lambda js, d: _ext(js).update(byteStride=6),
               f"{EP}/byteStride: 6 is not a multiple of 4 up to 256 (ATTRIBUTES)"),
    "from-fallback": (lambda js, d: _ext(js).update(buffer=1),
                      f"{EP}/buffer: buffer 1 is a fallback buffer, which holds no compressed "
                      "data"),
    "past-the-end": (lambda js, d: _ext(js).update(byteOffset=len(d)),
                     f"{EP}: bytes {{end}} to"),
    "not-an-object": (lambda js, d: js["bufferViews"][1]["extensions"].update(
        EXT_meshopt_compression=5), f"{EP}: is not an object"),
    "undeclared": (lambda js, d: (js["extensionsUsed"].remove("EXT_meshopt_compression"),
                                  js["extensionsRequired"].remove("EXT_meshopt_compression")),
                   "/extensions/EXT_meshopt_compression: EXT_meshopt_compression is used but "
                   "not declared in extensionsUsed"),  # the first view read says so
    "huge": (lambda js, d: (js["buffers"][1].update(byteLength=2**40), js["bufferViews"][1].update(
        byteLength=2**38), _ext(js).update(count=2**35)), "decoded bytes"),
}


@pytest.mark.parametrize("case", CASES)
def test_a_broken_meshopt_view_is_refused_at_its_pointer(fox, tmp_path, case):
    js, data = json.loads(json.dumps(fox[0])), fox[1]
    edit, message = CASES[case]
    changed = edit(js, data)
    if isinstance(changed, bytes):
        data = changed
    (tmp_path / "fox.bin").write_bytes(data)
    js["buffers"][0]["uri"] = "fox.bin"
    path = tmp_path / "fox.gltf"
    path.write_text(json.dumps(js))
    r = run("inspect", path)
    assert r.exit_code == 2, r.output
    assert r.output.count("\n") == 1 and "Traceback" not in r.output
    assert message.format(end=len(data)) in r.output, r.output
