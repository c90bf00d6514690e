"""Blender's view of skin2gltf's outputs; run by ``.venv-blender/bin/python`` (bpy 5.0.1).

Not a test module: ``tests/blender/test_blender.py`` runs it in a subprocess, because ``bpy``
lives in its own virtual environment (``make blender-env``).

    python blender_eval.py gltf FILE.glb --times T0,T1,... --out OUT.npz [--clip NAME]
    python blender_eval.py cache FILE.glb CACHE.pc2|.mdd --frames F0,F1,... --fps FPS
                           --forward +Z --up -Y --out OUT.npz

``gltf``: imports FILE with ``bpy.ops.import_scene.gltf`` (its defaults), plays the clip (the
importer's action, or ``--clip``) and evaluates every armature-deformed mesh at each time: frame
``t * fps`` of the scene (24 unless the file says otherwise), set with
``scene.frame_set(frame, subframe=fraction)``, so half frames are Blender's own interpolation
between its keyframes.

``cache``: imports FILE for its rest mesh, replaces the armature modifier with a Mesh Cache
modifier reading CACHE (``forward_axis``/``up_axis`` from ``--forward``/``--up``, frame start 0,
scene fps FPS) and evaluates it at the given scene frames.

OUT.npz holds, per deformed mesh ``i`` (in Blender's object order), ``rest_i`` (V, 3) and
``pos_i`` (T, V, 3): world positions in glTF's axes (Blender's (x, y, z) is glTF's (x, -z, y)),
plus ``fps``.
"""

from __future__ import annotations

import argparse
import math
import sys

import bpy
import numpy as np

AXES = {"+X": "POS_X", "+Y": "POS_Y", "+Z": "POS_Z", "-X": "NEG_X", "-Y": "NEG_Y",
        "-Z": "NEG_Z"}


def gltf_from_blender(p: np.ndarray) -> np.ndarray:
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


def deformed_meshes() -> list:
    return [o for o in bpy.data.objects if o.type == "MESH"
            and any(m.type in ("ARMATURE", "MESH_CACHE") for m in o.modifiers)]


def world_positions(obj, depsgraph) -> np.ndarray:
    ev = obj.evaluated_get(depsgraph)
    me = ev.to_mesh()
    co = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    m = np.array(ev.matrix_world)
    p = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
    return gltf_from_blender(p)


def rest_positions(obj) -> np.ndarray:
    co = np.empty(len(obj.data.vertices) * 3)
    obj.data.vertices.foreach_get("co", co)
    m = np.array(obj.matrix_world)
    return gltf_from_blender(co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3])


def evaluate(objs: list, frames: list[float]) -> list[np.ndarray]:
    scene = bpy.context.scene
    out = [np.empty((len(frames), len(o.data.vertices), 3)) for o in objs]
    for i, f in enumerate(frames):
        whole = math.floor(f)
        scene.frame_set(int(whole), subframe=f - whole)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        for k, o in enumerate(objs):
            out[k][i] = world_positions(o, depsgraph)
    return out


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["gltf", "cache"])
    ap.add_argument("file")
    ap.add_argument("cache", nargs="?")
    ap.add_argument("--times", default="")
    ap.add_argument("--frames", default="")
    ap.add_argument("--clip", default=None)
    ap.add_argument("--fps", type=float, default=None)
    ap.add_argument("--forward", default="+Z")
    ap.add_argument("--up", default="-Y")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=a.file)
    scene = bpy.context.scene
    objs = deformed_meshes()
    rests = [rest_positions(o) for o in objs]
    if a.mode == "gltf":
        if a.clip is not None:
            for arm in (o for o in bpy.data.objects if o.type == "ARMATURE"):
                action = bpy.data.actions[a.clip]
                arm.animation_data.action = action
                arm.animation_data.action_slot = action.slots[0]
        fps = scene.render.fps / scene.render.fps_base
        frames = [float(t) * fps for t in a.times.split(",") if t]
    else:
        fps = float(a.fps)
        scene.render.fps = int(round(fps))
        scene.render.fps_base = scene.render.fps / fps
        for o in objs:
            for m in list(o.modifiers):
                if m.type == "ARMATURE":
                    o.modifiers.remove(m)
            mc = o.modifiers.new("cache", "MESH_CACHE")
            mc.cache_format = "PC2" if a.cache.lower().endswith(".pc2") else "MDD"
            mc.filepath = a.cache
            mc.forward_axis = AXES[a.forward]
            mc.up_axis = AXES[a.up]
            mc.frame_start = 0.0
        frames = [float(f) for f in a.frames.split(",") if f]
    pos = evaluate(objs, frames)
    arrays = {"fps": np.array(fps)}
    for k, (r, p) in enumerate(zip(rests, pos, strict=True)):
        arrays[f"rest_{k}"] = r
        arrays[f"pos_{k}"] = p
    np.savez(a.out, **arrays)


if __name__ == "__main__":
    main(sys.argv[1:])
