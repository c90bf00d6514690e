"""three.js and Babylon.js, each with its meshopt decoder (three's own; meshoptimizer's npm one
given to Babylon locally), play a compressed file within its error bound against the input, over
every clip at the input's key times and midpoints (tests/helpers/delivery.py); and the Khronos
validator passes the file.

- ``convert --compress`` (once this checkout has it): within its default budget, 1e-4 of the
  diagonal, and the validator reports no error and no warning.
- gltfpack ``-cc -af 0`` (its filters, without its 30 Hz resampling, whose error is gltfpack's
  choice and not a decoder's): within 1e-2 of the diagonal. Why that bound: positions in 14
  bits are within sqrt(3)/2 / 16383 = 5.3e-5 of the diagonal; 8-bit weights (off by at most
  1/510 each, summing to one) move a vertex by at most 4/510 of the spread of its joints'
  transforms of it, below the diagonal: 7.8e-3; 16-bit quaternion components turn a joint by
  about 6e-5 rad, some 6e-4 down a chain of ten joints with arms below the diagonal; together
  under 1e-2 (measured: 4.5e-4 on Fox, 2e-4 on RiggedSimple, in both engines). A decoder
  that skipped a filter or misread a normalised type errs by tenths.
"""

from __future__ import annotations

import pytest
from helpers.delivery import (
    glb_json,
    have_gltfpack,
    play_error,
    run_compress,
    run_gltfpack,
)
from helpers.oracles import validate
from helpers.paths import HAVE_SAMPLES, SAMPLES

pytestmark = pytest.mark.skipif(not HAVE_SAMPLES, reason="needs the samples in ../shared")

SAMPLES_PLAYED = ("Fox.glb", "RiggedSimple.gltf")
GLTFPACK_BOUND = 1e-2
OUR_BUDGET = 1e-4
#: gltfpack's own warnings on every skinned file it writes (its skinned mesh nodes sit under
#: another node and keep a transform): the file's, not a decoder's.
GLTFPACK_WARNINGS = {"NODE_SKINNED_MESH_LOCAL_TRANSFORMS", "NODE_SKINNED_MESH_NON_ROOT"}
MAX_TIMES = 60


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("delivery")
    out = {}
    for name in SAMPLES_PLAYED:
        stem = name.split(".")[0]
        if have_gltfpack():
            out["gltfpack", name] = folder / f"{stem}.gltfpack.glb"
            run_gltfpack(SAMPLES / name, out["gltfpack", name], "cc", ("-af", "0"))
        out["ours", name] = folder / f"{stem}.ours.glb"
        run_compress(SAMPLES / name, out["ours", name])
    return out


def _need(tool: str) -> None:
    if tool == "gltfpack" and not have_gltfpack():
        pytest.skip("needs npm gltfpack in tests/js/node_modules")


#: Babylon's loader takes seconds a clip on a loaded machine: it plays the one-clip sample.
PLAYS = [("Fox.glb", "three"), ("RiggedSimple.gltf", "three"), ("RiggedSimple.gltf", "babylon")]


@pytest.mark.parametrize(("name", "engine"), PLAYS, ids=[f"{n}-{e}" for n, e in PLAYS])
@pytest.mark.parametrize("tool", ["ours", "gltfpack"])
def test_the_compressed_file_plays_within_its_bound(files, tool, name, engine):
    _need(tool)
    path = files[tool, name]
    assert "EXT_meshopt_compression" in glb_json(path).get("extensionsUsed", [])
    error = play_error(SAMPLES / name, path, engine=engine, max_times=MAX_TIMES)
    assert error["worst"] <= (OUR_BUDGET if tool == "ours" else GLTFPACK_BOUND), error


@pytest.mark.parametrize("name", SAMPLES_PLAYED)
@pytest.mark.parametrize("tool", ["ours", "gltfpack"])
def test_the_validator_passes_the_compressed_file(files, tool, name):
    _need(tool)
    (report,) = validate([files[tool, name]])
    warnings = {m["code"] for m in report["messages"] if m["severity"] == 1}
    assert report["numErrors"] == 0, report["messages"]
    assert warnings <= (set() if tool == "ours" else GLTFPACK_WARNINGS), report["messages"]
