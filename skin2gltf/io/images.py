"""Write rendered previews: PNG stills, GIF and MP4 animations.

Every writer goes through :mod:`skin2gltf.io.atomic`: the file is made as a temporary in the
destination folder and renamed into place only when complete, so a failed or interrupted
write (a full disk, a file-size limit, ffmpeg failing) leaves the previous file as it was.
MP4 is encoded by the ffmpeg of imageio-ffmpeg, run directly so that its exit status and
its error output are checked.

Pillow, imageio and imageio-ffmpeg are imported lazily.
"""

from __future__ import annotations

import contextlib
import errno
import itertools
import json
import os
import signal
import subprocess
import sys
import tempfile
from collections.abc import Iterable, Iterator, Sequence, Sized
from fractions import Fraction
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from ..errors import Skin2GltfError
from ..limits import Budget, check_image
from . import gif_encoder
from .atomic import write_atomic, write_atomic_by_name

__all__ = ["ANIMATION_EXTENSIONS", "IMAGE_EXTENSIONS", "write_animation", "write_image"]

#: Extensions :func:`write_image` accepts (lower case).
IMAGE_EXTENSIONS: tuple[str, ...] = (".png",)
#: Extensions :func:`write_animation` accepts (lower case).
ANIMATION_EXTENSIONS: tuple[str, ...] = (".gif", ".mp4")


def _as_rgb8(image: np.ndarray, what: str = "image") -> np.ndarray:
    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        raise Skin2GltfError(f"{what} must be uint8, got {arr.dtype}")
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise Skin2GltfError(f"{what} must be (H, W, 3), got {arr.shape}")
    return np.ascontiguousarray(arr)


def _extension(path: Path, allowed: Sequence[str]) -> str:
    ext = path.suffix.lower()
    if ext not in allowed:
        raise Skin2GltfError(
            f"unsupported extension {path.suffix or '(none)'!r} for {path.name!r}; "
            f"expected one of {', '.join(allowed)}"
        )
    return ext


def write_image(path: str | os.PathLike[str], image: np.ndarray) -> None:
    """Write one ``(H, W, 3)`` ``uint8`` image as PNG.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; its extension must be ``.png``. The folder must exist.
    image : numpy.ndarray
        ``(H, W, 3)`` ``uint8`` RGB.

    Raises
    ------
    Skin2GltfError
        Unknown extension or a malformed image.
    """
    from PIL import Image

    path = Path(path)
    _extension(path, IMAGE_EXTENSIONS)
    rgb = _as_rgb8(image)
    write_atomic(path, lambda f: Image.fromarray(rgb).save(f, format="PNG"))


def _even(frame: np.ndarray) -> np.ndarray:
    """Pad to even width and height by repeating the last row / column (yuv420p needs it)."""
    pad_h, pad_w = frame.shape[0] % 2, frame.shape[1] % 2
    if pad_h or pad_w:
        frame = np.pad(frame, ((0, pad_h), (0, pad_w), (0, 0)), mode="edge")
    return frame


def gif_delays_ms(count: int, fps: float) -> list[int]:
    """Per-frame GIF delays (ms, whole centiseconds) that add up to ``count / fps`` seconds.

    A GIF stores each delay in 1/100 s: 24 fps cannot be 4.1667 cs a frame, so the delays
    alternate between 4 and 5 cs, each frame ending at the centisecond nearest its true end,
    and a 72-frame GIF at 24 fps plays for exactly 3.00 s.
    """
    ends = np.rint(np.arange(1, count + 1) * (100.0 / fps)).astype(np.int64)
    delays = np.diff(ends, prepend=0)
    return [int(10 * max(d, 1)) for d in delays]


def write_animation(path: str | os.PathLike[str], images: Iterable[np.ndarray], fps: float) -> None:
    """Write frames as an animated GIF (looping forever) or an H.264 MP4.

    Parameters
    ----------
    path : str or os.PathLike
        Destination ending in ``.gif`` or ``.mp4``. The folder must exist.
    images : sequence of numpy.ndarray, or a sized iterable of them
        At least one frame, all ``(H, W, 3)`` ``uint8`` of one shape. A sized iterable
        (``len()`` and one pass, e.g. :class:`skin2gltf.render.FrameStream`) is encoded frame
        by frame as it yields them: each frame is checked, and handed to the encoder (Pillow
        quantizes it to a palette image; ffmpeg reads it from its pipe) before the next one
        is asked for.
    fps : float
        Frames per second (> 0). GIF stores delays in 1/100 s: they are chosen so that
        the whole GIF lasts ``len(images) / fps`` to the nearest 1/100 s
        (:func:`gif_delays_ms`); viewers commonly slow delays under 0.02 s down.

    Notes
    -----
    MP4 uses libx264 with the yuv420p pixel format, which needs even dimensions:
    odd widths / heights are padded by one repeated row / column. Pillow's GIF
    writer merges consecutive identical frames into one longer frame, so a GIF of
    a still clip may hold fewer frames than given (its total duration is kept). It keeps
    every frame as a palette image (a byte a pixel) until it writes the file.

    Raises
    ------
    Skin2GltfError
        Unknown extension, no frames, mismatched or malformed frames, or ``fps <= 0``.
    """
    path = Path(path)
    ext = _extension(path, ANIMATION_EXTENSIONS)
    fps = float(fps)
    if not fps > 0 or not np.isfinite(fps):
        raise Skin2GltfError(f"{fps} is not a positive number", option="fps")
    if not isinstance(images, Sized):
        images = list(images)
    count = len(images)
    if not count:
        raise Skin2GltfError("write_animation needs at least one frame")
    frames = _checked(images)
    try:
        _write_frames(path, ext, frames, count, fps)
    finally:  # a stream's renderer (its OpenGL context) is freed here, even on an error
        close = getattr(images, "close", None)
        if close is not None:
            close()


def _write_frames(path: Path, ext: str, frames: Iterator[np.ndarray], count: int,
                  fps: float) -> None:
    """:func:`write_animation`'s encoding of the checked ``frames`` (``count`` of them)."""
    if ext == ".gif":
        delays = gif_delays_ms(count, fps)
        write_atomic(path, lambda f: _encode_gif(f, frames, delays, path))
    else:
        write_atomic_by_name(path, lambda tmp: _encode_mp4(tmp, frames, fps, path))


def _checked(images: Iterable[np.ndarray]) -> Iterator[np.ndarray]:
    """``images`` one at a time, each checked (``(H, W, 3)`` uint8, the first one's shape)."""
    shape = None
    for k, img in enumerate(images):
        frame = _as_rgb8(img, f"frame {k}")
        if shape is None:
            shape = frame.shape
        elif frame.shape != shape:
            raise Skin2GltfError(f"frame {k} has shape {frame.shape}, expected {shape}")
        yield frame


def _encode_gif(f: BinaryIO, frames: Iterator[np.ndarray], delays: list[int], path: Path
                ) -> None:
    """Write ``frames`` (one per delay) as a GIF into ``f`` through Pillow's GIF writer, run in
    a process of its own (:mod:`skin2gltf.io.gif_encoder`) that quantizes and compresses each
    frame while this one renders the next. Pillow itself, not imageio's plugin: that one
    retries the save when it is garbage collected after a failed write, printing "Exception
    ignored ... Traceback".

    Its operating-system errors are raised here as they happened there (:class:`OSError`, the
    file-size limit as ``EFBIG``), so the message is the one an error in this process gets;
    anything that interrupts the frames kills it."""
    f.flush()
    root = str(Path(__file__).resolve().parents[2])  # the encoder imports this package
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [root, *filter(None, [os.environ.get("PYTHONPATH")])]))

    def chunks() -> Iterator[bytes]:
        first = next(frames)
        yield f"{first.shape[1]} {first.shape[0]} {len(delays)} {json.dumps(delays)}\n".encode()
        for frame in itertools.chain([first], frames):
            yield frame.tobytes()

    status, said = _feed([sys.executable, "-m", "skin2gltf.io.gif_encoder"], chunks(),
                         f.fileno(), env)
    said = said.strip()
    if status == -signal.SIGXFSZ:
        raise OSError(errno.EFBIG, os.strerror(errno.EFBIG))
    if status == gif_encoder.OS_ERROR and said.isdigit():
        raise OSError(int(said), os.strerror(int(said)))
    if status != 0:
        last = said.splitlines()[-1] if said else f"exit status {status}"
        raise Skin2GltfError(f"{path}: cannot write: the GIF encoder failed ({last})")


#: Bytes a pipe that carries frames holds (Linux's default is 64 KB, a quarter of a 320x240
#: frame; 1 MB is the most an ordinary user may ask for).
PIPE_BYTES = 1 << 20


def widen_pipe(fd: int) -> None:
    """Let the pipe ``fd`` hold :data:`PIPE_BYTES`, so that a process writing frames into it
    goes on while the reader is busy with the last one (Linux; elsewhere, or refused, the pipe
    stays as it is). The bytes that pass are the same."""
    import fcntl

    try:
        fcntl.fcntl(fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), PIPE_BYTES)
    except OSError:
        pass


def _feed(cmd: list[str], chunks: Iterable[bytes], stdout: Any,
          env: dict[str, str] | None = None) -> tuple[int, str]:
    """Run an encoder ``cmd`` in its own process group (a Ctrl-C reaches us, and we stop it)
    with ``chunks`` written to its standard input, and wait for it; anything that interrupts
    the chunks kills it. Returns its exit status (negative: the signal that ended it) and what
    it said on standard error."""
    with tempfile.TemporaryFile() as err:
        p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=stdout, stderr=err, env=env,
                             process_group=0)
        widen_pipe(p.stdin.fileno())  # type: ignore[union-attr]
        try:
            try:
                for chunk in chunks:
                    p.stdin.write(chunk)  # type: ignore[union-attr]
                p.stdin.close()  # type: ignore[union-attr]
            except BrokenPipeError:  # it stopped: its status and message say why
                pass
            status = p.wait()
        except BaseException:
            p.kill()
            p.wait()
            raise
        err.seek(0)
        return status, err.read().decode("utf-8", "replace")


#: libx264's constant rate factor (0 lossless .. 51): what imageio's quality 8 of 10 gives.
MP4_CRF = 10


def _encode_mp4(tmp: str, frames: Iterator[np.ndarray], fps: float, path: Path) -> None:
    """Encode ``frames`` into the file ``tmp`` with ffmpeg (H.264, yuv420p, MP4).

    ffmpeg runs in its own process group (a Ctrl-C reaches us, and we stop it) and is killed
    if anything interrupts the frames; a non-zero exit status, a signal or an empty result is a
    :class:`Skin2GltfError` that quotes ffmpeg's last error line.
    """
    import imageio_ffmpeg

    first = next(frames)
    h, w = _even(first).shape[:2]
    rate = Fraction(fps).limit_denominator(1001 * 1000)
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-hide_banner", "-loglevel", "error",
           "-y", "-f", "rawvideo", "-vcodec", "rawvideo", "-s", f"{w}x{h}", "-pix_fmt", "rgb24",
           "-r", str(rate), "-i", "pipe:0", "-an", "-vcodec", "libx264", "-pix_fmt", "yuv420p",
           "-crf", str(MP4_CRF), "-f", "mp4", tmp]
    chunks = (_even(frame).tobytes() for frame in itertools.chain([first], frames))
    status, text = _feed(cmd, chunks, subprocess.DEVNULL)
    lines = [ln.strip() for ln in text.splitlines()]
    said = next((ln for ln in reversed(lines) if ln), "")
    if status < 0:
        name = signal.Signals(-status).name
        why = " (the file-size limit, ulimit -f, was reached)" if name == "SIGXFSZ" else ""
        raise Skin2GltfError(f"{path}: cannot write: ffmpeg was killed by {name}{why}")
    if status != 0:
        raise Skin2GltfError(f"{path}: cannot write: ffmpeg failed (exit status {status})"
                             + (f": {said}" if said else ""))
    if os.path.getsize(tmp) == 0:
        raise Skin2GltfError(f"{path}: cannot write: ffmpeg wrote nothing"
                             + (f" ({said})" if said else ""))


@contextlib.contextmanager
def _header_only() -> Iterator[None]:
    """Pillow's own bomb guard off: it warns on stderr above 89 megapixels and raises its own
    exception above twice that, while our limits (read from the header first) decide."""
    from PIL import Image

    saved = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None
    try:
        yield
    finally:
        Image.MAX_IMAGE_PIXELS = saved


def image_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) of an image file's bytes from its header (nothing is decoded), None
    when Pillow cannot read the header (KTX2, broken)."""
    import io

    from PIL import Image

    try:
        with _header_only(), Image.open(io.BytesIO(data)) as im:
            return int(im.width), int(im.height)
    except Exception:  # whatever a broken header makes Pillow raise: there is no size
        return None


def decode_image(data: bytes, what: str = "image", budget: Budget | None = None) -> np.ndarray:
    """An image file's bytes (PNG, JPEG, WebP, ...) as an (H, W, 4) uint8 RGBA array.

    Its size is read from the header and held to ``budget``'s limits (``image_pixels``, and
    ``texture_bytes`` over all textures it is charged for; the default limits when None)
    before a pixel is decoded: :class:`~skin2gltf.limits.LimitError` names the limit.
    """
    import io

    from PIL import Image, UnidentifiedImageError

    budget = Budget() if budget is None else budget
    try:
        with _header_only(), Image.open(io.BytesIO(data)) as im:
            check_image(im.width, im.height, budget, what)
            return np.asarray(im.convert("RGBA"), dtype=np.uint8)
    except (UnidentifiedImageError, OSError, ValueError, Image.DecompressionBombError,
            SyntaxError, EOFError) as e:
        raise Skin2GltfError(f"{what}: cannot decode ({e})") from None
