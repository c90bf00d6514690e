"""Conversion speed of a real-sized character (issue target: a 35,000-vertex, 59-primitive
skinned character with a texture converts in under 1 s).

The character is made here: three copies of the bundled monster (31 joints, a 12-key walk),
their triangles split into 59 primitives of one mesh, with a 512x512 PNG base-colour
texture, written as GLB. The bench times ``skin2gltf convert`` of that file as the command
runs it (read the whole scene, write it again), median of 5 runs in one process, and writes
``bench/convert.json``.

Usage: ``python bench/bench_convert.py``.
"""

from __future__ import annotations

import io
import json
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from skin2gltf.cli import cli
from skin2gltf.io.gltf_write import write_gltf
from skin2gltf.monster import monster
from skin2gltf.rig import Image, MeshInfo, Scene

OUT = Path(__file__).resolve().parent / "convert.json"
PRIMITIVES = 59


def character():
    rig = monster()
    (m,) = rig.meshes
    uvs = m.uvs if m.uvs is not None else np.zeros((m.positions.shape[0], 2))
    parts = []
    chunks = np.array_split(np.arange(m.faces.shape[0]), PRIMITIVES // 3 + 1)
    for copy in range(3):
        shift = np.array([1.5 * copy, 0.0, 0.0])
        for k, faces in enumerate(chunks):
            if len(parts) == PRIMITIVES:
                break
            used, local = np.unique(m.faces[faces], return_inverse=True)
            parts.append(replace(m, name=f"part_{copy}_{k}", positions=m.positions[used] + shift,
                                 faces=local.reshape(-1, 3), joints=m.joints[used],
                                 weights=m.weights[used], normals=m.normals[used],
                                 uvs=uvs[used], group=0, material=0))
    from PIL import Image as PILImage

    buf = io.BytesIO()
    noise = np.random.default_rng(0).integers(0, 255, (512, 512, 3), dtype=np.uint8)
    PILImage.fromarray(noise).save(buf, format="PNG")
    scene = Scene(name="character", images=[Image(buf.getvalue(), "image/png")],
                  textures=[{"source": 0}],
                  materials=[{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
                  meshes=[MeshInfo("character")])
    return replace(rig, meshes=parts, scene=scene)


def main() -> None:
    rig = character()
    vertices = sum(m.positions.shape[0] for m in rig.meshes)
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "character.glb", Path(tmp) / "out.glb"
        write_gltf(rig, src)
        runner = CliRunner()
        samples = []
        for _ in range(6):
            start = time.perf_counter()
            r = runner.invoke(cli, ["convert", str(src), "-o", str(dst)])
            samples.append(time.perf_counter() - start)
            assert r.exit_code == 0, r.output
        seconds = statistics.median(samples[1:])  # the first run pays for imports
        size = src.stat().st_size
    result = {"vertices": int(vertices), "primitives": len(rig.meshes), "bytes": size,
              "convert_seconds": seconds, "target_seconds": 1.0}
    print(f"convert: {vertices:,} vertices, {len(rig.meshes)} primitives, {size:,} bytes: "
          f"{seconds:.3f} s (target < 1 s)")
    OUT.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
