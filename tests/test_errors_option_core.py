"""The core modules' errors name the option they concern as data (``error.option``), not as a
flag in their text, so that a command names it by its own flag; their text stays as before."""

from __future__ import annotations

import json

import click
import numpy as np
import pytest

from skin2gltf import cli as cli_module
from skin2gltf.cli import flag_for
from skin2gltf.errors import Skin2GltfError
from skin2gltf.generate import cylinder
from skin2gltf.io.joint_map import read_joint_map
from skin2gltf.resample import uniform_times
from skin2gltf.rig import Animation, find_clip, find_joint
from skin2gltf.simplify import simplify_animation


def _raised(fn, *args, **kw) -> Skin2GltfError:
    with pytest.raises(Skin2GltfError) as e:
        fn(*args, **kw)
    return e.value


def test_an_unknown_clip_is_an_error_of_the_clip_option():
    clips = [Animation("walk"), Animation("Walk"), Animation(None)]
    e = _raised(find_clip, clips, "9")
    assert (e.option, e.where) == ("clip", None)
    assert e.message == ("no clip 9 (clips: 0 'walk', 1 'Walk', 2 (unnamed); or an index "
                         "0 to 2)")
    assert str(e) == "--clip: " + e.message
    e = _raised(find_clip, clips, "WALK")
    assert e.option == "clip"
    assert e.message == ("'WALK' names 2 entries ignoring case: 0 'walk', 1 'Walk'; give the "
                         "exact name or the index")


def test_a_joint_is_an_error_of_the_option_given_or_of_none():
    names = ["Hips", "hips", "Spine"]
    e = _raised(find_joint, names, "Neck")
    assert e.option == "joint"
    assert e.message == ("no joint named 'Neck' (joints: 0 'Hips', 1 'hips', 2 'Spine'; or an "
                         "index 0 to 2)")
    e = _raised(find_joint, names, "HIPS", option=None)
    assert e.option is None
    assert str(e) == ("'HIPS' names 2 entries ignoring case: 0 'Hips', 1 'hips'; give the "
                      "exact name or the index")
    assert _raised(find_joint, names, "7", option="source_joint").option == "source_joint"


def test_a_joint_map_says_the_file_line_and_side_of_an_ambiguous_name(tmp_path):
    path = tmp_path / "map.json"
    path.write_text(json.dumps({"a": "xa"}, indent=1))
    e = _raised(read_joint_map, path, ["a", "b"], ["Xa", "xA"])
    assert e.option is None
    assert str(e) == (f"{path}:2: BVH joint: 'xa' names 2 entries ignoring case: 0 'Xa', "
                      "1 'xA'; give the exact name or the index")


@pytest.mark.parametrize(("kw", "option", "message"), [
    ({"radius": -1.0}, "radius", "-1.0 is not a positive number"),
    ({"length": float("nan")}, "length", "nan is not a positive number"),
    ({"segments": 2}, "segments", "2 is less than 3"),
    ({"rings": 1}, "rings", "1 is less than 2"),
    ({"pose": "roll"}, "pose", "'roll' is not one of bend, twist"),
    ({"angles_deg": []}, "angles", "give at least one angle"),
    ({"weights": "soft"}, "weights", "'soft' is not one of linear, rigid, heat"),
])
def test_the_cylinders_arguments_are_errors_of_their_options(kw, option, message):
    e = _raised(cylinder, **kw)
    assert (e.option, e.message) == (option, message)
    assert str(e) == f"--{option}: {message}"


def test_resample_and_simplify_rates_are_errors_of_their_options():
    e = _raised(uniform_times, 0.0, 1.0, -2.0)
    assert (e.option, e.message) == ("resample",
                                     "-2.0 is not a positive number of frames per second")
    e = _raised(uniform_times, 0.0, 10.0, 1e9)
    assert (e.option, e.message) == ("resample", "1e+09 fps makes 1e+10 keys; at most 1,000,000")
    rig = cylinder()
    e = _raised(simplify_animation, rig, rig.animations[0], 0.0)
    assert (e.option, e.message) == ("simplify", "0.0 is not a positive tolerance")


def test_a_command_without_the_flag_names_the_option_plainly(monkeypatch):
    @click.command()
    @click.option("--take", "clip")
    def toy(clip: str) -> None:
        pass

    monkeypatch.setattr(cli_module, "_argv", ["--take", "9"])
    e = _raised(find_clip, [Animation("walk")], "9")
    assert e.text(flag_for(e.option, toy)) == ("--take: no clip 9 (clips: 0 'walk'; or an "
                                               "index 0 to 0)")
    e = _raised(uniform_times, 0.0, 1.0, np.nan)
    assert e.text(flag_for(e.option, toy)) == ("resample: nan is not a positive number of "
                                               "frames per second")
