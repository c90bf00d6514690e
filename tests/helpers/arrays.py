"""Reading a bake's .npz in the tests: every array, and the file closed (numpy's NpzFile keeps
it open until collected, which a later test's warning check would catch)."""

from __future__ import annotations

import os

import numpy as np


def read_npz(path: str | os.PathLike) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {name: z[name] for name in z.files}
