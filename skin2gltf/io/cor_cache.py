"""On-disk store for precomputed CoR centres, one ``.npy`` per rig mesh (keyed by content).

Best effort: a cache that cannot be read or written is skipped, never an error.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .atomic import write_atomic


def default_directory() -> Path:
    """``$SKIN2GLTF_CACHE_DIR``, else ``$XDG_CACHE_HOME/skin2gltf``, else ``~/.cache/...``."""
    env = os.environ.get("SKIN2GLTF_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "skin2gltf"


class DiskCache:
    """A ``get``/``__setitem__`` mapping of hex keys to float64 arrays in ``directory``."""

    def __init__(self, directory: str | os.PathLike | None = None) -> None:
        self.directory = Path(directory) if directory is not None else default_directory()

    def _path(self, key: str) -> Path:
        return self.directory / "cor" / f"{key}.npy"

    def get(self, key: str, default: np.ndarray | None = None) -> np.ndarray | None:
        try:
            return np.load(self._path(key), allow_pickle=False)
        except (OSError, ValueError):
            return default

    def __setitem__(self, key: str, value: np.ndarray) -> None:
        path = self._path(key)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(path, lambda f: np.save(f, np.asarray(value, dtype=np.float64)))
        except Exception:  # noqa: BLE001 - a cache that cannot be written is just skipped
            pass
