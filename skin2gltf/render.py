"""Headless preview rendering of a posed triangle mesh, frame by frame.

This module knows nothing of file formats or of the rig model: it takes plain
numpy arrays (a :class:`PreviewScene`) and returns ``(H, W, 3)`` ``uint8``
images. Rendering goes through pyrender on OSMesa (software OpenGL), so it
works on machines without a display or a GPU.

pyrender and PyOpenGL are imported lazily, inside the functions that need
them, and ``PYOPENGL_PLATFORM`` defaults to ``"osmesa"`` *before* that import:
PyOpenGL binds its platform once, when it is first imported. Importing this
module therefore costs nothing and never touches OpenGL.

Everything is deterministic: the same call gives the same pixels.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import offscreen
from .geometry import vertex_normals
from .offscreen import add_at

__all__ = [
    "BACKGROUND",
    "CAMERAS",
    "CAMERA_MOTIONS",
    "FrameStream",
    "MODES",
    "PreviewScene",
    "RendererUnavailable",
    "camera_for",
    "camera_path",
    "contact_sheet",
    "extremes",
    "frame_normals",
    "import_pyrender",
    "iter_frames",
    "page_view",
    "project",
    "render_frames",
    "render_stream",
    "travel_and_size",
    "warm_renderer",
]

#: Render modes accepted by :func:`render_frames`.
MODES: tuple[str, ...] = ("shaded", "wireframe", "weights", "skeleton")
#: Camera names accepted by :func:`render_frames` and :func:`camera_for`.
CAMERAS: tuple[str, ...] = ("front", "side", "top", "three-quarter")
#: How the camera moves over a clip: ``fixed`` frames everything the clip shows, ``follow``
#: keeps the character (:attr:`PreviewScene.track`) in the middle, framed by its own extent.
CAMERA_MOTIONS: tuple[str, ...] = ("fixed", "follow")
#: Half-width, seconds, of the window over which a following camera smooths its track.
FOLLOW_SMOOTHING: float = 0.5
#: Floor cells at most (a long path under a following camera gets larger cells).
MAX_FLOOR_CELLS: int = 40_000
#: RGB of every pixel that no geometry covers (and of empty contact-sheet cells).
BACKGROUND: tuple[int, int, int] = (236, 238, 242)

#: Vertical field of view of the preview camera, radians.
YFOV: float = math.radians(35.0)
#: Share of the frame kept free on each side (the content fits in the middle 80 %).
MARGIN: float = 0.10

#: The smallest width and height of a rendered image, in pixels.
MIN_SIZE = 16
# Three-quarter view: azimuth from +Z towards +X, and elevation above the horizon.
_TQ_AZIMUTH = math.radians(35.0)
_TQ_ELEVATION = math.radians(22.0)

# Colours are linear RGB factors as pyrender's shaders take them.
_CLAY = (0.50, 0.60, 0.80, 1.0)
_FAINT_FILL = (0.82, 0.85, 0.90, 1.0)
_WIRE = (0.03, 0.05, 0.10, 1.0)
_GHOST = (0.45, 0.58, 0.80, 0.30)
_BONE = (0.95, 0.70, 0.15)
_JOINT = (0.85, 0.08, 0.10)
_FLOOR_A = (0.62, 0.64, 0.68)
_FLOOR_B = (0.72, 0.74, 0.78)
_FLOOR_A_UNLIT = (0.80, 0.81, 0.84)
_FLOOR_B_UNLIT = (0.87, 0.88, 0.91)
_STAMP_INK = (30, 34, 42)
_AMBIENT = (0.28, 0.28, 0.30)

_SPHERE_TEMPLATE: tuple[np.ndarray, np.ndarray] | None = None


class RendererUnavailable(RuntimeError):
    """Headless OpenGL (pyrender on OSMesa) cannot be set up on this machine."""


@dataclass
class SurfaceLook:
    """How faces ``start:stop`` of a :class:`PreviewScene` look in ``shaded`` mode.

    ``base_color`` is RGBA in [0, 1]; ``texture`` an (H, W, 4) uint8 base-colour image
    sampled with the scene's ``uvs`` (``wrap`` the glTF wrap modes s and t);
    ``vertex_colors`` multiplies in the scene's ``vertex_colors``; alpha as glTF's
    ``alphaMode``/``alphaCutoff``; ``double_sided`` as glTF's.
    """

    start: int
    stop: int
    base_color: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    texture: np.ndarray | None = None
    wrap: tuple[int, int] = (10497, 10497)
    vertex_colors: bool = False
    alpha_mode: str = "OPAQUE"
    alpha_cutoff: float = 0.5
    double_sided: bool = False


@dataclass
class PreviewScene:
    """A posed mesh sequence to preview, in world space (Y up).

    Parameters
    ----------
    faces : numpy.ndarray
        ``(T, 3)`` integer triangle indices into the vertices.
    positions : numpy.ndarray
        ``(F, V, 3)`` float vertex positions, one row per sampled frame.
    times : numpy.ndarray
        ``(F,)`` time of each frame, seconds.
    colors : numpy.ndarray or None
        ``(V, 3)`` per-vertex colours in ``[0, 1]`` for the ``'weights'`` mode.
    joints : numpy.ndarray or None
        ``(F, J, 3)`` joint world positions per frame, for the ``'skeleton'`` mode.
    parents : numpy.ndarray or None
        ``(J,)`` parent index of each joint, ``-1`` for roots.
    frame_also : numpy.ndarray or None
        ``(N, 3)`` extra points the camera must frame, so that several scenes rendered side
        by side (e.g. one per deformer) share one camera; ``(F, N, 3)``: points per frame.
    label : str
        Text added after the time stamp (e.g. the deformer's name).
    looks, uvs, vertex_colors
        How ``shaded`` mode colours the faces (see :class:`SurfaceLook`).
    track : numpy.ndarray or None
        ``(F, 3)`` the point a following camera keeps in view (``camera_motion='follow'``),
        before smoothing; by default each frame's vertex centroid.
    framing : numpy.ndarray or None
        ``(F,)`` bool: the frames whose track that camera smooths (a still's framing samples,
        not the time it shows between them); the others' is interpolated in time between
        them, as the frames of a clip would see it. By default every frame.

    Raises
    ------
    ValueError
        If shapes or values are inconsistent. Arrays are converted on
        construction: ``faces`` and ``parents`` to ``int64``, the rest to
        ``float64`` (``colors`` clipped to ``[0, 1]``).
    """

    faces: np.ndarray
    positions: np.ndarray
    times: np.ndarray
    colors: np.ndarray | None = None
    joints: np.ndarray | None = None
    parents: np.ndarray | None = None
    frame_also: np.ndarray | None = None
    label: str = ""
    looks: list[SurfaceLook] | None = None
    uvs: np.ndarray | None = None
    vertex_colors: np.ndarray | None = None
    track: np.ndarray | None = None
    framing: np.ndarray | None = None

    def __post_init__(self) -> None:
        positions = _positions(self.positions)
        n_frames, n_verts = positions.shape[:2]
        faces = _faces(self.faces, n_verts)
        times = np.asarray(self.times, dtype=np.float64).reshape(-1)
        if times.shape != (n_frames,):
            raise ValueError(f"times must be ({n_frames},), got {np.shape(self.times)}")
        colors = None if self.colors is None else _colors(self.colors, n_verts)
        joints, parents = _joints_and_parents(self.joints, self.parents, n_frames)
        for look in self.looks or ():
            if not 0 <= look.start <= look.stop <= faces.shape[0]:
                raise ValueError(f"a look's faces {look.start}..{look.stop} are outside "
                                 f"0..{faces.shape[0]}")
        for name in ("uvs", "vertex_colors"):
            if getattr(self, name) is not None:
                setattr(self, name, _per_vertex(name, getattr(self, name), n_verts))
        if self.frame_also is not None:
            self.frame_also = _frame_also(self.frame_also, n_frames)
        track = positions.mean(axis=1) if self.track is None else np.asarray(
            self.track, dtype=np.float64)
        if track.shape != (n_frames, 3) or not np.all(np.isfinite(track)):
            raise ValueError(f"track must be ({n_frames}, 3) finite, got {track.shape}")
        if self.framing is not None:
            self.framing = np.asarray(self.framing, dtype=bool)
            if self.framing.shape != (n_frames,) or not self.framing.any():
                raise ValueError(f"framing must be ({n_frames},) with a frame, got "
                                 f"{self.framing.shape}")
        self.faces, self.positions, self.times = faces, positions, times
        self.colors, self.joints, self.parents = colors, joints, parents
        self.track = track

    @property
    def n_frames(self) -> int:
        """int : Number of sampled frames ``F``."""
        return int(self.positions.shape[0])


# Every check in this module raises ValueError, not Skin2GltfError: the arrays come from code
# inside the package (preview.scene_arrays), the mode, camera and camera motion from the CLI's
# choices, the frame indices and the contact sheet's cells from preview, so a bad one is a
# caller's bug. The one a user can cause, a --size below 16 pixels, reaches the user through
# preview.render_preview, which words it as "preview: ...".


def _positions(a: Any) -> np.ndarray:
    """``(F, V, 3)`` float64 finite positions with F, V >= 1."""
    positions = np.asarray(a, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[2] != 3 or positions.shape[:2] < (1, 1):
        raise ValueError(f"positions must be (F, V, 3) with F, V >= 1, got {positions.shape}")
    if not np.all(np.isfinite(positions)):
        raise ValueError("positions contain NaN or infinity")
    return positions


def _faces(a: Any, n_verts: int) -> np.ndarray:
    """``(T, 3)`` int64 triangles indexing ``n_verts`` vertices (an empty array: no faces)."""
    faces = np.asarray(a)
    if faces.size == 0:
        faces = faces.reshape(0, 3)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must be (T, 3), got {faces.shape}")
    if faces.size and not np.issubdtype(faces.dtype, np.integer):
        raise ValueError(f"faces must hold integers, got dtype {faces.dtype}")
    faces = faces.astype(np.int64)
    if faces.size and (faces.min() < 0 or faces.max() >= n_verts):
        raise ValueError(f"faces index outside 0..{n_verts - 1}")
    return faces


def _colors(a: Any, n_verts: int) -> np.ndarray:
    """``(V, 3)`` float64 colours clipped to [0, 1] (NaN as 0)."""
    colors = np.asarray(a, dtype=np.float64)
    if colors.shape != (n_verts, 3):
        raise ValueError(f"colors must be ({n_verts}, 3), got {colors.shape}")
    return np.clip(np.nan_to_num(colors), 0.0, 1.0)


def _joints_and_parents(joints: Any, parents: Any, n_frames: int
              ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``(F, J, 3)`` float64 finite joint positions and their ``(J,)`` int64 parents (-1 for
    a root), both or neither."""
    if (joints is None) != (parents is None):
        raise ValueError("joints and parents must be given together")
    if joints is None:
        return None, None
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[0] != n_frames or joints.shape[2] != 3:
        raise ValueError(f"joints must be ({n_frames}, J, 3), got {joints.shape}")
    if not np.all(np.isfinite(joints)):
        raise ValueError("joints contain NaN or infinity")
    parents = np.asarray(parents).reshape(-1)
    if parents.shape != (joints.shape[1],):
        raise ValueError(f"parents must be ({joints.shape[1]},), got {parents.shape}")
    if parents.size and not np.issubdtype(parents.dtype, np.integer):
        raise ValueError(f"parents must hold integers, got dtype {parents.dtype}")
    parents = parents.astype(np.int64)
    if parents.size and (parents.min() < -1 or parents.max() >= joints.shape[1]):
        raise ValueError("parents index outside -1..J-1")
    return joints, parents


def _per_vertex(name: str, a: Any, n_verts: int) -> np.ndarray:
    """A float64 array of one row per vertex (``uvs``, ``vertex_colors``)."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != n_verts:
        raise ValueError(f"{name} must have one row per vertex, got {a.shape}")
    return a


def _frame_also(a: Any, n_frames: int) -> np.ndarray:
    """``(N, 3)`` or ``(F, N, 3)`` float64 extra points to frame."""
    also = np.asarray(a, dtype=np.float64)
    if not (also.ndim == 2 or (also.ndim == 3 and also.shape[0] == n_frames)) or (
            also.shape[-1] != 3):
        raise ValueError(f"frame_also must be (N, 3) or ({n_frames}, N, 3), got "
                         f"{also.shape}")
    return also


# --------------------------------------------------------------------------------------
# Camera
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _View:
    """The camera of each frame of a clip plus what the scene builder derives from the bounds."""

    poses: np.ndarray  # (F, 4, 4) camera-to-world per frame, pyrender's (looks down local -Z)
    yfov: float
    aspect: float
    znear: float
    zfar: float
    scale: float  # diagonal of what is framed: all frames' bounds, or the character's (>0)
    floor_y: float
    floor_rect: tuple[float, float, float, float]  # xmin, xmax, zmin, zmax


def _view_axes(camera: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right, up and forward (viewing direction) unit vectors of a named camera."""
    if camera == "front":
        forward, up_hint = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
    elif camera == "side":
        forward, up_hint = np.array([-1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    elif camera == "top":
        forward, up_hint = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, -1.0])
    elif camera == "three-quarter":
        ce = math.cos(_TQ_ELEVATION)
        to_cam = np.array(
            [math.sin(_TQ_AZIMUTH) * ce, math.sin(_TQ_ELEVATION), math.cos(_TQ_AZIMUTH) * ce]
        )
        forward, up_hint = -to_cam, np.array([0.0, 1.0, 0.0])
    else:
        raise ValueError(f"unknown camera {camera!r}; expected one of {', '.join(CAMERAS)}")
    right = np.cross(forward, up_hint)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return right, up, forward


def _check_size(size: tuple[int, int]) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"size must be (width, height), got {size!r}") from None
    if width < MIN_SIZE or height < MIN_SIZE or (width, height) != tuple(size):
        raise ValueError(f"size must be two integers >= {MIN_SIZE}, got {size!r}")
    return width, height


def _frame_points(scene: PreviewScene, joints: bool = True) -> np.ndarray:
    """``(F, K, 3)``: each frame's vertices, joints (unless not ``joints``) and extra points
    to frame."""
    parts = [scene.positions]
    if joints and scene.joints is not None and scene.joints.size:
        parts.append(scene.joints)
    also = scene.frame_also
    if also is not None and also.size:
        parts.append(also if also.ndim == 3 else np.broadcast_to(
            also, (scene.n_frames, *also.shape)))
    return np.concatenate(parts, axis=1)


#: Rows folded into one when :func:`extremes` reduces: its inner loop runs over this many
#: times 3 contiguous numbers instead of 3.
_FOLD = 512


def extremes(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lowest and highest coordinates ``(..., 3)`` of ``points`` ``(..., N, 3)`` over N
    (N >= 1): what ``points.min(axis=-2)`` and ``points.max(axis=-2)`` give, the same
    numbers (a minimum is exact in any order), without numpy's reduction along an axis whose
    rows hold 3 numbers each (several times slower): blocks of :data:`_FOLD` rows are
    reduced as rows of ``3 * _FOLD`` numbers, then folded."""
    pts = np.asarray(points)
    n, lead = pts.shape[-2], pts.shape[:-2]
    fold = min(n, _FOLD)
    whole = n - n % fold
    head = pts[..., :whole, :].reshape(*lead, whole // fold, 3 * fold)
    lo = head.min(axis=-2).reshape(*lead, fold, 3).min(axis=-2)
    hi = head.max(axis=-2).reshape(*lead, fold, 3).max(axis=-2)
    if whole < n:
        lo = np.minimum(lo, pts[..., whole:, :].min(axis=-2))
        hi = np.maximum(hi, pts[..., whole:, :].max(axis=-2))
    return lo, hi


def _smoothed(times: np.ndarray, values: np.ndarray, half: float) -> np.ndarray:
    """``values`` (F, 3) at ``times`` (F,) smoothed by a local linear fit over the samples
    within ``half`` seconds of each time: a steady walk stays exactly on its line (also at
    the clip's ends), the sway of a gait is averaged out."""
    order = np.argsort(times, kind="stable")
    t, v = times[order], values[order]
    t = t - t[0]
    zero = np.zeros((1,))
    c1, c2 = np.concatenate([zero, np.cumsum(t)]), np.concatenate([zero, np.cumsum(t * t)])
    cv = np.concatenate([np.zeros((1, 3)), np.cumsum(v, axis=0)])
    ctv = np.concatenate([np.zeros((1, 3)), np.cumsum(t[:, None] * v, axis=0)])
    lo = np.searchsorted(t, t - half - 1e-9, side="left")
    hi = np.searchsorted(t, t + half + 1e-9, side="right")
    n = (hi - lo).astype(np.float64)
    st = c1[hi] - c1[lo] - n * t
    stt = c2[hi] - c2[lo] - 2.0 * t * (c1[hi] - c1[lo]) + n * t * t
    sv = cv[hi] - cv[lo]
    stv = ctv[hi] - ctv[lo] - t[:, None] * sv
    den = n * stt - st * st
    ok = den > 1e-12 * np.maximum(n * stt, 1e-300)
    fit = (stt[:, None] * sv - st[:, None] * stv) / np.where(ok, den, 1.0)[:, None]
    out = np.where(ok[:, None], fit, sv / n[:, None])
    result = np.empty_like(out)
    result[order] = out
    return result


def _follow_track(scene: PreviewScene) -> np.ndarray:
    """``(F, 3)`` where a following camera aims: the scene's track, smoothed over its framing
    frames (:attr:`PreviewScene.framing`) and interpolated between them."""
    if scene.framing is None:
        return _smoothed(scene.times, scene.track, FOLLOW_SMOOTHING)
    times = scene.times[scene.framing]
    order = np.argsort(times, kind="stable")  # np.interp reads them in order
    smooth = _smoothed(times, scene.track[scene.framing], FOLLOW_SMOOTHING)[order]
    times = times[order]
    return np.column_stack([np.interp(scene.times, times, smooth[:, i]) for i in range(3)])


def travel_and_size(scene: PreviewScene) -> tuple[float, float]:
    """How far the character travels over the scene's frames, and its own size.

    Returns ``(travel, size)``: the diagonal of the bounding box of the smoothed track
    (:attr:`PreviewScene.track`), and the diagonal of the bounding box of the vertices (and
    ``frame_also``) taken about that track, over all frames: the character's extent wherever
    it is. A clip whose ``travel`` exceeds ``size`` is one that a fixed camera shows small.
    Joints are left out: a root joint left at the origin while the hips walk away is no part
    of the character's size.
    """
    track = _follow_track(scene)
    rel_lo, rel_hi = extremes((_frame_points(scene, joints=False) - track[:, None]
                               ).reshape(-1, 3))
    size = float(np.linalg.norm(rel_hi - rel_lo))
    return float(np.linalg.norm(np.ptp(track, axis=0))), size


def _fit(pts: np.ndarray, right: np.ndarray, up: np.ndarray, forward: np.ndarray,
         aspect: float, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Eye offset of the tightest centred perspective fit of ``pts`` (N, 3), and their depths.

    The camera at c = a*right + b*up - d*forward: a point p lands inside the fitted part of
    the frame iff |right.p - a| <= tx * (forward.p + d) and likewise for up; both bounds are
    linear in (a, d), so the tightest centred fit has a closed form.
    """
    tan_y = math.tan(YFOV / 2) * (1.0 - 2.0 * MARGIN)
    tan_x = math.tan(YFOV / 2) * aspect * (1.0 - 2.0 * MARGIN)
    pr, pu, pf = pts @ right, pts @ up, pts @ forward
    hi_x, lo_x = float(np.max(pr - tan_x * pf)), float(np.min(pr + tan_x * pf))
    hi_y, lo_y = float(np.max(pu - tan_y * pf)), float(np.min(pu + tan_y * pf))
    a, b = 0.5 * (hi_x + lo_x), 0.5 * (hi_y + lo_y)
    d = max((hi_x - lo_x) / (2 * tan_x), (hi_y - lo_y) / (2 * tan_y))
    d = max(d, 0.05 * scale - float(pf.min()))  # everything well in front of the lens
    return a * right + b * up - d * forward, pf + d


def _box(centre: np.ndarray, half: float) -> np.ndarray:
    """The 8 corners of a cube: a tiny one keeps a fit well-posed for a single point."""
    return centre + half * np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T


def _floor_corners(x0: float, x1: float, z0: float, z1: float, ys: Sequence[float]
                   ) -> np.ndarray:
    return np.array([[x, y, z] for x in (x0, x1) for z in (z0, z1) for y in ys])


def _build_view(scene: PreviewScene, camera: str, size: tuple[int, int],
                motion: str = "fixed") -> _View:
    """Fit a perspective camera to the clip: one for all frames (``fixed``: everything the
    clip shows, over all frames, and the floor under it), or one per frame (``follow``: the
    same direction and distance, fitted to the character's own extent about its smoothed
    track (vertices only, see :func:`travel_and_size`), moved along with the track)."""
    if motion not in CAMERA_MOTIONS:
        raise ValueError(f"unknown camera motion {motion!r}; expected one of "
                         f"{', '.join(CAMERA_MOTIONS)}")
    right, up, forward = _view_axes(camera)
    width, height = _check_size(size)
    aspect = width / height
    frames = _frame_points(scene, joints=motion == "fixed")
    world = frames.reshape(-1, 3)
    lo, hi = extremes(world)
    n = scene.n_frames
    if motion == "fixed":
        track = np.zeros((n, 3))
        rel, rel_lo, rel_hi = world, lo, hi
    else:  # the character's own extent about its track (see travel_and_size)
        track = _follow_track(scene)
        rel = (frames - track[:, None]).reshape(-1, 3)
        rel_lo, rel_hi = extremes(rel)
    scale = float(np.linalg.norm(rel_hi - rel_lo))
    if not scale > 1e-9:
        scale = max(1.0, float(np.abs(lo).max()) * 1e-3)
    pad = 0.12 * scale
    floor_y = float(lo[1]) - 1e-3 * scale
    floor_rect = (float(lo[0]) - pad, float(hi[0]) + pad, float(lo[2]) - pad, float(hi[2]) + pad)
    # The floor the camera frames: all of it (fixed), or the patch under the character
    # (follow), at the floor's height seen from every point of the track.
    ys = sorted({floor_y - float(track[:, 1].min()), floor_y - float(track[:, 1].max())})
    patch = _floor_corners(float(rel_lo[0]) - pad, float(rel_hi[0]) + pad,
                           float(rel_lo[2]) - pad, float(rel_hi[2]) + pad, ys)
    framed = np.concatenate([rel, patch, _box(0.5 * (rel_lo + rel_hi), 0.05 * scale)])
    offset, depth = _fit(framed, right, up, forward, aspect, scale)
    eyes = track + offset
    znear = max(0.5 * float(depth.min()), 1e-4 * scale)
    zfar = 1.5 * float(depth.max()) + 0.1 * scale
    if motion == "follow":  # the whole floor stays in range as the camera moves over it
        corners = _floor_corners(*floor_rect, [floor_y])
        zfar = max(zfar, 1.01 * float(((corners[None] - eyes[:, None]) @ forward).max()))
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, 0], poses[:, :3, 1], poses[:, :3, 2] = right, up, -forward
    poses[:, :3, 3] = eyes
    return _View(poses, YFOV, aspect, znear, zfar, scale, floor_y, floor_rect)


def camera_for(
    scene: PreviewScene, camera: str = "three-quarter", size: tuple[int, int] = (640, 480)
) -> tuple[np.ndarray, float, float]:
    """Return the camera :func:`render_frames` uses for ``scene``.

    Parameters
    ----------
    scene : PreviewScene
        The clip; the camera frames its bounds over all frames (and the floor).
    camera : str
        One of :data:`CAMERAS`.
    size : tuple of int
        ``(width, height)`` of the images, pixels.

    Returns
    -------
    pose : numpy.ndarray
        ``(4, 4)`` camera-to-world matrix; the camera looks down its local -Z
        with +Y up (the OpenGL and pyrender convention).
    yfov : float
        Vertical field of view, radians.
    aspect : float
        ``width / height``.

    Raises
    ------
    ValueError
        For an unknown camera or a bad size.
    """
    view = _build_view(scene, camera, size)
    return view.poses[0].copy(), view.yfov, view.aspect


def camera_path(
    scene: PreviewScene, camera: str = "three-quarter", size: tuple[int, int] = (640, 480),
    motion: str = "fixed",
) -> tuple[np.ndarray, float, float]:
    """The camera of every frame of ``scene`` as :func:`render_frames` places it.

    ``motion`` is one of :data:`CAMERA_MOTIONS`: ``fixed`` gives :func:`camera_for`'s pose
    for every frame; ``follow`` one pose per frame, each looking the same way from the same
    distance, fitted to the character's own extent about its track (smoothed over
    :data:`FOLLOW_SMOOTHING` seconds) and moved along with it. Returns ``(poses (F, 4, 4),
    yfov, aspect)``.
    """
    view = _build_view(scene, camera, size, motion)
    return view.poses.copy(), view.yfov, view.aspect


def page_view(scene: PreviewScene, camera: str = "three-quarter",
              size: tuple[int, int] = (640, 480), motion: str = "fixed") -> dict:
    """What :func:`render_frames` draws around the mesh, for a viewer that draws it itself
    (the HTML page, :mod:`skin2gltf.page`).

    Returns a dict: ``poses`` (F, 4, 4) the camera of every frame (as :func:`camera_path`),
    ``yfov``, ``aspect``, ``near``, ``far``, ``scale`` (the diagonal framed, which sizes the
    skeleton's joints); ``floor``: ``y``, ``xs`` and ``zs`` the cell edges, ``parity`` one
    0/1 per cell (x major, the lighter tone for 1); ``lights`` the directional lights (way
    travelled, intensity), ``ambient``, ``background`` (RGB bytes) and the linear colours
    ``clay``, ``faint``, ``wire``, ``ghost`` (RGBA), ``bone``, ``joint``, ``floor_lit`` and
    ``floor_unlit`` (each two tones; the unlit ones reach the image as they are).
    """
    view = _build_view(scene, camera, size, motion)
    pos, _nrm, col, _faces = _floor_geometry(view)
    tone_b = np.all(np.abs(col[::4] - _FLOOR_B) < 1e-9, axis=1)
    return {
        "poses": view.poses.copy(), "yfov": view.yfov, "aspect": view.aspect,
        "near": view.znear, "far": view.zfar, "scale": view.scale,
        "floor": {"y": view.floor_y, "xs": np.unique(pos[:, 0]), "zs": np.unique(pos[:, 2]),
                  "parity": tone_b},
        "lights": _lights(view.poses[0]), "ambient": _AMBIENT, "background": BACKGROUND,
        "clay": _CLAY[:3], "faint": _FAINT_FILL[:3], "wire": _WIRE[:3], "ghost": _GHOST,
        "bone": _BONE, "joint": _JOINT, "floor_lit": (_FLOOR_A, _FLOOR_B),
        "floor_unlit": (_FLOOR_A_UNLIT, _FLOOR_B_UNLIT),
    }


def project(points: np.ndarray, pose: np.ndarray, yfov: float, size: tuple[int, int]) -> np.ndarray:
    """Project world points to pixel coordinates of an image rendered with that camera.

    Parameters
    ----------
    points : numpy.ndarray
        ``(N, 3)`` world positions.
    pose : numpy.ndarray
        ``(4, 4)`` camera-to-world matrix as returned by :func:`camera_for`.
    yfov : float
        Vertical field of view, radians.
    size : tuple of int
        ``(width, height)`` of the image.

    Returns
    -------
    numpy.ndarray
        ``(N, 2)`` float ``(x, y)``: ``x`` grows to the right from the left edge, ``y``
        grows downwards from the top edge, in pixels, so pixel ``[row, col]`` covers
        ``col <= x < col + 1`` and ``row <= y < row + 1``. Points behind the camera
        give NaN.
    """
    width, height = _check_size(size)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pose = np.asarray(pose, dtype=np.float64)
    rel = pts - pose[:3, 3]
    x, y, z = rel @ pose[:3, 0], rel @ pose[:3, 1], -(rel @ pose[:3, 2])
    tan_y = math.tan(yfov / 2)
    tan_x = tan_y * width / height
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc_x = np.where(z > 0, x / (z * tan_x), np.nan)
        ndc_y = np.where(z > 0, y / (z * tan_y), np.nan)
    return np.stack([(ndc_x + 1.0) * 0.5 * width, (1.0 - ndc_y) * 0.5 * height], axis=1)


# --------------------------------------------------------------------------------------
# Geometry helpers (pure numpy)
# --------------------------------------------------------------------------------------


def _crisp_colour_mesh(
    faces: np.ndarray, colors: np.ndarray, jump: float = 0.5
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Keep hard colour boundaries hard: split triangles whose corner colours jump.

    A triangle whose corners differ by more than ``jump`` in some channel (e.g. across the
    rigid cylinder's joint boundary) is divided around its centroid and edge midpoints into
    three corner regions, each flat in its corner's colour; other triangles keep smooth
    interpolation. Returns ``(sources (V2, 3) int, weights (V2, 3), faces (T2, 3),
    colours (V2, 3))``: new vertex ``i`` sits at ``sum_k weights[i, k] * p[sources[i, k]]``.
    """
    c = colors[faces]  # (T, 3 corners, 3 channels)
    split = (c.max(axis=1) - c.min(axis=1)).max(axis=1) > jump
    keep, cut = faces[~split], faces[split]
    v = colors.shape[0]
    src = [np.column_stack([np.arange(v)] * 3)]
    wts = [np.tile([1.0, 0.0, 0.0], (v, 1))]
    cols = [colors]
    out_faces = [keep]
    if cut.size:
        third, half = 1.0 / 3.0, 0.5
        base = v
        for k in range(3):  # the region of corner k: corner, next midpoint, centroid, prev mid
            a, b, cc = cut[:, k], cut[:, (k + 1) % 3], cut[:, (k + 2) % 3]
            n = cut.shape[0]
            corner = (np.column_stack([a, a, a]), np.tile([1.0, 0, 0], (n, 1)))
            mid_ab = (np.column_stack([a, b, b]), np.tile([half, half, 0], (n, 1)))
            cent = (np.column_stack([a, b, cc]), np.tile([third, third, third], (n, 1)))
            mid_ca = (np.column_stack([a, cc, cc]), np.tile([half, half, 0], (n, 1)))
            for s_, w_ in (corner, mid_ab, cent, mid_ca):
                src.append(s_)
                wts.append(w_)
                cols.append(colors[a])
            i0, i1, i2, i3 = (base + q * n + np.arange(n) for q in range(4))
            out_faces += [np.column_stack([i0, i1, i2]), np.column_stack([i0, i2, i3])]
            base += 4 * n
    return (np.concatenate(src), np.concatenate(wts), np.concatenate(out_faces),
            np.concatenate(cols))


def _unit_sphere(n_lat: int = 8, n_lon: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere of radius 1: vertices (also its normals) and triangles."""
    global _SPHERE_TEMPLATE
    if _SPHERE_TEMPLATE is None:
        theta = np.linspace(0.0, np.pi, n_lat + 1)[1:-1]
        phi = np.linspace(0.0, 2 * np.pi, n_lon, endpoint=False)
        ring = np.stack(
            [
                np.outer(np.sin(theta), np.cos(phi)),
                np.repeat(np.cos(theta)[:, None], n_lon, axis=1),
                np.outer(np.sin(theta), np.sin(phi)),
            ],
            axis=-1,
        ).reshape(-1, 3)
        verts = np.concatenate([[[0.0, 1.0, 0.0]], ring, [[0.0, -1.0, 0.0]]])
        tris = []
        bottom = len(verts) - 1
        for j in range(n_lon):
            jn = (j + 1) % n_lon
            tris.append((0, 1 + jn, 1 + j))
            last = 1 + (n_lat - 2) * n_lon
            tris.append((bottom, last + j, last + jn))
        for i in range(n_lat - 2):
            for j in range(n_lon):
                jn = (j + 1) % n_lon
                a, b = 1 + i * n_lon + j, 1 + i * n_lon + jn
                c, e = a + n_lon, b + n_lon
                tris.extend([(a, b, e), (a, e, c)])
        _SPHERE_TEMPLATE = (verts, np.asarray(tris, dtype=np.int64))
    return _SPHERE_TEMPLATE


def _skeleton_geometry(
    joints: np.ndarray, parents: np.ndarray, scale: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Joint spheres and octahedral bones for one frame: positions, normals, colours, faces."""
    joint_r = 0.022 * scale
    s_verts, s_faces = _unit_sphere()
    n_j = len(joints)
    pos = [(joints[:, None, :] + joint_r * s_verts[None]).reshape(-1, 3)]
    nrm = [np.tile(s_verts, (n_j, 1))]
    faces = [(s_faces[None] + (np.arange(n_j) * len(s_verts))[:, None, None]).reshape(-1, 3)]
    col = [np.tile(_JOINT, (n_j * len(s_verts), 1))]

    child = np.flatnonzero(parents >= 0)
    if child.size:
        head, tail = joints[parents[child]], joints[child]
        vec = tail - head
        length = np.linalg.norm(vec, axis=1)
        # A joint on top of its parent (e.g. a rig's root joint at its armature's origin)
        # has no bone to draw, only its sphere.
        keep = length > 1e-6 * scale
        head, tail, vec, length = head[keep], tail[keep], vec[keep], length[keep]
    if child.size and len(head):
        axis = vec / length[:, None]
        helper = np.where(np.abs(axis[:, 1:2]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
        e1 = np.cross(axis, helper)
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(axis, e1)
        width = np.minimum(0.12 * length, 0.8 * joint_r)[:, None]
        waist = head + 0.2 * vec
        ring = np.stack(
            [waist + width * e1, waist + width * e2, waist - width * e1, waist - width * e2], axis=1
        )  # (B, 4, 3)
        tris = []
        for k in range(4):
            kn = (k + 1) % 4
            tris.append(np.stack([head, ring[:, kn], ring[:, k]], axis=1))
            tris.append(np.stack([tail, ring[:, k], ring[:, kn]], axis=1))
        tri = np.stack(tris, axis=1).reshape(-1, 3, 3)  # (B*8, 3, 3)
        fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-30)
        base = sum(len(p) for p in pos)
        pos.append(tri.reshape(-1, 3))
        nrm.append(np.repeat(fn, 3, axis=0))
        col.append(np.tile(_BONE, (len(tri) * 3, 1)))
        faces.append(base + np.arange(len(tri) * 3).reshape(-1, 3))
    return (np.concatenate(pos), np.concatenate(nrm), np.concatenate(col), np.concatenate(faces))


def _nice_step(x: float) -> float:
    """Largest 1-2-5 number not above ``x``."""
    exp = 10.0 ** math.floor(math.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * exp <= x:
            return m * exp
    return exp


def _floor_geometry(
    view: _View, unlit: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A checkered floor rectangle under the rig: positions, normals, colours, faces.

    ``unlit`` picks colours for the flat shader, which skips the lit shader's gamma.
    """
    x0, x1, z0, z1 = view.floor_rect
    cell = _nice_step(view.scale / 8.0)
    while (x1 - x0) * (z1 - z0) > MAX_FLOOR_CELLS * cell * cell:  # a long path's floor
        cell *= 2.0

    def breaks(lo: float, hi: float) -> np.ndarray:
        inner = np.arange(math.floor(lo / cell) + 1, math.ceil(hi / cell)) * cell
        return np.concatenate([[lo], inner[(inner > lo) & (inner < hi)], [hi]])

    xs, zs = breaks(x0, x1), breaks(z0, z1)
    gx0, gz0 = np.meshgrid(xs[:-1], zs[:-1], indexing="ij")
    gx1, gz1 = np.meshgrid(xs[1:], zs[1:], indexing="ij")
    gx0, gz0, gx1, gz1 = gx0.ravel(), gz0.ravel(), gx1.ravel(), gz1.ravel()
    parity = (np.floor((gx0 + gx1) / (2 * cell)) + np.floor((gz0 + gz1) / (2 * cell))) % 2
    y = np.full_like(gx0, view.floor_y)
    quad = np.stack(
        [
            np.stack([gx0, y, gz0], -1),
            np.stack([gx0, y, gz1], -1),
            np.stack([gx1, y, gz1], -1),
            np.stack([gx1, y, gz0], -1),
        ],
        axis=1,
    )
    n_q = len(quad)
    pos = quad.reshape(-1, 3)
    nrm = np.tile([0.0, 1.0, 0.0], (len(pos), 1))
    tone_a, tone_b = (_FLOOR_A_UNLIT, _FLOOR_B_UNLIT) if unlit else (_FLOOR_A, _FLOOR_B)
    col = np.repeat(np.where(parity[:, None] > 0, tone_b, tone_a), 4, axis=0)
    base = (np.arange(n_q) * 4)[:, None]
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]])
    return pos, nrm, col, faces


# --------------------------------------------------------------------------------------
# pyrender plumbing
# --------------------------------------------------------------------------------------


def import_pyrender():
    """Import pyrender for headless use, defaulting PyOpenGL to the OSMesa platform."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    wanted = os.environ["PYOPENGL_PLATFORM"].lower()
    bound = sys.modules.get("OpenGL.platform")
    if bound is not None and getattr(bound, "PLATFORM", None) is not None:
        name = type(bound.PLATFORM).__name__.lower()
        if not name.startswith(wanted):
            raise RendererUnavailable(
                f"PyOpenGL was imported with the {type(bound.PLATFORM).__name__} before "
                f"PYOPENGL_PLATFORM={wanted} took effect; render in a fresh process"
            )
    try:
        pyrender = offscreen.load()
    except Exception as exc:  # missing libOSMesa shows up as AttributeError or ImportError
        raise RendererUnavailable(
            f"cannot load pyrender with PYOPENGL_PLATFORM={wanted}: {exc!r}. Headless "
            "rendering needs libOSMesa (Debian: apt-get install libosmesa6) and "
            "PyOpenGL >= 3.1.4"
        ) from exc
    return pyrender


def _material(pyrender, rgba, *, double_sided=True, wireframe=False, blend=False):
    return pyrender.MetallicRoughnessMaterial(
        baseColorFactor=list(rgba),
        metallicFactor=0.0,
        roughnessFactor=0.75,
        alphaMode="BLEND" if blend else "OPAQUE",
        doubleSided=double_sided,
        wireframe=wireframe,
    )


def _look_material(pyrender, look: SurfaceLook):
    texture = None
    if look.texture is not None:
        sampler = pyrender.Sampler(wrapS=int(look.wrap[0]), wrapT=int(look.wrap[1]))
        texture = pyrender.Texture(source=look.texture, source_channels="RGBA",
                                   sampler=sampler)
    # Metals need an environment to reflect, which a preview has not: show them as dielectric.
    return pyrender.MetallicRoughnessMaterial(
        baseColorFactor=list(look.base_color),
        baseColorTexture=texture,
        metallicFactor=0.0,
        roughnessFactor=0.75,
        alphaMode=look.alpha_mode,
        alphaCutoff=float(look.alpha_cutoff),
        doubleSided=bool(look.double_sided),
    )


def _look_parts(pyrender, scene: PreviewScene, pos: np.ndarray, nrm: np.ndarray,
                faces32: np.ndarray, cache: dict[int, Any]) -> list[dict[str, Any]]:
    """One part per look, its material (and texture upload), faces and attributes made once
    per clip."""
    parts = []
    assert scene.looks is not None
    for k, look in enumerate(scene.looks):
        if look.stop <= look.start:
            continue
        if k not in cache:
            extra: dict[str, Any] = {"material": _look_material(pyrender, look),
                                     "indices": faces32[look.start:look.stop]}
            if look.texture is not None and scene.uvs is not None:
                # pyrender uploads images bottom row first (OpenGL's t up): glTF's v runs down.
                extra["texcoord_0"] = np.column_stack([scene.uvs[:, 0], 1.0 - scene.uvs[:, 1]])
            if look.vertex_colors and scene.vertex_colors is not None:
                extra["color_0"] = scene.vertex_colors
            cache[k] = extra
        parts.append(dict(positions=pos, normals=nrm, **cache[k]))
    return parts


def _light_pose(direction: np.ndarray) -> np.ndarray:
    """Pose whose local -Z points along ``direction`` (the way the light travels)."""
    z = -direction / np.linalg.norm(direction)
    x = np.cross([0.0, 1.0, 0.0], z)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x, np.cross(z, x), z
    return pose


def _supersampling(width: int, height: int) -> int:
    return 2 if max(width, height) <= 2048 else 1


def _downsample(image: np.ndarray, factor: int) -> np.ndarray:
    """Box-filter an ``(H*f, W*f, >=3)`` image down by ``factor`` (rounding half up)."""
    rgb = image[..., :3]
    if factor == 1:
        return np.ascontiguousarray(rgb)
    h, w = rgb.shape[0] // factor, rgb.shape[1] // factor
    acc = np.zeros((h, w, 3), dtype=np.uint32)
    for dy in range(factor):
        for dx in range(factor):
            acc += rgb[dy : h * factor : factor, dx : w * factor : factor]
    n = factor * factor
    return ((acc + n // 2) // n).astype(np.uint8)


def _share_programs(renderer) -> None:
    """Make pyrender reuse compiled shader programs across frames.

    pyrender 0.1.45 keys its program cache on ``OpenGL.contextdata.getContext()``,
    which on OSMesa is a fresh ctypes pointer object on every call that compares
    unequal to the last one, so every frame recompiles (and leaks) its programs.
    One renderer owns one context, so the context can be dropped from the key.
    """
    cache = getattr(getattr(renderer, "_renderer", None), "_program_cache", None)
    original = getattr(cache, "get_program", None)
    if original is None or getattr(original, "shared", False):
        return
    memo: dict = {}

    def get_program(vertex_shader, fragment_shader, geometry_shader=None, defines=None):
        key = (
            vertex_shader,
            fragment_shader,
            geometry_shader,
            tuple(sorted((defines or {}).items())),
        )
        if key not in memo:
            memo[key] = original(
                vertex_shader, fragment_shader, geometry_shader=geometry_shader, defines=defines
            )
        return memo[key]

    get_program.shared = True  # type: ignore[attr-defined]
    cache.get_program = get_program


_FONT_CACHE: dict[int, object] = {}


def _font(px: int):
    from PIL import ImageFont

    if px not in _FONT_CACHE:
        try:
            _FONT_CACHE[px] = ImageFont.load_default(size=px)
        except (TypeError, AttributeError, OSError):  # Pillow < 10.1 or without FreeType
            _FONT_CACHE[px] = ImageFont.load_default()
    return _FONT_CACHE[px]


def _stamp(image: np.ndarray, text: str) -> np.ndarray:
    """Draw ``text`` in the top-left margin of ``image`` (returns a new array)."""
    from PIL import Image, ImageDraw

    height, width = image.shape[:2]
    px = max(10, round(0.05 * height))
    pil = Image.fromarray(image)
    draw = ImageDraw.Draw(pil)
    x, y = round(0.025 * width), round(0.022 * height)
    draw.text(
        (x, y),
        text,
        font=_font(px),
        fill=_STAMP_INK,
        stroke_width=max(1, px // 10),
        stroke_fill=BACKGROUND,
    )
    return np.asarray(pil)


def _format_time(t: float) -> str:
    return f"t = {t:.2f} s"


def render_frames(
    scene: PreviewScene,
    mode: str = "shaded",
    size: tuple[int, int] = (640, 480),
    camera: str = "three-quarter",
    frame_indices: Sequence[int] | None = None,
    progress: Callable[[int, int], None] | None = None,
    stamp: bool = True,
    camera_motion: str = "fixed",
) -> list[np.ndarray]:
    """Render frames of a posed mesh sequence with one camera for the whole clip.

    Parameters
    ----------
    scene : PreviewScene
        Mesh, per-frame positions and optional colours / skeleton.
    mode : str
        ``'shaded'``: lit solid mesh with smooth per-frame normals.
        ``'wireframe'``: triangle edges over a faint fill.
        ``'weights'``: the per-vertex ``scene.colors``, unlit (flat), so pure
        colours stay pure.
        ``'skeleton'``: bones (octahedra from parent to joint) and joints (spheres),
        posed per frame, seen through a translucent mesh.
    size : tuple of int
        ``(width, height)`` of each image, pixels (each at least 16).
    camera : str
        ``'front'`` (looking down -Z), ``'side'`` (looking along -X), ``'top'`` (looking
        down -Y, -Z up in the image) or ``'three-quarter'`` (from front-right, above).
        The camera frames the union of the bounds over *all* frames of ``scene`` with
        a ~10 % margin, whatever ``frame_indices`` selects (see :func:`camera_for`).
    frame_indices : sequence of int, optional
        Which frames to render, in order; all frames by default.
    progress : callable, optional
        Called as ``progress(done, total)`` after each rendered frame.
    stamp : bool
        Draw the frame time (``"t = 1.25 s"``) in the top-left corner.
    camera_motion : str
        ``'fixed'`` (one camera for the clip) or ``'follow'`` (the camera moves with the
        character, framing its own extent over all frames; see :func:`camera_path`).

    Returns
    -------
    list of numpy.ndarray
        One ``(height, width, 3)`` ``uint8`` image per selected frame.

    Raises
    ------
    ValueError
        Unknown ``mode`` or ``camera``, bad ``size`` or frame index, or a mode whose
        data the scene lacks (``colors`` for ``'weights'``, ``joints`` for ``'skeleton'``).
    RendererUnavailable
        pyrender / OSMesa cannot be loaded.

    Notes
    -----
    Over 60 lines for this documentation; the code is the clip's set-up: the static scene
    (:func:`_static_scene`), what one frame draws (:class:`_Frames`) and the loop over the
    frames (:func:`_render_each`).
    """
    return list(iter_frames(scene, mode, size, camera, frame_indices, progress, stamp,
                            camera_motion))


class FrameStream:
    """The images of :func:`iter_frames`: ``len()`` of them, rendered one at a time as they are
    iterated (once), so a writer encodes each frame while the next is rendered and no list of
    frames is held. ``close()`` (or the end of the iteration) frees the OpenGL context."""

    def __init__(self, count: int, frames: Iterator[np.ndarray]) -> None:
        self.count, self._frames = count, frames

    def __len__(self) -> int:
        return self.count

    def __iter__(self) -> Iterator[np.ndarray]:
        return self._frames

    def close(self) -> None:
        close = getattr(self._frames, "close", None)
        if close is not None:
            close()


def iter_frames(scene: PreviewScene, mode: str = "shaded", size: tuple[int, int] = (640, 480),
                camera: str = "three-quarter", frame_indices: Sequence[int] | None = None,
                progress: Callable[[int, int], None] | None = None, stamp: bool = True,
                camera_motion: str = "fixed", worker: Any = None) -> FrameStream:
    """:func:`render_frames`' images as a :class:`FrameStream`, rendered as they are asked for
    (by ``worker``, a :class:`skin2gltf.render_process.Worker`, when given).

    The arguments are checked (and the camera fitted) now, raising what :func:`render_frames`
    raises; the OpenGL context is made at the first frame (:class:`RendererUnavailable` then)
    and lives until the last. One context renders every frame: the scene (camera, lights,
    floor, materials, shader programs) is made once, and each frame moves the camera and writes
    the posed vertex positions and normals into the buffers of the meshes already there.
    """
    _check_mode(scene, mode)
    view = _build_view(scene, camera, size, camera_motion)
    width, height = _check_size(size)
    indices = _frame_list(scene, frame_indices)
    if worker is not None and indices:
        return FrameStream(len(indices), worker.frames(scene, mode, view, (width, height),
                                                       indices, progress, stamp))
    return FrameStream(len(indices), render_stream(scene, mode, view, (width, height), indices,
                                                   progress, stamp))


def render_stream(scene: PreviewScene, mode: str, view: _View, size: tuple[int, int],
                  indices: list[int], progress: Callable[[int, int], None] | None,
                  stamp: bool, renderer: Any = None,
                  normals: Sequence[np.ndarray] | None = None) -> Iterator[np.ndarray]:
    """The frames ``indices`` of ``scene`` seen through ``view`` (:func:`_build_view`), one
    image at a time, in one offscreen context: ``renderer``'s (from :func:`warm_renderer`
    for this ``size``), or one made now; freed at the end. ``normals``: each frame's
    :func:`frame_normals`, if computed already."""
    if not indices:
        if renderer is not None:
            offscreen.close(renderer)
        return
    pyrender = import_pyrender()
    ss = _supersampling(*size)
    pscene, cam_node = _static_scene(pyrender, view, mode)
    frames = _Frames(pyrender, scene, mode, view, normals)
    if renderer is None:
        renderer = _offscreen_renderer(pyrender, size)
    try:
        yield from _render_each(renderer, pscene, cam_node, frames, indices, ss, stamp,
                                progress)
    finally:
        offscreen.close(renderer)


def _offscreen_renderer(pyrender, size: tuple[int, int]) -> Any:
    ss = _supersampling(*size)
    try:
        return pyrender.OffscreenRenderer(size[0] * ss, size[1] * ss)
    except Exception as exc:
        raise RendererUnavailable(f"cannot create an offscreen OpenGL context: {exc!r}") from exc


def warm_renderer(size: tuple[int, int], mode: str = "shaded", pyrender: Any = None,
                  draw: bool = True) -> Any:
    """An offscreen renderer for frames of ``size`` that has drawn, once, a small scene of
    ``mode`` (a triangle over the floor, its skeleton, the time stamp): its shader programs,
    and llvmpipe's code for them, are compiled, and the stamp's font is loaded (not with
    ``draw`` False: the context alone). Give it to :func:`render_stream` for the same
    ``size`` (and, to gain most, ``mode``). ``pyrender``: what :func:`import_pyrender` gave,
    if it was called already."""
    pyrender = pyrender or import_pyrender()
    renderer = _offscreen_renderer(pyrender, size)
    if not draw:
        return renderer
    try:
        tiny = PreviewScene(faces=[[0, 1, 2]], positions=[[[0, 0, 0], [1, 0, 0], [0, 1, 0]]],
                            times=[0.0], colors=[[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                            joints=[[[0, 0, 0], [0, 1, 0]]], parents=[-1, 0])
        view = _build_view(tiny, "three-quarter", size)
        pscene, cam_node = _static_scene(pyrender, view, mode)
        frames = _Frames(pyrender, tiny, mode, view)
        for _ in _render_each(renderer, pscene, cam_node, frames, [0], _supersampling(*size),
                              True, None):
            pass
    except BaseException:
        offscreen.close(renderer)
        raise
    return renderer


def _check_mode(scene: PreviewScene, mode: str) -> None:
    """Refuse an unknown ``mode`` or one whose data ``scene`` lacks."""
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; expected one of {', '.join(MODES)}")
    if mode == "weights" and scene.colors is None:
        raise ValueError("mode 'weights' needs scene.colors")
    if mode == "skeleton" and scene.joints is None:
        raise ValueError("mode 'skeleton' needs scene.joints and scene.parents")


def _frame_list(scene: PreviewScene, frame_indices: Sequence[int] | None) -> list[int]:
    """The frames to render, in order: ``frame_indices`` checked, or all of them."""
    if frame_indices is None:
        return list(range(scene.n_frames))
    indices = [int(i) for i in frame_indices]
    bad = [i for i in indices if not 0 <= i < scene.n_frames]
    if bad:
        raise ValueError(f"frame index {bad[0]} outside 0..{scene.n_frames - 1}")
    return indices


def _lights(pose: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """The two directional lights of a clip, fixed to its first camera ``pose``: the way each
    light travels, and its intensity."""
    right, up, fwd = pose[:3, 0], pose[:3, 1], -pose[:3, 2]
    return [(fwd - 0.9 * up - 0.5 * right, 3.2), (fwd + 0.3 * up + 0.9 * right, 1.1)]


def _static_scene(pyrender, view: _View, mode: str) -> tuple[Any, Any]:
    """The pyrender scene of what stays over the clip: the camera (at the first frame's pose),
    two directional lights fixed to it and the floor. Returns the scene and the camera node."""
    bg = [c / 255.0 for c in BACKGROUND] + [1.0]
    pscene = pyrender.Scene(bg_color=bg, ambient_light=list(_AMBIENT))
    cam_node = add_at(
        pscene,
        pyrender.PerspectiveCamera(
            yfov=view.yfov, aspectRatio=view.aspect, znear=view.znear, zfar=view.zfar
        ),
        view.poses[0],
    )
    for direction, intensity in _lights(view.poses[0]):
        add_at(pscene, pyrender.DirectionalLight(intensity=intensity), _light_pose(direction))
    f_pos, f_nrm, f_col, f_faces = _floor_geometry(view, unlit=mode == "weights")
    floor = pyrender.Primitive(
        positions=f_pos,
        normals=f_nrm,
        color_0=f_col,
        indices=f_faces.astype(np.uint32),
        material=_material(pyrender, (1.0, 1.0, 1.0, 1.0)),
    )
    add_at(pscene, pyrender.Mesh([floor]), np.eye(4))
    return pscene, cam_node


def frame_normals(positions: np.ndarray, faces: np.ndarray, mode: str
                  ) -> list[np.ndarray] | None:
    """The vertex normals ``mode`` draws each frame of ``positions`` (F, V, 3) with, for
    :func:`render_stream`'s ``normals``: what it computes frame by frame (None for a mode
    that draws none)."""
    if mode == "weights" or not len(faces):
        return None
    return [vertex_normals(p, faces) for p in positions]


class _Frames:
    """What one frame of a clip draws in a render mode: the mesh posed at that frame (and the
    skeleton in ``skeleton`` mode), with the materials and index arrays made once per clip."""

    def __init__(self, pyrender, scene: PreviewScene, mode: str, view: _View,
                 normals: Sequence[np.ndarray] | None = None) -> None:
        self.pyrender, self.scene, self.mode, self.view = pyrender, scene, mode, view
        self.normals = normals  # each frame's vertex_normals, if computed already
        self.faces32 = scene.faces.astype(np.uint32)
        if mode == "weights":
            src, w, faces, colours = _crisp_colour_mesh(scene.faces, scene.colors)
            self.crisp = (src, w, faces.astype(np.uint32), colours)
        self.mats = _mode_materials(pyrender, mode)
        self.look_cache: dict[int, Any] = {}

    def parts(self, fi: int) -> list[dict[str, Any]]:
        """What frame ``fi`` draws, in drawing order: one ``pyrender.Primitive``'s keyword
        arguments per mesh (arrays that stay over the clip are the same objects each frame)."""
        parts = self._mesh_parts(fi)
        if self.mode == "skeleton":
            s_pos, s_nrm, s_col, s_faces = _skeleton_geometry(
                self.scene.joints[fi], self.scene.parents, self.view.scale
            )
            parts.append(dict(positions=s_pos, normals=s_nrm, color_0=s_col,
                              indices=s_faces.astype(np.uint32), material=self.mats[1]))
        return parts

    def _mesh_parts(self, fi: int) -> list[dict[str, Any]]:
        scene, mode, mats, faces32 = self.scene, self.mode, self.mats, self.faces32
        pos = scene.positions[fi]
        if not len(faces32):
            return []  # nothing to draw but the skeleton (if any) and the floor
        if mode == "weights":
            src, w, crisp_faces32, colours = self.crisp
            crisp_pos = np.einsum("vk,vkc->vc", w, pos[src])
            return [dict(positions=crisp_pos, color_0=colours, indices=crisp_faces32,
                         material=mats[0])]
        nrm = (vertex_normals(pos, scene.faces) if self.normals is None
               else self.normals[fi])
        if mode == "shaded" and scene.looks:
            return _look_parts(self.pyrender, scene, pos, nrm, faces32, self.look_cache)
        parts = [dict(positions=pos, normals=nrm, indices=faces32, material=mats[0])]
        if mode == "wireframe":
            # Pull the edges a hair towards the eye so they win the depth test.
            eye = self.view.poses[fi, :3, 3]
            near = eye + (pos - eye) * (1.0 - 2e-3)
            parts.append(dict(positions=near, normals=nrm, indices=faces32, material=mats[1]))
        return parts


def _mode_materials(pyrender, mode: str) -> list:
    """The materials of a render mode: the mesh's, then the wireframe's or the bones'."""
    if mode == "shaded":  # single-sided, as glTF's default material is (viewers cull)
        return [_material(pyrender, _CLAY, double_sided=False)]
    if mode == "wireframe":
        return [_material(pyrender, _FAINT_FILL), _material(pyrender, _WIRE, wireframe=True)]
    if mode == "weights":
        return [_material(pyrender, (1.0, 1.0, 1.0, 1.0))]
    return [
        _material(pyrender, _GHOST, double_sided=False, blend=True),
        _material(pyrender, (1.0, 1.0, 1.0, 1.0), double_sided=False),
    ]


def _render_each(renderer, pscene, cam_node, frames: _Frames, indices: list[int], ss: int,
                 stamp: bool, progress: Callable[[int, int], None] | None
                 ) -> Iterator[np.ndarray]:
    """Render ``indices`` one after the other: each frame's vertices replace the last one's
    (:class:`_Shown`) and the camera moves to the frame's pose; images downsampled by ``ss``
    and stamped."""
    pyrender, scene = frames.pyrender, frames.scene
    flags = pyrender.RenderFlags.FLAT if frames.mode == "weights" else pyrender.RenderFlags.NONE
    _share_programs(renderer)
    if frames.mode == "wireframe" and ss > 1:
        try:  # the context is current right after creation; the state persists
            from OpenGL import GL

            GL.glLineWidth(float(ss))
        except Exception:  # thin lines are an acceptable fallback
            pass
    shown = _Shown(pyrender, pscene)
    size = (int(renderer.viewport_width), int(renderer.viewport_height))
    last: tuple[np.ndarray, _Box | None] | None = None  # the camera and box of the last frame
    image = None
    for done, fi in enumerate(indices, start=1):
        offscreen.make_current(renderer)
        pose = frames.view.poses[fi]
        pscene.set_pose(cam_node, pose)
        parts = frames.parts(fi)
        shown.show(parts)
        box = _moving_box(parts, pose, frames.view, size)
        region = _redrawn(last, pose, box)
        raw = offscreen.render_color(renderer, pscene, flags, None if region is None else (
            region[0], region[1], region[2] - region[0], region[3] - region[1]))
        image = _downsampled(raw, ss, image, region)
        last = (pose, box)
        shown_image = image
        if stamp:
            text = _format_time(float(scene.times[fi]))
            shown_image = _stamp(image, f"{text}   {scene.label}" if scene.label else text)
        if progress is not None:
            progress(done, len(indices))
        yield shown_image


#: A window rectangle ``(x0, y0, x1, y1)``, pixels from the bottom left, ``x1``, ``y1`` past it.
_Box = tuple[int, int, int, int]
#: Pixels (of the rendered, supersampled frame) added on each side of the box of what moves
#: (:func:`_moving_box`): the rounding between this projection and OpenGL's float32 one, and
#: wireframe lines drawn ``ss`` pixels wide.
_BOX_MARGIN = 4


def _moving_box(parts: list[dict[str, Any]], pose: np.ndarray, view: _View,
                size: tuple[int, int]) -> _Box | None:
    """The rectangle of an image of ``size`` that holds every pixel the meshes ``parts`` (the
    moving ones: the floor stays) can cover seen from camera ``pose``, :data:`_BOX_MARGIN`
    wider, clamped to the image; None when a vertex is not beyond the near plane (then its
    projection bounds nothing)."""
    width, height = size
    points = [p["positions"] for p in parts if len(p["positions"])]
    if not points:
        return (0, 0, 0, 0)
    rel = np.concatenate(points) - pose[:3, 3]
    depth = -(rel @ pose[:3, 2])
    if not depth.min() > view.znear:
        return None
    tan_y = math.tan(view.yfov / 2)
    x = (rel @ pose[:3, 0]) / (depth * (tan_y * view.aspect))
    y = (rel @ pose[:3, 1]) / (depth * tan_y)
    x0, x1 = ((float(x.min()) + 1.0) * 0.5 * width, (float(x.max()) + 1.0) * 0.5 * width)
    y0, y1 = ((float(y.min()) + 1.0) * 0.5 * height, (float(y.max()) + 1.0) * 0.5 * height)
    m = _BOX_MARGIN
    return (min(width, max(0, math.floor(x0) - m)), min(height, max(0, math.floor(y0) - m)),
            max(0, min(width, math.ceil(x1) + m)), max(0, min(height, math.ceil(y1) + m)))


def _redrawn(last: tuple[np.ndarray, _Box | None] | None, pose: np.ndarray,
             box: _Box | None) -> _Box | None:
    """What a frame must draw again over the last one (``last``: its camera and moving box,
    None before the first): the union of both boxes of what moves, or None for the whole
    frame (the first one, a camera that moved, a box that bounds nothing). Outside that union
    nothing moving was or is seen, so the last frame's pixels there are this one's."""
    if last is None or box is None or last[1] is None or not np.array_equal(last[0], pose):
        return None
    boxes = [b for b in (last[1], box) if b[2] > b[0] and b[3] > b[1]]
    if not boxes:
        return (0, 0, 0, 0)
    return (min(b[0] for b in boxes), min(b[1] for b in boxes),
            max(b[2] for b in boxes), max(b[3] for b in boxes))


def _downsampled(raw: np.ndarray, ss: int, last: np.ndarray | None,
                 region: _Box | None) -> np.ndarray:
    """``raw`` box-filtered down by ``ss`` (:func:`_downsample`); with the ``last`` frame's
    result and the ``region`` redrawn since (window pixels of ``raw``), only the output pixels
    that region touches are filtered again (the others are the last frame's)."""
    if last is None or region is None:
        return _downsample(raw, ss)
    out = last.copy()
    height = raw.shape[0]
    r0, r1 = (height - region[3]) // ss, -(-(height - region[1]) // ss)
    c0, c1 = region[0] // ss, -(-region[2] // ss)
    if r1 > r0 and c1 > c0:
        out[r0:r1, c0:c1] = _downsample(raw[r0 * ss:r1 * ss, c0 * ss:c1 * ss], ss)
    return out


class _Shown:
    """The meshes of the frame on screen, one node each. Made at the first frame, then changed
    in place: while a part keeps its vertex count, triangles, material and other attributes,
    only its positions and normals are written into its vertex buffer
    (:func:`~skin2gltf.offscreen.set_vertices`); parts that change more (a skeleton whose
    bones come and go) are all made anew."""

    #: The arrays of a part that change from frame to frame.
    MOVING = ("positions", "normals")

    def __init__(self, pyrender, pscene) -> None:
        self.pyrender, self.pscene = pyrender, pscene
        self.nodes: list[Any] = []
        self.parts: list[dict[str, Any]] = []

    def show(self, parts: list[dict[str, Any]]) -> None:
        """Put ``parts`` (keyword arguments of ``pyrender.Primitive``) on screen."""
        if self._same_but_moved(parts):
            for node, part in zip(self.nodes, parts, strict=True):
                (primitive,) = node.mesh.primitives
                offscreen.set_vertices(primitive, part["positions"], part.get("normals"))
            self.parts = parts
            return
        for node in self.nodes:
            self.pscene.remove_node(node)
        self.nodes = [add_at(self.pscene, self.pyrender.Mesh([self.pyrender.Primitive(**p)]),
                             np.eye(4)) for p in parts]
        self.parts = parts

    def _same_but_moved(self, parts: list[dict[str, Any]]) -> bool:
        if len(parts) != len(self.parts) or not parts:
            return False
        for new, old in zip(parts, self.parts, strict=True):
            if new.keys() != old.keys() or new["positions"].shape != old["positions"].shape:
                return False
            for key, value in new.items():
                if key not in self.MOVING and not (value is old[key] or (
                        isinstance(value, np.ndarray) and np.array_equal(value, old[key]))):
                    return False
        return True


def contact_sheet(images: list[np.ndarray], cols: int, rows: int) -> np.ndarray:
    """Tile equally sized images left-to-right, top-to-bottom.

    Parameters
    ----------
    images : list of numpy.ndarray
        At most ``cols * rows`` images, all of one ``(H, W, 3)`` shape and ``uint8``.
    cols, rows : int
        Grid size (each at least 1). Cells without an image are filled with
        :data:`BACKGROUND`.

    Returns
    -------
    numpy.ndarray
        ``(rows * H, cols * W, 3)`` ``uint8``.

    Raises
    ------
    ValueError
        No images, too many images, mismatched shapes or a bad grid.
    """
    cols, rows = int(cols), int(rows)
    if cols < 1 or rows < 1:
        raise ValueError(f"cols and rows must be >= 1, got {cols} x {rows}")
    if not images:
        raise ValueError("contact_sheet needs at least one image")
    if len(images) > cols * rows:
        raise ValueError(f"{len(images)} images do not fit in {cols} x {rows} cells")
    first = np.asarray(images[0])
    if first.ndim != 3 or first.shape[2] != 3:
        raise ValueError(f"images must be (H, W, 3), got {first.shape}")
    h, w = first.shape[:2]
    sheet = np.empty((rows * h, cols * w, 3), dtype=np.uint8)
    sheet[...] = BACKGROUND
    for k, img in enumerate(images):
        img = np.asarray(img)
        if img.shape != first.shape:
            raise ValueError(f"image {k} has shape {img.shape}, expected {first.shape}")
        r, c = divmod(k, cols)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = img
    return sheet
