"""The unit of a human figure, guessed from its rest pose alone (skin2gltf.humanoid): heights
by hand from the offsets, the factor and the note as exact text."""

from __future__ import annotations

import numpy as np
from helpers.bvh_samples import HUMAN, HUMAN_HEIGHT

from skin2gltf.humanoid import guess_scale, rest_height

NAMES = [n for n, _, _ in HUMAN]
PARENTS = np.array([-1 if p is None else NAMES.index(p) for _, p, _ in HUMAN])
OFFSETS = np.array([o for _, _, o in HUMAN], dtype=np.float64)


def test_the_height_is_the_extent_of_the_summed_offsets_along_up():
    # Head end at 0.1 + 0.25 + 0.2 + 0.1 + 0.18 = 0.83 above the hips, the toes 0.94 below.
    height, human = rest_height(NAMES, PARENTS, OFFSETS)
    assert abs(height - HUMAN_HEIGHT) < 1e-12 and human
    # Read as Z-up, the figure lies along -z: its height along y is its depth, and it is
    # not standing.
    height, human = rest_height(NAMES, PARENTS, OFFSETS, up="z")
    assert abs(height - 0.12) < 1e-12 and not human


def test_a_figure_in_centimetres_is_scaled_to_metres_and_said_so():
    factor, note = guess_scale(NAMES, PARENTS, OFFSETS * 100.0, where="walk.bvh")
    assert factor == 0.01
    assert note == ("walk.bvh: a human figure 177 units tall, taken as centimetres: scaled by "
                    "0.01 to 1.77 m; --scale 1 keeps the file's units")


def test_of_two_units_that_fit_the_one_nearer_the_typical_height_wins():
    # 38 units: as inches 0.965 m, as CMU units (inches / 0.45) 2.14 m; both are human
    # heights, and 2.14 is nearer 1.7 (by the ratio: 1.26 against 1.76).
    factor, note = guess_scale(NAMES, PARENTS, OFFSETS * (38.0 / HUMAN_HEIGHT))
    assert factor == 0.0254 / 0.45
    assert note == (": a human figure 38 units tall, taken as CMU units (inches / 0.45): "
                    "scaled by 0.0564444 to 2.14 m; --scale 1 keeps the file's units")


def test_metres_and_non_humans_keep_their_units():
    assert guess_scale(NAMES, PARENTS, OFFSETS) == (1.0, None)
    names = [f"j{k}" for k in range(len(NAMES))]
    chain = np.tile([0.0, 1.0, 0.0], (len(NAMES), 1))
    assert guess_scale(names, np.arange(len(NAMES)) - 1, chain * 0.08) == (1.0, None)
    # Not a human height in any unit: kept.
    assert guess_scale(NAMES, PARENTS, OFFSETS * 1e5) == (1.0, None)
