"""Atomic output: nothing half written, and several files all or nothing."""

import os

import pytest

from skin2gltf.errors import Skin2GltfError
from skin2gltf.io import atomic


def test_failed_fill_leaves_the_old_file(tmp_path):
    p = tmp_path / "a.bin"
    p.write_bytes(b"old")

    def fill(f):
        f.write(b"half")
        raise OSError(28, "No space left on device")

    with pytest.raises(Skin2GltfError, match="a.bin: cannot write: No space left"):
        atomic.write_atomic(p, fill)
    assert p.read_bytes() == b"old" and sorted(os.listdir(tmp_path)) == ["a.bin"]


def test_a_failed_second_rename_undoes_the_first(tmp_path, monkeypatch):
    a, b = tmp_path / "x.bin", tmp_path / "x.gltf"
    a.write_bytes(b"old bin")
    b.write_bytes(b"old gltf")
    real = os.replace
    calls = []

    def flaky(src, dst):
        calls.append(dst)
        if str(dst) == str(b) and str(src).endswith(".part"):
            raise OSError(13, "Permission denied")
        return real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", flaky)
    with pytest.raises(Skin2GltfError, match="x.gltf: cannot write"):
        atomic.write_many_atomic([(a, lambda f: f.write(b"new bin")),
                                 (b, lambda f: f.write(b"new gltf"))])
    monkeypatch.setattr(atomic.os, "replace", real)
    assert a.read_bytes() == b"old bin" and b.read_bytes() == b"old gltf"
    assert sorted(os.listdir(tmp_path)) == ["x.bin", "x.gltf"]


def test_new_files_get_the_usual_mode(tmp_path):
    p = tmp_path / "m.txt"
    atomic.write_bytes_atomic(p, b"x")
    umask = os.umask(0)
    os.umask(umask)
    assert (p.stat().st_mode & 0o777) == (0o666 & ~umask)
