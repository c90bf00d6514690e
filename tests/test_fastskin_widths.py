"""The fast kernel's vector widths: which one a CPU gets, and that all give the same bake.

tests/test_fastskin.py runs every accuracy test at every width (its ``kernel`` fixture); here,
the choice of width as a pure function of LLVM's feature string, the environment variables that
steer it (``SKIN2GLTF_SIMD_WIDTH``, numba's ``NUMBA_CPU_NAME`` / ``NUMBA_CPU_FEATURES``), each
read at import in a fresh interpreter, and bit-for-bit equal positions across widths. Nothing
here runs AVX-512 instructions: a kernel compiled for AVX-512 would stop a machine without it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers.rigs import random_rig

from skin2gltf import fastskin
from skin2gltf.errors import Skin2GltfError

ROOT = Path(__file__).resolve().parents[1]
T = fastskin.TILE
numba_only = pytest.mark.skipif(fastskin.backend() != "numba", reason="needs numba")

HASWELL = "+avx,+avx2,+fma,+sse,+sse2,+sse3,+ssse3,+sse4.1,+sse4.2,+popcnt,+f16c,+bmi,+bmi2"
SKYLAKE_X = HASWELL + ",+avx512f,+avx512dq,+avx512bw,+avx512vl,+avx512cd"


@pytest.mark.parametrize(
    ("features", "width"),
    [
        (SKYLAKE_X, 16),
        ("+avx512f", 16),
        (HASWELL + ",-avx512f,-avx512vl", 8),
        ("+sse2, +avx2 ,-avx512f", 8),
        ("+avx,+sse4.2,-avx2,-avx512f", 4),  # Sandy Bridge: no AVX2
        ("+neon,+fp-armv8,+v8a", 4),  # ARM
        ("", 4),  # NUMBA_CPU_NAME=generic
    ],
)
def test_width_for_cpu_features(features, width):
    assert fastskin.choose_width(features) == width


def import_in_child(env: dict[str, str], code: str) -> subprocess.CompletedProcess:
    """Runs ``code`` after ``from skin2gltf import fastskin`` in a fresh interpreter."""
    full = {**os.environ, "PYTHONPATH": str(ROOT), **env}
    for name in ("SKIN2GLTF_SIMD_WIDTH", "NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES"):
        if name not in env:
            full.pop(name, None)
    return subprocess.run(
        [sys.executable, "-c", "from skin2gltf import fastskin\n" + code],
        env=full,
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )


@numba_only
@pytest.mark.parametrize(
    ("env", "width"),
    [
        ({"SKIN2GLTF_SIMD_WIDTH": "4"}, 4),
        ({"SKIN2GLTF_SIMD_WIDTH": "16", "NUMBA_CPU_NAME": "generic"}, 16),  # the override wins
        ({"NUMBA_CPU_NAME": "generic"}, 4),  # numba then compiles for no features
        ({"NUMBA_CPU_NAME": "haswell", "NUMBA_CPU_FEATURES": HASWELL}, 8),
        ({"NUMBA_CPU_NAME": "skylake-avx512", "NUMBA_CPU_FEATURES": SKYLAKE_X}, 16),
    ],
)
def test_width_chosen_at_import(env, width):
    """Only imported, never run: no kernel is compiled for the CPU named here."""
    proc = import_in_child(env, "print(fastskin.FRAME_BLOCK)")
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout.split()[-1]) == width


def test_bad_width_override_is_refused():
    proc = import_in_child({"SKIN2GLTF_SIMD_WIDTH": "32"}, "")
    assert proc.returncode != 0
    assert "SKIN2GLTF_SIMD_WIDTH='32'" in proc.stderr
    with pytest.raises(Skin2GltfError, match="vector width"):
        rng = np.random.default_rng(0)
        p, _, j, w, mats = random_rig(rng, 5, 2, 3, 2)
        out = np.empty((2, 5, 3), np.float32)
        fastskin.Blender(p, j, w).into(out, mats, width=12)


def awkward_rig():
    """Tiles, blocks and rows of every kind: a short last tile and frame block, and 37 frames
    (not a multiple of any width) of 2 T + 5 vertices (rows off every cache-line boundary)."""
    rng = np.random.default_rng(28)
    return random_rig(rng, 2 * T + 5, 4, 23, 37)


@numba_only
@pytest.mark.parametrize("stream", [False, True])
def test_every_width_bakes_the_same_bits(monkeypatch, stream):
    """Each output element is the same chain of fused multiply-adds at every width."""
    if stream:
        monkeypatch.setattr(fastskin, "STREAM_BYTES", 0)
    p, n, j, w, mats = awkward_rig()
    skin = fastskin.Blender(p, j, w, n)
    outs = {}
    for width in fastskin.WIDTHS:
        out = np.full((37, 2 * T + 5, 3), np.nan, np.float32)
        nout = np.full_like(out, np.nan)
        skin.into(out, mats, nout, width=width)
        outs[width] = out, nout
    for width in fastskin.WIDTHS[1:]:
        assert np.array_equal(outs[width][0], outs[16][0]), width
        # Normals too, but for AVX-512's 16 lanes (an estimate and a Newton step, about 1 ulp).
        assert np.allclose(outs[width][1], outs[16][1], rtol=0, atol=1e-6), width
    assert np.array_equal(outs[8][1], outs[4][1])


@numba_only
@pytest.mark.skipif(
    fastskin.choose_width(fastskin.target_features()) < 8, reason="this machine has no AVX2"
)
@pytest.mark.parametrize(
    "env",
    [
        {"NUMBA_CPU_NAME": "haswell", "NUMBA_CPU_FEATURES": HASWELL},  # the AVX2 kernel
        {"NUMBA_CPU_NAME": "generic"},  # no SIMD features at all: the 4-lane fallback
    ],
    ids=["haswell", "generic"],
)
def test_kernel_compiled_for_another_cpu(env, tmp_path):
    """numba compiles the width's kernel for the named CPU; its bake is the same, bit for bit."""
    p, n, j, w, mats = awkward_rig()
    np.savez(tmp_path / "rig.npz", p=p, n=n, j=j, w=w, mats=mats)
    code = f"""
import json, numpy as np
d = np.load({str(tmp_path / "rig.npz")!r})
out = np.empty((37, d["p"].shape[0], 3), np.float32)
nout = np.empty_like(out)
fastskin.Blender(d["p"], d["j"], d["w"], d["n"]).into(out, d["mats"], nout)
np.save({str(tmp_path / "out.npy")!r}, np.stack([out, nout]))
print(json.dumps({{"width": fastskin.FRAME_BLOCK, "features": fastskin.target_features()}}))
"""
    proc = import_in_child(env, code)
    assert proc.returncode == 0, proc.stderr
    child = json.loads(proc.stdout.splitlines()[-1])
    assert child["width"] == fastskin.choose_width(env.get("NUMBA_CPU_FEATURES", ""))
    theirs = np.load(tmp_path / "out.npy")
    out = np.empty_like(theirs[0])
    nout = np.empty_like(out)
    fastskin.Blender(p, j, w, n).into(out, mats, nout, width=child["width"])
    assert np.array_equal(theirs[0], out)
    assert np.allclose(theirs[1], nout, rtol=0, atol=1e-6)
