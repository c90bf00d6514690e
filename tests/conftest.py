"""Shared test fixtures."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# CI lays shared/ beside the clone; a developer's checkout has it at ../shared too.
SAMPLES = ROOT.parent / "shared" / "samples" / "gltf"


@pytest.fixture(scope="session")
def samples() -> list[Path]:
    files = sorted(SAMPLES.glob("*.gltf"))
    assert files, f"no sample glTF files in {SAMPLES}"
    return files
