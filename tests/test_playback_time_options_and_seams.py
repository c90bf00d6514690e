"""One rule for time (a time outside the clip is an error naming its range) and the seam rule
(a loop's movie does not repeat its first frame and lasts exactly the clip's duration)."""

import imageio.v2 as imageio
import pytest
from click.testing import CliRunner
from helpers.arrays import read_npz
from PIL import Image

from skin2gltf.cli import cli
from skin2gltf.generate import cylinder
from skin2gltf.io.images import gif_delays_ms
from skin2gltf.playback import is_seamless


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def rigs(tmp_path_factory):
    d = tmp_path_factory.mktemp("time")
    files = {
        "pingpong": ["--angles", "0,30,60,90"],  # keys 0 1 2 3 2 1 0: 6 s
        "loop": ["--angles", "0,30,60", "--playback", "loop"],  # 0 1 2 0: 3 s
        "once": ["--angles", "0,30,60,90", "--playback", "once"],  # 0 1 2 3: 3 s
    }
    out = {}
    for name, args in files.items():
        out[name] = d / f"{name}.glb"
        r = run("cylinder", "-o", out[name], "--segments", "6", "--rings", "3", *args)
        assert r.exit_code == 0, r.output
    return out


@pytest.mark.parametrize(("command", "args", "message"), [
    ("preview", ["--time", "7"], "--time: 7 s is outside clip 'bend' (0 to 6 s)"),
    ("preview", ["--time", "-0.5"], "--time: -0.5 s is outside clip 'bend' (0 to 6 s)"),
    ("preview", ["--sheet", "2x1", "--end", "6.5"],
     "--end: 6.5 s is outside clip 'bend' (0 to 6 s)"),
    ("preview", ["--sheet", "2x1", "--start", "-1"],
     "--start: -1 s is outside clip 'bend' (0 to 6 s)"),
    ("preview", ["--sheet", "2x1", "--start", "4", "--end", "2"],
     "--end: 2 s is before --start 4 s"),
    ("bake", ["--start", "9"], "--start: 9 s is outside clip 'bend' (0 to 6 s)"),
    ("bake", ["--end", "6.01"], "--end: 6.01 s is outside clip 'bend' (0 to 6 s)"),
    ("bake", ["--start", "-2", "--end", "1"], "--start: -2 s is outside clip 'bend' (0 to 6 s)"),
])
def test_a_time_outside_the_clip_is_an_error_naming_its_range(rigs, tmp_path, command, args,
                                                               message):
    out = tmp_path / ("x.png" if command == "preview" else "x.npz")
    r = run(command, rigs["pingpong"], "-o", out, *args)
    assert r.exit_code == 2, r.output
    assert r.stderr.splitlines() == [f"Error: {message}"]
    assert not out.exists()


def test_times_at_the_ends_of_the_clip_are_fine(rigs, tmp_path):
    for args in (["--time", "0"], ["--time", "6"], ["--sheet", "2x1", "--start", "0",
                                                    "--end", "6"]):
        r = run("preview", rigs["pingpong"], "-o", tmp_path / "ok.png", "--size", "64x64", *args)
        assert r.exit_code == 0, r.output
    r = run("bake", rigs["pingpong"], "-o", tmp_path / "ok.npz", "--start", "6", "--end", "6")
    assert r.exit_code == 0, r.output
    assert read_npz(tmp_path / "ok.npz")["times"].tolist() == [6.0]


def test_which_clips_are_seamless():
    assert is_seamless(cylinder().skeleton, cylinder().animations[0])  # pingpong
    loop = cylinder(angles_deg=(0, 30, 60), playback="loop")
    assert is_seamless(loop.skeleton, loop.animations[0])
    once = cylinder(playback="once")
    assert not is_seamless(once.skeleton, once.animations[0])
    assert not is_seamless(once.skeleton, None)


def gif_frames(path):
    with Image.open(path) as im:
        delays = []
        for k in range(im.n_frames):
            im.seek(k)
            delays.append(im.info["duration"])
    return len(delays), sum(delays)


def test_a_looping_3_s_clip_at_24_fps_is_72_gif_frames_lasting_3_s(rigs, tmp_path):
    out = tmp_path / "loop.gif"
    r = run("preview", rigs["loop"], "-o", out, "--size", "48x48", "--quiet")
    assert r.exit_code == 0, r.output
    assert gif_frames(out) == (72, 3000)
    # The seam frame (t = 3 s, the first pose again) is left out; a once clip keeps its end.
    out = tmp_path / "once.gif"
    r = run("preview", rigs["once"], "-o", out, "--size", "48x48", "--fps", "4", "--quiet")
    assert r.exit_code == 0, r.output
    assert gif_frames(out) == (13, 3250)


def test_a_6_s_pingpong_mp4_lasts_6_s(rigs, tmp_path):
    out = tmp_path / "pp.mp4"
    r = run("preview", rigs["pingpong"], "-o", out, "--size", "48x48", "--fps", "5", "--quiet")
    assert r.exit_code == 0, r.output
    reader = imageio.get_reader(out, format="FFMPEG")
    try:
        frames = sum(1 for _ in reader)
        fps = reader.get_meta_data()["fps"]
    finally:
        reader.close()
    assert frames == 30 and fps == 5
    assert f"{frames / fps:.2f}" == "6.00"


def test_gif_delays_add_up_to_the_duration():
    d = gif_delays_ms(72, 24)
    assert sum(d) == 3000 and set(d) == {40, 50}
    assert gif_delays_ms(3, 2) == [500, 500, 500]
    assert sum(gif_delays_ms(7, 30)) == 230  # 7/30 s to the nearest centisecond


def test_a_rig_without_a_clip_has_only_time_zero(tmp_path):
    rest = tmp_path / "rest.glb"
    r = run("cylinder", "-o", rest, "--segments", "6", "--rings", "3", "--angles", "0")
    assert r.exit_code == 0, r.output
    r = run("preview", rest, "-o", tmp_path / "x.png", "--time", "1")
    assert r.exit_code == 2, r.output
    assert r.stderr.splitlines() == [
        "Error: --time: 1 s is outside the bind pose (the rig has no clip: only time 0)"]
    r = run("preview", rest, "-o", tmp_path / "ok.png", "--size", "64x64", "--time", "0")
    assert r.exit_code == 0, r.output
