"""Record every command's output on every sample and fixture, and compare two records.

A refactoring promises that the tool's public behaviour does not move: every output byte and
every line it prints stay as they were. This script is the check: ``record`` runs each case (a
command line on an input, in a folder of its own) and writes a JSON record of its exit status,
its stdout and stderr (with the case's folders replaced by placeholders) and the SHA-256 of every
file it wrote; ``compare`` lists every case whose record differs.

    python scripts/golden.py record before.json            # on the old tree
    python scripts/golden.py record after.json             # on the new tree
    python scripts/golden.py compare before.json after.json
    python scripts/golden.py record x.json --only 'bake|Fox'   # a subset (regex on case ids)

The inputs: the bundled monster (``fixtures/``), the generated cylinder (rigid, linear) and the
third-party samples in ``../shared/samples`` (glTF and BVH) when they are there
(``SKIN2GLTF_SHARED`` points elsewhere). Cases run in-process through Click's runner, several at
once (``--jobs``), each in a fresh temporary folder.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing
import os
import re
import shutil
import sys
import tempfile
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("SKIN2GLTF_SHARED", ROOT.parent / "shared"))
GLTF = SHARED / "samples" / "gltf"
BVH = SHARED / "samples" / "bvh"
FIXTURES = ROOT / "fixtures"
MIXAMO = BVH / "mixamo_freebvh.bvh"

#: Each input: (name, how it is made in the case folder). ``file`` is copied in; ``course``
#: copies the monster's three files; ``cylinder`` runs the generator with these options.
INPUTS: list[tuple[str, str, object]] = [
    ("monster", "course", None),
    ("cyl_rigid", "cylinder", ["--weights", "rigid"]),
    ("cyl_linear", "cylinder", ["--weights", "linear"]),
    ("cyl_heat_twist", "cylinder", ["--weights", "heat", "--pose", "twist", "--no-caps"]),
    *[(p.stem, "file", p) for p in sorted(GLTF.glob("*.gl*"))],
    *[(p.stem, "file", p) for p in sorted(BVH.glob("*.bvh"))],
]

SHORT = ["--fps", "6", "--end", "0.5"]
SMALL = ["--size", "64x48"]

#: Command lines run on every input; ``{in}`` is the input's path in the case folder.
COMMANDS: dict[str, list[str]] = {
    "convert-glb": ["convert", "{in}", "-o", "out.glb"],
    "convert-gltf": ["convert", "{in}", "-o", "out.gltf"],
    "convert-embed": ["convert", "{in}", "-o", "out.gltf", "--embed"],
    "convert-bvh": ["convert", "{in}", "-o", "out.bvh"],
    "convert-resample": ["convert", "{in}", "-o", "out.glb", "--resample", "24"],
    "convert-simplify": ["convert", "{in}", "-o", "out.glb", "--simplify", "1e-4"],
    "convert-colors": ["convert", "{in}", "-o", "out.glb", "--color-weights",
                       "--max-influences", "2"],
    "convert-motion": ["convert", "{in}", "-o", "out.glb", "--motion", str(MIXAMO)],
    "convert-playback": ["convert", "{in}", "-o", "out.glb", "--playback", "pingpong",
                         "--root-motion", "0,0,1", "--interpolation", "step"],
    "convert-verbose": ["convert", "{in}", "-o", "out.glb", "-v"],
    "convert-compress": ["convert", "{in}", "-o", "out.glb", "--compress"],
    "inspect": ["inspect", "{in}"],
    "inspect-json": ["inspect", "{in}", "--json"],
    "inspect-strict": ["inspect", "{in}", "--strict"],
    "preview-still": ["preview", "{in}", "-o", "still.png", *SMALL, "--time", "0.25"],
    "preview-weights": ["preview", "{in}", "-o", "w.png", *SMALL, "--mode", "weights"],
    "preview-joint": ["preview", "{in}", "-o", "j.png", *SMALL, "--mode", "weights",
                      "--joint", "1"],
    "preview-skeleton": ["preview", "{in}", "-o", "s.png", *SMALL, "--mode", "skeleton"],
    "preview-wire": ["preview", "{in}", "-o", "wire.png", *SMALL, "--mode", "wireframe"],
    "preview-sheet": ["preview", "{in}", "-o", "sheet.png", *SMALL, "--sheet", "2x2"],
    "preview-gif": ["preview", "{in}", "-o", "a.gif", *SMALL, "--fps", "4", "--end", "0.75"],
    "preview-fixed": ["preview", "{in}", "-o", "f.gif", *SMALL, "--fps", "4", "--end", "0.5",
                      "--camera-motion", "fixed", "--camera", "side"],
    "preview-methods": ["preview", "{in}", "-o", "m.png", *SMALL, "--method", "lbs,dqs,cor"],
    "preview-page": ["preview", "{in}", "-o", "page.html", *SMALL],
    "bake-plan": ["bake", "{in}", "-o", "c.pc2", *SHORT, "--dry-run"],
    "bake-npz": ["bake", "{in}", "-o", "c.npz", *SHORT],
    "bake-pc2": ["bake", "{in}", "-o", "c.pc2", *SHORT],
    "bake-mdd": ["bake", "{in}", "-o", "c.mdd", *SHORT, "--z-up"],
    "bake-glb": ["bake", "{in}", "-o", "c.glb", *SHORT],
    "bake-gltf": ["bake", "{in}", "-o", "c.gltf", *SHORT, "--normals"],
    "bake-normals": ["bake", "{in}", "-o", "n.npz", *SHORT, "--normals"],
    "bake-dqs": ["bake", "{in}", "-o", "d.npz", *SHORT, "--method", "dqs", "--normals"],
    "bake-cor": ["bake", "{in}", "-o", "r.npz", *SHORT, "--method", "cor"],
    "bake-influences": ["bake", "{in}", "-o", "i.npz", *SHORT, "--max-influences", "2"],
    "quality": ["quality", "{in}", "--fps", "6"],
    "quality-json": ["quality", "{in}", "--fps", "6", "--json", "--method", "dqs"],
    "quality-frames": ["quality", "{in}", "--fps", "4", "--frames", "--method", "cor"],
    "bad-option": ["bake", "{in}", "-o", "x.npz", "--fps", "0"],
    "bad-clip": ["bake", "{in}", "-o", "x.npz", "--clip", "no such clip"],
}

#: Cases that are not one command on one input.
EXTRA: dict[str, list[list[str]]] = {
    "cylinder-default": [["cylinder", "-o", "cyl.glb"]],
    "cylinder-gltf": [["cylinder", "-o", "cyl.gltf", "--weights", "linear"]],
    "monster-files": [["monster", "-o", "m"]],
    "batch": [["batch", "src", "dst", "-j", "1"], ["batch", "src", "dst", "-j", "1"]],
    "batch-bad-scale": [["batch", "src", "dst", "--scale", "-1"]],
    "batch-bad-old-scale": [["batch", "src", "dst", "--bvh-scale", "-1"]],
    "motion-bvh-on-bvh": [
        ["convert", str(MIXAMO), "-o", "m.glb"],
        ["convert", "m.glb", "-o", "r.glb", "--motion", str(BVH / "mocapbank.bvh")],
        ["bake", "r.glb", "-o", "r.pc2", "--fps", "10", "--end", "1"],
        ["convert", "r.glb", "-o", "r.bvh"],
    ],
}


def case_ids(only: str | None) -> list[str]:
    ids = [f"{cmd}:{name}" for name, _, _ in INPUTS for cmd in COMMANDS]
    ids += [f"{name}:-" for name in EXTRA]
    return [i for i in ids if only is None or re.search(only, i)]


def _make_input(name: str, kind: str, what: object, here: Path) -> str:
    from click.testing import CliRunner

    from skin2gltf.cli import cli

    if kind == "file":
        shutil.copy(what, here / Path(what).name)
        return Path(what).name
    if kind == "course":
        for p in FIXTURES.glob("monster.*"):
            shutil.copy(p, here / p.name)
        return "monster.obj"
    result = CliRunner().invoke(cli, ["cylinder", "-o", "cyl.glb", *what])
    assert result.exit_code == 0, result.output
    return "cyl.glb"


def _make_batch_source(here: Path) -> None:
    src = here / "src"
    src.mkdir()
    for p in FIXTURES.glob("monster.*"):
        shutil.copy(p, src / p.name)
    for p in list(GLTF.glob("Simple*.gltf"))[:1] + list(BVH.glob("mocap*.bvh"))[:1]:
        shutil.copy(p, src / p.name)


def _normalise(text: str, here: Path) -> str:
    text = text.replace(str(here.resolve()), "<CASE>").replace(str(here), "<CASE>")
    text = text.replace(str(SHARED.resolve()), "<SHARED>").replace(str(ROOT), "<ROOT>")
    return re.sub(r"in \d+(\.\d+)? ?(ms|s)\b", "in <T>", text)


def _manifest_bytes(p: Path) -> bytes:
    """batch's manifest without what differs from run to run by design: each output's size,
    mtime and inode, and the hash of the tool's own code (any change of the code changes it)."""
    doc = json.loads(p.read_text())
    for entry in doc.get("rigs", {}).values():
        entry.pop("output", None)
        entry.pop("tool", None)
    return json.dumps(doc, sort_keys=True).encode()


def _digest(here: Path, skip: set[str]) -> dict[str, str]:
    out = {}
    for p in sorted(here.rglob("*")):
        rel = p.relative_to(here).as_posix()
        if p.is_file() and rel not in skip:
            data = _manifest_bytes(p) if p.name == ".skin2gltf-batch.json" else p.read_bytes()
            out[rel] = hashlib.sha256(data).hexdigest()[:16]
    return out


def run_case(case: str) -> tuple[str, dict]:
    from click.testing import CliRunner

    from skin2gltf.cli import cli

    cmd, name = case.split(":")
    with tempfile.TemporaryDirectory(prefix="golden-") as tmp:
        here = Path(tmp)
        old = os.getcwd()
        os.chdir(here)
        try:
            if name == "-":
                runs = EXTRA[cmd]
                if cmd.startswith("batch"):
                    _make_batch_source(here)
            else:
                kind, what = next((k, w) for n, k, w in INPUTS if n == name)
                src = _make_input(name, kind, what, here)
                runs = [[a.replace("{in}", src) for a in COMMANDS[cmd]]]
            before = {p.relative_to(here).as_posix() for p in here.rglob("*") if p.is_file()}
            record: dict = {"runs": []}
            for args in runs:
                try:
                    r = CliRunner().invoke(cli, args, catch_exceptions=True)
                    exc = None
                    if r.exception is not None and not isinstance(r.exception, SystemExit):
                        exc = "".join(traceback.format_exception_only(r.exception)).strip()
                    record["runs"].append({
                        "exit": r.exit_code,
                        "stdout": _normalise(r.stdout, here),
                        "stderr": _normalise(r.stderr, here),
                        "exception": exc,
                    })
                except Exception as e:  # noqa: BLE001 - a record, not a crash
                    record["runs"].append({"crash": repr(e)})
            record["files"] = _digest(here, before)
        finally:
            os.chdir(old)
    return case, record


def record(out: Path, only: str | None, jobs: int) -> None:
    ids = case_ids(only)
    results: dict[str, dict] = {}
    # batch starts processes of its own, which a pool's (daemonic) workers may not: the cases
    # that are not one command on one input run here, one after another.
    pooled = [i for i in ids if not i.endswith(":-")]
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(jobs, maxtasksperchild=20) as pool:
        for case, rec in pool.imap_unordered(run_case, pooled):
            results[case] = rec
            print(f"\r{len(results)}/{len(ids)} {case:50.50}", end="", file=sys.stderr, flush=True)
    for case in sorted(set(ids) - set(pooled)):
        results[case] = run_case(case)[1]
    print(file=sys.stderr)
    out.write_text(json.dumps(dict(sorted(results.items())), indent=1) + "\n")
    print(f"{len(results)} cases recorded in {out}")


def compare(a: Path, b: Path) -> int:
    ra, rb = json.loads(a.read_text()), json.loads(b.read_text())
    bad = 0
    for case in sorted(set(ra) & set(rb)):
        if ra[case] != rb[case]:
            bad += 1
            print(f"DIFFERS {case}")
            for key in ("runs", "files"):
                if ra[case].get(key) != rb[case].get(key):
                    print(f"  {key}:\n    before {json.dumps(ra[case].get(key))[:600]}\n"
                          f"    after  {json.dumps(rb[case].get(key))[:600]}")
    only = sorted(set(ra) ^ set(rb))
    for case in only:
        print(f"ONLY IN {'before' if case in ra else 'after'}: {case}")
    same = len(set(ra) & set(rb)) - bad
    print(f"{same} cases identical, {bad} differ, {len(only)} in one record only")
    return 1 if bad else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    r = sub.add_parser("record")
    r.add_argument("out", type=Path)
    r.add_argument("--only", help="regex on case ids (command:input)")
    r.add_argument("--jobs", type=int, default=2)
    c = sub.add_parser("compare")
    c.add_argument("before", type=Path)
    c.add_argument("after", type=Path)
    sub.add_parser("list")
    args = ap.parse_args()
    if args.what == "record":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
        record(args.out, args.only, args.jobs)
        return 0
    if args.what == "list":
        print("\n".join(case_ids(None)))
        return 0
    return compare(args.before, args.after)


if __name__ == "__main__":
    sys.exit(main())
