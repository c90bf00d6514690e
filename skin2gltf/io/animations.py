"""The course ``.animations`` format: key poses of a skeleton.

No header; one line ``px py pz qx qy qz qw`` per joint, the local pose of that joint, and
every J lines (J the joint count of the skeleton) make one keyframe. Keyframes are evenly
spaced in time; the spacing is not stored (see ``seconds_per_key`` of
:func:`skin2gltf.playback.clip_from_keys`). Quaternions are xyzw and normalised on load.
Blank lines and ``#`` comments are skipped.

The API is the format's four functions, as for every course format: :func:`parse_animations`
and :func:`format_animations` on text, :func:`read_animations` and :func:`write_animations`
on files (the last for scripts and tests; the tool writes a rig's files at once with
:func:`skin2gltf.io.course.write_course_rig`).
"""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import ArrayLike

from .. import words
from ..dtypes import F64
from ..errors import Skin2GltfError
from .atomic import write_text_atomic
from .text import (
    check_finite,
    end_line,
    field_lines,
    format_float,
    parse_floats,
    parse_quaternion,
    read_text,
    split_lines,
)

POSE_FIELDS = ("px", "py", "pz", "qx", "qy", "qz", "qw")


def parse_animations(text: str, source_name: str, joint_count: int) -> tuple[F64, F64]:
    """Key poses from ``.animations`` text.

    Parameters
    ----------
    text : str
        The file's contents.
    source_name : str
        The path as the user gave it, for messages.
    joint_count : int
        J, the number of joints of the skeleton the poses belong to (at least 1).

    Returns
    -------
    key_t : (K, J, 3) float64 local translations of every joint at every key.
    key_q : (K, J, 4) float64 local unit xyzw rotations.

    Raises
    ------
    Skin2GltfError
        For a malformed line, a zero quaternion, no keyframe at all, or a line count that is
        not a multiple of J.
    """
    if joint_count < 1:
        raise Skin2GltfError(f"{source_name}: joint count {joint_count} is less than 1")
    lines = split_lines(text)
    values: list[list[float]] = []
    for where, fields, _ in field_lines(lines, source_name, POSE_FIELDS):
        t = parse_floats(fields[:3], where, POSE_FIELDS[:3])
        values.append(t + parse_quaternion(fields[3:], where))
    eof = f"{source_name}:{end_line(lines)}: end of file"
    if not values:
        raise Skin2GltfError(f"{eof}: no keyframes")
    keys, rest = divmod(len(values), joint_count)
    if rest:
        raise Skin2GltfError(
            f"{eof}: {words.count(len(values), 'pose line')} are not a multiple of the "
            f"{words.count(joint_count, 'joint')} "
            f"(keyframe {keys + 1} has only {rest})"
        )
    a = np.array(values, dtype=np.float64).reshape(keys, joint_count, 7)
    return np.ascontiguousarray(a[..., :3]), np.ascontiguousarray(a[..., 3:])


def read_animations(path: str | os.PathLike, joint_count: int) -> tuple[F64, F64]:
    """Read a ``.animations`` file of a J-joint skeleton; see :func:`parse_animations`.

    Returns key translations (K, J, 3) and key xyzw rotations (K, J, 4).
    """
    return parse_animations(read_text(path), str(path), joint_count)


def format_animations(key_t: ArrayLike, key_q: ArrayLike) -> str:
    """``.animations`` text of key translations (K, J, 3) and xyzw rotations (K, J, 4).

    Floats are written with ``repr``, so unit quaternions read back bit for bit.
    """
    t = np.asarray(key_t, dtype=np.float64)
    q = np.asarray(key_q, dtype=np.float64)
    if t.ndim != 3 or t.shape[2] != 3 or q.shape != t.shape[:2] + (4,):
        raise Skin2GltfError(
            f"key poses must be (K, J, 3) and (K, J, 4), not {t.shape} and {q.shape}"
        )
    if t.shape[0] == 0 or t.shape[1] == 0:
        raise Skin2GltfError("no keyframes to write")
    check_finite(t, "key translations")
    check_finite(q, "key rotations")
    if np.any(np.all(q == 0.0, axis=-1)):
        raise Skin2GltfError("a key rotation is a zero quaternion")
    rows = np.concatenate([t, q], axis=-1).reshape(-1, 7)
    return "".join(" ".join(format_float(x) for x in row) + "\n" for row in rows)


def write_animations(path: str | os.PathLike, key_t: ArrayLike, key_q: ArrayLike) -> None:
    """Write key poses (K, J, 3) and (K, J, 4) xyzw as an ``.animations`` file, atomically."""
    write_text_atomic(path, lambda: format_animations(key_t, key_q))
