"""Safe output: every file is written as a temporary beside its target and renamed into place.

What this module promises (the README's "Reliability" section says the same):

- A target is replaced only by a complete file: the content goes to ``.<name>.<host>-<pid>-
  <token>.part`` in the target's folder, is flushed and synced, and only then renamed over
  ``<name>``. On an error (a full disk, a file-size limit, a writer's own error) or a caught
  signal the temporary is removed and ``<name>`` is left as it was.
- The PID in a temporary's name lets a later write clear what a killed run left behind:
  writing ``<name>`` removes ``.<name>.*.part`` files of this host whose process is gone
  (:func:`remove_stale_temps`).
- Several files of one output are renamed while SIGINT/SIGTERM/SIGHUP are held back and under
  an exclusive lock on the folder, so a caught signal cannot split a set and two writers of
  one set cannot interleave their renames. A ``.gltf`` with a separate buffer names it by its
  content (``<stem>.<hash8>.bin``): the new ``.bin`` is renamed first, the ``.gltf`` last, so a
  reader of the ``.gltf`` never finds another write's buffer; unreferenced buffers of that
  naming are removed after.
- Targets are regular files or absent: a folder, FIFO, socket or device is refused, except the
  null device, which takes the output as a sink. A file the command read (see
  :func:`recording_reads`) is refused as a target.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import os
import re
import secrets
import signal
import socket
import stat
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from ..errors import Skin2GltfError
from .files import not_regular

__all__ = ["check_target", "process_alive", "protect_inputs", "recording_reads",
           "remove_stale_temps", "temp_owner",
           "temp_path", "write_atomic", "write_atomic_by_name", "write_bytes_atomic",
           "write_gltf_file", "write_gltf_with_bin", "write_many_atomic", "write_text_atomic",
           "formatted"]

#: A short tag of this host in temporary names: only this host's dead writers are cleared.
HOST_TAG = hashlib.sha1(socket.gethostname().encode("utf-8", "replace")).hexdigest()[:4]
_TEMP = re.compile(r"^\.(?P<name>.+)\.(?P<host>[0-9a-f]{4})-(?P<pid>\d+)-[0-9a-f]{8}"
                   r"(?:\.(?:bin|old))?\.part$")
#: The signals that stop a command or a batch run cleanly (exit status 128 + the number: 130,
#: 143, 129), and that are held back while a set of files is renamed into place.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

_live: set[str] = set()  # temporaries this process has made and not yet renamed or removed
_protected: dict[tuple[int, int], str] = {}  # (st_dev, st_ino) of the command's inputs
_reads: list[list[str]] | None = None  # open() calls recorded by recording_reads()


#: For the fault tests only: ``fill`` stalls a write (up to 30 s; a signal ends it) once its
#: first temporary is complete, ``commit`` stalls for 1 s between the renames of a set (with
#: the signals held back). Nothing else reads it.
STALL_ENV = "SKIN2GLTF_TEST_STALL"


def _stall(point: str) -> None:
    if os.environ.get(STALL_ENV) == point:
        for _ in range(300 if point == "fill" else 10):
            time.sleep(0.1)


def temp_path(path: Path, tag: str = "") -> Path:
    """The temporary name for ``path``: ``.<name>.<host>-<pid>-<token><tag>.part`` beside it."""
    return path.with_name(f".{path.name}.{HOST_TAG}-{os.getpid()}-{secrets.token_hex(4)}"
                          f"{tag}.part")


def temp_owner(name: str) -> int | None:
    """The process number in a temporary file name of :func:`temp_path`'s form written on this
    host, or None (another naming, or another host's writer)."""
    m = _TEMP.match(name)
    return int(m["pid"]) if m is not None and m["host"] == HOST_TAG else None


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (another user's counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: alive, another user's
        return True
    return True


def remove_stale_temps(folder: str | os.PathLike, names: Iterable[str] | None = None) -> list[Path]:
    """Remove temporaries in ``folder`` left by killed writers of this host.

    Only files of this module's naming (:func:`temp_path`) whose process no longer exists are
    removed, and with ``names`` only those of these target names. Returns what was removed.
    """
    wanted = None if names is None else set(names)
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    me = os.getpid()
    for entry in entries:
        m = _TEMP.match(entry.name)
        if m is None or m["host"] != HOST_TAG or (wanted is not None and m["name"] not in wanted):
            continue
        pid = int(m["pid"])
        if pid == me or process_alive(pid):
            continue
        try:
            if entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            pass
    return removed


def remove_live_temps() -> None:
    """Remove every temporary this process still holds (the CLI calls it on a signal)."""
    for tmp in list(_live):
        try:
            os.unlink(tmp)
        except OSError:
            pass
        _live.discard(tmp)


# --- what the command read ------------------------------------------------------------------

def _audit(event: str, args: tuple) -> None:
    if event != "open" or _reads is None:
        return
    path, mode, flags = (tuple(args) + (None, None, None))[:3]
    if isinstance(path, int) or path is None:
        return
    if isinstance(mode, str):
        if "r" not in mode or "+" in mode:
            return
    elif isinstance(flags, int) and flags & os.O_ACCMODE != os.O_RDONLY:
        return
    try:
        _reads[-1].append(os.path.abspath(os.fsdecode(path)))
    except (TypeError, ValueError):
        pass


_hooked = False


@contextmanager
def recording_reads() -> Iterator[list[str]]:
    """Record the files opened for reading inside the block (absolute paths).

    Every reader opens its files with ``open`` (a rig, its sidecars, buffers, textures, a
    motion or joint map), so an audit hook sees them all without each reader keeping a list.
    """
    global _reads, _hooked
    if not _hooked:
        sys.addaudithook(_audit)
        _hooked = True
    outer = _reads
    seen: list[str] = []
    _reads = [*(outer or []), seen]
    try:
        yield seen
    finally:
        _reads = outer
        if outer:
            outer[-1].extend(seen)


def protect_inputs(paths: Iterable[str | os.PathLike]) -> None:
    """Refuse, from now on in this process, to write over any of ``paths`` (by device and
    inode, so links and other names of them count too). Missing paths are skipped."""
    for p in paths:
        try:
            st = os.stat(p)
        except (OSError, ValueError):
            continue
        if stat.S_ISREG(st.st_mode):
            _protected.setdefault((st.st_dev, st.st_ino), os.fspath(p))


def clear_protected() -> None:
    """Forget :func:`protect_inputs` (the CLI calls it when a command starts)."""
    _protected.clear()


# --- targets --------------------------------------------------------------------------------

def is_null_device(path: str | os.PathLike) -> bool:
    """True when ``path`` is the null device (``/dev/null`` or another name of it)."""
    try:
        st, null = os.stat(path), os.stat(os.devnull)
    except (OSError, ValueError):
        return False
    return stat.S_ISCHR(st.st_mode) and st.st_rdev == null.st_rdev


def check_target(path: str | os.PathLike) -> None:
    """Raise unless ``path`` is absent, the null device (a sink), or a regular file that is
    not an input of the command."""
    if is_null_device(path):
        return
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return
    except OSError as e:
        raise Skin2GltfError(f"{path}: cannot write: {e.strerror or e}") from None
    kind = not_regular(st.st_mode)
    if kind is not None:
        hint = "; give -o - to write to a pipe" if kind.startswith("a FIFO") else ""
        raise Skin2GltfError(f"{path}: cannot write: it is {kind}, not a regular file "
                             f"(only regular files are written or replaced){hint}")
    source = _protected.get((st.st_dev, st.st_ino))
    if source is not None:
        name = os.path.relpath(source)
        name = source if name.startswith("..") else name
        same = "" if os.path.abspath(source) == os.path.abspath(path) else f" ({name})"
        raise Skin2GltfError(f"{path}: cannot write: it is an input of this command{same}; "
                             "give another output name")


# --- writing --------------------------------------------------------------------------------

def _open_temp(path: Path, tag: str = "") -> tuple[int, str]:
    tmp = str(temp_path(path, tag))
    _live.add(tmp)  # before it exists: a signal right after the open still finds it
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666)
    except BaseException:
        _live.discard(tmp)
        raise
    return fd, tmp


def _fill_temp(path: Path, fill: Callable[[BinaryIO], None], tag: str = "",
               wrap: Callable[[BinaryIO], BinaryIO] | None = None) -> str:
    fd, tmp = _open_temp(path, tag)
    try:
        with os.fdopen(fd, "wb") as f:
            fill(wrap(f) if wrap is not None else f)
            f.flush()
            os.fsync(f.fileno())
            _stall("fill")
    except BaseException:
        _discard(tmp)
        raise
    return tmp


def _discard(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass
    except OSError:
        return
    _live.discard(tmp)


def _renamed(tmp: str, path: Path) -> None:
    os.replace(tmp, path)
    _live.discard(tmp)


@contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP wait until the block ends; then each that came is raised
    again, for the handler that was in place (the CLI's clean exit, or the default).

    Not ``pthread_sigmask``: a process-directed signal goes to any thread that does not block
    it (numpy's BLAS threads), and Python then runs the handler in the main thread anyway.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came: list[int] = []

    def hold(signum: int, frame: object) -> None:
        came.append(signum)

    old = {}
    try:
        for s in STOP_SIGNALS:
            current = signal.getsignal(s)
            if current is not signal.SIG_IGN:
                old[s] = signal.signal(s, hold)
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)
        for s in dict.fromkeys(came):
            signal.raise_signal(s)


@contextmanager
def _folder_locked(folder: Path) -> Iterator[None]:
    """An exclusive ``flock`` on ``folder`` itself (no lock file is left); where the file
    system has no such locks, the block runs unlocked."""
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    except OSError:
        yield
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:
            pass
        yield
        try:
            os.fsync(fd)  # the renames themselves reach the disk
        except OSError:
            pass
    finally:
        os.close(fd)


def _cannot_write(path: Path, e: OSError) -> Skin2GltfError:
    text = e.strerror or str(e)
    if e.errno == errno.EFBIG:
        text += " (the file-size limit, ulimit -f, was reached)"
    return Skin2GltfError(f"{path}: cannot write: {text}")


def _to_sink(items: Sequence[tuple[Path, Callable[[BinaryIO], None]]]) -> bool:
    """Write items aimed at the null device straight into it; True when all were."""
    if not items or not all(is_null_device(p) for p, _ in items):
        return False
    for path, fill in items:
        try:
            with open(path, "wb") as f:
                fill(f)
        except OSError as e:
            raise _cannot_write(path, e) from None
    return True


def _folder(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


def write_many_atomic(items: Sequence[tuple[Path, Callable[[BinaryIO], None]]],
                      after: Callable[[], None] | None = None) -> None:
    """Write several files (e.g. the course's ``.obj``, ``.skeleton``, ``.animations``) so that
    none is half written and the set is replaced together.

    Each is filled as a temporary first; only when all are complete are they renamed, with the
    signals held back and the folder locked. The file each replaces is kept as a hard link
    until the last rename went through, so a failed rename undoes the earlier ones: the folder
    holds all the new files or all the old ones (only a SIGKILL or a crash between the renames
    can leave a mixture). ``after()`` runs in the same locked, signal-free step.
    """
    items = [(Path(p), fill) for p, fill in items]
    if _to_sink(items):
        return
    current = items[0][0] if items else Path(".")
    temps: list[tuple[str, Path]] = []
    try:
        for path, _ in items:
            current = path
            check_target(path)
            remove_stale_temps(_folder(path), [path.name])
        for path, fill in items:
            current = path
            temps.append((_fill_temp(path, fill), path))
        folders = sorted({_folder(p) for p in (p for p, _ in items)})
        with _folder_locked(folders[0]), _signals_held():
            _commit(temps, len(folders) == 1)
            if after is not None:
                after()
        temps = []
    except OSError as e:
        if isinstance(e, _CommitError):
            current, e = e.path, e.cause
        raise _cannot_write(current, e) from None
    finally:
        for tmp, _ in temps:
            _discard(tmp)


class _CommitError(OSError):
    def __init__(self, path: Path, cause: OSError) -> None:
        super().__init__(cause.errno, cause.strerror)
        self.path, self.cause = path, cause


def _commit(temps: list[tuple[str, Path]], one_folder: bool) -> None:
    if len(temps) == 1:
        tmp, path = temps[0]
        try:
            _renamed(tmp, path)
        except OSError as e:
            raise _CommitError(path, e) from None
        return
    done: list[tuple[Path, str | None]] = []  # (target, a hard link to the file it replaced)
    try:
        for tmp, path in temps:
            backup, linked = None, True
            if os.path.lexists(path):
                backup = str(temp_path(path, ".old"))
                try:
                    os.link(path, backup, follow_symlinks=False)
                except OSError:  # no hard links here: move it aside instead
                    os.replace(path, backup)
                    linked = False
                _live.add(backup)
            if done:
                _stall("commit")
            try:
                _renamed(tmp, path)
            except OSError as e:
                if backup is not None:
                    if linked:
                        _discard(backup)  # the target still is the old file
                    else:
                        done.append((path, backup))
                raise _CommitError(path, e) from None
            done.append((path, backup))
    except OSError:
        for path, backup in reversed(done):
            try:
                if backup is not None:
                    os.replace(backup, path)
                    _live.discard(backup)
                elif os.path.lexists(path):
                    os.unlink(path)
            except OSError:
                pass
        raise
    for _, backup in done:
        if backup is not None:
            _discard(backup)


def write_atomic(path: str | os.PathLike, fill: Callable[[BinaryIO], None]) -> None:
    """Create ``path`` by calling ``fill(file)`` on a temporary file, then renaming it.

    On any error the temporary file is removed and ``path`` is left as it was, so a failed
    command never leaves half an output file.
    """
    write_many_atomic([(Path(path), fill)])


def write_atomic_by_name(path: str | os.PathLike, make: Callable[[str], None]) -> None:
    """Like :func:`write_atomic` for a writer that needs a file name, not a file (ffmpeg):
    ``make(temporary_name)`` creates the content, which is then synced and renamed."""
    path = Path(path)
    if is_null_device(path):
        with tempfile.TemporaryDirectory(prefix="skin2gltf-sink-") as folder:
            make(os.path.join(folder, "out"))
        return
    tmp = None
    try:
        check_target(path)
        remove_stale_temps(_folder(path), [path.name])
        fd, tmp = _open_temp(path)
        os.close(fd)
        make(tmp)
        fd = os.open(tmp, os.O_RDONLY | os.O_CLOEXEC)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        with _folder_locked(_folder(path)), _signals_held():
            _renamed(tmp, path)
    except OSError as e:
        raise _cannot_write(path, e) from None
    finally:
        if tmp is not None and tmp in _live:
            _discard(tmp)


class _Hashing:
    """A binary file that also feeds what is written to a hash."""

    def __init__(self, f: BinaryIO, h: hashlib._Hash) -> None:
        self._f, self._h = f, h

    def write(self, data: bytes | memoryview) -> int:
        self._h.update(data)
        return self._f.write(data)

    def __getattr__(self, name: str) -> object:
        return getattr(self._f, name)


def bin_name(gltf: Path, digest: str) -> str:
    """The name of a ``.gltf``'s separate buffer: ``<stem>.<first 8 hex of its SHA-256>.bin``."""
    return f"{gltf.stem}.{digest[:8]}.bin"


def _bin_pattern(gltf: Path) -> re.Pattern[str]:
    return re.compile(re.escape(gltf.stem) + r"\.[0-9a-f]{8}\.bin")


def remove_unreferenced_bins(gltf: Path, keep: str | None) -> None:
    """Remove ``<stem>.<hash8>.bin`` buffers of ``gltf`` other than ``keep``: earlier writes'
    (regular files only, and never a file the command read)."""
    pattern = _bin_pattern(gltf)
    try:
        entries = list(os.scandir(_folder(gltf)))
    except OSError:
        return
    for entry in entries:
        if entry.name != keep and pattern.fullmatch(entry.name):
            try:
                st = entry.stat(follow_symlinks=False)
                if stat.S_ISREG(st.st_mode) and (st.st_dev, st.st_ino) not in _protected:
                    os.unlink(entry.path)  # an input of the command is never removed
            except OSError:
                pass


def write_gltf_file(path: Path, fill: Callable[[BinaryIO], None]) -> None:
    """Write a one-file ``.gltf`` (or ``.glb``); a ``.gltf`` drops buffers of earlier writes."""
    path = Path(path)
    after = (lambda: remove_unreferenced_bins(path, None)) if path.suffix.lower() == ".gltf" \
        else None
    write_many_atomic([(path, fill)], after=after)


def write_gltf_with_bin(path: str | os.PathLike, fill_bin: Callable[[BinaryIO], None],
                        make_json: Callable[[str], bytes]) -> list[Path]:
    """Write a ``.gltf`` and its separate buffer as one unit; returns ``[gltf, bin]``.

    ``fill_bin(file)`` writes the buffer; ``make_json(bin_uri)`` then returns the JSON that
    names it. The buffer is named by its content (:func:`bin_name`) and renamed into place
    first, the ``.gltf`` last (under the folder lock, signals held back); buffers of earlier
    writes of this ``.gltf`` are removed after. So the ``.gltf`` always names a buffer of its
    own write, a killed run leaves the old pair whole, and of two concurrent writers the one
    that renames last wins with its own buffer.
    """
    path = Path(path)
    if _to_sink([(path, lambda f: None)]):
        return [path]
    tmp_bin = tmp_json = None
    current = path
    try:
        check_target(path)
        remove_stale_temps(_folder(path), [path.name])
        h = hashlib.sha256()
        tmp_bin = _fill_temp(path, fill_bin, ".bin", wrap=lambda f: _Hashing(f, h))  # type: ignore[arg-type,return-value]
        bin_path = path.with_name(bin_name(path, h.hexdigest()))
        current = bin_path
        check_target(bin_path)
        data = make_json(bin_path.name)
        current = path
        tmp_json = _fill_temp(path, lambda f: f.write(data))
        with _folder_locked(_folder(path)), _signals_held():
            current = bin_path
            existed = os.path.lexists(bin_path)
            _renamed(tmp_bin, bin_path)
            _stall("commit")
            current = path
            try:
                _renamed(tmp_json, path)
            except OSError:
                if not existed:  # the old .gltf names the old buffer: drop the new one
                    _discard(str(bin_path))
                raise
            remove_unreferenced_bins(path, bin_path.name)
        return [path, bin_path]
    except OSError as e:
        raise _cannot_write(current, e) from None
    finally:
        for tmp in (tmp_bin, tmp_json):
            if tmp is not None and tmp in _live:
                _discard(tmp)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    write_atomic(path, lambda f: f.write(data))


def formatted(path: str | os.PathLike, make: Callable[[], str]) -> bytes:
    """``make()`` as UTF-8; a Skin2GltfError from it becomes ``"<path>: cannot write: ..."``."""
    try:
        return make().encode("utf-8")
    except Skin2GltfError as e:
        raise e.within(f"{path}: cannot write") from None


def write_text_atomic(path: str | os.PathLike, make: Callable[[], str]) -> None:
    """Write the text ``make()`` returns to ``path`` atomically (see :func:`formatted`)."""
    write_bytes_atomic(path, formatted(path, make))
