"""Worker processes that stop when told, and never outlive the process that started them.

:func:`stop_signals` turns SIGINT and SIGTERM into a flag (and a byte on a pipe, so that a
wait wakes up) instead of an exception at an arbitrary point. :class:`WorkerPool` runs a
function on items in worker processes and gives back each result as it is ready; leaving it
(at the end, on a signal, or on an error) ends every worker: SIGTERM first, which each worker
turns into a clean exit (a write in progress removes its temporary file on the way out), then
SIGKILL for one that is stuck in a long computation. A worker ignores SIGINT (a Ctrl-C on the
terminal reaches the whole process group: the parent decides), and asks the kernel for SIGTERM
when its parent dies (Linux ``PR_SET_PDEATHSIG``), so a parent killed with SIGKILL leaves no
worker behind holding its caller's pipes.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

from .io.atomic import STOP_SIGNALS

#: Seconds a worker is given to exit after SIGTERM before it is killed.
GRACE = 0.5
#: Seconds to wait, after a busy worker quit on a stop signal, for the same signal here.
STOP_GRACE = 0.5
_PR_SET_PDEATHSIG = 1


@dataclass
class Stop:
    """Which stop signal arrived (None: none yet); ``fileno`` becomes readable when one does."""

    signum: int | None = None
    _read: int = -1
    _write: int = -1

    def fileno(self) -> int:
        return self._read

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else ""


@contextmanager
def stop_signals() -> Iterator[Stop]:
    """While inside, SIGINT, SIGTERM and SIGHUP set ``Stop.signum`` instead of raising; a
    second one ends the process at once (its default action, for a run stuck where it does not
    look at the flag); the previous handlers are restored on leaving. A signal already
    ignored (``nohup``) stays ignored. Outside the main thread (where Python cannot take
    signals) nothing is installed."""
    stop = Stop()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    stop._read, stop._write = os.pipe()
    os.set_blocking(stop._read, False)
    os.set_blocking(stop._write, False)

    def handler(signum: int, frame: Any) -> None:
        if stop.signum is not None:  # a second one: stop now, whatever is in progress
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        stop.signum = signum
        try:
            os.write(stop._write, b"\0")
        except OSError:
            pass

    old = {s: signal.signal(s, handler) for s in STOP_SIGNALS
           if signal.getsignal(s) is not signal.SIG_IGN}  # nohup's choice stays
    try:
        yield stop
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        os.close(stop._read)
        os.close(stop._write)


_in_worker = False
_holding = False  # in a worker: a stop waits until the current item's result is sent
_pending = False  # a stop came while holding
_quitting = False  # _Quit has been raised


def hold_stop() -> None:
    """In a worker: let a stop signal wait until the current item's result has been sent.
    Call it just before making the item's output visible, so that an item is either done and
    reported, or not done: never done and reported lost. Elsewhere it does nothing.

    A flag, not the signal mask: a signal sent to the process goes to any thread that does not
    block it (numpy's BLAS threads), and Python runs the handler in the main thread anyway."""
    global _holding
    _holding = _in_worker


class _Quit(BaseException):
    """Raised in a worker by SIGTERM: unwinds (running ``finally`` blocks) and exits."""


def _quit(signum: int, frame: Any) -> None:
    global _pending, _quitting
    if _holding:
        _pending = True
    elif not _quitting:  # a second one (SIGHUP, then the parent's SIGTERM) must not cut the
        _quitting = True  # unwinding short; the handler stays: one reset to SIG_IGN here
        raise _Quit       # would make Python raise "signal ignored due to race condition"


def _release() -> None:
    global _holding
    _holding = False
    if _pending:
        _quit(signal.SIGTERM, None)


def die_with_parent(parent: int) -> None:
    """Have this process receive SIGTERM when ``parent`` (its parent) dies (Linux's
    ``PR_SET_PDEATHSIG``; elsewhere a closed pipe ends it instead); ``_Quit`` if it is dead
    already."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the closed pipe ends the worker instead
        pass
    if os.getppid() != parent:  # the parent died before the request took effect
        raise _Quit


#: The thread-count setters and getters of OpenBLAS: the build numpy's wheels bundle
#: (scipy-openblas, 64-bit integers), then the plain ones; a setter takes a C int.
_BLAS_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
                 "openblas_set_num_threads64_", "openblas_set_num_threads")
_BLAS_GETTERS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
                 "openblas_get_num_threads64_", "openblas_get_num_threads")


def _loaded_blas() -> list[tuple[Any, Any]]:
    """(setter, getter or None) of each OpenBLAS this process loaded (numpy's); none where
    its libraries cannot be listed (``/proc/self/maps``: Linux)."""
    import ctypes

    try:
        with open("/proc/self/maps") as maps:
            paths = sorted({line.split()[-1] for line in maps
                            if "openblas" in line.lower() and ".so" in line})
    except OSError:
        return []
    found = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)  # loaded already: the same library, not a second copy
        except OSError:
            continue
        setter = next((getattr(lib, n) for n in _BLAS_SETTERS if hasattr(lib, n)), None)
        getter = next((getattr(lib, n) for n in _BLAS_GETTERS if hasattr(lib, n)), None)
        if setter is not None:
            found.append((setter, getter))
    return found


def one_blas_thread() -> None:
    """Have the OpenBLAS this process loaded (numpy's) compute each product on the calling
    thread alone. For a worker, whose siblings already keep every CPU busy: OpenBLAS's own
    threads would only take turns with them, and each spins on its CPU for a while after a
    product, waiting for the next (``--simplify`` on a 14-clip character spent about a
    quarter more CPU in two workers than in one process). The results are the same: a
    product's threads share out its rows and columns, not its sums. Does nothing where no
    OpenBLAS is loaded or its libraries cannot be listed (``/proc/self/maps``: Linux)."""
    import ctypes

    for setter, _getter in _loaded_blas():
        setter(ctypes.c_int(1))


@contextmanager
def blas_on_one_thread() -> Iterator[None]:
    """:func:`one_blas_thread` for the time of a ``with`` block, OpenBLAS's thread count as it
    was afterwards (a library caller keeps its own)."""
    import ctypes

    libs = _loaded_blas()
    before = [(setter, None if getter is None else int(getter())) for setter, getter in libs]
    one_blas_thread()
    try:
        yield
    finally:
        for setter, count in before:
            if count is not None:
                setter(ctypes.c_int(count))


def _serve(conn: Connection, work: Callable[[Any], Any], parent: int,
           inherited: list[Connection]) -> None:
    global _in_worker
    _in_worker = True
    one_blas_thread()
    signal.set_wakeup_fd(-1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _quit)
    if signal.getsignal(signal.SIGHUP) is not signal.SIG_IGN:
        signal.signal(signal.SIGHUP, _quit)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)  # held back by the parent's start
    try:
        for other in inherited:  # the parent's ends of the other workers' pipes
            other.close()
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.close(null)
        die_with_parent(parent)
        while True:
            item = conn.recv()
            if item is None:
                return
            conn.send(work(item))
            _release()  # see hold_stop
    except (_Quit, EOFError, OSError):
        return


@dataclass
class _Worker:
    process: Any
    conn: Connection
    item: Any = None
    busy: bool = False


@dataclass
class WorkerPool:
    """Run ``work(item)`` in up to ``size`` processes; see :meth:`run`.

    ``died(item, exitcode)`` makes the result of an item whose worker died without answering
    (a crash, the kernel's out-of-memory killer, a stop signal sent to the worker alone: exit
    status 0); a new worker takes the next item. A worker that quit on a stop signal sent to
    the whole process group, which reached it before this process heard of it, leaves its
    item in :attr:`interrupted`, as a stopped run does (:meth:`_stopping`).
    """

    size: int
    work: Callable[[Any], Any]
    died: Callable[[Any, int | None], Any]
    stop: Stop = field(default_factory=Stop)
    #: ``(item, result)`` of items whose result came while the pool was being closed.
    late: list[tuple[Any, Any]] = field(default_factory=list)
    #: ``(item, process id)`` of items whose worker was stopped before it answered (by
    #: :meth:`close`, or by the stop signal that stops the run).
    interrupted: list[tuple[Any, int]] = field(default_factory=list)
    _workers: list[_Worker] = field(default_factory=list)

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _start(self) -> _Worker:
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("fork" if "fork" in methods else None)
        ours, theirs = ctx.Pipe()
        inherited = [w.conn for w in self._workers] + [ours]
        process = ctx.Process(target=_serve, args=(theirs, self.work, os.getpid(), inherited),
                              daemon=True)
        # The child inherits this thread's handlers, which raise: it starts with the stop
        # signals held back, and lets them through once its own are set (_serve).
        held = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            process.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
        theirs.close()
        worker = _Worker(process, ours)
        self._workers.append(worker)
        return worker

    def run(self, items: Iterable[Any]) -> Iterator[tuple[Any, Any]]:
        """Yield ``(item, result)`` as each item is done, until all are or a stop signal
        arrives (then it returns early: see ``stop.signum``)."""
        queue = deque(items)
        while queue or any(w.busy for w in self._workers):
            if self.stop.signum is not None:
                return
            for w in self._workers:
                if queue and not w.busy:
                    self._give(w, queue.popleft())
            while queue and len(self._workers) < self.size:
                self._give(self._start(), queue.popleft())
            waits: list[Any] = [w.conn for w in self._workers if w.busy]
            waits += [w.process.sentinel for w in self._workers]
            if self.stop.fileno() >= 0:
                waits.append(self.stop.fileno())
            ready = set(wait(waits))
            if self.stop.signum is not None:
                return
            if self.stop.fileno() in ready:  # a byte without a signal (a worker's, forked
                try:                           # before it set its own handlers): drop it
                    os.read(self.stop.fileno(), 512)
                except OSError:
                    pass
            for w in list(self._workers):
                if w.busy and w.conn in ready:
                    try:
                        result = w.conn.recv()
                    except (EOFError, OSError):  # it died: its end of the pipe closed
                        w.process.join()
                    else:
                        item, w.item, w.busy = w.item, None, False
                        yield item, result
                        continue
                if w.process.sentinel in ready or not w.process.is_alive():
                    w.process.join()
                    self._workers.remove(w)
                    w.conn.close()
                    if w.busy and w.process.exitcode == 0 and self._stopping():
                        self.interrupted.append((w.item, w.process.pid))
                        return
                    if w.busy:
                        yield w.item, self.died(w.item, w.process.exitcode)

    def _stopping(self) -> bool:
        """After a busy worker quit on a stop signal (exit status 0): True when this process
        gets one too within :data:`STOP_GRACE` seconds (the signal went to the whole process
        group and reached the worker first); False when the worker alone was stopped."""
        if self.stop.fileno() >= 0 and self.stop.signum is None:
            wait([self.stop.fileno()], STOP_GRACE)
        return self.stop.signum is not None

    def _give(self, worker: _Worker, item: Any) -> None:
        worker.item, worker.busy = item, True
        try:
            worker.conn.send(item)
        except OSError:
            pass  # it died; its sentinel tells

    def close(self) -> None:
        """End every worker: asked to finish when idle, SIGTERM when busy (and always when a
        stop signal came), SIGKILL after :data:`GRACE` seconds; wait for all."""
        for w in self._workers:
            if w.busy or self.stop.signum is not None:
                _signal(w.process.pid, signal.SIGTERM)
            else:
                try:
                    w.conn.send(None)
                except OSError:
                    pass
        deadline = time.monotonic() + GRACE
        alive = [w for w in self._workers if w.process.is_alive()]
        while alive and time.monotonic() < deadline:
            wait([w.process.sentinel for w in alive], deadline - time.monotonic())
            alive = [w for w in alive if w.process.is_alive()]
        for w in alive:
            _signal(w.process.pid, signal.SIGKILL)
        for w in self._workers:
            w.process.join()
            try:
                if w.busy and w.conn.poll():
                    self.late.append((w.item, w.conn.recv()))
                    w.busy = False
            except (EOFError, OSError):
                pass
            if w.busy:
                self.interrupted.append((w.item, w.process.pid))
            w.conn.close()
        self._workers.clear()


def _signal(pid: int, signum: int) -> None:
    try:
        os.kill(pid, signum)
    except ProcessLookupError:
        pass


def cpu_count() -> int:
    """The CPUs this process may run on (its affinity mask where the system has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def parallel_map(work: Callable[[Any], Any], items: Iterable[Any],
                 size: int | None = None) -> list[Any]:
    """``[work(item) for item in items]``, computed in up to ``size`` (default
    :func:`cpu_count`) forked worker processes, in the items' order.

    For work that takes no input from the pipe but an index: each worker inherits ``work`` and
    the items by the fork, and only the results are pickled back. Runs in this process instead
    where that cannot help or cannot be done: fewer than two items or CPUs, no ``fork``, in a
    worker already (a ``batch`` job: its pool already keeps the CPUs busy), or in a daemonic
    process (which multiprocessing lets have no children). An item whose worker raised or
    died is computed again here, so that its error is raised as in a serial run.

    The workers are forked: ``work`` must not use what a fork does not carry over, such as
    numba's parallel (prange) kernels after this process ran one (its OpenMP layer aborts
    the child), an OpenGL context or a thread this process started. Each worker may take as
    much memory as a serial run of its item.
    """
    items = list(items)
    size = min(len(items), cpu_count() if size is None else size)
    if size < 2 or _in_worker or multiprocessing.current_process().daemon or \
            "fork" not in multiprocessing.get_all_start_methods():
        return [work(item) for item in items]

    def run(i: int) -> tuple[bool, Any]:
        try:
            return True, work(items[i])
        except Exception:  # noqa: BLE001 - computed again in the parent, which raises it
            return False, None

    done: dict[int, Any] = {}
    with WorkerPool(size, run, lambda i, code: (False, None)) as pool:
        for i, (ok, result) in pool.run(range(len(items))):
            if ok:
                done[i] = result
    return [done[i] if i in done else work(items[i]) for i in range(len(items))]
