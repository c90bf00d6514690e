"""``write_bvh`` on small rigs built in code: which nodes and channels BVH carries (the text
read as written, line by line), and its messages."""

from __future__ import annotations

import numpy as np
import pytest

from skin2gltf.errors import Skin2GltfError
from skin2gltf.io.bvh import format_bvh, write_bvh
from skin2gltf.rig import Animation, Channel, Rig, Skeleton, Skin

Q_Z90 = [0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)]  # 90 degrees about z


def rig(skinned: bool = True, extra: tuple[Channel, ...] = ()) -> Rig:
    """Root -> Bone, a skin over both, and a root node Prop outside it (a mesh node, say)."""
    sk = Skeleton(["Root", "Bone", "Prop"], [-1, 0, -1], [[0, 1, 0], [0, 1, 0], [2, 0, 0]],
                  np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)))
    skins = [Skin([0, 1], np.tile(np.eye(4), (2, 1, 1)))] if skinned else []
    turn = Channel(1, "rotation", [0.0, 1.0], [[0.0, 0.0, 0.0, 1.0], Q_Z90])
    return Rig("r", sk, skins, [], [Animation("clip", [turn, *extra])])


def block_names(text: str) -> list[str]:
    return [ln.split(None, 1)[1] for ln in text.splitlines()
            if ln.strip().split(None, 1)[0] in ("ROOT", "JOINT")]


def header(text: str) -> tuple[str, str]:
    lines = text.splitlines()
    i = lines.index("MOTION")
    return lines[i + 1], lines[i + 2]


def test_only_the_skins_joints_are_written(tmp_path):
    # A clip key on Prop (not a joint) neither adds it nor changes the frames.
    prop = Channel(2, "translation", [0.0, 0.5, 1.0], [[2, 0, 0], [3, 0, 0], [2, 0, 0]])
    out = tmp_path / "a.bvh"
    assert write_bvh(rig(extra=(prop,)), out) == [out]
    text = out.read_text()
    assert block_names(text) == ["Root", "Bone"]
    assert header(text) == ("Frames: 2", "Frame Time: 1")


def test_morph_weights_keys_are_not_frames(tmp_path):
    # BVH has no morph weights: a weights channel, even with keys between the others, is left
    # out and does not add frames.
    weights = Channel(1, "weights", [0.0, 0.5, 1.0], [[0.0], [1.0], [0.0]])
    out = tmp_path / "w.bvh"
    write_bvh(rig(extra=(weights,)), out)
    assert header(out.read_text()) == ("Frames: 2", "Frame Time: 1")


def test_a_rig_without_skins_writes_every_node(tmp_path):
    out = tmp_path / "b.bvh"
    write_bvh(rig(skinned=False), out)
    assert block_names(out.read_text()) == ["Root", "Bone", "Prop"]


def test_the_default_rotation_order_is_zxy(tmp_path):
    out = tmp_path / "c.bvh"
    write_bvh(rig(), out)
    assert "CHANNELS 3 Zrotation Xrotation Yrotation" in out.read_text()


def test_output_must_end_in_bvh(tmp_path):
    out = tmp_path / "a.txt"
    with pytest.raises(Skin2GltfError) as e:
        write_bvh(rig(), out)
    assert str(e.value) == f"{out}: BVH output must end in .bvh"
    assert not out.exists()


def test_a_format_error_names_the_output(tmp_path):
    out = tmp_path / "d.bvh"
    with pytest.raises(Skin2GltfError) as e:
        write_bvh(rig(), out, rotation_order="ABC")
    assert str(e.value) == (f"{out}: cannot write: --rotation-order: 'ABC' is not one of XYZ, "
                            "XZY, YXZ, YZX, ZXY, ZYX")
    assert not out.exists()


def test_names_are_made_words_and_unique(tmp_path):
    # BVH names end at the line and may not hold braces: white space and braces become "_";
    # an unnamed node is node_<index> (as inspect shows it); a repeat gets _2. (One repeat
    # only: a mutant of the numbering must fail, not loop.)
    names = ["a b", "a_b", "a{b}", "", "x"]
    sk = Skeleton(names, [-1, 0, 1, 2, 3], np.tile([0.0, 1.0, 0.0], (5, 1)),
                  np.tile([0.0, 0.0, 0.0, 1.0], (5, 1)))
    out = tmp_path / "n.bvh"
    write_bvh(Rig("n", sk, [], []), out)
    assert block_names(out.read_text()) == ["a_b", "a_b_2", "a_b_", "node_3", "x"]
    # format_bvh, given the skeleton itself, calls an empty name joint_<index>.
    assert block_names(format_bvh(sk, None))[3] == "joint_3"


@pytest.mark.parametrize("clips", [[], [Animation("empty", [])]])
def test_no_clip_is_one_rest_frame_at_30_fps(tmp_path, clips):
    sk = Skeleton(["Root", "Bone"], [-1, 0], [[0, 1, 0], [0, 1, 0]],
                  np.tile([0.0, 0.0, 0.0, 1.0], (2, 1)))
    out = tmp_path / "rest.bvh"
    write_bvh(Rig("rest", sk, [], [], clips), out)
    text = out.read_text()
    assert header(text) == ("Frames: 1", "Frame Time: 0.03333333333")
    # The one frame: the root's position (its offset moved by nothing) and no turns.
    assert [float(v) for v in text.splitlines()[-1].split()] == [0.0] * 9


def test_translation_noise_below_a_billionth_of_the_size_is_not_motion(tmp_path):
    # A 200-unit skeleton (centimetres, say): Bone's translation wobbles by 1e-8, below
    # 1e-9 * 200 = 2e-7, so it keeps rotation channels only; Tip moves by 1e-6 and gets positions.
    sk = Skeleton(["Root", "Bone", "Tip"], [-1, 0, 1], [[0, 0, 0], [0, 100, 0], [0, 100, 0]],
                  np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)))
    wobble = Channel(1, "translation", [0.0, 1.0], [[0, 100, 0], [1e-8, 100, 0]])
    moves = Channel(2, "translation", [0.0, 1.0], [[0, 100, 0], [1e-6, 100, 0]])
    out = tmp_path / "noise.bvh"
    write_bvh(Rig("noise", sk, [], [], [Animation("c", [wobble, moves])]), out)
    channels = [ln.split() for ln in out.read_text().splitlines() if "CHANNELS" in ln]
    assert [c[1] for c in channels] == ["6", "3", "6"]
