"""The renderer in a process of its own, started before the rig is read, so that importing
pyrender and PyOpenGL and making the OpenGL context run on the other CPU while this process
reads and poses the rig.

:func:`start` forks this process (nothing is imported again: the child has numpy and the
package already) while it holds no OpenGL state. The child imports pyrender
(:func:`skin2gltf.render._import_pyrender`), makes an offscreen context of the size the
preview asked for and draws a small scene in it once, which compiles the shader programs and
llvmpipe's code for them, then waits for a job. :meth:`Worker.frames` sends it one: the
frames to render of a :class:`~skin2gltf.render.PreviewScene` with its camera path, cut down
to those frames; the child renders them with :func:`skin2gltf.render.render_stream`, the
in-process path, and sends each image back as it is done. Pixels and errors are those of the
in-process path: an exception in the child comes back as the same type (``ValueError``,
:class:`~skin2gltf.render.RendererUnavailable`, else ``RuntimeError``) with its message.

The child holds the read end of the job pipe: when this process closes it (:meth:`Worker.close`,
or by exiting) the child exits. Its standard streams are ``/dev/null``. Where ``os.fork`` is
missing, or OpenGL is imported already (a context made before a fork would not work in the
child), :func:`start` gives None and the caller renders in its own process.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import pickle
import struct
import sys
import weakref
from collections.abc import Callable, Iterator, Sequence
from typing import Any, BinaryIO

import numpy as np

from . import render

#: A message from the child: kind (``F`` frame, ``E`` error, ``D`` done) and payload length.
_HEADER = struct.Struct("<cQ")
#: Exception types an error from the child comes back as (by name); others as RuntimeError.
_RAISED: dict[str, type[BaseException]] = {"ValueError": ValueError,
                                           "RendererUnavailable": render.RendererUnavailable}


def start(size: tuple[int, int], mode: str = "shaded") -> Worker | None:
    """A :class:`Worker` for frames of ``size`` (width, height) in ``mode``, the child started
    now; None where a child cannot be forked (see the module docstring)."""
    if not hasattr(os, "fork") or any(m == "OpenGL" or m.startswith("OpenGL.")
                                      for m in sys.modules):
        return None
    jobs_r, jobs_w = os.pipe()
    out_r, out_w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns
        os.close(jobs_w)
        os.close(out_r)
        _child(jobs_r, out_w, size, mode)
    os.close(jobs_r)
    os.close(out_w)
    return Worker(pid, os.fdopen(jobs_w, "wb"), os.fdopen(out_r, "rb"))


class Worker:
    """The parent's side of a render child (see the module docstring)."""

    def __init__(self, pid: int, jobs: BinaryIO, results: BinaryIO) -> None:
        self.pid, self.jobs, self.results = pid, jobs, results
        self._finalizer = weakref.finalize(self, _reap, pid, jobs, results)

    def frames(self, scene: render.PreviewScene, mode: str, view: Any, size: tuple[int, int],
               indices: Sequence[int], progress: Callable[[int, int], None] | None,
               stamp: bool) -> Iterator[np.ndarray]:
        """The images of ``indices`` as :func:`skin2gltf.render.render_stream` renders them,
        rendered by the child; ``progress(done, total)`` after each."""
        job = (_cut(scene, indices), mode, dataclasses.replace(view, poses=view.poses[indices]),
               size, stamp)
        pickle.dump(job, self.jobs, protocol=pickle.HIGHEST_PROTOCOL)
        self.jobs.flush()
        done = 0
        while True:
            kind, payload = _read(self.results)
            if kind == b"D":
                return
            if kind == b"E":
                name, message = pickle.loads(payload)
                raise _RAISED.get(name, RuntimeError)(message)
            done += 1
            if progress is not None:
                progress(done, len(indices))
            yield np.frombuffer(payload, dtype=np.uint8).reshape(size[1], size[0], 3)

    def close(self) -> None:
        """End the child (it has finished its jobs, or is stopped) and reap it."""
        self._finalizer()


def _reap(pid: int, jobs: BinaryIO, results: BinaryIO) -> None:
    import signal

    for f in (jobs, results):
        try:
            f.close()
        except OSError:
            pass
    try:
        os.kill(pid, signal.SIGKILL)  # a child in the middle of a job stops now
        os.waitpid(pid, 0)
    except (ProcessLookupError, ChildProcessError):
        pass


def _cut(scene: render.PreviewScene, indices: Sequence[int]) -> render.PreviewScene:
    """``scene`` holding only the frames ``indices``, in that order (frame k is
    ``indices[k]``), and nothing the renderer does not read (the camera is fitted already)."""
    idx = np.asarray(indices, dtype=np.int64)
    cut = copy.copy(scene)
    cut.positions, cut.times = scene.positions[idx], scene.times[idx]
    if scene.joints is not None:
        cut.joints = scene.joints[idx]
    cut.frame_also = cut.track = cut.framing = None
    return cut


def _read(source: BinaryIO) -> tuple[bytes, bytearray]:
    """A message from the child: its kind and its payload (writable, so that a frame can be
    an array of its own without a copy)."""
    header = source.read(_HEADER.size)
    if len(header) != _HEADER.size:
        raise render.RendererUnavailable("the renderer's process ended unexpectedly")
    kind, length = _HEADER.unpack(header)
    payload = bytearray(length)
    if source.readinto(payload) != length:
        raise render.RendererUnavailable("the renderer's process ended unexpectedly")
    return kind, payload


def _child(jobs_fd: int, out_fd: int, size: tuple[int, int], mode: str) -> None:
    """The child's life: get ready, then render each job until the job pipe closes."""
    status = 0
    try:
        null = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1, 2):
            os.dup2(null, fd)
        jobs, out = os.fdopen(jobs_fd, "rb"), os.fdopen(out_fd, "wb")
        ready = _ready(size, mode)
        while True:
            try:
                job = pickle.load(jobs)
            except EOFError:
                break
            _serve(job, ready, out)
            ready = None  # a context of its own for every later job, as in one process
    except BaseException:
        status = 1
    finally:
        os._exit(status)


def _ready(size: tuple[int, int], mode: str) -> Any:
    """pyrender imported and a warmed-up context for frames of ``size`` (or the exception
    that stopped it, raised again at the first job)."""
    try:
        return render.warm_renderer(size, mode)
    except Exception as exc:  # noqa: BLE001 - told to the parent with its first job
        return exc


def _serve(job: tuple, ready: Any, out: BinaryIO) -> None:
    """Render one job, writing each frame, then ``D`` (or ``E`` and the error)."""
    scene, mode, view, size, stamp = job
    try:
        if isinstance(ready, Exception):
            raise ready
        for image in render.render_stream(scene, mode, view, size, list(range(scene.n_frames)),
                                          None, stamp, renderer=ready):
            data = np.ascontiguousarray(image, dtype=np.uint8).tobytes()
            out.write(_HEADER.pack(b"F", len(data)))
            out.write(data)
            out.flush()
    except Exception as exc:  # noqa: BLE001 - every error goes back to the parent
        message = pickle.dumps((type(exc).__name__, str(exc)))
        out.write(_HEADER.pack(b"E", len(message)) + message)
    else:
        out.write(_HEADER.pack(b"D", 0))
    out.flush()
