"""Animation bytes: `convert --resample 30 --simplify 1e-4` against glTF-Transform's `resample`.

Run by `make bench` (never by the test suite). The inputs are dense 30 fps clips, the case both
tools are for: the monster, the glTF samples in ../shared/samples/gltf (when present) and a
synthetic 50-joint, 60 s clip (6,000 vertices), each written by `convert --resample 30`. Both
tools read the same input file. For each output we count the animation bytes (every accessor a
sampler reads, counted once) and measure the worst vertex error against the input with three.js
(`tests/js/replay.mjs`) at every key time of the input and the midpoints between them (900
consecutive ones from the middle of a longer clip), over every clip, as a fraction of the
bounding-box diagonal of the input's clip. Ours is also run at glTF-Transform's measured error,
for a comparison at equal error. Last, simplifying the 50-joint clip is timed (wall and CPU, the
best of SPEED_RUNS runs, with the load average before it).
Results go to bench/anim.json and a table on stdout.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# This checkout's package first (not one installed elsewhere, e.g. another worktree's editable
# install), then the test oracles.
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from helpers.oracles import JS_DIR, ensure_node_modules, replay  # noqa: E402

from skin2gltf.generate import cylinder  # noqa: E402
from skin2gltf.io.gltf_write import write_gltf  # noqa: E402
from skin2gltf.rig import Animation, Channel, Mesh, Rig, Skeleton, Skin  # noqa: E402
from skin2gltf.simplify import simplify_animation  # noqa: E402
from skin2gltf.skinning import bind_inverses  # noqa: E402

SAMPLES = ROOT.parent / "shared" / "samples" / "gltf"
SK = [sys.executable, "-m", "skin2gltf.cli"]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(
    [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}


def gltf_json(path: Path) -> dict:
    data = path.read_bytes()
    if data[:4] == b"glTF":
        (length,) = struct.unpack_from("<I", data, 12)
        return json.loads(data[20 : 20 + length])
    return json.loads(data)


_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
_SIZE = {5126: 4, 5120: 1, 5121: 1, 5122: 2, 5123: 2}


def _accessor_bytes(acc: dict) -> int:
    return acc["count"] * _WIDTH[acc["type"]] * _SIZE[acc["componentType"]]


def animation_bytes(path: Path) -> int:
    """Bytes of every accessor an animation sampler reads (each counted once)."""
    return sum(animation_parts(path)[k] for k in ("times", "values"))


def animation_parts(path: Path) -> dict[str, int]:
    """Where the animation bytes go: ``times`` (input accessors, each counted once), ``values``
    (output accessors) and ``json``: the compact JSON of the ``animations`` array and of the
    accessors and buffer views the samplers read, as both files would hold it re-serialised the
    same way (so that neither tool's JSON formatting counts)."""
    js = gltf_json(path)
    anims = js.get("animations", [])
    inputs = {s["input"] for a in anims for s in a["samplers"]}
    outputs = {s["output"] for a in anims for s in a["samplers"]} - inputs
    acc = js.get("accessors", [])
    views = sorted({acc[i]["bufferView"] for i in inputs | outputs if "bufferView" in acc[i]})
    text = json.dumps([anims, [acc[i] for i in sorted(inputs | outputs)],
                       [js["bufferViews"][v] for v in views]], separators=(",", ":"))
    return {"times": sum(_accessor_bytes(acc[i]) for i in inputs),
            "values": sum(_accessor_bytes(acc[i]) for i in outputs),
            "json": len(text.encode())}


SPEED_RUNS = 3
MAX_TIMES = 900  # per clip; past that, a run of consecutive keys and midpoints from the middle


def clip_end(path: Path, index: int) -> float:
    from skin2gltf.io.gltf_read import read_gltf

    return read_gltf(path).animations[index].duration


def key_times(path: Path) -> list[np.ndarray]:
    """Per clip: every key time of the file and the midpoints between them (at most MAX_TIMES
    consecutive ones, from the middle of a long clip)."""
    from skin2gltf.io.gltf_read import read_gltf

    out = []
    for a in read_gltf(path).animations:
        keys = np.unique(np.concatenate([c.times for c in a.channels]))
        t = np.sort(np.concatenate([keys, (keys[:-1] + keys[1:]) / 2]))
        if t.size > MAX_TIMES:
            start = (t.size - MAX_TIMES) // 2
            t = t[start : start + MAX_TIMES]
        out.append(t)
    return out


def positions(path: Path, times: np.ndarray, index: int) -> np.ndarray:
    return np.concatenate([m["positions"] for m in replay(path, times, clip=index)["meshes"]],
                          axis=1)


def worst_error(reference: Path, candidate: Path) -> float:
    """Worst vertex distance over the diagonal of the reference clip's box (from 101 times
    spread over the whole clip and the times compared)."""
    worst = 0.0
    for index, times in enumerate(key_times(reference)):
        a = positions(reference, times, index)
        b = positions(candidate, times, index)
        spread = positions(reference, np.linspace(0.0, clip_end(reference, index), 101), index)
        both = np.concatenate([a, spread])
        d = float(np.linalg.norm(both.max(axis=(0, 1)) - both.min(axis=(0, 1))))
        worst = max(worst, float(np.linalg.norm(a - b, axis=-1).max()) / d)
    return worst


def ours(src: Path, out: Path, tol: float) -> float:
    t0 = time.perf_counter()
    subprocess.run([*SK, "convert", str(src), "-o", str(out), "--resample", "30",
                    "--simplify", repr(tol)], check=True, capture_output=True, cwd=ROOT,
                   env=ENV)
    return time.perf_counter() - t0


def gltf_transform(src: Path, out: Path) -> None:
    exe = JS_DIR / "node_modules" / ".bin" / "gltf-transform"
    subprocess.run([str(exe), "resample", str(src), str(out)], check=True, capture_output=True)


def fifty_joint_rig(seconds: float = 60.0, fps: float = 30.0) -> Rig:
    """A 50-joint tree (five 10-joint chains) skinning a 24x50 tube per chain, with smooth
    random motion keyed at ``fps`` for ``seconds``."""
    base = cylinder(rings=50, segments=24, caps=False)
    rng = np.random.default_rng(0)
    n = 50
    parents = np.array([-1 if j % 10 == 0 else j - 1 for j in range(n)])
    t = np.zeros((n, 3))
    t[:, 1] = np.where(parents < 0, 0.0, 0.4)
    t[parents < 0, 0] = np.arange(5) * 2.0
    sk = Skeleton([f"j{j}" for j in range(n)], parents, t, np.tile([0, 0, 0, 1.0], (n, 1)))
    meshes = []
    p0 = base.meshes[0].positions
    for chain in range(5):
        y = p0[:, 1] / p0[:, 1].max() * 3.6
        pos = np.c_[p0[:, 0] + chain * 2.0, y, p0[:, 2]]
        seg = np.clip(y / 0.4, 0, 8.999)
        lo = np.floor(seg).astype(int)
        frac = seg - lo
        joints = np.c_[chain * 10 + lo, chain * 10 + lo + 1]
        weights = np.c_[1 - frac, frac]
        meshes.append(Mesh(f"tube{chain}", pos, base.meshes[0].faces, joints, weights))
    skin = Skin(np.arange(n), bind_inverses(sk))
    times = np.arange(int(seconds * fps) + 1) / fps
    channels = []
    for j in range(n):
        freq = rng.uniform(0.05, 0.4, 3)
        phase = rng.uniform(0, 2 * np.pi, 3)
        amp = rng.uniform(0.02, 0.2, 3)
        angles = amp * np.sin(2 * np.pi * freq * times[:, None] + phase)
        from scipy.spatial.transform import Rotation

        q = Rotation.from_euler("xyz", angles).as_quat()
        channels.append(Channel(j, "rotation", times, q))
    channels.append(Channel(0, "translation", times,
                            np.c_[np.zeros_like(times), 0.1 * np.sin(times), times / 10]))
    return Rig("fifty", sk, skin, meshes, [Animation("wander", channels)])


def main() -> None:
    ensure_node_modules()
    rows = []
    with tempfile.TemporaryDirectory(prefix="skin2gltf-bench-anim-") as tmp:
        d = Path(tmp)
        inputs = []
        monster = d / "monster_30fps.glb"
        subprocess.run([*SK, "convert", str(ROOT / "fixtures" / "monster.obj"), "-o",
                        str(monster), "--resample", "30", "--seconds-per-key", "0.25",
                        "--playback", "pingpong"], check=True, capture_output=True, cwd=ROOT,
                   env=ENV)
        inputs.append(("monster", monster))
        for name in ("CesiumMan.glb", "Fox.glb", "RiggedSimple.gltf", "RobotExpressive.glb"):
            if (SAMPLES / name).exists():
                dense = d / f"{Path(name).stem}_30fps.glb"
                subprocess.run([*SK, "convert", str(SAMPLES / name), "-o", str(dense),
                                "--resample", "30"], check=True, capture_output=True, cwd=ROOT,
                               env=ENV)
                inputs.append((name, dense))
        fifty = d / "fifty_30fps.glb"
        write_gltf(fifty_joint_rig(), fifty)
        inputs.append(("50 joints, 60 s", fifty))
        for label, src in inputs:
            gt, us = d / f"{src.stem}_gt.glb", d / f"{src.stem}_us.glb"
            gltf_transform(src, gt)
            seconds = ours(src, us, 1e-4)
            row = {"input": label, "input_bytes": animation_bytes(src),
                   "gltf_transform_bytes": animation_bytes(gt),
                   "gltf_transform_error": worst_error(src, gt),
                   "ours_bytes": animation_bytes(us), "ours_error": worst_error(src, us),
                   "ours_seconds": round(seconds, 2),
                   "gltf_transform_parts": animation_parts(gt),
                   "ours_parts": animation_parts(us)}
            if row["gltf_transform_error"] > 0:
                eq = d / f"{src.stem}_eq.glb"
                tol = max(row["gltf_transform_error"], 1e-9)
                ours(src, eq, tol)
                row["ours_at_their_error_bytes"] = animation_bytes(eq)
                row["ours_at_their_error"] = worst_error(src, eq)
                row["ours_at_their_error_parts"] = animation_parts(eq)
            rows.append(row)
            print(json.dumps(row), flush=True)

    rig = fifty_joint_rig()
    anim = rig.animations[0]
    runs = []
    for _ in range(SPEED_RUNS):  # the best of a few: other jobs share the 2 cores
        load = os.getloadavg()[0]
        t0, c0 = time.perf_counter(), time.process_time()
        simple, rep = simplify_animation(rig, anim, 1e-4)
        runs.append((time.perf_counter() - t0, time.process_time() - c0, load))
    wall, cpu, load = min(runs)
    speed = {"joints": 50, "fps": 30, "seconds": 60, "vertices": int(sum(
        m.positions.shape[0] for m in rig.meshes)), "keys_before": rep.keys_before,
             "keys_after": rep.keys_after, "simplify_seconds": round(wall, 2),
             "simplify_cpu_seconds": round(cpu, 2), "runs": len(runs),
             "simplify_seconds_all": [round(r[0], 2) for r in runs],
             "load_average_before": round(load, 2),
             "measured_error": rep.measured / rep.diagonal}
    print(json.dumps(speed), flush=True)

    speed["load_average"] = [round(x, 2) for x in os.getloadavg()]
    out = {"rows": rows, "speed": speed}
    (ROOT / "bench" / "anim.json").write_text(json.dumps(out, indent=2) + "\n")
    print()
    print("| input | input bytes | glTF-Transform bytes (worst error) | ours 1e-4 bytes (worst "
          "error) | ours at glTF-Transform's error | ours / glTF-Transform |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        eq = (f"{r['ours_at_their_error_bytes']:,} ({r['ours_at_their_error']:.2g})"
              if "ours_at_their_error_bytes" in r else "-")
        ref = r.get("ours_at_their_error_bytes", r["ours_bytes"])
        print(f"| {r['input']} | {r['input_bytes']:,} | {r['gltf_transform_bytes']:,} "
              f"({r['gltf_transform_error']:.2g}) | {r['ours_bytes']:,} ({r['ours_error']:.2g}) | "
              f"{eq} | {ref / r['gltf_transform_bytes']:.2f} |")
    print()
    print("| input | glTF-Transform times + values + JSON | ours at their error, same | "
          "ours / glTF-Transform with JSON |")
    print("| --- | ---: | ---: | ---: |")
    for r in rows:
        ref = r.get("ours_at_their_error_parts", r["ours_parts"])
        g = r["gltf_transform_parts"]
        print(f"| {r['input']} | {g['times']:,} + {g['values']:,} + {g['json']:,} | "
              f"{ref['times']:,} + {ref['values']:,} + {ref['json']:,} | "
              f"{sum(ref.values()) / sum(g.values()):.2f} |")
    load = os.getloadavg()
    print(f"\nload average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (2 cores)")
    print(f"\nsimplify, 50 joints x 30 fps x 60 s ({speed['vertices']:,} vertices), best of "
          f"{speed['runs']} (load {speed['load_average_before']} before it): "
          f"{speed['simplify_seconds']} s wall, {speed['simplify_cpu_seconds']} s CPU, "
          f"{speed['keys_before']:,} -> {speed['keys_after']:,} keys")


if __name__ == "__main__":
    main()
