"""Reader options reach `batch`: given to the run they apply to every rig whose reader takes
them; a sidecar NAME.skin2gltf.json beside a rig overrides them for that rig, and a bad one
fails that rig alone with a line naming the sidecar and the key. Also: `-r` recurses (DST
mirrors SRC), what is not read is listed, `-j 0` is one job per CPU, the rigs' notes show."""

import json
import os

import numpy as np
import pytest
from click.testing import CliRunner
from helpers.gltf_raw import Raw

import skin2gltf.io.load
from skin2gltf.cli import cli
from skin2gltf.generate import cylinder
from skin2gltf.io.course import write_course_rig
from skin2gltf.io.gltf_write import write_gltf

BVH = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 100 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Leg
\t{
\t\tOFFSET 0 -100 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -100 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.5
0 0 0 0 0 0 10 20 30
1 2 3 40 50 60 70 80 90
"""


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def course(folder, name, keys=4):
    rig = cylinder(segments=6, rings=3)
    kt = np.zeros((keys, 3, 3))
    kq = np.tile([0.0, 0.0, 0.0, 1.0], (keys, 3, 1))
    write_course_rig(folder, name, rig.skeleton, rig.meshes[0], kt, kq)


def duration(glb):
    raw = Raw(glb)
    return max(float(raw.accessor(s["input"]).max())
               for a in raw.json["animations"] for s in a["samplers"])


def height(glb):
    """The skeleton's extent along y: the joints' world positions from the nodes' offsets."""
    raw = Raw(glb)
    nodes = raw.json["nodes"]
    ys = []

    def walk(i, y):
        y += nodes[i].get("translation", [0, 0, 0])[1]
        ys.append(y)
        for c in nodes[i].get("children", []):
            walk(c, y)

    for root in raw.json["scenes"][0]["nodes"]:
        walk(root, 0.0)
    return max(ys) - min(ys)


def sidecar(folder, name, options):
    (folder / f"{name}.skin2gltf.json").write_text(json.dumps(options))


def errors(result):
    return [ln for ln in result.stderr.splitlines() if ln.startswith("Error:")]


def test_options_reach_every_rig_of_their_kind_and_a_sidecar_overrides_them(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    course(src, "arm")
    course(src, "leg")
    sidecar(src, "leg", {"seconds-per-key": 0.25, "playback": "once"})
    (src / "walk.bvh").write_text(BVH)
    (src / "run.bvh").write_text(BVH)
    sidecar(src, "run", {"--scale": 0.02, "body": "none"})  # the flag's spelling works too
    write_gltf(cylinder(segments=6, rings=3), src / "tube.glb")  # takes none of them: fine
    r = run("batch", src, dst, "--seconds-per-key", "0.5", "--playback", "pingpong",
            "--scale", "0.01")
    assert r.exit_code == 0, r.output
    assert duration(dst / "arm.glb") == pytest.approx(3.0)  # pingpong: 2 (4 - 1) 0.5 s
    assert duration(dst / "leg.glb") == pytest.approx(0.75)  # once: (4 - 1) 0.25 s
    assert height(dst / "walk.glb") == pytest.approx(2.0, abs=1e-6)  # 200 cm x 0.01
    assert height(dst / "run.glb") == pytest.approx(4.0, abs=1e-6)  # x 0.02
    assert "meshes" in Raw(dst / "walk.glb").json and "meshes" not in Raw(dst / "run.glb").json
    assert "skipped" not in r.stderr  # the sidecars belong to their rigs


def test_a_sidecar_naming_files_reads_them_and_tracks_them(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    course(src, "arm")
    os.replace(src / "arm.skeleton", src / "shared.skeleton")
    os.replace(src / "arm.animations", src / "takes.animations")
    sidecar(src, "arm", {"skeleton": "shared.skeleton", "animations": "takes.animations",
                         "seconds-per-key": 2})
    r = run("batch", src, dst, "-v")
    assert r.exit_code == 0, r.output
    assert duration(dst / "arm.glb") == pytest.approx(8.0)  # loop: 4 keys x 2 s
    assert "skipped" not in r.stderr
    with open(src / "shared.skeleton", "a") as f:
        f.write("# edited\n")
    again = run("batch", src, dst, "-v")
    assert f"converted {src / 'arm.obj'}" in again.stderr


@pytest.mark.parametrize(("options", "message"), [
    ({"seconds-per-kye": 1}, "'seconds-per-kye': not an option (options: animations, body, "
     "interpolation, joint-map, motion, playback, root-motion, scale, seconds-per-key, "
     "skeleton, texture, up); did you mean 'seconds-per-key'?"),
    ({"scale": 0.01}, "'scale': applies to .bvh rigs only, not .obj"),
    ({"playback": "sometimes"},
     "'playback': 'sometimes' is not one of 'loop', 'pingpong', 'once'."),
    ({"seconds-per-key": "soon"}, "'seconds-per-key': 'soon' is not a valid float."),
    ({"seconds-per-key": True}, "'seconds-per-key': true is not a value for it"),
    ({"root-motion": [0, 1]}, "'root-motion': '0.0,1.0' must have 3 comma-separated numbers"),
    ({"skeleton": "../arm.skeleton"}, "'skeleton': '../arm.skeleton' leaves the file's folder "
     "(give a file in the rig's folder, by a name relative to it)"),
    ({"skeleton": "nope.skeleton"}, "'skeleton': File '{src}/nope.skeleton' does not exist."),
    ([1, 2], "expected a JSON object of options, e.g. {\"seconds-per-key\": 0.25}"),
])
def test_a_bad_sidecar_fails_its_rig_alone_naming_the_file_and_the_key(tmp_path, options,
                                                                         message):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    course(src, "arm")
    course(src, "leg")
    sidecar(src, "arm", options)
    r = run("batch", src, dst)
    assert r.exit_code == 1, r.output
    side = src / "arm.skin2gltf.json"
    assert errors(r) == [f"Error: {side}: {message.replace('{src}', str(src))}"]
    assert sorted(p.name for p in dst.glob("*.glb")) == ["leg.glb"]


def test_a_sidecar_that_is_not_json_or_a_value_the_reader_refuses_names_the_sidecar(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    course(src, "arm")
    course(src, "leg")
    (src / "arm.skin2gltf.json").write_text('{"up": "z",\n "playback": }\n')
    sidecar(src, "leg", {"seconds-per-key": -1})
    r = run("batch", src, dst)
    assert r.exit_code == 1, r.output
    bad_json, bad_value = errors(r)
    assert bad_json == f"Error: {src / 'arm.skin2gltf.json'}:2: not valid JSON (Expecting value)"
    # Refused by the option's own check or by the reader: either way the line names the
    # sidecar and the option.
    assert str(src / "leg.skin2gltf.json") in bad_value and "seconds-per-key" in bad_value
    assert "-1" in bad_value and not list(dst.glob("leg.glb"))


def test_bvh_scale_is_the_old_name_of_scale(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    (src / "walk.bvh").write_text(BVH)
    r = run("batch", src, dst, "--bvh-scale", "0.01")
    assert r.exit_code == 0, r.output
    assert "warning: --bvh-scale is deprecated: it is --scale, as for convert" in r.stderr
    assert height(dst / "walk.glb") == pytest.approx(2.0, abs=1e-6)
    assert "--bvh-scale" not in run("batch", "--help").output
    both = run("batch", src, dst, "--bvh-scale", "0.01", "--scale", "1")
    assert both.exit_code == 2
    assert errors(both) == ["Error: --bvh-scale is the old name of --scale: give one"]


def test_without_a_scale_the_reader_decides_and_its_notes_show_per_rig(tmp_path, monkeypatch):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    (src / "walk.bvh").write_text(BVH)
    (src / "run.bvh").write_text(BVH)
    real = skin2gltf.io.load.load_rig

    def noting(path, **options):
        rig = real(path, **options)
        rig.guesses.append("lengths look like centimetres; give --scale to choose")
        rig.warnings.append(f"{path.name} has no mesh")
        return rig

    monkeypatch.setattr(skin2gltf.io.load, "load_rig", noting)
    r = run("batch", src, dst)
    assert r.exit_code == 0, r.output
    notes = [ln for ln in r.stderr.splitlines() if ln.startswith(("note:", "warning:"))]
    assert notes == [  # -j 1: in order
        f"note: {src / 'run.bvh'}: lengths look like centimetres; give --scale to choose",
        "warning: run.bvh has no mesh",
        f"note: {src / 'walk.bvh'}: lengths look like centimetres; give --scale to choose",
        "warning: walk.bvh has no mesh"]
    assert run("batch", src, tmp_path / "quiet", "-q").stderr == ""


def test_recursive_mirrors_subfolders_and_without_it_they_are_listed(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    (src / "a" / "b").mkdir(parents=True)
    (src / ".git").mkdir()
    course(src, "top")
    course(src / "a", "mid")
    course(src / "a" / "b", "low")
    course(src / ".git", "hidden")
    write_gltf(cylinder(segments=6, rings=3), src / "top.glb")  # loses to top.obj
    (src / "notes.txt").write_text("not a rig")
    (src / "orphan.skin2gltf.json").write_text("{}")
    (src / ".top.glb.k2j4.part").write_text("a writer's temporary file")
    (src / "a" / "mid.glb.part").write_text("half a file")
    flat = run("batch", src, dst)
    assert flat.exit_code == 0, flat.output
    assert sorted(p.relative_to(dst).as_posix() for p in dst.rglob("*.glb")) == ["top.glb"]
    assert [ln for ln in flat.stderr.splitlines() if ln.startswith("note: skipped")] == [
        f"note: skipped {src / 'top.glb'}: top.obj makes the output top.glb",
        f"note: skipped {src / 'notes.txt'}: not a rig (.txt) and read by none",
        f"note: skipped {src / 'orphan.skin2gltf.json'}: a sidecar for no rig orphan.*",
        f"note: skipped folder {src / 'a'}: give -r to convert the rigs in subfolders"]
    deep = run("batch", src, dst, "-r", "-v")
    assert deep.exit_code == 0, deep.output
    assert sorted(p.relative_to(dst).as_posix() for p in dst.rglob("*.glb")) == [
        "a/b/low.glb", "a/mid.glb", "top.glb"]
    assert f"note: skipped {src / 'a' / 'mid.glb.part'}: not a rig (.part) and read by none" \
        in deep.stderr.splitlines()
    assert "hidden" not in deep.stderr and "k2j4" not in deep.stderr
    # Same names in different folders are different rigs, each with its own record.
    assert run("batch", src, dst, "-r", "-v").stderr.splitlines()[-1] == (
        "batch: 0 rigs converted, 3 up to date, 0 failed (of 3)")


def test_jobs_0_is_one_job_per_cpu(tmp_path, monkeypatch):
    import skin2gltf.workers

    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    for name in ("a", "b", "c"):
        course(src, name)
    sizes = []
    real = skin2gltf.workers.WorkerPool.__init__

    def init(self, size, *args, **kw):
        sizes.append(size)
        real(self, size, *args, **kw)

    monkeypatch.setattr(skin2gltf.workers.WorkerPool, "__init__", init)
    r = run("batch", src, dst, "-j", "0")
    assert r.exit_code == 0, r.output
    assert sizes == [min(3, len(os.sched_getaffinity(0)))]
    assert sorted(p.name for p in dst.glob("*.glb")) == ["a.glb", "b.glb", "c.glb"]


@pytest.mark.parametrize("value", ["1e308", "-1", "0"])
def test_seconds_per_key_is_checked_as_convert_checks_it(tmp_path, value):
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.mkdir()
    r = CliRunner().invoke(cli, ["batch", str(src), str(dst), "--seconds-per-key", value])
    assert r.exit_code == 2
    assert "is not a time between keys" in r.stderr
