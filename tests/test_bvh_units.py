"""BVH units guessed from the figure: a human skeleton in centimetres, inches, millimetres or
CMU's units comes out in metres with one note; metres, ``--scale`` and other shapes stay."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from helpers.bvh_samples import HUMAN, HUMAN_HEIGHT, human_bvh
from helpers.gltf_raw import Raw
from scipy.spatial.transform import Rotation

from skin2gltf.cli import cli


def rest_height(glb) -> float:
    """Height (y extent) of the rest pose's nodes, composed from the file's own node TRS."""
    raw = Raw(glb)
    nodes = raw.json["nodes"]
    parent = {c: k for k, n in enumerate(nodes) for c in n.get("children", [])}
    world: dict[int, np.ndarray] = {}

    def matrix(n):
        m = np.eye(4)
        m[:3, :3] = Rotation.from_quat(n.get("rotation", [0, 0, 0, 1])).as_matrix() \
            * np.asarray(n.get("scale", [1, 1, 1]))
        m[:3, 3] = n.get("translation", [0, 0, 0])
        return m

    def of(k):
        if k not in world:
            world[k] = (of(parent[k]) if k in parent else np.eye(4)) @ matrix(nodes[k])
        return world[k]

    joints = raw.json["skins"][0]["joints"]
    y = np.array([of(k)[1, 3] for k in joints])
    return float(np.ptp(y))


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def convert(tmp_path, text, *options):
    src = tmp_path / "walk.bvh"
    src.write_text(text)
    out = tmp_path / "walk.glb"
    r = run("convert", src, "-o", out, "--body", "none", *options)
    assert r.exit_code == 0, r.output
    notes = [ln for ln in r.stderr.splitlines() if ln.startswith("note: ")]
    return rest_height(out), notes, src


UNITS = {  # unit: (its size in metres, its name in the note, the scale the note gives)
    "cm": (0.01, "centimetres", "0.01"),
    "inch": (0.0254, "inches", "0.0254"),
    "mm": (0.001, "millimetres", "0.001"),
    "cmu": (0.0254 / 0.45, "CMU units (inches / 0.45)", "0.0564444"),
}


@pytest.mark.parametrize("unit", UNITS)
def test_a_human_figure_in_other_units_comes_out_in_metres_with_a_note(tmp_path, unit):
    size, name, scale = UNITS[unit]
    height, notes, src = convert(tmp_path, human_bvh(HUMAN, size))
    assert 1.0 <= height <= 2.2 and height == pytest.approx(HUMAN_HEIGHT, rel=1e-5)
    assert notes == [f"note: {src}: a human figure {HUMAN_HEIGHT / size:.4g} units tall, taken as "
                     f"{name}: scaled by {scale} to 1.77 m; --scale 1 keeps the file's units"]


def test_a_figure_in_metres_stays_without_a_note(tmp_path):
    height, notes, _ = convert(tmp_path, human_bvh(HUMAN, 1.0))
    assert height == pytest.approx(HUMAN_HEIGHT, rel=1e-5) and notes == []


def test_an_explicit_scale_wins_without_a_note(tmp_path):
    height, notes, _ = convert(tmp_path, human_bvh(HUMAN, 0.01), "--scale", "1")
    assert height == pytest.approx(177.0, rel=1e-5) and notes == []
    height, notes, _ = convert(tmp_path, human_bvh(HUMAN, 0.01), "--scale", "0.02")
    assert height == pytest.approx(3.54, rel=1e-5) and notes == []


def test_quiet_hides_the_note(tmp_path):
    src = tmp_path / "walk.bvh"
    src.write_text(human_bvh(HUMAN, 0.01))
    r = run("convert", src, "-o", tmp_path / "w.glb", "-q")
    assert r.exit_code == 0 and r.stderr == ""


def test_names_that_say_nothing_the_shape_tells_a_human(tmp_path):
    names = [f"bone{k}" for k in range(len(HUMAN))]
    height, notes, _ = convert(tmp_path, human_bvh(HUMAN, 0.01, names))
    assert height == pytest.approx(HUMAN_HEIGHT, rel=1e-5) and len(notes) == 1


def test_a_skeleton_that_is_no_human_keeps_its_units(tmp_path):
    # A 1.77-unit-per-cm chain (a tail, a rope): 177 units tall, but no body to measure.
    chain = [("Root", None, (0, 0, 0))] + [(f"link{k}", "Root" if k == 0 else f"link{k - 1}",
                                            (0, 0.2, 0)) for k in range(8)]
    chain.append(("link7_end", "link7", (0, 0.17, 0)))
    height, notes, _ = convert(tmp_path, human_bvh(chain, 0.01))
    assert height == pytest.approx(177.0, rel=1e-5) and notes == []


def test_an_arm_pose_bvh_of_a_human_in_cm_without_legs_is_not_guessed(tmp_path):
    upper = [j for j in HUMAN if "Leg" not in j[0] and "Foot" not in j[0]]
    height, notes, _ = convert(tmp_path, human_bvh(upper, 0.01))
    assert notes == [] and height > 50


def test_a_figure_lying_down_is_not_measured_as_standing(tmp_path):
    # Z-up lengths read as Y-up: the body lies along z and is only its toes' 0.12 m "tall" in
    # y; in a unit of 4 mm that is 30 units, which CMU's units would make 1.69 m.
    lying = [(n, p, (x, -z, y)) for n, p, (x, y, z) in HUMAN]
    height, notes, _ = convert(tmp_path, human_bvh(lying, 0.004))
    assert height == pytest.approx(0.12 / 0.004, rel=1e-5) and notes == []
    height, notes, _ = convert(tmp_path, human_bvh(lying, 0.01), "--up", "z")
    assert height == pytest.approx(HUMAN_HEIGHT, rel=1e-5) and len(notes) == 1
