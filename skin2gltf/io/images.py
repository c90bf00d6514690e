"""Write rendered previews: PNG stills, GIF and MP4 animations.

Every writer renders into a temporary file in the destination folder and
moves it into place with :func:`os.replace`, so a failed or interrupted write
never leaves a partial file under the requested name (an existing file there is
kept until the new one is complete).

Pillow, imageio and imageio-ffmpeg are imported lazily.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from ..errors import Skin2GltfError
from ..limits import Budget, check_image

__all__ = ["ANIMATION_EXTENSIONS", "IMAGE_EXTENSIONS", "write_animation", "write_image"]

#: Extensions :func:`write_image` accepts (lower case).
IMAGE_EXTENSIONS: tuple[str, ...] = (".png",)
#: Extensions :func:`write_animation` accepts (lower case).
ANIMATION_EXTENSIONS: tuple[str, ...] = (".gif", ".mp4")


def _as_rgb8(image: np.ndarray, what: str = "image") -> np.ndarray:
    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        raise ValueError(f"{what} must be uint8, got {arr.dtype}")
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{what} must be (H, W, 3), got {arr.shape}")
    return np.ascontiguousarray(arr)


def _extension(path: Path, allowed: Sequence[str]) -> str:
    ext = path.suffix.lower()
    if ext not in allowed:
        raise ValueError(
            f"unsupported extension {path.suffix or '(none)'!r} for {path.name!r}; "
            f"expected one of {', '.join(allowed)}"
        )
    return ext


@contextlib.contextmanager
def _atomic_target(path: Path, ext: str) -> Iterator[str]:
    """Yield a temporary path beside ``path`` (same extension); replace ``path`` on success."""
    # Not mkstemp: its 0600 mode would stick to the result. A random name is as safe here.
    tmp = str(path.with_name(f".{path.stem}.{os.getpid()}.{secrets.token_hex(6)}.tmp{ext}"))
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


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
    ValueError
        Unknown extension or a malformed image.
    """
    from PIL import Image

    path = Path(path)
    ext = _extension(path, IMAGE_EXTENSIONS)
    rgb = _as_rgb8(image)
    with _atomic_target(path, ext) as tmp:
        Image.fromarray(rgb).save(tmp, format="PNG")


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


def write_animation(path: str | os.PathLike[str], images: Sequence[np.ndarray], fps: float) -> None:
    """Write frames as an animated GIF (looping forever) or an H.264 MP4.

    Parameters
    ----------
    path : str or os.PathLike
        Destination ending in ``.gif`` or ``.mp4``. The folder must exist.
    images : sequence of numpy.ndarray
        At least one frame, all ``(H, W, 3)`` ``uint8`` of one shape.
    fps : float
        Frames per second (> 0). GIF stores delays in 1/100 s: they are chosen so that
        the whole GIF lasts ``len(images) / fps`` to the nearest 1/100 s
        (:func:`gif_delays_ms`); viewers commonly slow delays under 0.02 s down.

    Notes
    -----
    MP4 uses libx264 with the yuv420p pixel format, which needs even dimensions:
    odd widths / heights are padded by one repeated row / column. Pillow's GIF
    writer merges consecutive identical frames into one longer frame, so a GIF of
    a still clip may hold fewer frames than given (its total duration is kept).

    Raises
    ------
    ValueError
        Unknown extension, no frames, mismatched or malformed frames, or ``fps <= 0``.
    """
    path = Path(path)
    ext = _extension(path, ANIMATION_EXTENSIONS)
    fps = float(fps)
    if not fps > 0 or not np.isfinite(fps):
        raise ValueError(f"fps must be a positive number, got {fps}")
    frames = [_as_rgb8(img, f"frame {k}") for k, img in enumerate(images)]
    if not frames:
        raise ValueError("write_animation needs at least one frame")
    shape = frames[0].shape
    for k, frame in enumerate(frames):
        if frame.shape != shape:
            raise ValueError(f"frame {k} has shape {frame.shape}, expected {shape}")

    with _atomic_target(path, ext) as tmp:
        if ext == ".gif":
            import imageio.v3 as iio

            # The v3 pillow plugin hands duration (milliseconds per frame) and loop to Pillow.
            iio.imwrite(
                tmp,
                np.stack(frames),
                plugin="pillow",
                extension=".gif",
                duration=gif_delays_ms(len(frames), fps),
                loop=0,
            )
        else:
            import imageio.v2 as imageio

            writer = imageio.get_writer(
                tmp,
                format="FFMPEG",
                mode="I",
                fps=fps,
                codec="libx264",
                pixelformat="yuv420p",
                quality=8,
                macro_block_size=1,
                ffmpeg_log_level="error",
            )
            try:
                for frame in frames:
                    writer.append_data(_even(frame))
            finally:
                writer.close()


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
