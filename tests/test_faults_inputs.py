"""Faults from what an input names or asks for (issue 27: points 2, 3, 4 and 9).

- Confinement: a file an input names (glTF buffers and images, ``mtllib``, ``map_Kd``, the
  ``.skeleton``/``.animations`` and ``RIG.png`` found beside an OBJ) is read only if its real
  path stays inside the input's folder, unless ``--allow-outside``; and only a regular file.
- FIFOs: such a name on a FIFO is refused before it is read; the CLI runs in a subprocess with
  a timeout, so a regression hangs nothing.
- Deep chains: the work of convert, inspect and bake grows linearly with the joints of one
  chain (the worst case for a walk to the root), measured as operation counts at n and 4n,
  never by a clock.
- Image bombs and oversize previews: refused from the header or the options before anything
  of that size is allocated, with the limit and ``--allow-large`` named.

Each refusal is one ``Error:`` line, exit status 2 and no output file.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from skin2gltf import limits as limits_module
from skin2gltf.cli import cli
from skin2gltf.limits import Budget, Limits

ROOT = Path(__file__).resolve().parents[1]
SECRET = b"TOP SECRET: the bytes of a file outside the input's folder"
OUTSIDE = "leads outside the input's folder (through a symbolic link); --allow-outside reads it"


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def refused(result, *needles: str) -> str:
    """The one Error: line of a refused command (exit 2), which holds every needle."""
    assert result.exit_code == 2, (result.exit_code, result.output)
    line = result.stderr.strip()
    assert line.startswith("Error: ") and "\n" not in line, result.stderr
    for needle in needles:
        assert needle in line, line
    return line


# ---- inputs built in code ------------------------------------------------------------------


def png_bytes(width: int, height: int, pixels: bytes | None = None) -> bytes:
    """A PNG written by hand (no Pillow): 8-bit RGB of ``width`` x ``height``. ``pixels`` (the
    RGB bytes, row by row) are stored when given; otherwise one short row, so that the header
    may claim any size while the file stays tiny."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    if pixels is None:
        raw = b"\0" + b"\0\0\0" * 4
    else:
        stride = 3 * width
        raw = b"".join(b"\0" + pixels[r * stride:(r + 1) * stride] for r in range(height))
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw))
            + chunk(b"IEND", b""))


#: An image outside the input's folder: a 4 x 4 PNG holding the secret's bytes as pixels.
SECRET_PNG = png_bytes(4, 4, (SECRET * 2)[:48])


def textured_obj(folder: Path, name: str = "tri", texture: bytes | None = None) -> Path:
    """A course rig ``name``.obj (one textured triangle, weighted to joint 0) with its
    ``name``.skeleton (one joint), and ``name``.png beside it when ``texture`` is given."""
    folder.mkdir(parents=True, exist_ok=True)
    obj = folder / f"{name}.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n"
                   "sk 0 1\nsk 0 1\nsk 0 1\n")
    (folder / f"{name}.skeleton").write_text("-1 0 0 0 0 0 0 1\n")
    if texture is not None:
        (folder / f"{name}.png").write_bytes(texture)
    return obj


def gltf_with_files(folder: Path, image: str | None = "tex.png") -> Path:
    """``tri.gltf`` beside its ``tri.bin`` in ``folder``, its one texture the external file
    ``image`` (written as a 4x4 PNG unless it exists), made by our converter from an OBJ."""
    src = textured_obj(folder / "src", texture=png_bytes(4, 4, bytes(range(48))))
    assert run("convert", src, "-o", folder / "tri.gltf").exit_code == 0
    js = json.loads((folder / "tri.gltf").read_text())
    # The writer names the buffer by its content (tri.<hash8>.bin); the cases below want a
    # plain name to link, swap and replace.
    os.replace(folder / js["buffers"][0]["uri"], folder / "tri.bin")
    js["buffers"][0]["uri"] = "tri.bin"
    if image is not None:
        js["images"] = [{"uri": image}]
        if not (folder / image).exists() and not (folder / image).is_symlink():
            (folder / image).write_bytes(png_bytes(4, 4, bytes(range(48))))
    (folder / "tri.gltf").write_text(json.dumps(js))
    return folder / "tri.gltf"


@pytest.fixture
def secret(tmp_path) -> Path:
    """A file outside the input folder ``tmp_path / 'in'`` (which is created)."""
    (tmp_path / "in").mkdir()
    (tmp_path / "secret").mkdir()
    path = tmp_path / "secret" / "key.txt"
    path.write_bytes(SECRET)
    return path


# ---- symbolic links ------------------------------------------------------------------------


def test_a_buffer_linked_inside_the_folder_is_read(tmp_path):
    gltf = gltf_with_files(tmp_path / "in")
    (tmp_path / "in" / "data").mkdir()
    os.replace(tmp_path / "in" / "tri.bin", tmp_path / "in" / "data" / "tri.bin")
    (tmp_path / "in" / "tri.bin").symlink_to("data/tri.bin")
    out = tmp_path / "out.glb"
    assert run("convert", gltf, "-o", out).exit_code == 0
    assert out.stat().st_size > 0


def test_a_buffer_linked_outside_is_refused_naming_its_uri(tmp_path, secret):
    gltf = gltf_with_files(tmp_path / "in")
    os.replace(tmp_path / "in" / "tri.bin", secret.parent / "tri.bin")
    (tmp_path / "in" / "tri.bin").symlink_to("../secret/tri.bin")
    out = tmp_path / "out.glb"
    refused(run("convert", gltf, "-o", out), f"{gltf}: /buffers/0/uri: 'tri.bin' {OUTSIDE}")
    assert not out.exists()
    # The user who means it: --allow-outside reads it.
    assert run("convert", gltf, "-o", out, "--allow-outside").exit_code == 0
    assert out.exists()


def test_an_image_linked_outside_is_refused_and_allow_outside_reads_it(tmp_path, secret):
    gltf = gltf_with_files(tmp_path / "in", image="tex.png")
    (tmp_path / "in" / "tex.png").unlink()
    secret.write_bytes(SECRET_PNG)
    (tmp_path / "in" / "tex.png").symlink_to(os.path.relpath(secret, tmp_path / "in"))
    out = tmp_path / "out.glb"
    for command in (["convert", gltf, "-o", out], ["inspect", gltf]):
        refused(run(*command), f"{gltf}: /images/0/uri: 'tex.png' {OUTSIDE}")
    assert not out.exists()
    assert run("convert", gltf, "-o", out, "--allow-outside").exit_code == 0
    assert SECRET_PNG in out.read_bytes()  # what the user asked for, and only then


def test_a_folder_linked_outside_is_refused_too(tmp_path, secret):
    (tmp_path / "in" / "sub").symlink_to("../secret", target_is_directory=True)
    gltf = gltf_with_files(tmp_path / "in", image="sub/key.txt")
    refused(run("inspect", gltf), "/images/0/uri: 'sub/key.txt' " + OUTSIDE)


def test_a_link_out_to_a_fifo_is_refused_even_with_allow_outside(tmp_path, secret):
    gltf = gltf_with_files(tmp_path / "in")
    os.mkfifo(secret.parent / "pipe")
    (tmp_path / "in" / "tri.bin").unlink()
    (tmp_path / "in" / "tri.bin").symlink_to("../secret/pipe")
    refused(run("inspect", gltf, "--allow-outside"),
            "/buffers/0/uri: 'tri.bin' is a FIFO (named pipe), not a regular file")


def _mtl_rig(folder: Path) -> Path:
    obj = textured_obj(folder, "rig")
    obj.write_text("mtllib look.mtl\nusemtl skin\n" + obj.read_text())
    (folder / "look.mtl").write_text("newmtl skin\nKd 1 0 0\nmap_Kd tex.png\n")
    (folder / "tex.png").write_bytes(png_bytes(4, 4, bytes(range(48))))
    return obj


def test_map_kd_linked_outside_is_refused(tmp_path, secret):
    obj = _mtl_rig(tmp_path / "in")
    assert run("inspect", obj).exit_code == 0  # as made, it reads
    (tmp_path / "in" / "tex.png").unlink()
    secret.write_bytes(SECRET_PNG)
    (tmp_path / "in" / "tex.png").symlink_to("../secret/key.txt")
    out = tmp_path / "out.glb"
    refused(run("convert", obj, "-o", out),
            f"{tmp_path / 'in' / 'look.mtl'}:3: {tmp_path / 'in' / 'tex.png'}: {OUTSIDE}")
    assert not out.exists()
    assert run("convert", obj, "-o", out, "--allow-outside").exit_code == 0
    assert SECRET_PNG in out.read_bytes()


def test_an_mtllib_linked_outside_is_refused(tmp_path, secret):
    obj = _mtl_rig(tmp_path / "in")
    os.replace(tmp_path / "in" / "look.mtl", secret.parent / "look.mtl")
    (tmp_path / "in" / "look.mtl").symlink_to("../secret/look.mtl")
    refused(run("inspect", obj), f"{obj}:1: mtllib: {tmp_path / 'in' / 'look.mtl'}: {OUTSIDE}")


def test_the_texture_found_beside_an_obj_is_confined(tmp_path, secret):
    obj = textured_obj(tmp_path / "in", "rig")
    (tmp_path / "in" / "rig.png").symlink_to("../secret/key.txt")
    out = tmp_path / "out.glb"
    refused(run("convert", obj, "-o", out), f"{tmp_path / 'in' / 'rig.png'}: {OUTSIDE}")
    assert not out.exists()
    # Given explicitly, the same file is the user's choice.
    assert run("convert", obj, "-o", out, "--texture", tmp_path / "in" / "rig.png").exit_code == 0


def test_a_skeleton_found_by_name_is_confined_but_one_given_is_read(tmp_path, secret):
    obj = textured_obj(tmp_path / "in", "rig")
    os.replace(tmp_path / "in" / "rig.skeleton", secret.parent / "rig.skeleton")
    (tmp_path / "in" / "rig.skeleton").symlink_to("../secret/rig.skeleton")
    out = tmp_path / "out.glb"
    refused(run("convert", obj, "-o", out), f"{tmp_path / 'in' / 'rig.skeleton'}: {OUTSIDE}")
    assert not out.exists()
    given = tmp_path / "in" / "rig.skeleton"
    assert run("convert", obj, "-o", out, "--skeleton", given).exit_code == 0
    assert run("convert", obj, "-o", out, "--allow-outside").exit_code == 0


def test_animations_found_by_name_are_confined(tmp_path, secret):
    obj = textured_obj(tmp_path / "in", "rig")
    (secret.parent / "rig.animations").write_text("0 0 0 0 0 0 1\n")
    (tmp_path / "in" / "rig.animations").symlink_to("../secret/rig.animations")
    refused(run("inspect", obj), f"{tmp_path / 'in' / 'rig.animations'}: {OUTSIDE}")


# ---- FIFOs: refused before they are read (a subprocess with a timeout: never a hang) --------


def _cli_subprocess(*args, timeout: float = 120.0) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PYOPENGL_PLATFORM": "osmesa"}
    return subprocess.run([sys.executable, "-m", "skin2gltf.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=env)


def _fifo_gltf_buffer(d: Path) -> tuple[Path, str]:
    gltf = gltf_with_files(d)
    (d / "tri.bin").unlink()
    os.mkfifo(d / "tri.bin")
    return gltf, "/buffers/0/uri: 'tri.bin' is a FIFO (named pipe), not a regular file"


def _fifo_gltf_image(d: Path) -> tuple[Path, str]:
    gltf = gltf_with_files(d, image="pipe.png")
    (d / "pipe.png").unlink()
    os.mkfifo(d / "pipe.png")
    return gltf, "/images/0/uri: 'pipe.png' is a FIFO (named pipe), not a regular file"


def _fifo_map_kd(d: Path) -> tuple[Path, str]:
    obj = _mtl_rig(d)
    (d / "tex.png").unlink()
    os.mkfifo(d / "tex.png")
    return obj, f"look.mtl:3: {d / 'tex.png'}: is a FIFO (named pipe), not a regular file"


def _fifo_mtllib(d: Path) -> tuple[Path, str]:
    obj = _mtl_rig(d)
    (d / "look.mtl").unlink()
    os.mkfifo(d / "look.mtl")
    return obj, f"mtllib: {d / 'look.mtl'}: is a FIFO (named pipe), not a regular file"


def _fifo_skeleton(d: Path) -> tuple[Path, str]:
    obj = textured_obj(d, "rig")
    (d / "rig.skeleton").unlink()
    os.mkfifo(d / "rig.skeleton")
    return obj, f"{d / 'rig.skeleton'}: is a FIFO (named pipe), not a regular file"


def _fifo_texture(d: Path) -> tuple[Path, str]:
    obj = textured_obj(d, "rig")
    os.mkfifo(d / "rig.png")
    return obj, f"{d / 'rig.png'}: is a FIFO (named pipe), not a regular file"


@pytest.mark.parametrize("make", [_fifo_gltf_buffer, _fifo_gltf_image, _fifo_map_kd,
                                  _fifo_mtllib, _fifo_skeleton, _fifo_texture],
                         ids=lambda f: f.__name__[6:])
def test_a_fifo_named_by_an_input_is_refused_without_hanging(tmp_path, make):
    source, expected = make(tmp_path / "in")
    out = tmp_path / "out.glb"
    try:
        done = _cli_subprocess("convert", source, "-o", out)
    except subprocess.TimeoutExpired:
        pytest.fail(f"convert {source.name} hangs on a FIFO")
    assert done.returncode == 2, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and expected in lines[0], lines
    assert done.stdout == "" and not out.exists()


def test_a_file_swapped_for_a_fifo_after_the_check_is_refused_on_the_descriptor(tmp_path,
                                                                               monkeypatch):
    """The race between the check of the path and the open: the open neither blocks nor
    reads, and the open descriptor is checked again."""
    import threading

    from skin2gltf.io import files

    os.mkfifo(tmp_path / "late.bin")
    monkeypatch.setattr(files, "confined_path", lambda path, folder, allow=False: Path(path))
    outcome: list[BaseException | bytes] = []

    def read() -> None:
        try:
            outcome.append(files.read_confined(tmp_path / "late.bin", tmp_path))
        except BaseException as e:  # noqa: BLE001 - handed to the test thread
            outcome.append(e)

    worker = threading.Thread(target=read, daemon=True)
    worker.start()
    worker.join(30)
    assert outcome, "reading a FIFO blocked"
    assert isinstance(outcome[0], files.InputFileError)
    assert str(outcome[0]) == "is a FIFO (named pipe), not a regular file"


# ---- deep chains: linear work, counted --------------------------------------------------------


class Work:
    """Operations done by skin2gltf's own code while active: every line it executes, plus, for
    each call it makes to a list method that is linear in the list (``index``, ``count``,
    ``remove``, ``insert``), the list's length. Deterministic: no clock is read."""

    LINEAR = frozenset({"index", "count", "remove", "insert"})

    def __init__(self) -> None:
        self.count = 0
        self.package = str(ROOT / "skin2gltf")

    def _ours(self, frame) -> bool:
        return frame.f_code.co_filename.startswith(self.package)

    def _trace(self, frame, event, arg):
        if not self._ours(frame):
            return None
        return self._line

    def _line(self, frame, event, arg):
        if event == "line":
            self.count += 1
        return self._line

    def _profile(self, frame, event, arg):
        if event == "c_call" and getattr(arg, "__name__", "") in self.LINEAR:
            owner = getattr(arg, "__self__", None)
            if isinstance(owner, list) and self._ours(frame):
                self.count += len(owner)

    def __enter__(self) -> Work:
        # A coverage or debugger hook is put back afterwards (it misses only what is counted).
        self._saved = sys.gettrace(), sys.getprofile()
        sys.settrace(self._trace)
        sys.setprofile(self._profile)
        return self

    def __exit__(self, *exc) -> None:
        sys.settrace(self._saved[0])
        sys.setprofile(self._saved[1])


def chain_bvh(n: int) -> str:
    """``n`` nested joints, each 1 cm above its parent, and 2 frames."""
    lines = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0",
             "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    for j in range(1, n):
        lines += [f"JOINT j{j}", "{", "OFFSET 0 0.01 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["End Site", "{", "OFFSET 0 0.01 0", "}"] + ["}"] * n
    frame = " ".join(["0"] * (6 + 3 * (n - 1)))
    return "\n".join([*lines, "MOTION", "Frames: 2", "Frame Time: 0.04", frame, frame]) + "\n"


def chain_course(folder: Path, n: int) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "chain.skeleton").write_text("".join(f"{j - 1} 0 0 0.01 0 0 0 1\n"
                                                   for j in range(n)))
    (folder / "chain.animations").write_text(
        "".join("0 0 0 0 0 0 1\n" for _ in range(n)) + "\n"
        + "".join("0 0 0 0 0 0.0998334 0.9950042\n" for _ in range(n)))
    obj = folder / "chain.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nsk 0 1\nsk 0 1\nsk 0 1\n")
    return obj


def _deep_inputs(folder: Path, n: int) -> dict[str, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "chain.bvh").write_text(chain_bvh(n))
    obj = chain_course(folder / "course", n)
    assert run("convert", folder / "chain.bvh", "-o", folder / "chain.glb").exit_code == 0
    return {"bvh": folder / "chain.bvh", "obj": obj, "glb": folder / "chain.glb"}


DEEP_COMMANDS = {
    "convert": lambda src, d: ["convert", src, "-o", d / "out.glb"],
    "inspect": lambda src, d: ["inspect", src],
    "bake": lambda src, d: ["bake", src, "-o", d / "out.npz"],
}


@pytest.fixture(scope="module")
def deep_work(tmp_path_factory) -> dict[tuple[str, str], tuple[int, int]]:
    """Operations of each command on each input at n = 150 and 4n = 600 joints in one chain
    (after a warm-up run at 8 joints, so that imports and compilations are not counted)."""
    work: dict[tuple[str, str], list[int]] = {}
    for n in (8, 150, 600):
        d = tmp_path_factory.mktemp(f"deep{n}")
        for kind, src in _deep_inputs(d, n).items():
            for name, command in DEEP_COMMANDS.items():
                with Work() as w:
                    result = run(*command(src, d))
                assert result.exit_code == 0, (kind, name, n, result.output)
                if n != 8:
                    work.setdefault((kind, name), []).append(w.count)
    return {k: (v[0], v[1]) for k, v in work.items()}


@pytest.mark.parametrize("name", DEEP_COMMANDS)
@pytest.mark.parametrize("kind", ["bvh", "obj", "glb"])
def test_work_on_a_deep_chain_is_linear_in_its_joints(deep_work, kind, name):
    small, large = deep_work[(kind, name)]
    # Linear work is 4 times as much for 4 times the joints (less: part of it is fixed); a
    # walk to the root from every joint makes it 16 times.
    assert large / small < 5.0, (kind, name, small, large)


class CountingParents(np.ndarray):
    """A ``parents`` array that counts the elements every numpy operation on it touches."""

    touched = 0

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        CountingParents.touched += self.size
        args = [np.asarray(a) if isinstance(a, CountingParents) else a for a in inputs]
        return getattr(ufunc, method)(*args, **kwargs)


def _chain_rig(n: int):
    from skin2gltf.rig import Mesh, Rig, Skeleton, Skin

    sk = Skeleton([f"j{j}" for j in range(n)], np.arange(n) - 1, np.zeros((n, 3)),
                  np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)))
    sk.translations[1:, 1] = 0.01
    tri = Mesh("tri", np.eye(3), np.array([[0, 1, 2]]), np.zeros((3, 1), dtype=np.int64),
               np.ones((3, 1)))
    return Rig("chain", sk, [Skin(np.arange(n), np.tile(np.eye(4), (n, 1, 1)))], [tri])


def _gltf_nodes(rig) -> None:
    from skin2gltf.io.gltf_write import build_document

    doc, _ = build_document(rig)
    n = len(rig.skeleton)
    assert doc["skins"][0]["skeleton"] == 0 and doc["nodes"][n - 2]["children"] == [n - 1]


def _bvh_text(rig) -> None:
    from skin2gltf.io.bvh import format_bvh

    text = format_bvh(rig.skeleton, None)
    assert text.count("JOINT ") == len(rig.skeleton) - 1


@pytest.mark.parametrize("write", [_gltf_nodes, _bvh_text], ids=["gltf", "bvh"])
def test_writing_a_deep_chain_touches_each_parent_a_bounded_number_of_times(write):
    """The writers' children lists and skeleton root: a few passes over ``parents``, not one
    pass per node (numpy's loops are invisible to the line count above)."""
    n = 2000
    rig = _chain_rig(n)
    rig.skeleton.parents = rig.skeleton.parents.view(CountingParents)
    CountingParents.touched = 0
    write(rig)
    assert CountingParents.touched <= 8 * n  # a pass per node would be n * n


def test_the_skeleton_root_is_the_lowest_common_ancestor():
    from skin2gltf.rig import common_ancestor

    #      0         5
    #    1   2       6
    #   3 4
    parents = np.array([-1, 0, 0, 1, 1, -1, 5])
    assert common_ancestor(parents, [3, 4]) == 1
    assert common_ancestor(parents, [3, 2]) == 0
    assert common_ancestor(parents, [1, 3]) == 1
    assert common_ancestor(parents, [4]) == 4
    assert common_ancestor(parents, [3, 6]) is None
    assert common_ancestor(parents, []) is None


# ---- image bombs and oversize previews --------------------------------------------------------


def test_a_png_claiming_2_to_the_31_pixels_a_side_is_refused_from_its_header(tmp_path):
    bomb = png_bytes(2**31 - 1, 2**31 - 1)
    assert len(bomb) < 100
    obj = textured_obj(tmp_path / "in", "rig", texture=bomb)
    glb = tmp_path / "rig.glb"
    assert run("convert", obj, "-o", glb).exit_code == 0  # carried as bytes, never decoded
    out = tmp_path / "rig.png"
    for source in (obj, glb):
        refused(run("preview", source, "-o", out, "--size", "32x32"),
                f"{source}: image 0: 2,147,483,647 x 2,147,483,647 = ",
                "more than the limit of 67,108,864 pixels a texture", "--allow-large")
        assert not out.exists()
    info = run("inspect", glb, "--json")
    assert json.loads(info.stdout)["images"][0]["size"] == [2**31 - 1, 2**31 - 1]


def test_an_81_megapixel_texture_is_beyond_the_default_limit(tmp_path):
    obj = textured_obj(tmp_path / "in", "rig", texture=png_bytes(9000, 9000))
    out = tmp_path / "rig.png"
    refused(run("preview", obj, "-o", out, "--size", "32x32"),
            "image 0: 9,000 x 9,000 = 81,000,000 pixels is more than the limit", "--allow-large")
    assert not out.exists()


def test_allow_large_lifts_the_texture_limits(tmp_path, monkeypatch):
    monkeypatch.setattr(limits_module, "DEFAULT", Limits(image_pixels=15))
    obj = textured_obj(tmp_path / "in", "rig", texture=png_bytes(4, 4, bytes(range(48))))
    out = tmp_path / "rig.png"
    refused(run("preview", obj, "-o", out, "--size", "32x32"),
            "image 0: 4 x 4 = 16 pixels is more than the limit of 15 pixels a texture (by 1)")
    assert run("preview", obj, "-o", out, "--size", "32x32", "--allow-large").exit_code == 0
    assert out.exists()


def test_decoded_textures_are_charged_against_texture_bytes():
    from skin2gltf.io.images import decode_image
    from skin2gltf.limits import LimitError

    data = png_bytes(4, 4, bytes(range(48)))
    budget = Budget(Limits(texture_bytes=100))
    rgba = decode_image(data, "image 0", budget)
    assert rgba.shape == (4, 4, 4) and rgba[0, 1].tolist() == [3, 4, 5, 255]
    with pytest.raises(LimitError, match=r"^image 1: 128 bytes of decoded textures in all is "
                                         r"more than the limit of 100 \(by 28\); --allow-large"):
        decode_image(data, "image 1", budget)


@pytest.fixture(scope="module")
def cylinder(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("cyl") / "cylinder.glb"
    assert run("cylinder", "-o", out).exit_code == 0
    return out


@pytest.mark.parametrize("args, asked, pixels", [
    (["--sheet", "20x20", "--size", "2000x2000"], "--sheet 20x20 --size 2000x2000",
     "400 x 2,000 x 2,000 = 1,600,000,000 pixels"),
    (["--size", "20000x20000"], "--size 20000x20000", "1 x 20,000 x 20,000 = 400,000,000"),
    (["--sheet", "4x4", "--size", "1000x1000", "--method", "lbs,dqs"],
     "--sheet 4x4 --size 1000x1000 --method lbs,dqs", "32 x 1,000 x 1,000 = 32,000,000"),
], ids=["sheet", "still", "methods"])
def test_an_oversize_preview_is_refused_before_it_renders(tmp_path, cylinder, monkeypatch, args,
                                                          asked, pixels):
    if "--method" in asked:  # 32 megapixels: under the default, over this one
        monkeypatch.setattr(limits_module, "DEFAULT", Limits(output_pixels=31_000_000))
    out = tmp_path / "sheet.png"
    refused(run("preview", cylinder, "-o", out, *args), f"Error: {asked}: {pixels}",
            "pixels to render, more than the limit of", "--allow-large renders it anyway")
    assert not out.exists()


def test_an_oversize_movie_is_refused_before_it_renders(tmp_path, cylinder):
    out = tmp_path / "clip.gif"
    refused(run("preview", cylinder, "-o", out, "--size", "1920x1080", "--fps", "100"),
            "Error: --size 1920x1080 --fps 100: ", " x 1,920 x 1,080 = ",
            "more than the limit of 268,435,456", "--allow-large")
    assert not out.exists()


def test_a_preview_that_would_pose_too_much_is_refused_before_posing(tmp_path, cylinder,
                                                                     monkeypatch):
    """All frames are posed at once (a still is framed over 48 of them): a rig of a million
    joints would hold gigabytes of matrices. The cylinder under a 500 kB limit stands in."""
    monkeypatch.setattr(limits_module, "DEFAULT", Limits(decoded_bytes=500_000))
    assert run("inspect", cylinder).exit_code == 0  # reading it is within that limit
    out = tmp_path / "still.png"
    refused(run("preview", cylinder, "-o", out, "--size", "32x32"),
            f"Error: {cylinder}: posing ", " frames of 4 nodes and 458 vertices takes about ",
            "more than the limit of 500,000", "--allow-large poses it anyway")
    assert not out.exists()
