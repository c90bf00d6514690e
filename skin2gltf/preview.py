"""From a rig to preview pictures: posed arrays for the renderer at the times the time rule
(:func:`skin2gltf.playback.preview_times`) gives.

This module joins the rig model to :mod:`skin2gltf.render` (which knows only arrays) and
:mod:`skin2gltf.io.images` (which knows image files).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from .deformers import Deformer
from .errors import Skin2GltfError
from .evaluate import as_deformer, evaluate
from .limits import (
    DEFAULT,
    Budget,
    LimitError,
    Limits,
    check_output_pixels,
    check_posed_bytes,
)
from .playback import FRAMING_SAMPLES, MOVIE, SHEET, STILL, is_seamless, preview_times
from .rig import Animation, Mesh, Rig, find_joint
from .skinning import flat_view, weight_colors
from .workers import blas_on_one_thread

MAX_CELLS = 400  # cells of one contact sheet
# The heat ramp of ``--mode weights --joint``, as Blender's weight paint: weight -> RGB,
# linear between these stops.
HEAT_STOPS = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
HEAT_COLOURS = np.array([[0.0, 0.0, 1.0],   # 0: blue
                         [0.0, 1.0, 1.0],   # 0.25: cyan
                         [0.0, 1.0, 0.0],   # 0.5: green
                         [1.0, 1.0, 0.0],   # 0.75: yellow
                         [1.0, 0.0, 0.0]])  # 1: red


def heat_colors(weight: np.ndarray) -> np.ndarray:
    """RGB (V, 3) in [0, 1] of weights (V,): the ramp :data:`HEAT_STOPS` -> :data:`HEAT_COLOURS`.

    Blue at 0, cyan at 0.25, green at 0.5, yellow at 0.75, red at 1, linear in between;
    weights outside [0, 1] are clamped.
    """
    w = np.clip(np.asarray(weight, dtype=np.float64), 0.0, 1.0)
    return np.column_stack([np.interp(w, HEAT_STOPS, HEAT_COLOURS[:, c]) for c in range(3)])


def joint_index(rig: Rig, joint: str) -> int:
    """The joint named by ``joint`` (a joint's name, or its index, 0-based) as an index of the
    flat view's palette (:func:`skin2gltf.skinning.flat_view`): for a rig with one skin, the
    skin's own joint index."""
    names = [rig.skeleton.names[int(n)] for n in flat_view(rig).skins[0].joints]
    return find_joint(names, joint, "joint")


def joint_weight(joints: np.ndarray, weights: np.ndarray, joint: int) -> np.ndarray:
    """Each vertex's weight (V,) of skin joint ``joint`` (0 where it has no influence)."""
    return np.where(np.asarray(joints) == joint, np.asarray(weights, dtype=np.float64),
                    0.0).sum(axis=1)


def output_kind(path: Path, sheet: tuple[int, int] | None,
                size: tuple[int, int] = (640, 480)) -> str:
    """``still`` or ``sheet`` for .png, ``movie`` for .gif/.mp4; raises on other names."""
    ext = path.suffix.lower()
    if ext == ".png":
        if sheet and sheet[0] * sheet[1] > MAX_CELLS:
            raise Skin2GltfError(f"{sheet[0]}x{sheet[1]} is more than {MAX_CELLS} cells",
                                 option="sheet")
        return SHEET if sheet else STILL
    if ext in (".gif", ".mp4"):
        if sheet:
            raise Skin2GltfError(f"{path}: --sheet makes a .png contact sheet")
        if ext == ".mp4" and (size[0] % 2 or size[1] % 2):
            raise Skin2GltfError(f"{size[0]}x{size[1]}: an .mp4 (H.264, yuv420p) needs an even "
                                 "width and height", option="size")
        return MOVIE
    raise Skin2GltfError(f"{path}: output must end in .png, .gif or .mp4")


def skeleton_joints(rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    """The joints a skeleton preview draws and the bone tree between them.

    Returns ``(nodes, parents)``: ``nodes`` (J,) int64 the skeleton nodes that are a joint of
    any skin (in node order; every node for a rig without skins), ``parents`` (J,) int64 each
    one's nearest ancestor among them as an index into ``nodes``, -1 for none. Nodes that are
    no joint (a scene's ``Armature`` or up-axis node, the node that carries a mesh, a prop
    parented to a hand) are left out, so no bone runs to or from them.
    """
    sk = rig.skeleton
    n = len(sk)
    used = np.zeros(n, dtype=bool)
    for skin in rig.skins:
        used[skin.joints] = True
    if not used.any():
        used[:] = True
    nodes = np.flatnonzero(used)
    slot = np.full(n, -1, dtype=np.int64)
    slot[nodes] = np.arange(nodes.size)
    parents = np.full(nodes.size, -1, dtype=np.int64)
    for k, j in enumerate(nodes):
        p = int(sk.parents[j])
        while p >= 0 and slot[p] < 0:
            p = int(sk.parents[p])
        parents[k] = slot[p] if p >= 0 else -1
    return nodes.astype(np.int64), parents


def scene_arrays(
    rig: Rig, animation: Animation | None, times: np.ndarray,
    deformer: Deformer | str = "lbs", joint: int | None = None,
    limits: Limits = DEFAULT, source: str = "",
) -> dict:
    """Posed arrays of all meshes merged: faces, positions (F, V, 3), colours, joints (the
    world positions of :func:`skeleton_joints` and their bone tree), and the look of each mesh
    (materials, textures, vertex colours) for ``shaded`` mode.

    The colours are :func:`~skin2gltf.skinning.weight_colors`, or with ``joint`` (a joint
    index of the flat view's palette: the skin's joint index for a rig with one skin) that
    joint's weight through :func:`heat_colors`. ``times`` (F,) must not be empty.
    """
    (frames,) = evaluate(rig, animation, times, as_deformer(deformer))
    posed, world = frames.positions, frames.world
    assert posed is not None
    flat = flat_view(rig)
    meshes = mirror_wound(rig.meshes, world[0])
    offsets = np.cumsum([0] + [m.positions.shape[0] for m in meshes])
    faces = np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=False)])
    if joint is None:
        colors = np.concatenate([weight_colors(m.joints, m.weights) for m in flat.meshes])
    else:
        colors = np.concatenate([heat_colors(joint_weight(m.joints, m.weights, joint))
                                 for m in flat.meshes])
    nodes, parents = skeleton_joints(rig)
    arrays = {
        "faces": faces,
        "positions": np.concatenate(posed, axis=1),
        "times": np.asarray(times, dtype=np.float64),
        "colors": colors,
        "joints": world[:, nodes][:, :, :3, 3],
        "parents": parents,
        **surface_looks(rig, limits, source),
    }
    corners = flat_corners(meshes)
    if corners is not None:
        src, arrays["faces"] = corners
        arrays["positions"] = arrays["positions"][:, src]
        for key in ("colors", "uvs", "vertex_colors"):
            if key in arrays:
                arrays[key] = arrays[key][src]
    return arrays


def mirror_wound(meshes: Sequence[Mesh], world: np.ndarray) -> list[Mesh]:
    """``meshes`` with the triangles of each whose node's world transform (``world`` (N, 4,
    4), the first frame's) mirrors (a negative determinant) wound the other way: glTF makes
    such a node's front faces clockwise, and three.js and Babylon.js draw them so (a
    renderer that culls back faces would otherwise show the mesh inside out)."""
    out = []
    for m in meshes:
        flip = m.node is not None and np.linalg.det(world[m.node, :3, :3]) < 0.0
        out.append(replace(m, faces=m.faces[:, ::-1]) if flip else m)
    return out


def flat_corners(meshes: Sequence[Mesh]) -> tuple[np.ndarray, np.ndarray] | None:
    """Meshes without normals drawn flat, as glTF asks of a viewer (three.js and Babylon.js
    draw them so): such a mesh's vertices copied once per triangle corner, so that the
    renderer's normals are the triangles' own. Returns, over all meshes merged, the vertex
    each new vertex copies (V',) and the new faces (T, 3) (the same triangles, in order); None
    when every mesh has normals."""
    if all(m.normals is not None for m in meshes):
        return None
    src, faces = [], []
    old = new = 0
    for m in meshes:
        if m.normals is None:
            idx = (m.faces + old).reshape(-1)
            faces.append(new + np.arange(idx.size, dtype=np.int64).reshape(-1, 3))
        else:
            idx = old + np.arange(m.positions.shape[0], dtype=np.int64)
            faces.append(m.faces + new)
        src.append(idx)
        old += m.positions.shape[0]
        new += idx.size
    return np.concatenate(src), np.concatenate(faces)


def surface_looks(rig: Rig, limits: Limits = DEFAULT, source: str = "") -> dict:
    """``looks``, ``uvs`` and ``vertex_colors`` for :class:`skin2gltf.render.PreviewScene`:
    each mesh's base colour (factor and texture, with the texture's ``texCoord`` set), vertex
    colours (COLOR_0), alpha mode and cutoff, and double-sidedness, as glTF defines them. A
    mesh without a material gets glTF's default (white, opaque); the preview's clay colour
    stays for rigs with no look at all.

    Textures are decoded within ``limits`` (``image_pixels``, ``texture_bytes``; the size read
    from each image's header first): beyond them :class:`~skin2gltf.limits.LimitError`, which
    names ``source`` (the input), is raised; an image that cannot be decoded is left out."""
    from .render import SurfaceLook

    sc = rig.scene
    if not sc.materials and not any("COLOR_0" in m.attributes for m in rig.meshes):
        return {}
    texture = _Textures(rig, limits, source)
    looks, uvs, vcols = [], [], []
    start = 0
    for m in rig.meshes:
        v = m.positions.shape[0]
        mat = sc.materials[m.material] if m.material is not None else {}
        pbr = mat.get("pbrMetallicRoughness") or {}
        factor = tuple(float(x) for x in pbr.get("baseColorFactor", (1.0, 1.0, 1.0, 1.0)))
        image, wrap, tex_coord = texture.look_up(pbr.get("baseColorTexture"))
        transform = texture_transform(pbr.get("baseColorTexture"))
        if transform is not None and isinstance(transform.get("texCoord"), int):
            tex_coord = transform["texCoord"]
        uv = m.uvs if tex_coord == 0 else m.attributes.get(f"TEXCOORD_{tex_coord}")
        if uv is None:
            uv, image = np.zeros((v, 2)), None
        uvs.append(uv[:, :2] if transform is None else transformed_uvs(uv[:, :2], transform))
        col = m.attributes.get("COLOR_0")
        if col is None:
            vcols.append(np.ones((v, 4)))
        else:
            vcols.append(np.column_stack([col, np.ones(v)]) if col.shape[1] == 3 else col)
        looks.append(SurfaceLook(
            start=start, stop=start + m.faces.shape[0], base_color=factor, texture=image,
            wrap=wrap, vertex_colors=col is not None,
            alpha_mode=str(mat.get("alphaMode", "OPAQUE")),
            alpha_cutoff=float(mat.get("alphaCutoff", 0.5)),
            double_sided=bool(mat.get("doubleSided", False))))
        start += m.faces.shape[0]
    return {"looks": looks, "uvs": np.concatenate(uvs), "vertex_colors": np.concatenate(vcols)}


def texture_transform(ref: dict | None) -> dict | None:
    """The ``KHR_texture_transform`` object of a glTF ``textureInfo`` (None without one)."""
    ext = ref.get("extensions") if isinstance(ref, dict) else None
    found = ext.get("KHR_texture_transform") if isinstance(ext, dict) else None
    return found if isinstance(found, dict) else None


def transformed_uvs(uv: np.ndarray, transform: dict) -> np.ndarray:
    """(V, 2) texture coordinates through a ``KHR_texture_transform`` (``offset``,
    ``rotation`` in radians, ``scale``): scaled, then rotated (u' = cos r u + sin r v,
    v' = -sin r u + cos r v), then offset, as the extension defines it. A quantized mesh
    (``KHR_mesh_quantization``: gltfpack's output, ``convert --compress``) keeps its UVs as
    integers that only this transform maps onto the image."""
    ox, oy = (float(x) for x in transform.get("offset", (0.0, 0.0)))
    sx, sy = (float(x) for x in transform.get("scale", (1.0, 1.0)))
    r = float(transform.get("rotation", 0.0))
    u, v = sx * uv[:, 0], sy * uv[:, 1]
    return np.column_stack([np.cos(r) * u + np.sin(r) * v + ox,
                            -np.sin(r) * u + np.cos(r) * v + oy])


class _Textures:
    """The rig's textures, each image decoded once, within ``limits``."""

    def __init__(self, rig: Rig, limits: Limits, source: str) -> None:
        self.scene = rig.scene
        self.decoded: dict[int, np.ndarray | None] = {}
        self.budget = Budget(limits)
        self.prefix = f"{source}: " if source else ""

    def look_up(self, ref: dict | None) -> tuple[np.ndarray | None, tuple[int, int], int]:
        """Image (or None), wrap modes (S, T) and texCoord set of a ``textureInfo``."""
        from .io.images import decode_image

        sc = self.scene
        if not isinstance(ref, dict) or not isinstance(ref.get("index"), int):
            return None, (10497, 10497), 0
        tex = sc.textures[ref["index"]]
        source = tex.get("source")
        for ext in (tex.get("extensions") or {}).values():
            if isinstance(ext, dict) and isinstance(ext.get("source"), int):
                source = ext["source"] if source is None else source
        if not isinstance(source, int):
            return None, (10497, 10497), 0
        if source not in self.decoded:
            img = sc.images[source]
            try:
                self.decoded[source] = decode_image(img.data, f"{self.prefix}image {source}",
                                                    self.budget)
            except LimitError:
                raise
            except Skin2GltfError:
                self.decoded[source] = None  # e.g. KTX2: shown by its factor alone
        sampler = sc.samplers[tex["sampler"]] if isinstance(tex.get("sampler"), int) else {}
        wrap = (int(sampler.get("wrapS", 10497)), int(sampler.get("wrapT", 10497)))
        return self.decoded[source], wrap, int(ref.get("texCoord", 0))


def camera_motion_for(rig: Rig, scene: Any) -> str:
    """``follow`` for a character that travels farther than its own size over ``scene``
    (noted in ``rig.guesses``), else ``fixed``."""
    from .render import travel_and_size

    travel, size = travel_and_size(scene)
    if not travel > size:
        return "fixed"
    rig.guesses.append(f"the camera follows the character, which travels {travel:.3g} m, more "
                       f"than its own size ({size:.3g} m); --camera-motion fixed shows the "
                       "whole path")
    return "follow"


def framed_bounds(arrays: Sequence[dict], per_frame: bool) -> np.ndarray:
    """Corners of the bounds of every method's positions: over the clip, (2M, 3) of each
    method's lowest and highest point; or (F, 8, 3), each frame's box over all methods, for a
    camera that moves."""
    from .render import extremes

    if not per_frame:
        return np.concatenate([extremes(a["positions"].reshape(-1, 3)) for a in arrays])
    lo = np.min([extremes(a["positions"])[0] for a in arrays], axis=0)
    hi = np.max([extremes(a["positions"])[1] for a in arrays], axis=0)
    box = np.stack([lo, hi])  # (2, F, 3)
    return np.stack([np.column_stack([box[i, :, 0], box[j, :, 1], box[k, :, 2]])
                     for i in (0, 1) for j in (0, 1) for k in (0, 1)], axis=1)


def render_preview(
    rig: Rig,
    kind: str,
    *,
    mode: str = "shaded",
    clip: str | None = None,
    time: float = 0.0,
    fps: float = 24.0,
    size: tuple[int, int] = (640, 480),
    sheet: tuple[int, int] | None = None,
    camera: str = "three-quarter",
    start: float | None = None,
    end: float | None = None,
    methods: Sequence[str] = ("lbs",),
    deformer: Deformer | None = None,
    progress: Callable[[int, int], None] | None = None,
    joint: str | None = None,
    limits: Limits = DEFAULT,
    source: str = "",
    camera_motion: str | None = None,
    stream: bool = False,
    worker: Any = None,
) -> Any:
    """Images (H, W, 3) uint8 of a preview of ``kind`` (see :func:`output_kind`): a list, or
    with ``stream`` (a movie of one method) a :class:`~skin2gltf.render.FrameStream` that
    renders each frame as it is taken (a writer encodes it before the next is rendered).

    A still or a sheet is one image; a movie one image per frame. With several ``methods``
    (deformer names), each image shows them side by side, left to right, through one shared
    camera, each labelled with its name; ``deformer`` holds what they share (the CoR centre
    store and sigma). ``joint`` (a name or skin index, with ``mode='weights'``) shows that
    joint's weight as a heat map (:func:`heat_colors`). The times shown are those of
    :func:`skin2gltf.playback.preview_times`.

    ``limits`` (``--allow-large`` lifts them) bound the pixels rendered (``output_pixels``:
    width x height x frames or cells x methods, checked before anything is posed) and the
    textures decoded; ``source`` names the input in messages.

    ``camera_motion`` is ``'fixed'`` (one camera frames the whole path), ``'follow'`` (the
    camera moves with the character, framed by its own extent; see
    :func:`skin2gltf.render.camera_path`) or None: follow when the character travels farther
    than its own size over the frames shown (:func:`skin2gltf.render.travel_and_size`),
    saying so in ``rig.guesses``, else fixed.

    ``worker`` (from :func:`start_renderer`) renders the frames in its process, and is
    closed once they are rendered.
    """
    try:
        return _preview(rig, kind, mode, clip, time, fps, size, sheet, camera, start, end,
                        methods, deformer, progress, joint, limits, source, camera_motion,
                        stream, worker)
    except BaseException:
        if worker is not None:
            worker.close()
        raise


def start_renderer(kind: str, size: tuple[int, int], mode: str = "shaded") -> Any:
    """A renderer started now in processes of its own for :func:`render_preview`'s
    ``worker`` (:func:`skin2gltf.render_process.start`), for a preview of ``kind``: call it
    before reading the rig, so that pyrender imports while the rig is read. One process for
    a still, two for the frames of a movie or a sheet. None where that cannot be done."""
    from . import render_process

    return render_process.start(size, mode, processes=1 if kind == STILL else 2)


def _preview(rig: Rig, kind: str, mode: str, clip: str | None, time: float, fps: float,
             size: tuple[int, int], sheet: tuple[int, int] | None, camera: str,
             start: float | None, end: float | None, methods: Sequence[str],
             deformer: Deformer | None, progress: Callable[[int, int], None] | None,
             joint: str | None, limits: Limits, source: str, camera_motion: str | None,
             stream: bool, worker: Any) -> Any:
    """:func:`render_preview`'s work, its arguments in order."""
    check_request(rig, mode, joint, camera_motion)
    slot = None if joint is None else joint_index(rig, joint)
    animation = rig.animation(clip)
    times, shown = preview_times(animation, kind, time=time, fps=fps, sheet=sheet,
                                 start=start, end=end,
                                 seamless=is_seamless(rig.skeleton, animation))
    chosen = [replace(deformer or Deformer(), method=m) for m in methods]
    _check_size(rig, kind, size, sheet, fps, methods, len(times), len(shown), limits, source)
    # Beside render children (busy importing pyrender), the posing's products on this thread
    # alone: OpenBLAS's own threads would take turns with them, spinning after each product.
    with blas_on_one_thread() if worker is not None else nullcontext():
        arrays = [scene_arrays(rig, animation, times, d, joint=slot, limits=limits,
                               source=source) for d in chosen]
    labels = list(methods) if len(methods) > 1 else [""] * len(methods)
    # A still's time between its framing samples has no say in a following camera's path:
    # the camera there is the clip's, as a movie's frame at that time and the page show it.
    between = kind == STILL and len(times) > FRAMING_SAMPLES
    framing = np.arange(len(times)) != shown[0] if between else None
    return _rendered(rig, arrays, labels, [int(i) for i in shown], progress,
                     sheet if kind == SHEET else None, stream=stream and kind == MOVIE,
                     framing=framing, mode=mode, size=size, camera=camera,
                     camera_motion=camera_motion, worker=worker)


def _check_size(rig: Rig, kind: str, size: tuple[int, int], sheet: tuple[int, int] | None,
                fps: float, methods: Sequence[str], posed: int, shown: int, limits: Limits,
                source: str) -> None:
    """Refuse a preview beyond ``limits``: the pixels of the ``shown`` frames of every method
    (named by the options that asked for them) and the bytes of the ``posed`` ones; and an
    image smaller than the renderer draws."""
    from .render import MIN_SIZE

    if min(size) < MIN_SIZE:
        raise Skin2GltfError(f"{size[0]}x{size[1]} is smaller than {MIN_SIZE}x{MIN_SIZE} pixels",
                             option="size")
    asked = f"--size {size[0]}x{size[1]}"
    if kind == SHEET and sheet is not None:
        asked = f"--sheet {sheet[0]}x{sheet[1]} {asked}"
    elif kind == MOVIE:
        asked = f"{asked} --fps {fps:g}"
    if len(methods) > 1:
        asked += f" --method {','.join(methods)}"
    check_output_pixels(size[0], size[1], shown * len(methods), limits, asked)
    check_posed_bytes(posed * len(methods), drawn_vertices(rig.meshes), len(rig.skeleton),
                      limits, source or f"rig {rig.name!r}")


def drawn_vertices(meshes: Sequence[Mesh]) -> int:
    """The vertices a preview draws of ``meshes``: each mesh's own, or for a mesh without
    normals (drawn flat, :func:`flat_corners`) one per triangle corner."""
    return sum(m.positions.shape[0] if m.normals is not None else m.faces.size for m in meshes)


def check_request(rig: Rig, mode: str, joint: str | None, camera_motion: str | None) -> None:
    """Refuse a preview that cannot be made, before anything is posed."""
    from . import render

    if camera_motion is not None and camera_motion not in render.CAMERA_MOTIONS:
        raise Skin2GltfError(f"{camera_motion!r} is not one of "
                             f"{', '.join(render.CAMERA_MOTIONS)}", option="camera_motion")
    if not any(m.positions.shape[0] for m in rig.meshes):
        raise Skin2GltfError(f"rig {rig.name!r} has no mesh to show (BVH input: leave out "
                             "--body none)")
    if joint is not None and mode != "weights":
        raise Skin2GltfError("shows one joint's weights: use it with --mode weights",
                             option="joint")


def _rendered(rig: Rig, arrays: list[dict], labels: list[str], shown: list[int],
              progress: Callable[[int, int], None] | None, sheet: tuple[int, int] | None,
              stream: bool = False, framing: np.ndarray | None = None, **view: Any) -> Any:
    """The frames ``shown`` of every method's ``arrays``, side by side through one camera
    (the first one's track, everyone's bounds), or with ``sheet`` their contact sheet;
    ``view``: mode, size, camera, camera_motion; ``framing`` as
    :attr:`~skin2gltf.render.PreviewScene.framing`. With ``stream`` and one method, a
    :class:`~skin2gltf.render.FrameStream` that renders them as they are taken."""
    from . import render

    worker = view.get("worker")
    track = arrays[0]["positions"].mean(axis=1)
    total = len(arrays) * len(shown)
    with _renderer_errors():
        if worker is not None:  # its children compute the normals while the camera is fitted
            for a in arrays:
                worker.prefetch(a["positions"], a["faces"], shown, view["mode"])
        motion = view.pop("camera_motion") or camera_motion_for(
            rig, render.PreviewScene(**arrays[0], track=track, framing=framing))
        corners = framed_bounds(arrays, per_frame=motion == "follow")
        streams = []
        for k, (label, a) in enumerate(zip(labels, arrays, strict=True)):
            scene = render.PreviewScene(**a, frame_also=corners, track=track, label=label,
                                        framing=framing)

            def step(done: int, _n: int, k: int = k) -> None:
                if progress is not None:
                    progress(k * len(shown) + done, total)

            streams.append(render.iter_frames(scene, camera_motion=motion,
                                              frame_indices=shown, progress=step, **view))
    if stream and len(streams) == 1 and sheet is None:
        return render.FrameStream(len(shown), _converted(streams[0], worker))
    with _renderer_errors():
        per_method = [list(s) for s in streams]  # one context at a time
    if worker is not None:
        worker.close()
    frames = [np.concatenate(row, axis=1) for row in zip(*per_method, strict=True)]
    if sheet is not None:
        return [render.contact_sheet(frames, sheet[0], sheet[1])]
    return frames


@contextmanager
def _renderer_errors() -> Iterator[None]:
    """The renderer's errors as this command's: it cannot start, or it refuses its input."""
    from . import render

    try:
        yield
    except render.RendererUnavailable as e:
        raise Skin2GltfError(f"preview: the renderer cannot start: {e}") from None
    except ValueError as e:
        raise Skin2GltfError(f"preview: {e}") from None


def _converted(frames: Iterable[np.ndarray], worker: Any = None) -> Iterator[np.ndarray]:
    """``frames`` as they are rendered, the renderer's errors said as :func:`_renderer_errors`
    says them; ``worker`` (if any) closed at the end."""
    try:
        with _renderer_errors():
            yield from frames
    finally:
        if worker is not None:
            worker.close()
