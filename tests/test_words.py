"""Counted nouns agree with their number."""

from click.testing import CliRunner

from skin2gltf.cli import cli
from skin2gltf.words import count, plural


def test_count_agrees():
    assert count(1, "joint") == "1 joint" and count(2, "joint") == "2 joints"
    assert count(0, "influence") == "0 influences" and count(1, "influence") == "1 influence"
    assert count(1, "vertex") == "1 vertex" and count(3, "vertex") == "3 vertices"
    assert count(1_200, "byte") == "1,200 bytes" and count(1, "sk line") == "1 sk line"
    assert plural(2, "mesh") == "meshes" and plural(2, "datum", "data") == "data"


def test_messages_with_one_of_something(tmp_path):
    obj, skel = tmp_path / "one.obj", tmp_path / "one.skeleton"
    skel.write_text("-1 0 0 0 0 0 0 1\n")
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nsk 0 1\nsk 0 1\nf 1 2 3\n")
    r = CliRunner().invoke(cli, ["inspect", str(obj)])
    assert r.stderr.splitlines() == [f"Error: {obj}:6: end of file: 2 sk lines for 3 v lines"]
    obj.write_text("v 0 0 0\nsk 0 1\nf 1 1 2\n")
    r = CliRunner().invoke(cli, ["inspect", str(obj)])
    assert "(1 v line so far)" in r.stderr
