"""Shared test fixtures."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# CI lays shared/ beside the clone; a developer's checkout has it at ../shared too.
# SKIN2GLTF_SHARED names it elsewhere (make mutate runs the tests from a copy in mutants/).
SHARED = Path(os.environ.get("SKIN2GLTF_SHARED") or ROOT.parent / "shared")
SAMPLES = SHARED / "samples" / "gltf"


@pytest.fixture(scope="session")
def samples() -> list[Path]:
    files = sorted(SAMPLES.glob("*.gltf"))
    assert files, f"no sample glTF files in {SAMPLES}"
    return files


@pytest.fixture(autouse=True)
def private_cache(tmp_path_factory, monkeypatch):
    """Keep the CoR centre cache of every test out of the user's home."""
    monkeypatch.setenv("SKIN2GLTF_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "cache"))
