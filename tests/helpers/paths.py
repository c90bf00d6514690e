"""Where the tests find the checkout, the shared samples and the fixtures."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# CI lays shared/ beside the clone; a developer's checkout has it at ../shared too.
# SKIN2GLTF_SHARED names another shared/ (make mutate runs the tests from a copy in
# mutants/); SKIN2GLTF_SAMPLES another glTF sample folder (a missing one hides the samples, to
# check that the suite still passes on a clone alone).
SHARED = Path(os.environ.get("SKIN2GLTF_SHARED") or ROOT.parent / "shared")
SAMPLES = Path(os.environ.get("SKIN2GLTF_SAMPLES") or SHARED / "samples" / "gltf")
HAVE_SAMPLES = (SAMPLES / "SimpleSkin.gltf").is_file()
needs_samples = pytest.mark.skipif(
    not HAVE_SAMPLES, reason=f"the third-party glTF samples are not at {SAMPLES}"
)
