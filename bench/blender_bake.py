"""Blender's Armature modifier baking the benchmark's case: the peer column of bench_bake.py.

Run by the Blender environment's Python (``make blender-env``: bpy 5.0.1 as a module), never
imported by the project::

    .venv-blender/bin/python bench/blender_bake.py CASE.npz [--threads 2]

``CASE.npz`` holds the arrays bench_bake.py bakes: ``positions`` (V, 3), ``joints`` (V, K),
``weights`` (V, K) and ``skin_mats`` (F, J, 4, 4). The script builds, from exactly those:

* a mesh of the V rest points, with one vertex group per joint holding the weights;
* an armature of J bones whose rest pose is the identity (head at the origin, tail on +Y, no
  roll, no parents), so that a bone's deform matrix, pose times inverse rest, is its pose
  matrix, and its pose matrix is its local transform;
* an action with one LINEAR key per frame on every bone's location, rotation_quaternion and
  scale channels, decomposed from the skinning matrices (rigid with unit scale in the bench, so
  the decomposition is exact);
* an Armature modifier (vertex groups, no envelopes, no preserve volume: linear blend skinning;
  ``preserve 1`` below turns on Preserve Volume, Blender's dual quaternion skinning).

Then it answers requests on stdin, one line each, so the bench can take turns between this
process and its own kernel under the same load: ``bake`` evaluates the deformed mesh at every
frame (``scene.frame_set``, which runs the depsgraph: action, pose, modifier) and reads its
coordinates with ``foreach_get``, and prints ``{"seconds": ...}``; ``check PATH`` bakes once and
saves frames 0, F/2 and F-1 to ``PATH`` (.npy, (3, V, 3)) so the bench can compare them with its
own; ``preserve 1`` (or ``0``) turns the modifier's Preserve Volume (dual quaternion skinning)
on (off) for the bakes that follow; ``quit`` ends. The first line printed is
``{"ready": ..., "setup_seconds": ...}``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import bpy
import numpy as np
from mathutils import Matrix


def say(obj: dict) -> None:
    print(json.dumps(obj), flush=True)


def build(positions, joints, weights, skin_mats):
    """The scene, with frames 1..F carrying the F keys; returns the mesh object."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    v = positions.shape[0]
    f, nj = skin_mats.shape[:2]

    mesh = bpy.data.meshes.new("skin")
    mesh.vertices.add(v)
    mesh.vertices.foreach_set("co", positions.astype(np.float32).ravel())
    mesh.update()
    obj = bpy.data.objects.new("skin", mesh)
    scene.collection.objects.link(obj)

    groups = [obj.vertex_groups.new(name=f"j{j}") for j in range(nj)]
    for vi in range(v):
        for j, w in zip(joints[vi], weights[vi], strict=True):
            if w != 0.0:
                # ADD: a joint listed twice for one vertex contributes the sum, as in LBS.
                groups[int(j)].add([vi], float(w), "ADD")

    arm = bpy.data.armatures.new("rig")
    rig = bpy.data.objects.new("rig", arm)
    scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    for j in range(nj):
        b = arm.edit_bones.new(f"j{j}")
        b.head = (0.0, 0.0, 0.0)
        b.tail = (0.0, 1.0, 0.0)
        b.roll = 0.0
    bpy.ops.object.mode_set(mode="OBJECT")
    for j in range(nj):
        pb = rig.pose.bones[f"j{j}"]
        pb.rotation_mode = "QUATERNION"
        assert np.allclose(np.array(arm.bones[f"j{j}"].matrix_local), np.eye(4), atol=1e-6)

    action = bpy.data.actions.new("bake")
    rig.animation_data_create()
    rig.animation_data.action = action
    frames = np.arange(1, f + 1, dtype=np.float32)
    co = np.empty((f, 2), dtype=np.float32)
    co[:, 0] = frames
    for j in range(nj):
        trs = np.empty((f, 10))
        for i in range(f):
            loc, rot, scale = Matrix(skin_mats[i, j].tolist()).decompose()
            trs[i, :3] = loc
            trs[i, 3:7] = rot  # w x y z, Blender's order
            trs[i, 7:] = scale
        name = f"j{j}"
        channels = [("location", 3, 0), ("rotation_quaternion", 4, 3), ("scale", 3, 7)]
        for prop, n, first in channels:
            path = f'pose.bones["{name}"].{prop}'
            for idx in range(n):
                fc = action.fcurve_ensure_for_datablock(rig, path, index=idx, group_name=name)
                fc.keyframe_points.add(f)
                co[:, 1] = trs[:, first + idx]
                fc.keyframe_points.foreach_set("co", co.ravel())
                for kp in fc.keyframe_points:
                    kp.interpolation = "LINEAR"
                fc.update()

    mod = obj.modifiers.new("armature", "ARMATURE")
    mod.object = rig
    mod.use_vertex_groups = True
    mod.use_bone_envelopes = False
    mod.use_deform_preserve_volume = False
    scene.frame_start, scene.frame_end = 1, f
    return obj


def bake(obj, f: int, out: np.ndarray | None = None) -> float:
    """Evaluate every frame and read its coordinates; seconds taken."""
    scene = bpy.context.scene
    v = len(obj.data.vertices)
    buf = np.empty(v * 3, dtype=np.float32)
    t0 = time.perf_counter()
    for i in range(f):
        scene.frame_set(i + 1)
        dg = bpy.context.evaluated_depsgraph_get()
        ev = obj.evaluated_get(dg)
        ev.data.vertices.foreach_get("co", buf)
        if out is not None:
            out[i] = buf.reshape(v, 3)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("case", help=".npz with positions, joints, weights, skin_mats")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    t0 = time.perf_counter()
    data = np.load(args.case)
    skin_mats = data["skin_mats"]
    obj = build(data["positions"], data["joints"], data["weights"], skin_mats)
    scene = bpy.context.scene
    scene.render.threads_mode = "FIXED"
    scene.render.threads = args.threads
    f = skin_mats.shape[0]
    bake(obj, min(f, 2))  # first evaluation: builds the depsgraph
    say(
        {
            "ready": True,
            "setup_seconds": time.perf_counter() - t0,
            "blender": bpy.app.version_string,
        }
    )
    for line in sys.stdin:
        cmd = line.split()
        if not cmd or cmd[0] == "quit":
            break
        if cmd[0] == "bake":
            say({"seconds": bake(obj, f)})
        elif cmd[0] == "preserve":
            obj.modifiers["armature"].use_deform_preserve_volume = cmd[1] == "1"
            bake(obj, min(f, 2))  # re-evaluated with the new setting, untimed
            say({"preserve": cmd[1] == "1"})
        elif cmd[0] == "check":
            out = np.empty((f, len(obj.data.vertices), 3), dtype=np.float32)
            seconds = bake(obj, f, out)
            np.save(cmd[1], out[[0, f // 2, f - 1]])
            say({"seconds": seconds, "saved": cmd[1]})
        else:
            say({"error": f"unknown request {line.strip()!r}"})


if __name__ == "__main__":
    main()
