"""The command line: each command reads, calls the library once, writes and reports."""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from . import __version__
from .errors import Skin2GltfError


class Failure(click.ClickException):
    """A Skin2GltfError shown as one ``Error:`` line with exit status 2."""

    exit_code = 2


def _friendly(fn: Callable[..., Any]) -> Callable[..., Any]:
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except Skin2GltfError as e:
            raise Failure(str(e)) from None

    return wrapper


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


def _output(ctx: click.Context, param: click.Parameter, value: str) -> Path:
    path = Path(value)
    if not path.parent.is_dir():
        raise click.BadParameter(f"folder {str(path.parent)!r} does not exist")
    return path


INPUT = click.Path(exists=True, dir_okay=False, readable=True, path_type=Path)
PLAYBACK = click.Choice(["loop", "pingpong", "once"])
INTERP = click.Choice(["linear", "step"])


def course_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Options that say how to read the course formats (.obj with .skeleton/.animations)."""
    opts = [
        click.option("--skeleton", type=INPUT, help="Skeleton file [default: RIG.skeleton]."),
        click.option("--animations", type=INPUT,
                     help="Keyframe file [default: RIG.animations if it exists]."),
        click.option("--up", type=click.Choice(["y", "z"]), default=None,
                     help="Up axis of the source; z sources are stood upright [default: y]."),
        click.option("--seconds-per-key", type=float, default=None,
                     help="Seconds between keyframes [default: 1]."),
        click.option("--playback", type=PLAYBACK, default=None,
                     help="How the keys play [default: loop]."),
        click.option("--interpolation", type=INTERP, default=None,
                     help="Blend between keys or hold each [default: linear]."),
        click.option("--root-motion", callback=_floats(3), metavar="DX,DY,DZ",
                     help="Offset the root travels over one forward pass of the clip."),
        click.option("--texture", type=INPUT, default=None,
                     help="Base-colour texture (.png/.jpg) [default: RIG.png beside RIG.obj]."),
        # Not a course option, but every command that reads a rig takes these options.
        click.option("--allow-large", is_flag=True,
                     help="Read inputs beyond the resource limits (README: Limits)."),
    ]
    for o in reversed(opts):
        fn = o(fn)
    return fn


def _load(path: Path, auto_weights: bool = True, allow_large: bool = False,
          **course: Any) -> Any:
    from .io.load import load_rig

    return load_rig(path, auto_weights=auto_weights, allow_large=allow_large, **course)


def _report(paths: list[Path]) -> None:
    for p in paths:
        click.echo(f"wrote {p} ({p.stat().st_size:,} bytes)", err=True)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="skin2gltf")
def cli() -> None:
    """Turn skeleton rigs into animated, skinned glTF 2.0 that every viewer plays the same way."""


@cli.command()
@click.option("-o", "--output", required=True, callback=_output, help="OUT.glb or OUT.gltf.")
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
              help="Seconds between keys.")
@click.option("--playback", type=PLAYBACK, default="pingpong", show_default=True,
              help="once, loop (last key blends into the first) or pingpong.")
@click.option("--interpolation", type=INTERP, default="linear", show_default=True,
              help="Blend between keys, or hold each key until the next.")
@click.option("--color-weights", is_flag=True, help="Add COLOR_0 showing the weights.")
@click.option("--embed", is_flag=True, help="Put the buffer inside the .gltf as a data URI.")
@_friendly
def cylinder(output: Path, angles: list[float], color_weights: bool, embed: bool,
             **kw: Any) -> None:
    """Write the classic teaching rig: a cylinder bent by a 3-joint chain.

    Example: skin2gltf cylinder -o out/cylinder.glb --weights rigid
    """
    from .generate import cylinder as make
    from .io.gltf_write import write_gltf

    rig = make(angles_deg=angles, **kw)
    _report(write_gltf(rig, output, embed=embed, color_weights=color_weights))


@cli.command()
@click.argument("input", type=INPUT)
@click.option("-o", "--output", required=True, callback=_output, help="OUT.glb or OUT.gltf.")
@course_options
@click.option("--max-influences", type=click.Choice(["4", "8"]), default="4", show_default=True,
              help="Joints per vertex written (8 adds JOINTS_1/WEIGHTS_1).")
@click.option("--color-weights", is_flag=True, help="Add COLOR_0 showing the weights.")
@click.option("--embed", is_flag=True, help="Put the buffer inside the .gltf as a data URI.")
@_friendly
def convert(input: Path, output: Path, max_influences: str, color_weights: bool, embed: bool,
            **course: Any) -> None:
    """Convert a rig (OBJ with sk lines + .skeleton + .animations, or glTF/GLB) to skinned glTF.

    Example: skin2gltf convert fixtures/monster.obj -o out/monster.glb
    """
    from .io.gltf_write import write_gltf

    rig = _load(input, **course)
    for line in rig.repairs:
        click.echo(f"repaired: {line}", err=True)
    _report(write_gltf(rig, output, embed=embed, color_weights=color_weights,
                       max_influences=int(max_influences)))


@cli.command()
@click.argument("input", type=INPUT)
@click.option("-o", "--output", required=True, callback=_output,
              help="OUT.npz, .pc2, .mdd, or .glb/.gltf (morph-target animation).")
@course_options
@click.option("--fps", type=float, default=30.0, show_default=True, help="Samples per second.")
@click.option("--clip", default=None, help="Clip name [default: the first].")
@click.option("--start", type=float, default=None, help="First time, seconds [default: 0].")
@click.option("--end", type=float, default=None, help="Last time, seconds [default: clip end].")
@click.option("--normals", is_flag=True, help="Also bake per-frame normals.")
@click.option("--method", type=click.Choice(["lbs", "dqs", "cor"]), default="lbs",
              show_default=True, help="Deformer: linear blend, dual quaternion, or CoR.")
@click.option("--embed", is_flag=True, help="For .gltf output: buffer inside as a data URI.")
@click.option("--max-influences", type=click.IntRange(1, 64), default=None,
              help="Keep each vertex's N heaviest joints, renormalised (4: what viewers show "
                   "of convert's output) [default: all the rig has].")
@_friendly
def bake(input: Path, output: Path, fps: float, clip: str | None, start: float | None,
         end: float | None, normals: bool, method: str, embed: bool,
         max_influences: int | None, **course: Any) -> None:
    """Bake every vertex at every sampled frame into a vertex cache.

    Example: skin2gltf bake out/cylinder.glb -o out/cylinder.npz --fps 30
    """
    from .io.caches import bake_cache
    from .io.cor_cache import DiskCache
    from .skinning import clip_times, with_max_influences

    rig = _load(input, **course)
    if max_influences is not None:
        rig = with_max_influences(rig, max_influences)
    animation = rig.animation(clip)
    times = clip_times(animation, fps, start, end)
    _report(bake_cache(rig, animation, times, output, normals=normals, fps=fps, method=method,
                       embed=embed, cache=DiskCache()))


@cli.command()
@click.argument("input", type=INPUT)
@course_options
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("--strict", is_flag=True, help="Exit 1 if the file breaks any rule (problems).")
@_friendly
def inspect(input: Path, as_json: bool, strict: bool, **course: Any) -> None:
    """Describe a rig, its look and structure, and list every rule it breaks.

    Example: skin2gltf inspect out/cylinder.glb --json
    """
    from .report import describe, format_text

    info = describe(_load(input, auto_weights=False, **course))
    click.echo(json.dumps(info, indent=2) if as_json else format_text(info))
    if strict and info["problems"]:
        sys.exit(1)


@cli.command()
@click.argument("input", type=INPUT)
@course_options
@click.option("--method", type=click.Choice(["lbs", "dqs", "cor"]), default="lbs",
              show_default=True, help="Deformer: linear blend, dual quaternion, or CoR.")
@click.option("--fps", type=float, default=30.0, show_default=True, help="Samples per second.")
@click.option("--clip", default=None, help="Clip name [default: the first].")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@_friendly
def quality(input: Path, method: str, fps: float, clip: str | None, as_json: bool,
            **course: Any) -> None:
    """Measure how well a deformer keeps the shape: volume, edges, flips, pinching, bulging.

    Example: skin2gltf quality out/cylinder.glb --method cor --json
    """
    from .io.cor_cache import DiskCache
    from .quality import quality_report
    from .report import format_quality
    from .skinning import clip_times

    rig = _load(input, **course)
    animation = rig.animation(clip)
    report = quality_report(rig, animation, clip_times(animation, fps), method=method,
                            cache=DiskCache())
    click.echo(json.dumps(report, indent=2) if as_json else format_quality(report))


@cli.command()
@click.option("-o", "--output", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder to write monster.obj, monster.skeleton, monster.animations into.")
@_friendly
def monster(output: Path) -> None:
    """Write the bundled monster in the three course formats.

    Example: skin2gltf monster -o fixtures/
    """
    from .io.course import write_course_rig
    from .monster import monster_parts

    try:
        output.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise Skin2GltfError(f"{output}: cannot create the folder: {e.strerror or e}") from None
    skeleton, mesh, key_t, key_q = monster_parts()
    _report(write_course_rig(output, "monster", skeleton, mesh, key_t, key_q))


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
@click.argument("input", type=INPUT)
@click.option("-o", "--output", required=True, callback=_output,
              help="OUT.png (a still, or a sheet with --sheet), OUT.gif or OUT.mp4.")
@course_options
@click.option("--mode", type=click.Choice(["shaded", "wireframe", "weights", "skeleton"]),
              default="shaded", show_default=True, help="What to draw.")
@click.option("--time", "time_", type=float, default=0.0, show_default=True,
              help="Time of a still, seconds.")
@click.option("--fps", type=float, default=24.0, show_default=True,
              help="Frames per second of a .gif/.mp4.")
@click.option("--clip", default=None, help="Clip name [default: the first].")
@click.option("--start", type=float, default=None, help="First time of a clip or sheet.")
@click.option("--end", type=float, default=None, help="Last time of a clip or sheet.")
@click.option("--size", callback=_pair("WIDTHxHEIGHT, e.g. 640x480"), default="640x480",
              show_default=True, help="Image size in pixels.")
@click.option("--sheet", callback=_pair("COLSxROWS, e.g. 4x1"), default=None,
              help="A contact sheet of COLSxROWS evenly spaced frames in one PNG.")
@click.option("--camera", type=click.Choice(["front", "side", "top", "three-quarter"]),
              default="three-quarter", show_default=True, help="Where the camera looks from.")
@click.option("--method", "methods", default="lbs", show_default=True, metavar="M[,M...]",
              help="Deformers lbs, dqs, cor; several are shown side by side.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@_friendly
def preview(input: Path, output: Path, mode: str, time_: float, fps: float, clip: str | None,
            start: float | None, end: float | None, size: tuple[int, int],
            sheet: tuple[int, int] | None, camera: str, methods: str, quiet: bool,
            **course: Any) -> None:
    """Render a rig headless (OSMesa): a still, a contact sheet, or a clip.

    Example: skin2gltf preview out/cylinder.glb -o out/bend.png --sheet 4x1 --end 3
    """
    from .io.cor_cache import DiskCache
    from .io.images import write_animation, write_image
    from .preview import MOVIE, output_kind, render_preview

    kind = output_kind(output, sheet, size)
    rig = _load(input, **course)
    show = not quiet and sys.stderr.isatty()
    with click.progressbar(length=1, label="rendering", file=sys.stderr, hidden=not show) as bar:

        def progress(done: int, total: int) -> None:
            bar.length = total
            bar.update(done - bar.pos)

        images = render_preview(rig, kind, mode=mode, clip=clip, time=time_, fps=fps, size=size,
                                sheet=sheet, camera=camera, start=start, end=end,
                                methods=[m.strip() for m in methods.split(",")],
                                cache=DiskCache(), progress=progress)
    try:
        if kind == MOVIE:
            write_animation(output, images, fps)
        else:
            write_image(output, images[0])
    except (OSError, ValueError) as e:
        raise Failure(f"{output}: cannot write: {getattr(e, 'strerror', None) or e}") from None
    _report([output])


def main() -> None:
    """Console entry point."""
    cli(prog_name="skin2gltf")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
