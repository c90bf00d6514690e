"""Cache headers and the cache reader at their edges: hand-packed files (``struct``, from the
layouts in :mod:`skin2gltf.io.caches`' docstring), exact error messages and boundary values."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from skin2gltf.bake import bake_cache
from skin2gltf.errors import Skin2GltfError
from skin2gltf.evaluate import bake_chunks
from skin2gltf.io import caches

PC2 = struct.Struct("<12siiffi")


def pc2_bytes(version=1, points=2, start=0.0, rate=1.0, samples=3, magic=b"POINTCACHE2\0",
              body=None):
    head = PC2.pack(magic, version, points, start, rate, samples)
    if body is None:
        body = bytes(12 * max(points, 0) * max(samples, 0))
    return head + body


def message(path, **kwargs) -> str:
    with pytest.raises(Skin2GltfError) as e:
        caches.read_cache(path, **kwargs)
    return str(e.value)


# --- pc2_header ---------------------------------------------------------------------------------


def test_pc2_header_of_one_sample_has_rate_one():
    # One sample has no spacing: the rate is 1 frame; start frame = 0.25 s * 8 fps = 2.
    magic, version, points, start, rate, samples = PC2.unpack(
        caches.pc2_header(np.array([0.25]), 7, 8.0))
    assert (magic, version, points, start, rate, samples) == (b"POINTCACHE2\0", 1, 7, 2.0, 1.0, 1)


def test_pc2_header_of_two_samples_has_their_rate():
    # 0.5 s apart at 10 fps: 5 frames between samples, first at frame 1.
    _, _, _, start, rate, samples = PC2.unpack(caches.pc2_header(np.array([0.1, 0.6]), 3, 10.0))
    assert (start, samples) == (pytest.approx(1.0), 2)
    assert rate == pytest.approx(5.0)


def test_pc2_spacing_tolerance_is_inclusive_and_absolute_below_one_second():
    # steps 2**-22 and 2**-22 + 1e-6: their spread is exactly 1e-6 (all times below 1 s, so
    # the tolerance is 1e-6 * 1), which is still taken as even.
    x = 2.0**-22
    t = np.array([0.0, x, 2 * x + 1e-6])
    assert np.ptp(np.diff(t)) == 1e-6
    _, _, _, _, rate, samples = PC2.unpack(caches.pc2_header(t, 1, 1.0))
    assert samples == 3 and rate == pytest.approx((2 * x + 1e-6) / 2)
    # A spread of 1.5e-6 below 1 s is uneven: exact message.
    with pytest.raises(Skin2GltfError) as e:
        caches.pc2_header(np.array([0.0, 0.25, 0.5 + 1.5e-6]), 1, 30.0)
    assert str(e.value) == ".pc2: times must be evenly spaced (pc2 stores one sample rate)"


def test_pc2_spacing_tolerance_grows_with_the_times():
    # Around 100 s the tolerance is 1e-4: float noise of 1e-6 in a step is even.
    t = np.array([98.0, 99.0, 100.0 + 1e-6])
    _, _, _, start, rate, _ = PC2.unpack(caches.pc2_header(t, 1, 2.0))
    assert start == 196.0 and rate == pytest.approx(2.0)
    with pytest.raises(Skin2GltfError, match="evenly spaced"):
        caches.pc2_header(np.array([98.0, 99.0, 100.0 + 1e-3]), 1, 2.0)


# --- read_cache: .pc2 ---------------------------------------------------------------------------


def test_read_pc2_times_and_positions(tmp_path):
    pos = np.arange(2 * 3 * 3, dtype="<f4").reshape(3, 2, 3)
    path = tmp_path / "a.pc2"
    path.write_bytes(pc2_bytes(start=6.0, rate=2.0, body=pos.tobytes()))
    t, p, n = caches.read_cache(path, fps=12.0)
    assert t.dtype == np.float64
    np.testing.assert_array_equal(t, [6 / 12, 8 / 12, 10 / 12])  # frames 6, 8, 10 at 12 fps
    np.testing.assert_array_equal(p, pos)
    assert n is None


@pytest.mark.parametrize("points, samples", [(0, 5), (4, 0), (0, 0)])
def test_read_pc2_with_no_points_or_no_samples(tmp_path, points, samples):
    path = tmp_path / "empty.pc2"
    path.write_bytes(pc2_bytes(points=points, samples=samples))
    t, p, n = caches.read_cache(path)
    assert p.shape == (samples, points, 3) and n is None
    np.testing.assert_allclose(t, np.arange(samples) / 30.0)


def test_pc2_with_the_wrong_signature(tmp_path):
    path = tmp_path / "bad.pc2"
    path.write_bytes(pc2_bytes(magic=b"POINTCACHE3\0"))
    assert message(path) == f"{path}: not a Point Cache 2 file (no POINTCACHE2 signature)"


def test_pc2_shorter_than_its_header(tmp_path):
    path = tmp_path / "short.pc2"
    path.write_bytes(b"POINTCACHE2\0" + bytes(8))
    assert message(path) == f"{path}: not a Point Cache 2 file (no POINTCACHE2 signature)"


def test_pc2_of_another_version(tmp_path):
    path = tmp_path / "v2.pc2"
    path.write_bytes(pc2_bytes(version=2))
    assert message(path) == (f"{path}: unsupported pc2 header: version 2 (1 expected), "
                             "2 points and 3 samples (0 or more expected)")


@pytest.mark.parametrize("points, samples", [(-1, 2), (2, -1), (-1, -1)])
def test_pc2_with_negative_counts(tmp_path, points, samples):
    path = tmp_path / "neg.pc2"
    path.write_bytes(pc2_bytes(points=points, samples=samples) + bytes(24))
    # (The message once said "unsupported pc2 version 1" here: not what was wrong.)
    assert message(path) == (f"{path}: unsupported pc2 header: version 1 (1 expected), "
                             f"{points} points and {samples} samples (0 or more expected)")


def test_pc2_whose_size_disagrees_with_its_header(tmp_path):
    path = tmp_path / "cut.pc2"
    path.write_bytes(pc2_bytes(points=2, samples=3)[:-4])
    assert message(path) == f"{path}: {32 + 72 - 4} bytes where its header implies {32 + 72}"


# --- read_cache: .mdd ---------------------------------------------------------------------------


def test_read_mdd_times_and_positions(tmp_path):
    pos = np.linspace(-1, 1, 2 * 2 * 3).astype(">f4").reshape(2, 2, 3)
    path = tmp_path / "a.mdd"
    path.write_bytes(struct.pack(">ii2f", 2, 2, 0.25, 0.75) + pos.tobytes())
    t, p, n = caches.read_cache(path)
    assert t.dtype == np.float64
    np.testing.assert_array_equal(t, [0.25, 0.75])
    np.testing.assert_array_equal(p, pos)
    assert n is None


def test_read_mdd_with_no_frames(tmp_path):
    path = tmp_path / "f0.mdd"
    path.write_bytes(struct.pack(">ii", 0, 4))
    t, p, n = caches.read_cache(path)
    assert t.shape == (0,) and p.shape == (0, 4, 3) and n is None


def test_read_mdd_with_no_points(tmp_path):
    path = tmp_path / "v0.mdd"
    path.write_bytes(struct.pack(">ii2f", 2, 0, 0.0, 0.5))
    t, p, n = caches.read_cache(path)
    np.testing.assert_array_equal(t, [0.0, 0.5])
    assert p.shape == (2, 0, 3) and n is None


def test_mdd_shorter_than_its_header(tmp_path):
    path = tmp_path / "tiny.mdd"
    path.write_bytes(b"\0\0\0\1")
    assert message(path) == f"{path}: not an MDD file (too short)"


@pytest.mark.parametrize("frames, points", [(-1, 2), (2, -1), (-1, -1)])
def test_mdd_with_negative_counts(tmp_path, frames, points):
    path = tmp_path / "neg.mdd"
    path.write_bytes(struct.pack(">ii", frames, points) + bytes(64))
    assert message(path) == f"{path}: not an MDD file (negative counts)"


def test_mdd_whose_size_disagrees_with_its_header(tmp_path):
    path = tmp_path / "short.mdd"
    path.write_bytes(struct.pack(">ii", 3, 10) + bytes(12))
    assert message(path) == f"{path}: 20 bytes where its header implies {8 + 12 + 360}"


# --- read_cache: .npz and the rest ---------------------------------------------------------------


def test_read_npz_without_normals_and_with_float32_times(tmp_path):
    path = tmp_path / "a.npz"
    pos = np.ones((2, 3, 3), np.float32)
    np.savez(path, positions=pos, times=np.array([0.0, 0.1], np.float32))
    t, p, n = caches.read_cache(path)
    assert t.dtype == np.float64  # as documented, whatever the file stores
    np.testing.assert_array_equal(t, [0.0, np.float32(0.1)])
    np.testing.assert_array_equal(p, pos)
    assert n is None


def test_read_npz_with_normals(tmp_path):
    path = tmp_path / "n.npz"
    nrm = np.zeros((1, 2, 3), np.float32)
    nrm[..., 2] = 1.0
    np.savez(path, positions=np.zeros((1, 2, 3), np.float32), times=np.zeros(1), normals=nrm)
    _, _, n = caches.read_cache(path)
    np.testing.assert_array_equal(n, nrm)


def test_npz_without_positions(tmp_path):
    path = tmp_path / "p.npz"
    np.savez(path, times=np.zeros(1))
    assert message(path).startswith(f"{path}: not a skin2gltf .npz cache (")


def test_not_a_cache_extension(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("x")
    assert message(path) == (f"{path}: not a cache (extension is not one of "
                             ".npz, .pc2, .mdd, .glb, .gltf)")


def test_missing_cache_file(tmp_path):
    path = tmp_path / "missing.pc2"
    assert message(path) == f"{path}: cannot read: No such file or directory"


# --- bake_cache: times and the .npz container -----------------------------------------------------


@pytest.fixture(scope="module")
def small_rig():
    from skin2gltf import generate

    return generate.cylinder(segments=4, rings=2, length=1.0)


def test_times_that_collapse_in_float64_are_not_increasing(small_rig, tmp_path):
    # 2**53 and 2**53 + 1 are different integers but one double: as seconds they are equal.
    path = tmp_path / "t.npz"
    with pytest.raises(Skin2GltfError) as e:
        bake_cache(small_rig, None, [0, 2**53, 2**53 + 1], path)
    assert str(e.value) == f"{path}: bake times must be finite and strictly increasing"
    assert not path.exists()


def local_headers(path):
    """(name, date_time, version needed, sizes, extra ids) of each local file header, read by
    the ZIP specification (APPNOTE 4.3.7: signature, version, flags, method, time, date, crc,
    sizes, name and extra lengths)."""
    import zipfile

    data = path.read_bytes()
    out = []
    with zipfile.ZipFile(path) as z:
        for info in z.infolist():
            at = info.header_offset
            (sig, version, _, method, dostime, dosdate, _, csize, usize, nlen,
             xlen) = struct.unpack_from("<IHHHHHIIIHH", data, at)
            assert sig == 0x04034B50
            name = data[at + 30:at + 30 + nlen].decode()
            extra = data[at + 30 + nlen:at + 30 + nlen + xlen]
            ids = []
            while extra:
                hid, size = struct.unpack_from("<HH", extra)
                ids.append(hid)
                extra = extra[4 + size:]
            when = (1980 + (dosdate >> 9), (dosdate >> 5) & 15, dosdate & 31, dostime >> 11,
                    (dostime >> 5) & 63, 2 * (dostime & 31))
            out.append((name, when, version, method, csize, usize, ids))
    return out


def test_npz_members_are_stored_zip64_with_the_zip_epoch_as_date(small_rig, tmp_path):
    # Stored (method 0), ZIP64 local headers (version 4.5, sizes 0xFFFFFFFF, extra 0x0001) as
    # the members are streamed before their size is known, and a fixed date (1980-01-01, the
    # first a ZIP can hold) so that the same bake gives the same bytes.
    path = tmp_path / "z.npz"
    bake_cache(small_rig, None, [0.0, 0.5], path, normals=True)
    heads = local_headers(path)
    assert [h[0] for h in heads] == ["times.npy", "positions.npy", "normals.npy"]
    for _, when, version, method, csize, usize, ids in heads:
        assert when == (1980, 1, 1, 0, 0, 0)
        assert (version, method) == (45, 0)
        assert (csize, usize) == (0xFFFFFFFF, 0xFFFFFFFF)
        assert 0x0001 in ids


def two_mesh_rig():
    from dataclasses import replace

    from skin2gltf import generate
    from skin2gltf.rig import Mesh

    base = generate.cylinder(segments=4, rings=2, length=1.0)
    m = base.meshes[0]
    second = Mesh("second", m.positions + [2.0, 0.0, 0.0], m.faces, m.joints, m.weights)
    return replace(base, meshes=[m, second])


def test_iter_bake_defaults_to_lbs_and_the_rest_pose_is_the_bind_pose():
    rig = two_mesh_rig()
    want = np.concatenate([m.positions for m in rig.meshes]).astype(np.float32)
    chunks = list(bake_chunks(rig, None, [0.0, 1.0]))
    assert [(a, p.shape) for a, p, n in chunks] == [(0, (2, want.shape[0], 3))]
    np.testing.assert_allclose(chunks[0][1], np.stack([want, want]), atol=1e-6)


@pytest.mark.parametrize("method", ["dqs", "cor"])
def test_better_deformers_with_normals_over_two_meshes_at_rest(method):
    # At rest every deformer gives back the bind pose: both meshes, in order, side by side.
    rig = two_mesh_rig()
    want = np.concatenate([m.positions for m in rig.meshes])
    (_, pos, nrm), = bake_chunks(rig, None, [0.0], method, normals=True)
    assert pos.shape == (1, want.shape[0], 3) and nrm.shape == pos.shape
    np.testing.assert_allclose(pos[0], want, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(nrm[0], axis=-1), 1.0, atol=1e-5)


def test_lbs_by_default_and_in_any_case_on_the_same_kernel():
    # "LBS" names the same deformer as "lbs" (check_method takes any case): the same bytes,
    # and so does the default. (It once took the deformers' slower path for "LBS", whose
    # float32 rounding differs.)
    from skin2gltf import generate, playback

    rig = generate.cylinder(segments=8, rings=6, length=2.0)
    a = rig.animation(None)
    t = playback.clip_times(a, 12.0)

    def bake(**kw):
        return np.concatenate([p.copy() for _, p, _ in bake_chunks(rig, a, t, **kw)])

    lbs = bake(deformer="lbs")
    assert np.array_equal(bake(), lbs)
    assert np.array_equal(bake(deformer="LBS"), lbs)
    assert np.array_equal(bake(deformer=" Lbs "), lbs)
