"""Shared test fixtures."""

from pathlib import Path

import pytest
from oracles import ENGINES

ROOT = Path(__file__).resolve().parents[1]
# CI lays shared/ beside the clone; a developer's checkout has it at ../shared too.
SAMPLES = ROOT.parent / "shared" / "samples" / "gltf"


@pytest.fixture(scope="session")
def samples() -> list[Path]:
    files = sorted(SAMPLES.glob("*.gltf"))
    assert files, f"no sample glTF files in {SAMPLES}"
    return files


@pytest.fixture(params=ENGINES)
def engine(request) -> str:
    """Each JavaScript consumer that replays our files: three.js, then Babylon.js."""
    return request.param


@pytest.fixture(autouse=True)
def private_cache(tmp_path_factory, monkeypatch):
    """Keep the CoR centre cache of every test out of the user's home."""
    monkeypatch.setenv("SKIN2GLTF_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "cache"))
