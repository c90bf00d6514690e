"""Weights that do not sum to 1 are renormalised on reading, as viewers do (three.js's
``normalizeSkinWeights``), so that every command shows what a viewer shows: ``bake`` of such a
file gives the vertices three.js plays, not a hand pulled off its bones."""

from __future__ import annotations

import base64
import json

import numpy as np
from click.testing import CliRunner
from helpers.gltf_raw import DTYPES, Raw
from helpers.oracles import replay

from skin2gltf.cli import cli
from skin2gltf.generate import cylinder
from skin2gltf.io.gltf_write import write_gltf


def unnormalised(tmp_path):
    """The cylinder as an embedded .gltf whose WEIGHTS_0 sum to 1.6 on the upper half."""
    src = tmp_path / "c.gltf"
    write_gltf(cylinder(), src, embed=True)
    raw = Raw(src)
    doc = raw.json
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    acc = doc["accessors"][attrs["WEIGHTS_0"]]
    assert DTYPES[acc["componentType"]] == "<f4"
    view = doc["bufferViews"][acc["bufferView"]]
    data = bytearray(raw.buffers[0])
    off = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    w = np.frombuffer(data, dtype="<f4", count=acc["count"] * 4, offset=off).reshape(-1, 4).copy()
    z = raw.accessor(attrs["POSITION"])[:, 1]
    w[z > np.median(z)] *= 1.6
    data[off:off + w.nbytes] = w.tobytes()
    doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                + base64.b64encode(bytes(data)).decode())
    bad = tmp_path / "bad.gltf"
    bad.write_text(json.dumps(doc))
    return bad


def test_bake_of_unnormalised_weights_is_what_three_plays(tmp_path):
    bad = unnormalised(tmp_path)
    out = tmp_path / "c.npz"
    r = CliRunner().invoke(cli, ["bake", str(bad), "-o", str(out), "--fps", "2", "--end", "2"])
    assert r.exit_code == 0, r.output
    baked = np.load(out)
    times = baked["times"].astype(np.float64)
    three = replay(bad, times)["meshes"][0]["positions"]
    got = baked["positions"].astype(np.float64)
    diagonal = np.linalg.norm(np.ptp(three[0], axis=0))
    assert np.abs(got - three).max() <= 1e-6 * diagonal


def test_convert_says_the_weights_were_renormalised(tmp_path):
    bad = unnormalised(tmp_path)
    r = CliRunner().invoke(cli, ["convert", str(bad), "-o", str(tmp_path / "o.glb")])
    assert r.exit_code == 0, r.output
    assert "did not sum to 1 and are renormalised" in r.stderr
