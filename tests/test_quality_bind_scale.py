"""``quality`` measures a mesh's rest shape in the units it is posed in: a rig whose inverse bind
matrices carry a uniform scale (exported in centimetres, or quantized positions dequantized
through them as KHR_mesh_quantization files do) poses exactly as the rig without it, so every
metric must be the same."""

from dataclasses import replace

import numpy as np
import pytest

from skin2gltf.generate import cylinder
from skin2gltf.playback import clip_times
from skin2gltf.quality import quality_report

KEYS = ("volume_ratio_min", "volume_ratio_max", "edge_ratio_min", "edge_ratio_max",
        "edges_outside_share", "flipped_triangles")


@pytest.mark.parametrize("scale", [100.0, 1.0 / 4096.0])
def test_a_scale_folded_into_the_inverse_binds_changes_no_metric(scale):
    rig = cylinder(segments=16, rings=9, caps=True)
    s = np.diag([1.0 / scale] * 3 + [1.0])  # positions stored `scale` times larger
    folded = replace(rig,
                     meshes=[replace(m, positions=m.positions * scale) for m in rig.meshes],
                     skins=[replace(k, inverse_binds=k.inverse_binds @ s) for k in rig.skins])
    anim = rig.animation(None)
    t = clip_times(anim, 10.0, None, None)
    want = quality_report(rig, anim, t, cylinder=None)["worst"]
    got = quality_report(folded, folded.animation(None), t, cylinder=None)["worst"]
    assert want["volume_ratio_min"] is not None
    for k in KEYS:
        assert got[k] == pytest.approx(want[k], rel=1e-9, abs=1e-12), k
