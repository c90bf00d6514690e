"""Frames rendered in one context and streamed into the GIF/MP4 encoders (render.iter_frames).

The references are independent of the streaming path: each frame rendered alone in a fresh
context (fresh meshes, buffers and programs), Pillow's own quantization of each rendered
image, and ffmpeg's decoder.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from skin2gltf.errors import Skin2GltfError  # noqa: E402
from skin2gltf.generate import cylinder  # noqa: E402
from skin2gltf.io.images import write_animation  # noqa: E402
from skin2gltf.preview import scene_arrays  # noqa: E402
from skin2gltf.render import MODES, FrameStream, PreviewScene, iter_frames, render_frames  # noqa: E402

SIZE = (64, 48)
FRAMES = 5


@pytest.fixture(scope="module")
def scene() -> PreviewScene:
    rig = cylinder()
    clip = rig.animations[0]
    times = np.linspace(0.0, clip.duration, FRAMES)
    return PreviewScene(**scene_arrays(rig, clip, times))


def alone(scene: PreviewScene, mode: str) -> list[np.ndarray]:
    """Each frame rendered by itself: a context, scene and meshes of its own."""
    return [render_frames(scene, mode=mode, size=SIZE, frame_indices=[i])[0]
            for i in range(scene.n_frames)]


@pytest.mark.parametrize("mode", MODES)
def test_frames_rendered_in_one_context_equal_frames_rendered_alone(scene, mode):
    together = render_frames(scene, mode=mode, size=SIZE)
    assert len(together) == FRAMES
    for k, (a, b) in enumerate(zip(together, alone(scene, mode), strict=True)):
        assert np.array_equal(a, b), f"{mode} frame {k}"
    assert not np.array_equal(together[0], together[-1])  # the clip does move


def test_a_skeleton_whose_bones_come_and_go_is_drawn_anew(scene):
    joints = scene.joints.copy()
    joints[2, 2] = joints[2, 1]  # frame 2: the last joint on top of its parent, no bone
    changed = PreviewScene(faces=scene.faces, positions=scene.positions, times=scene.times,
                           colors=scene.colors, joints=joints, parents=scene.parents)
    together = render_frames(changed, mode="skeleton", size=SIZE)
    for k, (a, b) in enumerate(zip(together, alone(changed, "skeleton"), strict=True)):
        assert np.array_equal(a, b), f"frame {k}"


def test_a_stream_renders_each_frame_when_it_is_taken(scene):
    rendered = []
    stream = iter_frames(scene, size=SIZE, progress=lambda done, total: rendered.append(done))
    assert len(stream) == FRAMES and rendered == []
    frames = iter(stream)
    next(frames)
    assert rendered == [1]
    next(frames)
    assert rendered == [1, 2]
    stream.close()


def quantized(image: np.ndarray) -> np.ndarray:
    """What a GIF frame of ``image`` shows: Pillow's adaptive palette, back to RGB."""
    from PIL import Image

    return np.asarray(Image.fromarray(image).convert("P", palette=Image.Palette.ADAPTIVE)
                      .convert("RGB"))


def gif_frames(path) -> list[np.ndarray]:
    from PIL import Image, ImageSequence

    with Image.open(path) as im:
        return [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)]


def test_a_streamed_gif_holds_the_rendered_frames(scene, tmp_path):
    streamed, listed = tmp_path / "streamed.gif", tmp_path / "listed.gif"
    images = render_frames(scene, size=SIZE)
    write_animation(streamed, iter_frames(scene, size=SIZE), 24.0)
    write_animation(listed, images, 24.0)
    decoded = gif_frames(streamed)
    assert len(decoded) == FRAMES
    for k, (got, image) in enumerate(zip(decoded, images, strict=True)):
        assert np.array_equal(got, quantized(image)), f"frame {k}"
    assert streamed.read_bytes() == listed.read_bytes()


def test_a_streamed_mp4_holds_the_rendered_frames(scene, tmp_path):
    import imageio_ffmpeg

    streamed, listed = tmp_path / "streamed.mp4", tmp_path / "listed.mp4"
    images = render_frames(scene, size=SIZE)
    write_animation(streamed, iter_frames(scene, size=SIZE), 24.0)
    write_animation(listed, images, 24.0)
    reader = imageio_ffmpeg.read_frames(str(streamed))
    meta = next(reader)
    decoded = [np.frombuffer(f, np.uint8).reshape(meta["size"][1], meta["size"][0], 3)
               for f in reader]
    assert len(decoded) == FRAMES
    for k, (got, image) in enumerate(zip(decoded, images, strict=True)):
        error = np.abs(got.astype(np.int16) - image).mean()
        assert error < 3.0, f"frame {k}: mean error {error:.2f}"  # H.264 at CRF 10
    assert streamed.read_bytes() == listed.read_bytes()


class Failing:
    """A sized stream whose third frame fails, as a renderer that stops would."""

    def __init__(self, image: np.ndarray) -> None:
        self.image = image

    def __len__(self) -> int:
        return 4

    def __iter__(self):
        yield self.image
        yield self.image
        raise Skin2GltfError("preview: the renderer stopped")


@pytest.mark.parametrize("ext", [".gif", ".mp4"])
def test_a_stream_that_fails_leaves_no_file(scene, tmp_path, ext):
    image = render_frames(scene, size=SIZE, frame_indices=[0])[0]
    out = tmp_path / f"a{ext}"
    with pytest.raises(Skin2GltfError, match="renderer stopped"):
        write_animation(out, Failing(image), 24.0)
    assert list(tmp_path.iterdir()) == []


def test_frame_stream_is_sized_and_iterated_once():
    stream = FrameStream(2, iter([np.zeros((16, 16, 3), np.uint8)] * 2))
    assert len(stream) == 2
    assert len(list(stream)) == 2 and list(stream) == []


@pytest.mark.parametrize("ext", [".png", ".gif"])
def test_a_renderer_that_cannot_start_is_one_error_line_and_no_file(tmp_path, ext):
    """A streamed movie fails as a still does: the renderer starts while the writer encodes,
    and its failure is still the preview's one error line, with nothing written."""
    import subprocess
    import sys

    from click.testing import CliRunner

    from skin2gltf.cli import cli

    glb = tmp_path / "c.glb"
    assert CliRunner().invoke(cli, ["cylinder", "-o", str(glb)]).exit_code == 0
    out = tmp_path / f"bad{ext}"
    r = subprocess.run([sys.executable, "-c", "from skin2gltf.cli import main; main()",
                        "preview", str(glb), "-o", str(out), "--size", "32x24", "--fps", "4"],
                       capture_output=True, text=True,
                       env={**os.environ, "PYOPENGL_PLATFORM": "nosuch"})
    assert r.returncode == 2
    assert r.stderr.startswith("Error: preview: the renderer cannot start: ")
    assert r.stderr.count("\n") == 1 and r.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.glb"]
