"""``convert --compress`` pools every row of data in as few compressed views as the extension
allows: one per target, row size and filter whatever attribute the rows are (three.js reads the
interleaved and mixed views as the file says), and keys in bytes (morph weights that normalized
bytes hold exactly) in a compressed view too, not a plain one."""

from __future__ import annotations

from collections import Counter

from helpers.command import run
from helpers.gltf_files import feature_doc
from helpers.meshopt_files import decode_views, decode_views_three, load_file
from helpers.oracles import assert_valid

MESHOPT = "EXT_meshopt_compression"


def test_views_are_one_per_kind_and_all_compressed_but_images(tmp_path):
    src = feature_doc(tmp_path).save(tmp_path / "feature.gltf")
    out = tmp_path / "feature.glb"
    result = run("convert", src, "-o", out, "--compress")
    assert result.exit_code == 0, result.output
    assert_valid(out)
    doc, buffers = load_file(out)
    images = {im.get("bufferView") for im in doc.get("images", [])}
    views = doc["bufferViews"]
    assert all(MESHOPT in v.get("extensions", {}) for i, v in enumerate(views) if i not in images)
    kinds = Counter((v.get("target"), v["extensions"][MESHOPT]["byteStride"],
                     v["extensions"][MESHOPT].get("filter"))
                    for i, v in enumerate(views) if i not in images)
    assert max(kinds.values()) == 1, kinds
    # The morph weight keys in bytes (the STEP channel's 0 and 1) are among the pooled rows.
    animation = doc["animations"][0]
    outputs = [doc["accessors"][s["output"]] for s in animation["samplers"]]
    assert any(a["componentType"] in (5120, 5121) and a.get("normalized") for a in outputs)
    assert decode_views_three(doc, buffers) == decode_views(doc, buffers)
