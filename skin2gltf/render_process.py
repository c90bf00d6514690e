"""The renderer in processes of its own, started before the rig is read, so that importing
pyrender and PyOpenGL and making the OpenGL context run on the other CPU while this process
reads and poses the rig, and, for a movie or a sheet, two processes render every other frame
each.

:func:`start` forks this process (nothing is imported again: the child has numpy and the
package already) while it holds no OpenGL state. The child imports pyrender
(:func:`skin2gltf.render.import_pyrender`); asked for two, it forks the second child then,
before either makes an OpenGL context. Each makes an offscreen context of the size the
preview asked for and draws a small scene in it once (:func:`skin2gltf.render.warm_renderer`),
which compiles the shader programs and llvmpipe's code for them, then waits for a job (a
child whose job is there already when pyrender is imported, the rig having been read
first, renders it straight away).
:meth:`Worker.frames` sends each child its share of a job: its frames of a
:class:`~skin2gltf.render.PreviewScene`, with their cameras (fitted here, over the whole
clip); each child renders them with :func:`skin2gltf.render.render_stream`, the in-process
path (a frame redrawn over the child's own last one, see ``render._redrawn``), and sends each
image back as it is done; they are taken in turn, in the job's order. Pixels and errors are
those of the in-process path: an exception in a child comes back as the same type
(``ValueError``, :class:`~skin2gltf.render.RendererUnavailable`, else ``RuntimeError``) with
its message.

Each child holds the read end of its job pipe: when this process closes them
(:meth:`Worker.close`, or by exiting) the children exit; a first child not done yet (this
process failed before or during its job: a bad input, a signal) is told to end (SIGTERM: it
kills and reaps the second, then exits), so that an error does not wait for pyrender's
import, and killed if it has not ended within :data:`END_GRACE`. A child ignores SIGINT (this
process ends it), ends on SIGTERM and SIGHUP, and when its parent dies. Their standard
streams are ``/dev/null``. Where ``os.fork`` is missing, this process may run on
one CPU only, or OpenGL is imported already (a context made before a fork would not work in
the child), and for a single child when no CPU is idle at the moment (it would take turns
with this process), :func:`start` gives None and the caller renders in its own process.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import pickle
import signal
import struct
import sys
import time
import weakref
from collections.abc import Callable, Iterator, Sequence
from typing import Any, BinaryIO

import numpy as np

from . import render
from .io.atomic import STOP_SIGNALS
from .io.images import widen_pipe
from .workers import die_with_parent

#: A message from the child: kind (``F`` frame, ``E`` error, ``D`` done) and payload length.
_HEADER = struct.Struct("<cQ")
#: Exception types an error from the child comes back as (by name); others as RuntimeError.
_RAISED: dict[str, type[BaseException]] = {"ValueError": ValueError,
                                           "RendererUnavailable": render.RendererUnavailable}


def start(size: tuple[int, int], mode: str = "shaded", processes: int = 1) -> Worker | None:
    """A :class:`Worker` of ``processes`` (1 or 2) children for frames of ``size`` (width,
    height) in ``mode``, started now; None where a child cannot be forked (see the module
    docstring), or for one child when no CPU is idle now (it gains only beside this
    process). Two children share each job's frames, every other frame each, llvmpipe
    drawing in each one's own thread (``LP_NUM_THREADS=0``); one draws with llvmpipe's
    threads."""
    if not hasattr(os, "fork") or _cpus() < 2 or any(
            m == "OpenGL" or m.startswith("OpenGL.") for m in sys.modules):
        return None
    if processes == 1 and not _spare_cpu():
        return None  # the child's import would take turns with this process's reading
    ends = [(os.pipe(), os.pipe()) for _ in range(processes)]  # per child: jobs, results
    parent = os.getpid()
    # The stop signals are held back over the fork: the child must not take this process's
    # handlers (and its clean-up of this process's files) before _child replaces them.
    held = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        pid = os.fork()
    except OSError:  # no process to be had (EAGAIN, ENOMEM): render in this one
        signal.pthread_sigmask(signal.SIG_SETMASK, held)
        for pair in ends:
            for fd in (*pair[0], *pair[1]):
                os.close(fd)
        return None
    if pid == 0:  # the first child: never returns
        for (_jobs_r, jobs_w), (out_r, _out_w) in ends:
            os.close(jobs_w)
            os.close(out_r)
        _child([(jobs_r, out_w) for (jobs_r, _w), (_r, out_w) in ends], size, mode, parent)
    signal.pthread_sigmask(signal.SIG_SETMASK, held)
    pipes = []
    for (jobs_r, jobs_w), (out_r, out_w) in ends:
        os.close(jobs_r)
        os.close(out_w)
        widen_pipe(out_r)
        widen_pipe(jobs_w)
        pipes.append((os.fdopen(jobs_w, "wb"), os.fdopen(out_r, "rb")))
    return Worker(pid, pipes)



def _cpus() -> int:
    """The CPUs this process may run on (a child on the same one would only take turns)."""
    affinity = getattr(os, "sched_getaffinity", None)
    return len(affinity(0)) if affinity is not None else (os.cpu_count() or 1)


def _spare_cpu() -> bool:
    """Whether a CPU is idle now: fewer tasks ready to run than CPUs, this process among them
    (the fourth field of Linux's ``/proc/loadavg``; elsewhere, assumed so)."""
    try:
        with open("/proc/loadavg") as f:
            running = int(f.read().split()[3].split("/")[0])
    except (OSError, ValueError, IndexError):
        return True
    return running < _cpus()


class Worker:
    """The parent's side of the render children (see the module docstring): ``pid`` the
    first child's, ``pipes`` each child's job and result pipes."""

    def __init__(self, pid: int, pipes: list[tuple[BinaryIO, BinaryIO]]) -> None:
        self.pid, self.pipes = pid, pipes
        self.idle = [False]  # [True] once the children have done the jobs asked of them
        self._finalizer = weakref.finalize(self, _reap, pid, pipes, self.idle)
        #: What :meth:`prefetch` sent, in order: (positions, frames, mode) of each.
        self.prefetched: list[tuple[np.ndarray, tuple[int, ...], str]] = []

    def prefetch(self, positions: np.ndarray, faces: np.ndarray, indices: Sequence[int],
                 mode: str) -> None:
        """Send each child the posed vertices ``positions`` (F, V, 3) of its share of the
        frames ``indices`` now, before the camera is fitted: it computes their vertex
        normals (:func:`skin2gltf.render.frame_normals`) while this process frames the clip,
        and :meth:`frames` for a scene of these same ``positions``, frames and ``mode`` uses
        them."""
        n = len(self.pipes)
        for k, (jobs, _results) in enumerate(self.pipes):
            mine = np.asarray(indices[k::n], dtype=np.int64)
            _send(jobs, ("normals", positions[mine], np.asarray(faces), mode))
        self.prefetched.append((positions, tuple(int(i) for i in indices), mode))

    def _prefetched_for(self, scene: render.PreviewScene, indices: Sequence[int],
                        mode: str) -> int | None:
        """How many of the normals sent before to let go, the last one to use for this job
        (None: none of them is this job's; they stay)."""
        wanted = tuple(int(i) for i in indices)
        for k, (positions, frames, sent_mode) in enumerate(self.prefetched):
            if positions is scene.positions and frames == wanted and sent_mode == mode:
                del self.prefetched[:k + 1]
                return k + 1
        return None

    def frames(self, scene: render.PreviewScene, mode: str, view: Any, size: tuple[int, int],
               indices: Sequence[int], progress: Callable[[int, int], None] | None,
               stamp: bool) -> Iterator[np.ndarray]:
        """The images of ``indices`` as :func:`skin2gltf.render.render_stream` renders them,
        rendered by the children (child k the frames ``indices[k::n]``), in order;
        ``progress(done, total)`` after each."""
        n = len(self.pipes)
        self.idle[0] = False
        prefetched = self._prefetched_for(scene, indices, mode)
        for k, (jobs, _results) in enumerate(self.pipes):
            mine = list(indices[k::n])
            job = ("job", prefetched, _cut(scene, mine), mode,
                   dataclasses.replace(view, poses=view.poses[np.asarray(mine, dtype=np.int64)]),
                   size, stamp)
            _send(jobs, job)
        for done in range(1, len(indices) + 1):
            yield _frame(self.pipes[(done - 1) % n][1], size)
            if progress is not None:
                progress(done, len(indices))
        for _jobs, results in self.pipes:
            if _read(results)[0] != b"D":
                raise render.RendererUnavailable("the renderer's process sent more frames "
                                                 "than asked for")
        self.idle[0] = True

    def close(self) -> None:
        """End the children and reap them (:func:`_reap`)."""
        self._finalizer()


def _send(jobs: BinaryIO, message: tuple) -> None:
    """``message`` down a child's job pipe; a child that is gone is the renderer's end."""
    try:
        pickle.dump(message, jobs, protocol=pickle.HIGHEST_PROTOCOL)
        jobs.flush()
    except OSError:  # BrokenPipeError: killed (out of memory, a signal of its own)
        raise render.RendererUnavailable("the renderer's process ended unexpectedly") from None


def _frame(results: BinaryIO, size: tuple[int, int]) -> np.ndarray:
    """The next frame from a child, or the error it sent raised here."""
    kind, payload = _read(results)
    if kind == b"E":
        name, message = pickle.loads(payload)
        raise _RAISED.get(name, RuntimeError)(message)
    if kind != b"F":
        raise render.RendererUnavailable("the renderer's process sent fewer frames than "
                                         "asked for")
    return np.frombuffer(payload, dtype=np.uint8).reshape(size[1], size[0], 3)


#: Seconds a first child told to end (SIGTERM) has to end its second and itself before it is
#: killed.
END_GRACE = 2.0


def _reap(pid: int, pipes: list[tuple[BinaryIO, BinaryIO]], idle: list[bool]) -> None:
    """End the children: idle ones by closing their job pipes (they exit; the first reaps the
    second); a first child that is busy is told to end first (SIGTERM: it kills and reaps the
    second, then exits), and killed if it has not within :data:`END_GRACE`."""
    try:
        if not idle[0]:
            os.kill(pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    for pair in pipes:
        for f in pair:
            try:
                f.close()
            except OSError:
                pass
    try:
        if idle[0]:
            os.waitpid(pid, 0)
            return
        deadline = time.monotonic() + END_GRACE
        while not os.waitpid(pid, os.WNOHANG)[0]:
            if time.monotonic() > deadline:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                return
            time.sleep(0.005)
    except (ChildProcessError, ProcessLookupError):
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


class _Ended(BaseException):
    """A child told to end (SIGTERM, SIGHUP), or whose parent died."""


def _ended(signum: int, frame: object) -> None:
    raise _Ended(signum)


def _signals_of_a_child(parent: int) -> None:
    """A child's signals: SIGINT ignored (the parent, which a Ctrl-C reaches too, ends its
    children), SIGTERM and SIGHUP ending it (the first child ends the second first, see
    :func:`_child`), and SIGTERM when ``parent`` dies
    (:func:`skin2gltf.workers.die_with_parent`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for s in STOP_SIGNALS:
        if s != signal.SIGINT:
            signal.signal(s, _ended)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    die_with_parent(parent)


def _child(pipes: list[tuple[int, int]], size: tuple[int, int], mode: str, parent: int
           ) -> None:
    """The first child's life: import pyrender, fork the second child (if ``pipes`` has two
    pairs; no OpenGL context exists yet), then each gets ready and renders its jobs until
    its job pipe closes. Each ends when its parent does (the second's parent is the
    first)."""
    status, second = 0, -1
    try:
        _signals_of_a_child(parent)
        null = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1, 2):
            os.dup2(null, fd)
        if len(pipes) > 1:
            os.environ["LP_NUM_THREADS"] = "0"  # read when the first context is made
        loaded = _attempt(render.import_pyrender)
        if len(pipes) > 1:
            first = os.getpid()
            second = os.fork()
            if second == 0:
                die_with_parent(first)
        mine = pipes[1] if second == 0 else pipes[0]
        for pair in pipes:
            if pair != mine:
                for fd in pair:
                    os.close(fd)
        # A job waiting already (the rig read first) is not kept waiting by the small scene.
        ready = loaded if isinstance(loaded, BaseException) else _attempt(
            lambda: render.warm_renderer(size, mode, loaded, draw=not _waiting(mine[0])))
        _serve_jobs(mine, ready)
        if second > 0:
            os.waitpid(second, 0)
            second = -1
    except BaseException:
        status = 1
    finally:
        if second > 0:  # this one failed: the second ends with it
            try:
                os.kill(second, signal.SIGKILL)
                os.waitpid(second, 0)
            except OSError:
                pass
        os._exit(status)


def _waiting(fd: int) -> bool:
    """Whether the pipe ``fd`` has something to read (or is closed) now."""
    import select

    return bool(select.select([fd], [], [], 0)[0])


def _attempt(work: Callable[[], Any]) -> Any:
    """What ``work()`` returns, or the exception it raised (told to the parent with the
    first job)."""
    try:
        return work()
    except Exception as exc:  # noqa: BLE001 - told to the parent with its first job
        return exc


def _serve_jobs(pipe: tuple[int, int], ready: Any) -> None:
    """Compute the normals sent ahead (:meth:`Worker.prefetch`) and render each job read
    from ``pipe``'s job end until it closes; the first job with ``ready`` (the renderer made
    for it, or the exception that stopped it)."""
    jobs, out = os.fdopen(pipe[0], "rb"), os.fdopen(pipe[1], "wb")
    normals: list[Any] = []
    while True:
        try:
            message = pickle.load(jobs)
        except EOFError:
            return
        if message[0] == "normals":
            found = _attempt(lambda message=message: render.frame_normals(*message[1:]))
            normals.append(None if isinstance(found, BaseException) else found)
            continue
        mine = None
        if message[1] is not None:  # let go of those sent ahead of it, use the last
            mine = normals[message[1] - 1]
            del normals[:message[1]]
        _serve(message[2:], ready, out, mine)
        ready = None  # a context of its own for every later job, as in one process


def _serve(job: tuple, ready: Any, out: BinaryIO, normals: Any = None) -> None:
    """Render one job (with its frames' ``normals``, if computed ahead), writing each frame,
    then ``D`` (or ``E`` and the error)."""
    scene, mode, view, size, stamp = job
    try:
        if isinstance(ready, BaseException):
            raise ready
        for image in render.render_stream(scene, mode, view, size, list(range(scene.n_frames)),
                                          None, stamp, renderer=ready, normals=normals):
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
