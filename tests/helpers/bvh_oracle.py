"""three.js's own ``BVHLoader`` as an oracle for BVH files (``tests/js/bvh.mjs``).

See that script for how BVHLoader is driven (several roots wrapped in one, tracks evaluated
through their own interpolants, float64 tracks). Like :mod:`oracles`, it never skips.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from helpers.oracles import PathLike, _run_script


def bvh_world(path: PathLike, times: Sequence[float] | np.ndarray) -> dict[str, Any]:
    """World frames of every bone three.js makes of ``path`` at ``times``.

    Returns ``{'names': [str] (B,), 'roots': int, 'duration': float,
    'world': ndarray (T, B, 4, 4)}`` (row-major, ``M @ [x, y, z, 1]``); bones in file order,
    End Sites included (three names them ``ENDSITE``).
    """
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    out = json.loads(_run_script("bvh.mjs", [str(Path(path).resolve()), "--times",
                                             ",".join(repr(float(x)) for x in t)]))
    world = np.asarray(out["world"], dtype=np.float64).reshape(t.size, -1, 4, 4)
    return {"names": out["names"], "roots": out["roots"], "duration": float(out["duration"]),
            "world": world.swapaxes(-1, -2)}
