"""Batch conversion: which rigs of a folder to convert, and converting them in a process pool.

Every rig in SRC (an ``.obj`` with its sidecars, a ``.gltf`` with the files it names, a
``.glb``) becomes ``DST/<name>.glb``. Two rigs with one name make one output, from the first
of :data:`SOURCE_ORDER` (the OBJ wins). A rig is rebuilt only when its output is older than
one of its inputs or than skin2gltf's own sources, like ``make``; a rig that failed is not
retried until one of those changes (its error is kept in :data:`FAILURES` in DST and reported
again).
"""

from __future__ import annotations

import json
import os
import zlib
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path

from .errors import Skin2GltfError

SOURCE_ORDER = (".obj", ".gltf", ".glb", ".bvh")
# Files beside NAME.obj that are part of the rig (what the course reader and OBJ materials read).
OBJ_SIDECARS = (".skeleton", ".animations", ".mtl", ".png", ".jpg", ".jpeg")
FAILURES = ".skin2gltf-batch-failures.json"


@dataclass(frozen=True)
class Job:
    """One rig to convert: ``source`` (and the other ``inputs`` it reads) into ``output``."""

    name: str
    source: Path
    inputs: tuple[Path, ...]
    output: Path
    options: tuple[tuple[str, float], ...] = ()  # reader options, e.g. (("scale", 0.01),)


@dataclass
class Plan:
    """What a batch run does: ``todo`` to convert, ``current`` up to date, ``failed_before``
    (job, message) that failed with these very inputs and are not retried."""

    todo: list[Job] = field(default_factory=list)
    current: list[Job] = field(default_factory=list)
    failed_before: list[tuple[Job, str]] = field(default_factory=list)


def parse_shard(text: str) -> tuple[int, int]:
    """``"K/N"`` as ``(K, N)`` with ``1 <= K <= N``."""
    k, sep, n = text.partition("/")
    if not (sep and k.isdigit() and n.isdigit()) or not 1 <= int(k) <= int(n):
        raise Skin2GltfError(f"--shard: {text!r} is not K/N with 1 <= K <= N (e.g. 1/4)")
    return int(k), int(n)


def in_shard(name: str, shard: tuple[int, int] | None) -> bool:
    """Whether rig ``name`` belongs to shard ``(K, N)``: by a hash of the name, so a rig stays
    in its shard however the collection grows, and the N shards split it exactly."""
    if shard is None:
        return True
    k, n = shard
    return zlib.crc32(name.encode("utf-8")) % n == k - 1


def _gltf_files(path: Path) -> list[Path]:
    """Local files a ``.gltf`` names (buffers and images), those that exist."""
    try:
        doc = json.loads(path.read_bytes())
    except (OSError, ValueError, UnicodeDecodeError):
        return []  # the conversion reports it
    out = []
    for kind in ("buffers", "images"):
        items = doc.get(kind) if isinstance(doc, dict) else None
        for item in items if isinstance(items, list) else []:
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and ":" not in uri:
                p = path.parent / uri
                if p.is_file():
                    out.append(p)
    return out


def find_jobs(src: Path, dst: Path, shard: tuple[int, int] | None = None) -> list[Job]:
    """The rigs of folder ``src`` (not its subfolders) in name order, one job per name."""
    if not src.is_dir():
        raise Skin2GltfError(f"{src}: no such folder")
    found: dict[str, Path] = {}
    for p in sorted(src.iterdir()):
        ext = p.suffix.lower()
        if ext not in SOURCE_ORDER or not p.is_file():
            continue
        have = found.get(p.stem)
        if have is None or SOURCE_ORDER.index(ext) < SOURCE_ORDER.index(have.suffix.lower()):
            found[p.stem] = p
    jobs = []
    for name in sorted(found):
        if not in_shard(name, shard):
            continue
        source = found[name]
        ext = source.suffix.lower()
        if ext == ".obj":
            extra = [source.with_suffix(s) for s in OBJ_SIDECARS]
            extra = [p for p in extra if p.is_file()]
        elif ext == ".gltf":
            extra = _gltf_files(source)
        else:
            extra = []
        jobs.append(Job(name, source, (source, *extra), dst / f"{name}.glb"))
    return jobs


def tool_mtime(package: Path | None = None) -> float:
    """The newest modification time of skin2gltf's own sources (a change rebuilds everything)."""
    root = package or Path(__file__).resolve().parent
    return max((p.stat().st_mtime for p in root.rglob("*.py")), default=0.0)


def _stamp(job: Job) -> dict[str, float]:
    return {str(p): p.stat().st_mtime for p in job.inputs if p.exists()}


def _load_failures(dst: Path) -> dict:
    try:
        data = json.loads((dst / FAILURES).read_text("utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def plan(src: Path, dst: Path, shard: tuple[int, int] | None = None,
         tool: float | None = None, bvh_scale: float | None = None) -> Plan:
    """Sort the jobs of ``src`` into to do, up to date and failed before (see module doc).
    ``bvh_scale`` is the ``--scale`` of ``.bvh`` rigs (BVH is often in centimetres)."""
    tool = tool_mtime() if tool is None else tool
    failures = _load_failures(dst)
    out = Plan()
    for job in find_jobs(src, dst, shard):
        if bvh_scale is not None and job.source.suffix.lower() == ".bvh":
            job = replace(job, options=(("scale", float(bvh_scale)),))
        newest = max([tool, *(p.stat().st_mtime for p in job.inputs if p.exists())])
        if job.output.exists() and job.output.stat().st_mtime >= newest:
            out.current.append(job)
            continue
        record = failures.get(job.name)
        if (isinstance(record, dict) and record.get("inputs") == _stamp(job)
                and record.get("tool") == tool and isinstance(record.get("error"), str)):
            out.failed_before.append((job, record["error"]))
            continue
        out.todo.append(job)
    return out


def record_failures(dst: Path, jobs: Iterable[Job], results: dict[str, str | None],
                    tool: float | None = None) -> None:
    """Keep (in ``dst``) the errors of this run's failed jobs, forget those that succeeded."""
    tool = tool_mtime() if tool is None else tool
    failures = _load_failures(dst)
    for job in jobs:
        error = results.get(job.name)
        if error is None:
            failures.pop(job.name, None)
        else:
            failures[job.name] = {"inputs": _stamp(job), "tool": tool, "error": error}
    path = dst / FAILURES
    if failures:
        from .io.files import write_text_atomic

        write_text_atomic(path, lambda: json.dumps(failures, indent=1, sort_keys=True) + "\n")
    elif path.exists():
        os.unlink(path)


def convert_job(job: Job) -> str | None:
    """Convert one job; None on success, else the one-line error (naming the source)."""
    from .io.gltf_write import write_gltf
    from .io.load import load_rig

    try:
        write_gltf(load_rig(job.source, **dict(job.options)), job.output)
    except Skin2GltfError as e:
        message = str(e)
    except Exception as e:  # noqa: BLE001 - a bug on one rig must not stop the others
        message = f"internal error ({type(e).__name__}: {e})"
    else:
        return None
    message = " ".join(message.split())
    return message if str(job.source) in message else f"{job.source}: {message}"


def run_jobs(
    jobs: list[Job], workers: int = 1, convert: Callable[[Job], str | None] = convert_job
) -> Iterator[tuple[Job, str | None]]:
    """Convert ``jobs`` (in ``workers`` processes when more than one), yielding
    ``(job, error or None)`` as each finishes."""
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield job, convert(job)
        return
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
        futures = {pool.submit(convert, job): job for job in jobs}
        for future in as_completed(futures):
            yield futures[future], future.result()


def summary(work: Plan, results: dict[str, str | None]) -> tuple[str, list[str]]:
    """The run's summary line and its error messages (this run's and those kept from before,
    sorted by rig name)."""
    from .words import count

    failed = sorted([(name, e) for name, e in results.items() if e is not None]
                    + [(job.name, e) for job, e in work.failed_before])
    done = sum(1 for e in results.values() if e is None)
    total = len(work.todo) + len(work.current) + len(work.failed_before)
    line = (f"batch: {count(done, 'rig')} converted, {len(work.current):,} up to date, "
            f"{len(failed):,} failed (of {total:,})")
    return line, [e for _, e in failed]
