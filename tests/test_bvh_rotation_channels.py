"""A BVH joint's rotation channels compose in the order written, intrinsic, in degrees
(R = R_first R_second R_third, as three.js's BVHLoader reads them), whatever the order and
wherever position channels stand among them: judged by scipy's Rotation."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.bvh_samples import ORDERS
from scipy.spatial.transform import Rotation

from skin2gltf.io.bvh import parse_bvh, skeleton_and_clip


def one_joint(channels: list[str], rows: np.ndarray) -> str:
    body = "\n".join(" ".join(f"{v:.12g}" for v in r) for r in rows)
    return (f"HIERARCHY\nROOT A\n{{\n OFFSET 0 0 0\n CHANNELS {len(channels)} "
            f"{' '.join(channels)}\n End Site\n {{\n  OFFSET 0 1 0\n }}\n}}\n"
            f"MOTION\nFrames: {len(rows)}\nFrame Time: 0.1\n{body}\n")


def rotation_values(text: str) -> np.ndarray:
    _, clip = skeleton_and_clip(parse_bvh(text, "r.bvh"))
    (c,) = [c for c in clip.channels if c.path == "rotation"]
    return c.values


def assert_same(q: np.ndarray, want: Rotation) -> None:
    w = want.as_quat()
    assert np.allclose(np.abs(np.sum(q * w, axis=-1)), 1.0, atol=1e-12)


@pytest.mark.parametrize("order", ORDERS)
def test_rotation_channels_are_intrinsic_in_the_order_written(order):
    deg = np.random.default_rng(ORDERS.index(order)).uniform(-180, 180, (20, 3))
    q = rotation_values(one_joint([f"{a}rotation" for a in order], deg))
    assert_same(q, Rotation.from_euler(order, deg, degrees=True))  # upper case: intrinsic


def test_position_channels_between_rotations_do_not_change_the_order():
    deg = np.array([[30.0, -45.0, 60.0], [-100.0, 15.0, 170.0]])
    rows = np.column_stack([np.full(2, 0.5), deg[:, 0], np.zeros(2), deg[:, 1], np.ones(2),
                            deg[:, 2]])
    text = one_joint(["Xposition", "Yrotation", "Yposition", "Zrotation", "Zposition",
                      "Xrotation"], rows)
    assert_same(rotation_values(text), Rotation.from_euler("YZX", deg, degrees=True))
