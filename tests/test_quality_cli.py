"""`skin2gltf quality --json`: the issue's targets on the capped cylinder, r=0.5, L=4."""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import bend as closed

from skin2gltf.cli import cli
from skin2gltf.generate import cylinder


def quality(path, method, fps="1"):
    r = CliRunner().invoke(cli, ["quality", str(path), "--method", method, "--fps", fps,
                                 "--json"])
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout)


@pytest.fixture(scope="module")
def rigs(tmp_path_factory):
    d = tmp_path_factory.mktemp("q")
    bend, twist = d / "bend.glb", d / "twist.glb"
    run = CliRunner().invoke
    assert run(cli, ["cylinder", "-o", str(bend), "--weights", "linear"]).exit_code == 0
    assert run(cli, ["cylinder", "-o", str(twist), "--pose", "twist", "--angles", "0,180",
                     "--playback", "once"]).exit_code == 0
    return bend, twist


def rest_mesh():
    return cylinder(weights="linear").meshes[0].positions


def rest_faces():
    return cylinder(weights="linear").meshes[0].faces


def at(report, t):
    return next(f for f in report["frames"] if abs(f["time"] - t) < 1e-9)


def test_lbs_baseline_at_the_90_degree_bend(rigs):
    r = quality(rigs[0], "lbs")
    assert r["method"] == "lbs"
    f = at(r, 3.0)
    # The mesh moved by the closed-form LBS map (tests/helpers/bend.py), through float32 glTF.
    p, faces, theta = rest_mesh(), rest_faces(), np.pi / 2
    posed = closed.lbs(p, 4.0, theta)
    assert f["volume_ratio"] == pytest.approx(closed.volume(posed, faces) / closed.volume(p, faces),
                                              abs=1e-5)
    assert f["ring_ratio"] == pytest.approx(closed.ring_ratio(posed, p, 4.0, theta, 0.5), abs=1e-5)
    assert at(r, 0.0)["volume_ratio"] == pytest.approx(1.0, abs=1e-9)
    assert set(r["worst"]) == {"volume_ratio_min", "volume_ratio_max", "edge_ratio_min",
                               "edge_ratio_max", "edges_outside_share", "flipped_triangles",
                               "ring_ratio_min", "bulge_max"}


def test_cor_keeps_volume_and_ring_and_bulges_less_than_dqs(rigs):
    cor, dqs = quality(rigs[0], "cor"), quality(rigs[0], "dqs")
    f = at(cor, 3.0)
    assert 0.98 <= f["volume_ratio"] <= 1.02
    assert f["ring_ratio"] >= 0.98
    assert f["bulge"] <= 1.5
    assert cor["worst"]["bulge_max"] <= 1.5
    want = closed.bulge(closed.dqs(rest_mesh(), 4.0, np.pi / 2), 4.0, np.pi / 2, 0.5)
    assert at(dqs, 3.0)["bulge"] == pytest.approx(want, abs=1e-5)


def test_twist_dqs_and_cor_keep_the_ring_lbs_collapses_it(rigs):
    lbs = at(quality(rigs[1], "lbs"), 1.0)
    assert lbs["ring_ratio"] < 0.05  # the candy wrapper
    for method in ("dqs", "cor"):
        assert at(quality(rigs[1], method), 1.0)["ring_ratio"] >= 0.95, method


def test_open_mesh_volume_is_not_applicable(tmp_path):
    p = tmp_path / "open.glb"
    assert CliRunner().invoke(cli, ["cylinder", "-o", str(p), "--no-caps"]).exit_code == 0
    r = quality(p, "lbs")
    assert r["worst"]["volume_ratio_min"] is None and all(
        f["volume_ratio"] is None for f in r["frames"]
    )
    assert r["worst"]["ring_ratio_min"] is not None


def test_monster_has_no_cylinder_metrics_and_text_output(tmp_path):
    from helpers.paths import ROOT

    args = ["quality", str(ROOT / "fixtures" / "monster.obj"), "--fps", "2",
            "--seconds-per-key", "0.25"]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    # The summary only; the cylinder's ring and bulge do not apply and are left out.
    assert lines[0] == "method lbs, 7 frames" and lines[1].startswith("worst: V/V0 ")
    assert len(lines) == 2 and "ring" not in r.stdout and "bulge" not in r.stdout
    assert "n/a" not in r.stdout
    r = CliRunner().invoke(cli, [*args, "--frames"])
    lines = r.stdout.splitlines()
    assert lines[:2] == CliRunner().invoke(cli, args).stdout.splitlines()
    assert lines[2].split() == ["t", "(s)", "V/V0", "edge", "min", "edge", "max", "outside",
                                "flipped"]
    rows = [ln.split() for ln in lines[3:]]
    assert len(rows) == 7  # 0 .. 3 s at 2 fps
    js = json.loads(CliRunner().invoke(cli, [*args, "--json"]).stdout)
    assert js["worst"]["ring_ratio_min"] is None and js["frames"][0]["bulge"] is None
    # Each text row prints its frame's figures (test_quality checks the volumes themselves
    # against an independent evaluation), at the precision shown.
    for row, frame in zip(rows, js["frames"], strict=True):
        assert float(row[0]) == pytest.approx(frame["time"], abs=1e-9)
        digits = len(row[1].partition(".")[2])
        assert float(row[1]) == pytest.approx(frame["volume_ratio"], abs=0.6 * 10.0 ** -digits)
        assert int(row[-1]) == frame["flipped_triangles"]


def test_open_cylinder_text_leaves_the_volume_out(tmp_path):
    p = tmp_path / "open.glb"
    assert CliRunner().invoke(cli, ["cylinder", "-o", str(p), "--no-caps"]).exit_code == 0
    r = CliRunner().invoke(cli, ["quality", str(p), "--fps", "1", "--frames"])
    assert r.exit_code == 0, r.output
    assert "V/V0" not in r.stdout and "ring" in r.stdout
