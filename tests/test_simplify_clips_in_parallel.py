"""--simplify on every clip at once: the parallel path gives what the serial one gives, and the
simplified clips stay within TOL of the input on every vertex, measured here.

The measurement is a float64 reference written for the tests (``tests/helpers/reference.py``:
scipy's Slerp, forward kinematics and linear blend skinning vertex by vertex, no skin2gltf
function on the way) at every key time of both clips and the midpoints between, and at three
times between two of the input's keys, on the samples without morph targets and on the Mixamo
capture's character.
"""

import os
import time

import numpy as np
import pytest
from helpers.paths import SAMPLES, SHARED
from helpers.reference import lbs, skin_matrices, world_frames

from skin2gltf.io.load import load_rig
from skin2gltf.simplify import simplify_rig
from skin2gltf.skinning import flat_view, with_max_influences
from skin2gltf.workers import parallel_map

TOL = 1e-4
BVH = SHARED / "samples" / "bvh" / "mixamo_freebvh.bvh"
FILES = [SAMPLES / n for n in ("Fox.glb", "CesiumMan.glb", "RiggedSimple.gltf")] + [BVH]


def _square_after(x: int) -> int:
    time.sleep(0.02 * (3 - x))  # the first items finish last
    return x * x


def _fails_on_two(x: int) -> int:
    if x == 2:
        raise KeyError("two")
    return x


def test_parallel_map_keeps_the_items_order():
    assert parallel_map(_square_after, [0, 1, 2, 3], size=2) == [0, 1, 4, 9]


def test_parallel_map_raises_an_items_error_as_a_serial_run_would():
    with pytest.raises(KeyError, match="two"):
        parallel_map(_fails_on_two, [0, 1, 2, 3], size=2)


def test_parallel_map_runs_in_a_worker_process():
    pids = parallel_map(lambda _: os.getpid(), range(4), size=2)
    assert os.getpid() not in pids


def _channels(rig):
    return [[(c.node, c.path, c.interpolation, c.times.tobytes(), c.values.tobytes())
             for c in a.channels] for a in rig.animations]


@pytest.mark.skipif(not (SAMPLES / "Fox.glb").is_file(), reason=f"no Fox.glb in {SAMPLES}")
def test_clips_simplified_in_parallel_equal_the_serial_ones():
    rig = load_rig(SAMPLES / "Fox.glb")
    serial, serial_reports = simplify_rig(rig, TOL)
    par, par_reports = simplify_rig(rig, TOL, map_clips=parallel_map)
    assert _channels(par) == _channels(serial)
    assert par_reports == serial_reports
    assert [a.name for a in par.animations] == [a.name for a in rig.animations]


def _key_times(clip):
    return np.unique(np.concatenate([c.times for c in clip.channels]))


def _posed(rig, clip, times):
    """(F, V, 3) every vertex of every mesh, the reference's way, a few frames at a time."""
    skin = rig.skins[0]
    out = []
    for chunk in np.array_split(times, max(1, times.size // 16)):
        mats = skin_matrices(world_frames(rig.skeleton, clip, chunk), skin.joints,
                             skin.inverse_binds)
        out.append(np.concatenate([lbs(m.positions, m.joints, m.weights, mats)
                                   for m in rig.meshes], axis=1))
    return np.concatenate(out)


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_simplified_clips_stay_within_tol_on_every_vertex(path):
    if not path.is_file():
        pytest.skip(f"sample {path} is absent")
    rig = load_rig(path)
    if any(m.targets for m in rig.meshes):
        pytest.skip("the reference skins without morph targets")
    out, reports = simplify_rig(rig, TOL, map_clips=parallel_map)
    shown = flat_view(with_max_influences(rig, 4))
    for before, after, report in zip(rig.animations, out.animations, reports, strict=True):
        keys, own = np.union1d(_key_times(before), _key_times(after)), _key_times(before)
        quarters = own[:-1, None] + np.arange(4) / 4 * np.diff(own)[:, None]
        times = np.union1d(np.union1d(keys, (keys[1:] + keys[:-1]) / 2), quarters.ravel())
        want, got = _posed(shown, before, times), _posed(shown, after, times)
        flat = want.reshape(-1, 3)
        diagonal = np.linalg.norm(flat.max(axis=0) - flat.min(axis=0))
        # the report's diagonal is taken at fewer times: never larger (but for the file's
        # rotation keys, a hair off unit length, which scipy normalises), not much smaller
        assert 0.9 * diagonal <= report.diagonal <= diagonal * (1 + 1e-6)
        error = np.linalg.norm(got - want, axis=2).max()
        assert error <= TOL * report.diagonal * (1 + 1e-6), (before.name, error / diagonal)
