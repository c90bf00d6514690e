"""The command line: each command reads, calls the library once, writes and reports.

Shared pieces, so that a new option or command needs no new plumbing: :class:`Group` prints
every error as one ``Error:`` line (exit 2) and removes output folders it created for a
command that failed; :class:`Command` lays out ``--help`` in sections; the decorators
``course_options``, ``output_options`` and ``verbosity_options`` add the options that several
commands share; ``_load``, ``_emit`` and ``_progress`` read a rig (``-`` is standard input),
write one output (``-`` is standard output) and show progress on a terminal. Output formats
(``--format``'s choices, the names ``-o`` takes) are the rows of the tables in
:mod:`skin2gltf.io.formats`; an error's option is named by the flag typed (:func:`flag_for`).
"""

from __future__ import annotations

import functools
import json
import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import click

from . import __version__
from .errors import Skin2GltfError, option_words
from .io import formats
from .io.atomic import STOP_SIGNALS
from .words import count

COURSE_HEADING = "Course input (these apply to .obj input only)"
GENERAL_HEADING = "General"
BVH_HEADING = "Motion capture (BVH)"
_VERBOSITY = "skin2gltf.verbosity"
_created: list[Path] = []  # output folders made by this command, removed again if it fails
_pending: list[str] = []  # note:/warning: lines, shown once the command has succeeded
_argv: list[str] = []  # the command line as given, to name an error's option by the flag typed


class Failure(click.ClickException):
    """A Skin2GltfError shown as one ``Error:`` line with exit status 2."""

    exit_code = 2


class Command(click.Command):
    """A command whose ``--help`` lists its own options first, then the course-format options
    under :data:`COURSE_HEADING`, then ``-q``, ``-v`` and ``-h``."""

    def format_options(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        sections: dict[str, list[tuple[str, str]]] = {
            "Options": [], COURSE_HEADING: [], BVH_HEADING: [], GENERAL_HEADING: []}
        for p in self.get_params(ctx):
            record = None if isinstance(p, click.Argument) else p.get_help_record(ctx)
            if record is not None:
                is_help = p is self.get_help_option(ctx)
                title = getattr(p, "help_section", GENERAL_HEADING if is_help else "Options")
                sections[title].append(record)
        for title, rows in sections.items():
            if rows:
                with formatter.section(title):
                    formatter.write_dl(rows)


#: Exit status after a signal: 128 + its number, as a shell reports a process it ended.
SIGNAL_EXIT = {s: 128 + int(s) for s in STOP_SIGNALS}


class Stopped(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP arrived (a KeyboardInterrupt, so code that cleans up after
    Ctrl-C cleans up after all three)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


class _Halt(BaseException):
    """A :class:`Stopped` carried past Click's own Ctrl-C handling (which prints a blank
    line) to :meth:`Group.main`."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


@contextmanager
def _signals_stop_cleanly() -> Iterator[None]:
    """While the command runs: SIGINT, SIGTERM and SIGHUP raise :class:`Stopped` (once; a
    second one does not cut the cleanup short), signals already ignored stay ignored, and
    SIGXFSZ is ignored so that a file-size limit is an error of the write, not a kill."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    stopping: list[int] = []

    def stop(signum: int, frame: object) -> None:
        if not stopping:
            stopping.append(signum)
            raise Stopped(signum)

    old = {s: signal.getsignal(s) for s in (*SIGNAL_EXIT, signal.SIGXFSZ)}
    for s in SIGNAL_EXIT:
        if old[s] is not signal.SIG_IGN:
            signal.signal(s, stop)
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)


class Group(click.Group):
    """The ``skin2gltf`` group: every error, usage errors included, is one ``Error:`` line on
    stderr and exit status 2 (Click's "Did you mean" kept in it), never a traceback. A signal
    (SIGINT, SIGTERM, SIGHUP) removes the temporary files and created folders, prints one
    ``Error:`` line and exits 128 + the signal's number (130, 143, 129)."""

    command_class = Command

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None,
             complete_var: str | None = None, standalone_mode: bool = True,
             **extra: Any) -> Any:
        from .io import atomic

        _created.clear()
        _pending.clear()
        _argv[:] = list(sys.argv[1:] if args is None else args)
        atomic.clear_protected()
        try:
            with _signals_stop_cleanly():
                try:
                    rv = super().main(args, prog_name, complete_var, standalone_mode=False,
                                      **extra)
                except click.Abort as e:  # Ctrl-C outside a command (while parsing)
                    cause = e.__cause__
                    if isinstance(cause, KeyboardInterrupt):
                        raise _Halt(getattr(cause, "signum", signal.SIGINT)) from None
                    raise
                if not (isinstance(rv, int) and rv != 0):
                    _flush_notes()
        except click.ClickException as e:
            _remove_created()
            if not standalone_mode:
                raise
            click.echo(f"Error: {' '.join(e.format_message().split())}", err=True)
            sys.exit(2)
        except (click.Abort, _Halt, KeyboardInterrupt) as e:  # a Stopped outside invoke too
            atomic.remove_live_temps()
            _remove_created()
            signum = getattr(e, "signum", signal.SIGINT)
            if not standalone_mode:
                raise click.exceptions.Exit(SIGNAL_EXIT[signum]) from None
            what = "interrupted" if signum == signal.SIGINT else \
                f"terminated by {signal.Signals(signum).name}"
            if sys.stderr.isatty():
                click.echo(err=True)  # end the terminal's "^C"
            click.echo(f"Error: {what}", err=True)
            sys.exit(SIGNAL_EXIT[signum])
        finally:
            atomic.clear_protected()  # a later library call in this process writes freely
        if isinstance(rv, int) and rv != 0:
            _remove_created()
        if not standalone_mode:
            return rv
        sys.exit(rv if isinstance(rv, int) else 0)

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt as e:
            raise _Halt(getattr(e, "signum", signal.SIGINT)) from None

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The command list with each command's whole first sentence (Click cuts it at 45
        characters with "...")."""
        rows = []
        for name in self.list_commands(ctx):
            cmd = self.get_command(ctx, name)
            if cmd is not None and not cmd.hidden:
                rows.append((name, cmd.get_short_help_str(limit=500)))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


def _note(line: str) -> None:
    """Say ``line`` (``note: …`` or ``warning: …``) unless -q, once the command has succeeded:
    a failed command prints its one ``Error:`` line alone."""
    if _level() >= 1:
        _pending.append(line)


def _flush_notes() -> None:
    for line in _pending:
        click.echo(line, err=True)
    _pending.clear()


def _remove_created() -> None:
    for folder in reversed(_created):  # deepest first; only while still empty
        try:
            folder.rmdir()
        except OSError:
            pass
    _created.clear()


def _ensure_folder(folder: Path) -> None:
    """Create ``folder`` and missing parents (output folders are created everywhere)."""
    missing = []
    f = folder
    while not f.exists() and f != f.parent:
        missing.append(f)
        f = f.parent
    for m in reversed(missing):
        try:
            m.mkdir()
        except OSError as e:
            raise click.BadParameter(f"cannot create the folder {str(m)!r}: "
                                     f"{e.strerror or e}") from None
        _created.append(m)
    if not folder.is_dir():
        raise click.BadParameter(f"{str(folder)!r} is not a folder")


def _friendly(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The command ``fn`` with its :class:`Skin2GltfError` shown as one ``Error:`` line, and
    so is running out of memory: the limits refuse a file that asks for far more than its
    size, but one within them can still need more memory than the machine gives."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except Skin2GltfError as e:
            raise Failure(e.text(flag_for(e.option))) from None
        except MemoryError as e:
            what = kwargs.get("input") or kwargs.get("src") or fn.__name__
            raise Failure(f"{what}: out of memory ({e or 'no details'}); it is within the "
                          "input limits (see 'Limits' in the README), but needs more memory "
                          "than this machine gives") from None

    return wrapper


def flag_for(option: str | None, command: click.Command | None = None) -> str | None:
    """How the running command names the parameter ``option`` (an error's
    :attr:`~skin2gltf.errors.Skin2GltfError.option`): the flag the user typed (``--bvh-scale``
    or ``--scale``), else its long flag; the name alone (``seconds per key``) where the command
    has no such option; None for no option.

    The command's options for ``option`` are the one of that name, the one whose flag is
    ``--option`` (``--method`` of ``preview``, named ``methods``), and those marked as its old
    names (:data:`OLD_NAME_OF`)."""
    if option is None:
        return None
    if command is None:
        ctx = click.get_current_context(silent=True)
        command = ctx.command if ctx is not None else None
    flags = [f for p in (command.params if command is not None else ())
             if isinstance(p, click.Option) and option in _option_names(p)
             for f in (*p.opts, *p.secondary_opts)]
    if not flags:
        return option_words(option)
    typed = [f for f in flags if any(a == f or a.startswith(f + "=") for a in _argv)]
    return typed[0] if typed else next((f for f in flags if f.startswith("--")), flags[0])


#: The attribute that marks an option as an old name of another (its parameter name), so that
#: an error about that one names the old flag when the user typed it.
OLD_NAME_OF = "old_name_of"


def _option_names(p: click.Option) -> set[str | None]:
    """The option names an error may give for ``p``: its parameter name, the words of its long
    flags (``--method`` → ``method``), and the option it is an old name of."""
    words = {f[2:].replace("-", "_") for f in p.opts if f.startswith("--")}
    return {p.name, getattr(p, OLD_NAME_OF, None), *words}


class LazyChoice(click.Choice):
    """A :class:`click.Choice` whose choices ``load()`` gives when first needed (parsing,
    ``--help``): they follow the table they come from, and the module holding it is not
    imported for the other commands. ``bare`` shows them as ``a|b`` instead of ``[a|b]``."""

    def __init__(self, load: Callable[[], Sequence[str]], bare: bool = False) -> None:
        self._load = load
        self._bare = bare
        self.case_sensitive = True

    @property
    def choices(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(self._load())

    def get_metavar(self, param: click.Parameter, ctx: click.Context) -> str | None:
        return "|".join(self.choices) if self._bare else super().get_metavar(param, ctx)


def _methods() -> Sequence[str]:
    from .deformers import METHODS  # numpy: only when --method is parsed or shown

    return METHODS


METHOD = LazyChoice(_methods)


def _floats(count: int | None) -> Callable[[click.Context, click.Parameter, Any], Any]:
    def convert(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
        if value is None:
            return None
        try:
            out = [float(x) for x in str(value).split(",")]
        except ValueError:
            raise click.BadParameter(
                f"{value!r} is not a comma-separated list of numbers"
            ) from None
        if count is not None and len(out) != count:
            raise click.BadParameter(f"{value!r} must have {count} comma-separated numbers")
        if not all(abs(x) < float("inf") for x in out):
            raise click.BadParameter(f"{value!r} must hold finite numbers")
        return out

    return convert


class OutputFolder(str):
    """An ``-o`` that names a folder (an existing one, or a name ending in ``/``): the output
    is ``FOLDER/<input name>.<extension>`` (see :func:`_into`)."""


#: The longest time between keys --seconds-per-key takes (about 11.6 days): key times stay
#: finite and float32 keeps them apart to better than 0.1 s.
MAX_SECONDS_PER_KEY = 1e6


def _seconds_per_key(ctx: click.Context, param: click.Parameter,
                     value: float | None) -> float | None:
    """A time between keys: positive and at most :data:`MAX_SECONDS_PER_KEY` (a larger one
    would overflow the key times: 1e308 s a key is not a clip)."""
    if value is not None and not 0 < value <= MAX_SECONDS_PER_KEY:
        raise click.BadParameter(f"{value:g} is not a time between keys: give seconds "
                                 f"above 0 and at most {MAX_SECONDS_PER_KEY:g}")
    return value


def _output(ctx: click.Context, param: click.Parameter,
            value: str | None) -> Path | str | None:
    """``-`` (standard output), a folder (:class:`OutputFolder`), or a path whose folder
    exists (missing folders are created)."""
    if value is None or value == "-":
        return value
    if value.endswith(("/", os.sep)) or Path(value).is_dir():
        _ensure_folder(Path(value))
        return OutputFolder(value)
    path = Path(value)
    _ensure_folder(path.parent)
    return path


def _into(output: Path | str, fmt: str | None, stem: Path | str, default: str) -> Path | str:
    """The output file: for a folder, ``FOLDER/<stem><ext>`` with the extension of --format or
    ``default``; otherwise ``output`` itself."""
    if not isinstance(output, OutputFolder):
        return output
    if os.fspath(stem) == "-":
        raise click.BadParameter("a folder needs a file name for what is read from standard "
                                 "input: give -o FOLDER/NAME.EXT", param_hint="'-o'")
    ext = "." + fmt.lower() if fmt else default
    return Path(output) / f"{Path(stem).stem if not isinstance(stem, str) else stem}{ext}"


def _output_folder(ctx: click.Context, param: click.Parameter, value: str) -> Path:
    if value == "-":
        raise click.BadParameter("'-' (standard output) holds one file; this writes several "
                                 "into a folder")
    path = Path(value)
    _ensure_folder(path)
    return path


class RigInput(click.ParamType):
    """An existing rig file, or ``-`` for standard input."""

    name = "RIG"

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Path | str:
        if value == "-":
            return "-"
        return click.Path(exists=True, dir_okay=False, readable=True,
                          path_type=Path).convert(value, param, ctx)


INPUT = click.Path(exists=True, dir_okay=False, readable=True, path_type=Path)
#: A --motion: a file, or a folder of them.
MOTION = click.Path(exists=True, readable=True, path_type=Path)
RIG = RigInput()
PLAYBACK = click.Choice(["loop", "pingpong", "once"])
INTERP = click.Choice(["linear", "step"])
_CLIP = ("clip name (any case, if only one matches) or index from 0 [default: the first "
         "clip].")
CLIP_HELP = _CLIP[0].upper() + _CLIP[1:]
#: ``--clip`` of the commands that play one clip (``bake``, ``quality``, ``preview``).
clip_option = click.option("--clip", default=None, metavar="NAME|INDEX", help=CLIP_HELP)


def _apply(fn: Callable[..., Any], opts: list[Callable[..., Any]]) -> Callable[..., Any]:
    for o in reversed(opts):
        fn = o(fn)
    return fn


def _section(fn: Callable[..., Any], count: int, title: str) -> Callable[..., Any]:
    """Put the ``count`` options last added to ``fn`` under heading ``title`` in --help."""
    for p in fn.__click_params__[-count:]:  # type: ignore[attr-defined]
        p.help_section = title
    return fn


def course_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Options that say how to read the course formats (.obj with .skeleton/.animations),
    and --allow-large and --allow-outside, which every command that reads a rig takes."""
    fn = _section(_apply(fn, [
        click.option("--skeleton", type=INPUT, help="Skeleton file [default: RIG.skeleton]."),
        click.option("--animations", type=INPUT,
                     help="Keyframe file [default: RIG.animations if it exists]."),
        click.option("--up", type=click.Choice(["y", "z"]), default=None,
                     help="Up axis of the source; z sources are stood upright [default: z, the "
                          "course's convention]."),
        click.option("--seconds-per-key", type=float, default=None, callback=_seconds_per_key,
                     help="Seconds between keyframes [default: by their number: 1 for up to "
                          "24 key poses, the course's; 1/30 for more, taken as the frames of "
                          "a clip sampled at 30 fps; a note says which]."),
        click.option("--playback", type=PLAYBACK, default=None,
                     help="How the keys play [default: loop]."),
        click.option("--interpolation", type=INTERP, default=None,
                     help="Blend between keys or hold each [default: linear]."),
        click.option("--root-motion", callback=_floats(3), metavar="DX,DY,DZ",
                     help="Offset the root travels over one forward pass of the clip, in the "
                          "source's axes."),
        click.option("--texture", type=INPUT, default=None,
                     help="Base-colour texture (.png/.jpg) [default: RIG.png beside RIG.obj]."),
    ]), 8, COURSE_HEADING)
    return _section(_apply(fn, [
        click.option("--allow-large", is_flag=True,
                     help="Read inputs beyond the resource limits (README: Limits)."),
        click.option("--allow-outside", is_flag=True,
                     help="Follow symbolic links out of the input's folder for the files it "
                          "names (buffers, images, mtllib, map_Kd, sidecars found by name); "
                          "they must still be regular files (README: Reliability)."),
    ]), 2, GENERAL_HEADING)


def output_options(what: str, table: Callable[[], dict[str, formats.Format]], folder: str,
                   stdout: str | None = None) -> Callable[..., Any]:
    """``-o/--output`` and ``--format`` for a one-file output written by a row of ``table()``
    (:mod:`skin2gltf.io.formats`), whose extensions are --format's choices. ``folder`` says what
    a folder given as ``-o`` gets; ``stdout`` is the format of ``-o -`` without --format (None:
    it must be given)."""
    dash = (f"'-' writes {stdout.lstrip('.').upper()} to standard output unless --format says "
            "otherwise." if stdout else "'-' writes to standard output (give --format).")
    return lambda fn: _apply(fn, [
        click.option("-o", "--output", required=True, callback=_output,
                     help=f"{what} A folder (existing, or ending in /) gets {folder}. {dash}"),
        click.option("--format", "fmt", type=LazyChoice(lambda: formats.choices(table()), True),
                     default=None,
                     help="Output format for -o -, a folder, or a name without extension."),
    ])


def _verbosity(ctx: click.Context, param: click.Parameter, value: bool) -> None:
    if value:
        level = 0 if param.name == "quiet" else 2
        if ctx.meta.get(_VERBOSITY, level) != level:
            raise click.UsageError("-q/--quiet and -v/--verbose: give one or the other")
        ctx.meta[_VERBOSITY] = level


def verbosity_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``-q/--quiet`` (no progress, no ``wrote`` lines) and ``-v/--verbose`` (also what was
    read and noticed); errors always show."""
    return _section(_apply(fn, [
        click.option("-q", "--quiet", is_flag=True, expose_value=False, callback=_verbosity,
                     help="Print nothing but errors (and the command's own output)."),
        click.option("-v", "--verbose", is_flag=True, expose_value=False, callback=_verbosity,
                     help="Also say what was read and what the reader noticed."),
    ]), 2, GENERAL_HEADING)


def _level() -> int:
    return click.get_current_context().meta.get(_VERBOSITY, 1)


def _say(message: str, level: int = 1) -> None:
    if _level() >= level:
        click.echo(message, err=True)


@contextmanager
def _progress(label: str, total: int = 1) -> Iterator[Callable[[int, int], None]]:
    """A progress bar on stderr, only on a terminal and not with -q; yields
    ``progress(done, total)``."""
    show = _level() >= 1 and sys.stderr.isatty()
    with click.progressbar(length=max(total, 1), label=label, file=sys.stderr,
                           hidden=not show) as bar:

        def progress(done: int, count: int) -> None:
            bar.length = max(count, 1)
            bar.update(done - bar.pos)

        yield progress


@contextmanager
def _bar(bar: list[Callable[[int, int], None]], label: str, show: bool) -> Iterator[None]:
    """With ``show``, a :func:`_progress` bar that ``bar`` holds while the block runs."""
    if not show:
        yield
        return
    with _progress(label) as update:
        bar.append(update)
        try:
            yield
        finally:
            bar.remove(update)


def bvh_input_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Options for reading a BVH file as the rig."""
    opts = [
        click.option("--scale", type=float, default=None,
                     help="For .bvh input: multiply lengths (0.01: cm to m) [default: for a "
                          "human figure in cm, inches, mm or CMU units, the scale to metres "
                          "(a note says so); else 1]."),
        click.option("--body", type=click.Choice(["capsules", "none"]), default=None,
                     help="For .bvh input: capsules around the bones, or none (skeleton "
                          "only) [default: capsules]."),
    ]
    return _section(_apply(fn, opts), len(opts), BVH_HEADING)


def bvh_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Options for BVH input, and for putting a BVH clip on any rig (--motion): for commands
    that use the rig's motion (``inspect`` takes :func:`bvh_input_options` only)."""
    opts = [
        click.option("--motion", type=MOTION, multiple=True,
                     help="Put this BVH file's clip on the rig (joints matched by name; a "
                          "warning names the parts of the body left still, and pairing almost "
                          "nothing by name is an error). Also a .glb/.gltf (each of its clips) "
                          "or a folder of .bvh files; repeat it for a library of clips in one "
                          "file, named after their files."),
        click.option("--joint-map", type=INPUT, default=None,
                     help='JSON {"rig joint": "bvh joint"} pairing joints for --motion (taken '
                          "as given, however few it pairs)."),
        click.option("--in-place", is_flag=True, default=None,
                     help="With --motion: take the hips' travel out of the clip (it walks on "
                          "the spot)."),
        click.option("--no-plant-feet", "plant_feet", flag_value=False, default=None,
                     help="With --motion: do not solve the legs to keep planted feet where "
                          "the motion plants them (humanoids only)."),
    ]
    return bvh_input_options(_section(_apply(fn, opts), len(opts), BVH_HEADING))


def rig_to_file(what: str, table: Callable[[], dict[str, formats.Format]], folder: str,
                stdout: str | None = None) -> Callable[..., Any]:
    """What a command that reads a rig and writes one file takes: the INPUT argument,
    :func:`output_options` (``what``, ``table``, ``folder``, ``stdout``), :func:`course_options`
    and :func:`bvh_options`."""
    def decorate(fn: Callable[..., Any]) -> Callable[..., Any]:
        fn = output_options(what, table, folder, stdout)(course_options(bvh_options(fn)))
        return click.argument("input", type=RIG)(fn)

    return decorate


def bvh_output_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Options for .bvh output."""
    opts = [
        click.option("--clip", default=None, metavar="NAME|INDEX",
                     help="For .bvh output: the " + _CLIP),
        click.option("--fps", type=float, default=None,
                     help="For .bvh output: frames per second [default: the clip's own: the "
                          "source BVH's frame time, or the spacing of its keys]."),
        click.option("--rotation-order", default="ZXY", show_default=True,
                     type=click.Choice(["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"],
                                       case_sensitive=False),
                     metavar="[XYZ|XZY|YXZ|YZX|ZXY|ZYX]",
                     help="For .bvh output: the rotation channels of every joint."),
    ]
    return _section(_apply(fn, opts), len(opts), BVH_HEADING)


def anim_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Options that change a clip's keys before a glTF is written (``resample``, ``simplify``)."""
    opts = [
        click.option("--resample", type=float, default=None, metavar="FPS",
                     help="Key every clip on a uniform grid at FPS (slerp for rotations; STEP "
                          "channels keep their switches)."),
        click.option("--simplify", type=float, default=None, metavar="TOL",
                     help="Drop keys while every vertex stays within TOL x the bounding-box "
                          "diagonal (e.g. 1e-4); reports sizes and error on stderr."),
    ]
    return _apply(fn, opts)


def gltf_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Options of a skinned glTF written (``cylinder``, ``convert``), then :func:`anim_options`."""
    return _apply(anim_options(fn), [
        click.option("--color-weights", is_flag=True,
                     help="Add COLOR_0 showing the weights (equation 17: R lower joint, G "
                          "higher)."),
        click.option("--embed", is_flag=True,
                     help="Put the buffer inside the .gltf as a data URI."),
    ])


def _keys(rig: Any, resample: float | None, simplify: float | None,
          max_influences: int = 4) -> Any:
    out, lines = _keyed(rig, resample, simplify, max_influences)
    _say_keys(rig, out, lines)
    return out


def _say_keys(source: Any, rig: Any, lines: list[str]) -> None:
    for line in lines:
        _say(line)
    for warning in rig.warnings[len(source.warnings):]:
        _note(f"warning: {warning}")


def _keyed(rig: Any, resample: float | None, simplify: float | None,
           max_influences: int = 4) -> tuple[Any, list[str]]:
    """The rig with its clips resampled and simplified, and the lines that say so (said once
    every step succeeded: a failure is one Error: line)."""
    from .resample import resample_with_report
    from .simplify import simplify_rig
    from .workers import parallel_map

    source, lines = rig, []  # said once both steps succeeded: a failure is one Error: line
    if resample is not None:
        rig, resampled = resample_with_report(rig, resample, max_influences)
        for r in resampled:
            e = r.error
            lines.append(f"resampled {r.clip} at {r.fps:g} fps: {r.keys_before:,} -> "
                         f"{r.keys_after:,} keys, {r.bytes_before:,} -> {r.bytes_after:,} "
                         f"animation bytes; worst vertex error {e.measured:.3g} m = "
                         f"{e.relative:.3g} x diagonal against the input (over {e.times:,} "
                         f"times, measured at {e.measured_times:,})")
    if simplify is not None:
        rig, reports = simplify_rig(rig, simplify, max_influences, reference=source,
                                    map_clips=parallel_map)
        for r in reports:
            d = r.diagonal or 1.0
            lines.append(f"simplified {r.clip}: {r.keys_before:,} -> {r.keys_after:,} "
                         f"keys, {r.bytes_before:,} -> {r.bytes_after:,} animation bytes; worst "
                         f"vertex error {r.measured:.3g} m = {r.measured / d:.3g} x diagonal "
                         f"against the input (bound {r.bound / d:.3g} over {r.dense_times:,} "
                         f"times, measured at {r.measured_times:,})")
    return rig, lines


def _load(path: Path | str, auto_weights: bool = True, allow_large: bool = False,
          output: Path | str | None = None, **course: Any) -> Any:
    """Read the rig (``-``: standard input). Every file read on the way is protected from
    being written over by this command; with ``output``, that is checked at once (before a
    long bake or render)."""
    from .io import atomic
    from .io.load import load_rig
    from .io.stdio import is_stdio, stdin_rig_file

    with atomic.recording_reads() as read:
        if is_stdio(path):
            with stdin_rig_file(sys.stdin.buffer) as tmp:
                rig = load_rig(tmp, auto_weights=auto_weights, allow_large=allow_large,
                               **course)
        else:
            rig = load_rig(path, auto_weights=auto_weights, allow_large=allow_large, **course)
    atomic.protect_inputs(read)
    if output is not None and not is_stdio(output):
        atomic.check_target(output)
    if _level() >= 2:
        v = sum(m.positions.shape[0] for m in rig.meshes)
        clips = ", ".join(f"{a.title} {a.duration:g} s" for a in rig.animations) or "no clip"
        joints = len({int(j) for s in rig.skins for j in s.joints})
        _say(f"read {path}: {count(joints, 'joint')}, {count(v, 'vertex')}, "
             f"{clips}", 2)
        for note in rig.notes:
            _say(f"note: {note}", 2)
    for guess in rig.guesses:
        _note(f"note: {guess}")
    for warning in rig.warnings:
        _note(f"warning: {warning}")
    return rig


def _emit(output: Path | str, fmt: str | None, table: dict[str, formats.Format],
          write: Callable[[Path, bool], list[Path]], default: str | None = None) -> None:
    """Write one output in a format of ``table`` with ``write(target, one_file)``, report it.

    ``one_file`` is True for ``-`` and names without an extension, where the result must be a
    single file (a ``.gltf`` then embeds its buffer). ``default`` is the format of ``-`` (and
    of the null device) without --format.
    """
    from .io.atomic import check_target
    from .io.stdio import is_stdio, needs_one_file, output_suffix, output_target

    suffix = output_suffix(output, fmt, tuple(table), default)
    if not is_stdio(output):
        check_target(output)
    one = needs_one_file(output)
    stdout = sys.stdout.buffer if is_stdio(output) else None
    with output_target(output, suffix, stdout) as target:
        sizes = [(p, _size(p)) for p in write(target, one)]
    _flush_notes()
    for p, n in sizes:
        name = ("standard output" if is_stdio(output) else output) if one else p
        _say(f"wrote {name} ({n})")


def _size(path: Path) -> str:
    """``"1,234 bytes"``; a file another writer of the same output has replaced since (a
    ``.bin`` of an older write, removed by the newer one) says so instead of failing."""
    try:
        return count(path.stat().st_size, "byte")
    except FileNotFoundError:
        return "replaced since by another write of the same output"


@click.group(cls=Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="skin2gltf")
def cli() -> None:
    """Turn skeleton rigs into animated, skinned glTF 2.0 that every viewer plays the same way.

    Input '-' reads a .glb (or a .gltf with embedded buffers) from standard input; output
    '-' writes one file to standard output. Missing output folders are created.
    """


@cli.command()
@output_options("OUT.glb or OUT.gltf.", formats.gltf_writers, "cylinder.glb", ".glb")
@click.option("--radius", type=float, default=0.5, show_default=True, help="Cylinder radius.")
@click.option("--length", type=float, default=4.0, show_default=True,
              help="Cylinder length along its axis.")
@click.option("--segments", type=int, default=24, show_default=True, help="Points per ring.")
@click.option("--rings", type=int, default=17, show_default=True, help="Rings along the axis.")
@click.option("--caps/--no-caps", default=True, show_default=True, help="Close the ends.")
@click.option("--weights", type=click.Choice(["linear", "rigid", "heat"]), default="linear",
              show_default=True,
              help="rigid: z < L/2 to joint 0; linear: W1 = z/L; heat: bone heat diffusion.")
@click.option("--angles", callback=_floats(None), default="0,30,60,90", show_default=True,
              help="Turn of joint 1 at each key, degrees.")
@click.option("--pose", type=click.Choice(["bend", "twist"]), default="bend", show_default=True,
              help="Turn joint 1 about x (bend) or about its own bone axis (twist).")
@click.option("--seconds-per-key", type=float, default=1.0, show_default=True,
              callback=_seconds_per_key, help="Seconds between keys.")
@click.option("--playback", type=PLAYBACK, default="pingpong", show_default=True,
              help="once, loop (last key blends into the first) or pingpong.")
@click.option("--interpolation", type=INTERP, default="linear", show_default=True,
              help="Blend between keys, or hold each key until the next.")
@gltf_options
@verbosity_options
@_friendly
def cylinder(output: Path | str, fmt: str | None, angles: list[float], color_weights: bool,
             embed: bool, resample: float | None, simplify: float | None, **kw: Any) -> None:
    """Write the classic teaching rig: a cylinder bent by a 3-joint chain.

    Example: skin2gltf cylinder -o out/cylinder.glb --weights rigid
    """
    from .generate import cylinder as make

    output = _into(output, fmt, "cylinder", ".glb")
    rig = _keys(make(angles_deg=angles, **kw), resample, simplify)
    table = formats.gltf_writers()
    _emit(output, fmt, table, lambda target, one: formats.row_for(table, target).function(
        rig, target, one, embed=embed, color_weights=color_weights), default=".glb")


@cli.command()
@rig_to_file("OUT.glb, OUT.gltf or OUT.bvh.", lambda: formats.RIG_WRITERS,
             "the input's name with .glb", ".glb")
@bvh_output_options
@click.option("--max-influences", type=click.IntRange(1, 8), default=4, show_default=True,
              help="Joints per vertex written, 1 to 8 (5 to 8 add JOINTS_1/WEIGHTS_1).")
@click.option("--compress", is_flag=True,
              help="For the web: quantized geometry (KHR_mesh_quantization) in meshopt-"
                   "compressed buffers (EXT_meshopt_compression, which a viewer then needs) "
                   "and simplified keys, every vertex of every clip within --tolerance of the "
                   "input; reports bytes and error on stderr.")
@click.option("--tolerance", type=float, default=None, metavar="TOL",
              help="With --compress: the worst vertex error allowed, x the bounding-box "
                   "diagonal [default: 1e-4].")
@gltf_options
@verbosity_options
@_friendly
def convert(input: Path | str, output: Path | str, fmt: str | None, max_influences: int,
            color_weights: bool, embed: bool, clip: str | None, fps: float | None,
            rotation_order: str, resample: float | None, simplify: float | None,
            compress: bool, tolerance: float | None, **course: Any) -> None:
    """Convert a rig (OBJ with sk lines + .skeleton + .animations, glTF/GLB, or BVH) to skinned
    glTF, or its skeleton and a clip to BVH.

    Example: skin2gltf convert fixtures/monster.obj -o out/monster.glb
    """
    output = _into(output, fmt, input, ".glb")
    _check_compress(output, fmt, compress, tolerance, simplify, {"clip": clip, "fps": fps})
    rig = _load(input, output=output, **course)
    if compress:
        _convert_compressed(rig, output, fmt, resample, tolerance, max_influences,
                            color_weights, embed)
        return
    options = {"clip": clip, "fps": fps, "rotation_order": rotation_order, "embed": embed,
               "color_weights": color_weights, "max_influences": max_influences}

    def write(target: Path, one: bool) -> list[Path]:
        row = formats.row_for(formats.RIG_WRITERS, target)
        _refuse_stray(output, formats.RIG_WRITERS, row, {"clip": clip, "fps": fps})
        return row.function(rig, target, one,
                            **{k: v for k, v in options.items() if k in row.options})

    rig = _keys(rig, resample, simplify, max_influences)
    _emit(output, fmt, formats.RIG_WRITERS, write, default=".glb")
    for line in rig.repairs:  # after the output exists, so a failed write stays one line
        _say(f"repaired: {line}")


def _check_compress(output: Path | str, fmt: str | None, compress: bool,
                    tolerance: float | None, simplify: float | None,
                    bvh_only: dict[str, Any]) -> None:
    """Refuse, before the input is read, what ``--compress`` (or its absence) cannot take."""
    from .io.stdio import output_suffix

    if tolerance is not None and not compress:
        raise Skin2GltfError("applies with --compress only", option="tolerance")
    if not compress:
        return
    if simplify is not None:
        raise Skin2GltfError("--compress simplifies the keys itself, within --tolerance",
                             option="simplify")
    if tolerance is not None and not (math.isfinite(tolerance) and tolerance > 0):
        raise Skin2GltfError(f"{tolerance} is not a positive tolerance", option="tolerance")
    suffix = output_suffix(output, fmt, tuple(formats.RIG_WRITERS), ".glb")
    if suffix not in (".glb", ".gltf"):
        raise Skin2GltfError(f"{output}: --compress applies to .glb and .gltf output only")
    _refuse_stray(output, formats.RIG_WRITERS, formats.RIG_WRITERS[suffix], bvh_only)


def _convert_compressed(rig: Any, output: Path | str, fmt: str | None,
                        resample: float | None, tolerance: float | None, max_influences: int,
                        color_weights: bool, embed: bool) -> None:
    """``convert --compress``: :func:`skin2gltf.deliver.prepare` and ``encode``, its report,
    then the file."""
    from . import deliver

    source = rig
    rig, lines = _keyed(rig, resample, None, max_influences)
    made = deliver.compressed(rig, deliver.DEFAULT_TOLERANCE if tolerance is None else tolerance,
                              max_influences, color_weights, source=source)
    _say_keys(source, rig, lines)
    for line in deliver.report_lines(made):
        _say(line, 2 if line.startswith("  ") else 1)

    def write(target: Path, one: bool) -> list[Path]:
        return deliver.write(made, target, embed=embed or (one and target.suffix == ".gltf"))

    _emit(output, fmt, formats.RIG_WRITERS, write, default=".glb")
    for line in rig.repairs:
        _say(f"repaired: {line}")


def _refuse_stray(output: Path | str, table: dict[str, formats.Format], row: formats.Format,
                  given: dict[str, Any]) -> None:
    """Refuse ``given`` options that are set (not None) but that ``row`` does not take; the
    message names every option of ``given`` and the formats of ``table`` that take them all."""
    if any(v is not None and k not in row.options for k, v in given.items()):
        takers = " and ".join(e for e, r in table.items() if set(given) <= r.options)
        names = " and ".join(str(flag_for(k)) for k in given)
        raise Skin2GltfError(f"{output}: {names} apply to {takers} output only")


@cli.command()
@rig_to_file("OUT.npz, .pc2, .mdd, or .glb/.gltf (morph-target animation).",
             lambda: formats.CACHE_WRITERS, "the input's name with .npz")
@click.option("--fps", type=float, default=30.0, show_default=True, help="Samples per second.")
@clip_option
@click.option("--start", type=float, default=None,
              help="First time, seconds, within the clip [default: 0].")
@click.option("--end", type=float, default=None,
              help="Last time, seconds, within the clip [default: the clip's end].")
@click.option("--normals", is_flag=True, help="Also bake per-frame normals.")
@click.option("--method", type=METHOD, default="lbs",
              show_default=True, help="Deformer: linear blend, dual quaternion, or CoR.")
@click.option("--embed", is_flag=True, help="For .gltf output: buffer inside as a data URI.")
@click.option("--max-influences", type=click.IntRange(1, 64), default=None,
              help="Keep each vertex's N heaviest joints, renormalised (4: what viewers show "
                   "of convert's output) [default: all the rig has].")
@click.option("--z-up", is_flag=True,
              help="Write positions Z-up, in Blender's axes (x, -z, y), so that Blender's Mesh "
                   "Cache modifier reads a .pc2/.mdd with its default axes.")
@click.option("--dry-run", is_flag=True,
              help="Print the plan (frames, vertices, bytes to write, chunks) and write nothing.")
@verbosity_options
@_friendly
def bake(input: Path | str, output: Path | str, fmt: str | None, fps: float, clip: str | None,
         start: float | None, end: float | None, normals: bool, method: str, embed: bool,
         max_influences: int | None, z_up: bool, dry_run: bool, **course: Any) -> None:
    """Bake every vertex at every sampled frame into a vertex cache.

    Example: skin2gltf bake out/cylinder.glb -o out/cylinder.npz --fps 30
    """
    from .bake import bake_cache, large_bake_note, plan_bake
    from .deformers import Deformer
    from .io.caches import vertex_count
    from .io.cor_cache import DiskCache
    from .io.stdio import is_stdio
    from .limits import check_bake_size, limits_for
    from .playback import clip_times
    from .skinning import with_max_influences

    output = _into(output, fmt, input, ".npz")
    rig = _load(input, output=output, **course)
    if max_influences is not None:
        rig = with_max_influences(rig, max_influences)
    if z_up:
        from .rig import reoriented
        from .transforms import y_up_from_z_up

        rig = reoriented(rig, y_up_from_z_up().T)
    animation = rig.animation(clip)
    times = clip_times(animation, fps, start, end)
    def check_size() -> None:
        if not is_stdio(input):
            check_bake_size(times.size, vertex_count(rig), Path(input).stat().st_size,
                            limits_for(bool(course.get("allow_large"))), str(input), normals)

    if dry_run:  # the plan, with the refusal a real run would meet as one of its lines
        lines = _bake_plan(rig, times, output, fmt, fps=fps, normals=normals, embed=embed,
                           deformer=method)
        try:
            check_size()
        except Skin2GltfError as e:
            lines.append(f"  refused   {e}")
        click.echo("\n".join(lines))
        _flush_notes()
        return
    check_size()

    def write(target: Path, one: bool) -> list[Path]:
        gltf_embed = embed or (one and target.suffix == ".gltf")
        plan = plan_bake(rig, times, target, fps=fps, normals=normals, embed=gltf_embed,
                         deformer=method)
        note = large_bake_note(plan, "standard output" if is_stdio(output) else str(output))
        if note is not None:
            _say(f"note: {note}")
        with _progress("baking") as progress:  # closed before the "wrote" lines
            return bake_cache(rig, animation, times, target, normals=normals, fps=fps,
                              deformer=Deformer(method, DiskCache()), embed=gltf_embed,
                              progress=progress)

    _emit(output, fmt, formats.CACHE_WRITERS, write)


def _bake_plan(rig: Any, times: Any, output: Path | str, fmt: str | None, *, embed: bool,
               **options: Any) -> list[str]:
    """``bake --dry-run``'s lines for ``output``: the plan of the file that would be written
    (a name without extension, or ``-``, as the one file of ``--format``'s format)."""
    from .bake import plan_bake, plan_lines
    from .io.stdio import is_stdio, needs_one_file, output_suffix

    suffix = output_suffix(output, fmt, tuple(formats.CACHE_WRITERS))
    name = os.fspath(output)
    one = needs_one_file(output)
    target = Path(f"out{suffix}") if one else Path(name)
    plan = plan_bake(rig, times, target, embed=embed or (one and suffix == ".gltf"), **options)
    return plan_lines(plan, "standard output" if is_stdio(name) else name)


@cli.command()
@click.argument("input", type=RIG)
@course_options
@bvh_input_options
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("--strict", is_flag=True,
              help="Exit 1 if the file breaks any rule (problems, or repairs on reading); "
                   "with --humanoid, if it is not a humanoid.")
@click.option("--humanoid", is_flag=True,
              help="Show the humanoid map instead: each role's joint and how it was found, "
                   "and the roles not found.")
@verbosity_options
@_friendly
def inspect(input: Path | str, as_json: bool, strict: bool, humanoid: bool,
            **course: Any) -> None:
    """Describe a rig, its look and structure, and list every rule it breaks.

    Example: skin2gltf inspect out/cylinder.glb --json
    """
    from .report import describe, describe_humanoid, format_humanoid, format_text

    rig = _load(input, auto_weights=False, **course)
    if humanoid:
        found = describe_humanoid(rig)
        click.echo(json.dumps(found, indent=2) if as_json else format_humanoid(found))
        sys.exit(1 if strict and not found["humanoid"] else 0)
    info = describe(rig)
    click.echo(json.dumps(info, indent=2) if as_json else format_text(info))
    if strict and (info["problems"] or info["repairs"]):
        sys.exit(1)


@cli.command()
@click.argument("input", type=RIG)
@course_options
@bvh_options
@click.option("--method", type=METHOD, default="lbs",
              show_default=True, help="Deformer: linear blend, dual quaternion, or CoR.")
@click.option("--fps", type=float, default=30.0, show_default=True, help="Samples per second.")
@clip_option
@click.option("--frames", is_flag=True, help="Also list every sampled frame (text output).")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@verbosity_options
@_friendly
def quality(input: Path | str, method: str, fps: float, clip: str | None, frames: bool,
            as_json: bool, **course: Any) -> None:
    """Measure how well a deformer keeps the shape: volume, edges, flips, pinching, bulging.

    Example: skin2gltf quality out/cylinder.glb --method cor --json
    """
    from .deformers import Deformer
    from .io.cor_cache import DiskCache
    from .playback import clip_times
    from .quality import quality_report
    from .report import format_quality

    rig = _load(input, **course)
    animation = rig.animation(clip)
    with _progress("measuring") as progress:
        report = quality_report(rig, animation, clip_times(animation, fps),
                                Deformer(method, DiskCache()), progress=progress)
    if course.get("motion"):
        from .io.motions import read_motions
        from .limits import limits_for
        from .motion import motion_quality

        limits = limits_for(bool(course.get("allow_large")))
        motions = [m for p in course["motion"] for m in read_motions(
            p, limits=limits, allow_outside=bool(course.get("allow_outside")))]
        metrics = motion_quality(rig, motions, animation)
        if metrics is not None:
            report["motion"] = metrics.as_json()
    click.echo(json.dumps(report, indent=2) if as_json
               else format_quality(report, frames, verbose=_level() >= 2))


@cli.command()
@click.option("-o", "--output", required=True, callback=_output_folder,
              type=click.Path(file_okay=False),
              help="Folder to write monster.obj, monster.skeleton, monster.animations into "
                   "(created when missing).")
@verbosity_options
@_friendly
def monster(output: Path) -> None:
    """Write the bundled monster (Z-up, like the course's data) in the three course formats.

    Example: skin2gltf monster -o fixtures/
    """
    from .io.course import write_course_rig
    from .monster import monster_parts

    skeleton, mesh, key_t, key_q = monster_parts()
    for p in write_course_rig(output, "monster", skeleton, mesh, key_t, key_q):
        _say(f"wrote {p} ({_size(p)})")


def _pair(label: str) -> Callable[[click.Context, click.Parameter, Any], Any]:
    def convert(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
        if value is None:
            return None
        a, sep, b = str(value).lower().partition("x")
        if not (sep and a.isdigit() and b.isdigit()) or int(a) < 1 or int(b) < 1:
            raise click.BadParameter(f"{value!r} is not {label}")
        return int(a), int(b)

    return convert


@cli.command()
@rig_to_file("OUT.png (a still, or a sheet with --sheet), OUT.gif, OUT.mp4 or OUT.html (a "
             "page to play it in a browser).",
             lambda: formats.PREVIEW_WRITERS, "the input's name with .png")
@click.option("--mode", type=click.Choice(["shaded", "wireframe", "weights", "skeleton"]),
              default="shaded", show_default=True, help="What to draw.")
@click.option("--time", "time_", type=float, default=0.0, show_default=True,
              help="Time of a still, seconds, within the clip.")
@click.option("--fps", type=float, default=24.0, show_default=True,
              help="Frames per second of a .gif/.mp4.")
@clip_option
@click.option("--start", type=float, default=None,
              help="First time of a clip or sheet, within the clip [default: 0].")
@click.option("--end", type=float, default=None,
              help="Last time of a clip or sheet, within the clip [default: the clip's end].")
@click.option("--size", callback=_pair("WIDTHxHEIGHT, e.g. 640x480"), default="640x480",
              show_default=True, help="Image size in pixels.")
@click.option("--sheet", callback=_pair("COLSxROWS, e.g. 4x1"), default=None,
              help="A contact sheet of COLSxROWS evenly spaced frames in one PNG.")
@click.option("--camera", type=click.Choice(["front", "side", "top", "three-quarter"]),
              default="three-quarter", show_default=True, help="Where the camera looks from.")
@click.option("--camera-motion", type=click.Choice(["follow", "fixed"]), default=None,
              help="follow: the camera moves with the character, framed by its own size; "
                   "fixed: one camera frames the whole path [default: follow for a clip that "
                   "travels farther than the character's size, else fixed].")
@click.option("--method", "methods", default="lbs", show_default=True, metavar="M[,M...]",
              help="Deformers lbs, dqs, cor; several are shown side by side.")
@click.option("--joint", default=None, metavar="NAME|INDEX",
              help="With --mode weights: one joint's weight as a heat map (blue 0, cyan "
                   "0.25, green 0.5, yellow 0.75, red 1): its name (any case, if only one "
                   "matches) or its index among the skin's joints.")
@click.option("--no-embed", is_flag=True,
              help="For .html: write the rig as NAME.glb beside the page, which reads it by a "
                   "relative URL (serve the folder over HTTP), instead of inside it.")
@verbosity_options
@_friendly
def preview(input: Path | str, output: Path | str, fmt: str | None, mode: str, time_: float,
            fps: float, clip: str | None, start: float | None, end: float | None,
            size: tuple[int, int], sheet: tuple[int, int] | None, camera: str,
            camera_motion: str | None, methods: str, joint: str | None, no_embed: bool,
            **course: Any) -> None:
    """Render a rig headless (OSMesa): a still, a contact sheet, or a clip; or write a page
    that plays it in a browser, offline (three.js inlined).

    Example: skin2gltf preview out/cylinder.glb -o out/bend.png --sheet 4x1 --end 3
    """
    from .deformers import Deformer
    from .io.cor_cache import DiskCache
    from .io.stdio import output_suffix
    from .limits import limits_for
    from .playback import MOVIE
    from .preview import output_kind, render_preview, start_renderer

    output = _into(output, fmt, input, ".png")
    suffix = output_suffix(output, fmt, tuple(formats.PREVIEW_WRITERS))
    if suffix == ".html":
        return _preview_page(input, output, fmt, no_embed, sheet=sheet, mode=mode, clip=clip,
                             time=time_, size=size, camera=camera, camera_motion=camera_motion,
                             methods=methods, joint=joint, course=course)
    if no_embed:
        raise click.UsageError("--no-embed applies to .html output only")
    kind = output_kind(Path(str(output)).with_suffix(suffix) if output != "-"
                       else Path(f"-{suffix}"), sheet, size)
    worker = start_renderer(kind, size, mode)  # pyrender imports in it while the rig is read
    rig = _load(input, output=output, **course)
    guessed = len(rig.guesses)
    bar: list[Callable[[int, int], None]] = []  # the progress bar open now, if any
    stream = kind == MOVIE  # its frames are rendered while the writer encodes them

    def progress(done: int, total: int) -> None:
        for update in bar:
            update(done, total)

    with _bar(bar, "rendering", not stream):
        images = render_preview(rig, kind, mode=mode, clip=clip, time=time_, fps=fps, size=size,
                                sheet=sheet, camera=camera, start=start, end=end,
                                methods=[m.strip() for m in methods.split(",")],
                                deformer=Deformer(cache=DiskCache()), progress=progress,
                                joint=joint,
                                limits=limits_for(bool(course.get("allow_large"))),
                                source=str(input), camera_motion=camera_motion, stream=stream,
                                worker=worker)
    for guess in rig.guesses[guessed:]:
        _note(f"note: {guess}")

    def write(target: Path, one: bool) -> list[Path]:
        try:
            with _bar(bar, "rendering", stream):  # closed before the "wrote" lines
                formats.row_for(formats.PREVIEW_WRITERS, target).function(target, images, fps)
        except (OSError, ValueError) as e:
            raise Failure(f"{output}: cannot write: {getattr(e, 'strerror', None) or e}") from None
        return [target]

    _emit(output, fmt, formats.PREVIEW_WRITERS, write)


def _preview_page(input: Path | str, output: Path | str, fmt: str | None, no_embed: bool, *,
                  sheet: tuple[int, int] | None, methods: str, course: dict[str, Any],
                  **view: Any) -> None:
    """``preview`` of an ``.html`` output: the page (:func:`skin2gltf.page.build_page`)."""
    from .deformers import Deformer
    from .io.cor_cache import DiskCache
    from .io.stdio import is_stdio
    from .limits import limits_for
    from .page import build_page

    ctx = click.get_current_context()
    given = [f"--{n}" for n in ("fps", "start", "end")
             if ctx.get_parameter_source(n) == click.core.ParameterSource.COMMANDLINE]
    if sheet is not None:
        given.insert(0, "--sheet")
    if given:
        raise click.UsageError(f"{', '.join(given)}: a page plays the whole clip itself; "
                               "these apply to .png, .gif and .mp4 output")
    if no_embed and (is_stdio(output) or not Path(str(output)).suffix):
        raise click.UsageError("--no-embed writes NAME.glb beside the page: give -o NAME.html")
    rig = _load(input, output=output, **course)
    guessed = len(rig.guesses)
    with _progress("building the page"):
        page = build_page(rig, methods=[m.strip() for m in methods.split(",")],
                          deformer=Deformer(cache=DiskCache()),
                          limits=limits_for(bool(course.get("allow_large"))),
                          source=str(input), **view)
    for guess in rig.guesses[guessed:]:
        _note(f"note: {guess}")
    row = formats.PREVIEW_WRITERS[".html"]
    _emit(output, fmt, formats.PREVIEW_WRITERS,
          lambda target, one: row.function(target, page, embed=not no_embed))


def batch_reader_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Reader options of ``batch``: each applies to every rig whose reader takes it."""
    fn = _apply(fn, [click.option(
        "--up", type=click.Choice(["y", "z"]), default=None,
        help="Up axis of .obj and .bvh rigs [default: z for .obj, y for .bvh].")])
    fn = _section(_apply(fn, [
        click.option("--seconds-per-key", type=float, default=None, callback=_seconds_per_key,
                     help="Seconds between keyframes [default: convert's]."),
        click.option("--playback", type=PLAYBACK, default=None,
                     help="How the keys play [default: loop]."),
        click.option("--interpolation", type=INTERP, default=None,
                     help="Blend between keys or hold each [default: linear]."),
        click.option("--root-motion", callback=_floats(3), metavar="DX,DY,DZ",
                     help="Offset the root travels over one forward pass of the clip."),
    ]), 4, COURSE_HEADING)
    fn = _section(_apply(fn, [
        click.option("--scale", type=float, default=None,
                     help="Multiply the lengths of .bvh rigs (0.01: cm to m) [default: "
                          "convert's]."),
        click.option("--body", type=click.Choice(["capsules", "none"]), default=None,
                     help="Capsules around the bones of .bvh rigs, or none [default: "
                          "capsules]."),
        click.option("--bvh-scale", type=float, default=None, hidden=True,
                     help="The old name of --scale (deprecated)."),
    ]), 3, BVH_HEADING)
    _old_name(fn, "bvh_scale", "scale")
    return fn


def _old_name(fn: Callable[..., Any], name: str, of: str) -> None:
    """Mark option ``name`` of ``fn`` as an old name of option ``of`` (see :func:`flag_for`)."""
    for p in fn.__click_params__:  # type: ignore[attr-defined]
        if p.name == name:
            setattr(p, OLD_NAME_OF, of)


def _sidecar_value(name: str, value: Any, folder: Path) -> Any:
    """A batch sidecar's ``value`` for reader option ``name``, checked by the very option of
    ``convert`` that takes it on the command line (file names are relative to ``folder``)."""
    from .io.files import relative_name_problem

    param = next((p for p in convert.params if p.name == name), None)
    if param is None:
        raise Skin2GltfError("is not an option of convert")
    if value is None or isinstance(value, (bool, dict)):
        raise Skin2GltfError(f"{json.dumps(value)} is not a value for it")
    if isinstance(value, list):
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise Skin2GltfError(f"{json.dumps(value)} is not a list of numbers")
        value = ",".join(repr(float(v)) for v in value)
    if isinstance(param.type, click.Path):
        if not isinstance(value, str):
            raise Skin2GltfError(f"{json.dumps(value)} is not a file name")
        problem = relative_name_problem(value)
        if problem is not None:
            raise Skin2GltfError(f"{value!r} {problem} (give a file in the rig's folder, by "
                                 "a name relative to it)")
        value = str(folder / value)
    try:
        return param.process_value(click.Context(convert, info_name="convert"), value)
    except click.BadParameter as e:
        raise Skin2GltfError(" ".join(e.message.split())) from None


def _rig_flags() -> dict[str, str]:
    """How ``batch`` names each option a rig's reader takes (:func:`flag_for`: the flag typed,
    ``--bvh-scale`` for ``--bvh-scale``; plainly for the sidecars' own, such as ``skeleton``)."""
    from .io.formats import READERS
    from .io.load import MOTION_OPTIONS

    names = {n for r in READERS.values() for n in r.options} | set(MOTION_OPTIONS)
    return {n: str(flag_for(n)) for n in sorted(names)}


def _jobs(ctx: click.Context, param: click.Parameter, value: int) -> int:
    from .workers import cpu_count

    return cpu_count() if value == 0 else value


@cli.command()
@click.argument("src", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.argument("dst", type=click.Path(file_okay=False), callback=_output_folder)
@click.option("-j", "--jobs", type=click.IntRange(0, 256), default=1, show_default=True,
              callback=_jobs, help="Rigs converted at once, each in its own process; 0: one "
                                   "per CPU.")
@click.option("-r", "--recursive", is_flag=True,
              help="Also convert the rigs in subfolders, into the same subfolders of DST.")
@click.option("--shard", default=None, metavar="K/N",
              help="Convert only shard K of N (by a hash of each rig's name): N runs with "
                   "K = 1..N convert each rig exactly once.")
@click.option("--allow-large", is_flag=True,
              help="Read inputs beyond the resource limits (README: Limits).")
@click.option("--html", is_flag=True,
              help="Also a page per rig (DST/NAME.html, as preview -o NAME.html writes it) "
                   "with a thumbnail (DST/NAME.png), and DST/index.html linking them all.")
@batch_reader_options
@verbosity_options
@_friendly
def batch(src: Path, dst: Path, jobs: int, recursive: bool, shard: str | None,
          allow_large: bool, html: bool, bvh_scale: float | None, **options: Any) -> int:
    """Convert every rig in SRC (.obj with sidecars, .gltf, .glb, .bvh) into DST/<name>.glb,
    rebuilding only what changed; exit 1 if any rig failed, 130/143/129 if stopped by
    SIGINT/SIGTERM/SIGHUP.

    Options below apply to every rig that takes them. A file NAME.skin2gltf.json beside a rig
    holds options for that rig alone, by the names convert gives them, and overrides them:
    {"seconds-per-key": 0.04, "playback": "once", "skeleton": "shared.skeleton"}.

    Example: skin2gltf batch rigs/ out/rigs/ -j 0 -r
    """
    from .batch import convert_all, parse_shard, plan, record, summary, unfinished, write_index
    from .workers import stop_signals

    if html:  # three.js is there before any rig is converted
        from .io.html_page import three_dir

        try:
            three_dir()
        except Skin2GltfError as e:
            raise Skin2GltfError(e.message, option="html") from None

    if bvh_scale is not None:
        if options["scale"] not in (None, bvh_scale):
            raise click.UsageError("--bvh-scale is the old name of --scale: give one")
        options["scale"] = bvh_scale
        _say("warning: --bvh-scale is deprecated: it is --scale, as for convert")
    shards = parse_shard(shard) if shard else None
    with stop_signals() as stop:
        work = plan(src, dst, shards, options=options, check=_sidecar_value,
                    recursive=recursive, allow_large=allow_large,
                    stopped=lambda: stop.signum is not None, html=html)
        for line in work.skipped:
            _say(f"note: {line}")
        for p in work.removed:
            _say(f"note: removed {p}, a temporary file an interrupted run left")
        with _progress("converting", len(work.todo)) as progress:

            def report(job: Any, result: Any, done: int) -> None:
                _say(f"{'failed' if result.error else 'converted'} {job.source} -> "
                     f"{job.output}", 2)
                for note in result.notes:
                    _say(note, 2 if note.startswith("repaired:") else 1)
                progress(done, len(work.todo))

            results = convert_all(work, jobs, stop, report, flags=_rig_flags())
        record(work, results)
        if html and stop.signum is None:
            index, listed = write_index(dst)
            _say(f"wrote {index} ({count(listed, 'rig')})")
        line, errors = summary(work, results, stop.name)
        for e in errors:
            click.echo(f"Error: {e}", err=True)
        if stop.signum is not None:
            for source in unfinished(work, results):
                click.echo(f"not converted: {source} (interrupted)", err=True)
        _say(line)
        if stop.signum is not None:
            return SIGNAL_EXIT[stop.signum]
    return 1 if errors else 0


def main() -> None:
    """Console entry point: the command, then :func:`_end` with its exit status."""
    try:
        cli(prog_name="skin2gltf")
    except SystemExit as e:
        _end(e.code)
    _end(0)


def _end(code: object) -> None:
    """Exit with ``code`` as :class:`SystemExit` would, without Python's teardown when nothing
    but this thread is left: the ``atexit`` handlers run and the standard streams are
    flushed, then the process ends (the modules' and objects' clean-up at exit, 0.03-0.06 s
    after a preview, frees nothing the system does not). With other threads still running,
    the ordinary exit, which waits for them."""
    import atexit

    if threading.active_count() > 1:
        sys.exit(code)
    if isinstance(code, int):
        status = code
    elif code is None:
        status = 0
    else:  # a message, as SystemExit prints it
        print(code, file=sys.stderr)
        status = 1
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more to say
            pass
    os._exit(status & 0xFF)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
