"""The course ``.skeleton`` format.

One joint a line::

    parent_id px py pz qx qy qz qw   # optional name

``parent_id`` is -1 for a root and otherwise the index (0-based line order of the joint lines)
of a joint defined on an earlier line; ``p`` and ``q`` (xyzw) are local to the parent. A line
whose first non-blank character is ``#`` is a comment and blank lines are ignored. A joint
without a trailing ``# name`` is called ``joint_<index>``. Quaternions are normalised on load.

Files are UTF-8 (a byte-order mark is tolerated) with LF or CRLF line ends. Every error is a
:class:`~skin2gltf.errors.Skin2GltfError` reading ``<path>:<line>: <what is wrong>``.

The API is the format's four functions, as for every course format: :func:`parse_skeleton`
and :func:`format_skeleton` on text, :func:`read_skeleton` and :func:`write_skeleton` on
files (the last for scripts and tests that write rigs; the tool writes all three files at
once with :func:`skin2gltf.io.course.write_course_rig`).
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import Skin2GltfError
from ..rig import Skeleton
from .atomic import write_text_atomic
from .text import (
    check_finite,
    end_line,
    field_lines,
    format_float,
    parse_floats,
    parse_int,
    parse_quaternion,
    read_text,
    split_lines,
)

SKELETON_FIELDS = ("parent", "px", "py", "pz", "qx", "qy", "qz", "qw")

def parse_skeleton(text: str, source_name: str) -> Skeleton:
    """The skeleton described by ``.skeleton`` text (the file's contents); messages name
    ``source_name``, the path as the user gave it (``"<source_name>:<line>: ..."``).

    Returns N joints in file order: parents (N,) int64, translations (N, 3), unit xyzw
    rotations (N, 4), scales all ones.
    """
    lines = split_lines(text)
    names: list[str] = []
    parents: list[int] = []
    translations: list[list[float]] = []
    rotations: list[list[float]] = []
    for where, fields, comment in field_lines(lines, source_name, SKELETON_FIELDS):
        j = len(parents)
        parent = parse_int(fields[0], where, "parent")
        if parent < -1:
            raise Skin2GltfError(
                f"{where}: parent {parent} of joint {j} is not a joint (a root has parent -1)"
            )
        if parent >= j:
            raise Skin2GltfError(f"{where}: parent {parent} of joint {j} is not defined before it")
        t = parse_floats(fields[1:4], where, SKELETON_FIELDS[1:4])
        q = parse_quaternion(fields[4:8], where)
        name = comment.strip() if comment is not None else ""
        names.append(name or f"joint_{j}")
        parents.append(parent)
        translations.append(t)
        rotations.append(q)
    if not parents:
        raise Skin2GltfError(f"{source_name}:{end_line(lines)}: end of file: no joints")
    return Skeleton(names, np.array(parents), np.array(translations), np.array(rotations))


def read_skeleton(path: str | os.PathLike) -> Skeleton:
    """Read a ``.skeleton`` file; see :func:`parse_skeleton`."""
    return parse_skeleton(read_text(path), str(path))


def format_skeleton(skeleton: Skeleton) -> str:
    """``.skeleton`` text of ``skeleton``: every joint with its name as a trailing comment.

    Floats are written with ``repr`` so that reading gives back the identical arrays. Names
    are stripped of surrounding blanks when read back. Raises ``Skin2GltfError`` for what the
    format cannot hold: scales other than 1, names with line breaks, NaN or infinity.
    """
    if not np.all(skeleton.scales == 1.0):
        j = int(np.flatnonzero(np.any(skeleton.scales != 1.0, axis=1))[0])
        raise Skin2GltfError(
            f"joint {j} ({skeleton.names[j]!r}) has scale {skeleton.scales[j].tolist()}: "
            "the .skeleton format has no scales"
        )
    check_finite(skeleton.translations, "skeleton translations")
    check_finite(skeleton.rotations, "skeleton rotations")
    out = []
    for j in range(len(skeleton)):
        name = skeleton.names[j]
        if "\n" in name or "\r" in name:
            raise Skin2GltfError(f"joint {j}: name {name!r} contains a line break")
        values = [*skeleton.translations[j], *skeleton.rotations[j]]
        numbers = " ".join(format_float(x) for x in values)
        out.append(f"{int(skeleton.parents[j])} {numbers} # {name}\n")
    return "".join(out)


def write_skeleton(path: str | os.PathLike, skeleton: Skeleton) -> None:
    """Write ``skeleton`` as a ``.skeleton`` file atomically; see :func:`format_skeleton`."""
    write_text_atomic(path, lambda: format_skeleton(skeleton))
