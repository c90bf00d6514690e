#!/usr/bin/env python3
"""Per-module mutation score from mutmut's results, equivalent mutants left out.

Usage: ``python scripts/mutation_report.py`` (after ``mutmut run``; ``make mutate`` runs both).
Reads ``mutmut results --all true`` and ``mutation-equivalents.txt`` (one mutant name per line,
then `` # `` and the reason it cannot be killed), prints a table per module (killed, survived,
equivalent, not yet run, score = killed / (killed + survived)) and writes the survivors to
``mutants/survivors.txt`` for review.

When ``mutants/sample.txt`` exists (``make mutate SAMPLE=N``, see
``scripts/mutation_sample.py``), a second table gives the same counts over the sampled mutants
alone, and the score of a module whose sample is fully decided is an unbiased estimate of the
whole module's, with a 95 % Wilson interval. A module whose sample is not all decided is then
scored on its first decided draws (see :func:`decided_prefixes`).
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KILLED = {"killed", "timeout", "segfault", "caught by type check"}
# A mutant that no test reaches is as alive as one that every test lets through.
SURVIVED = {"survived", "suspicious", "no tests"}
SAMPLE = ROOT / "mutants" / "sample.txt"


def equivalents() -> dict[str, str]:
    path = ROOT / "mutation-equivalents.txt"
    out = {}
    if path.exists():
        for line in path.read_text().splitlines():
            name, _, reason = line.partition("#")
            if name.strip():
                out[name.strip()] = reason.strip()
    return out


def module_of(name: str) -> str:
    """mutmut names functions "pkg.mod.x_func__mutmut_N", methods "pkg.mod.xǁClassǁm__mutmut_N"."""
    return re.split(r"\.x(?:_|ǁ)", name, maxsplit=1)[0]


def statuses() -> dict[str, str]:
    """Every mutant's status as ``mutmut results --all true`` gives it."""
    mutmut = Path(sys.executable).with_name("mutmut")
    proc = subprocess.run([str(mutmut), "results", "--all", "true"], cwd=ROOT,
                          capture_output=True, text=True)
    if proc.returncode:
        raise SystemExit(proc.stderr)
    out = {}
    for line in proc.stdout.splitlines():
        m = re.match(r"\s*(\S+__mutmut_\d+):\s*(.+?)\s*$", line)
        if m:
            out[m.group(1)] = m.group(2)
    return out


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k / n."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def table(status: dict[str, str], eq: dict[str, str], names, interval: bool) -> list[str]:
    rows: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    survivors = []
    for name in names:
        s, module = status[name], module_of(name)
        if name in eq:
            rows[module]["equivalent"] += 1
        elif s in KILLED:
            rows[module]["killed"] += 1
        elif s in SURVIVED:
            rows[module]["survived"] += 1
            survivors.append(name)
        else:
            rows[module]["not run"] += 1
    head = f"{'module':<32} {'killed':>7} {'survived':>9} {'equiv.':>7} {'not run':>8} {'score':>7}"
    print(head + ("  95 % interval" if interval else ""))
    for module in sorted(rows):
        r = rows[module]
        done = r["killed"] + r["survived"]
        score = f"{100 * r['killed'] / done:.1f}%" if done else "-"
        line = (f"{module:<32} {r['killed']:>7} {r['survived']:>9} {r['equivalent']:>7} "
                f"{r['not run']:>8} {score:>7}")
        if interval and done and not r["not run"]:
            lo, hi = wilson(r["killed"], done)
            line += f"  {100 * lo:.1f}-{100 * hi:.1f}%"
        print(line)
    return survivors


#: A module whose sample is not all decided is scored on its first N draws, N the largest
#: multiple of this whose draws are all decided.
BLOCK = 10


def decided_prefixes(status: dict[str, str], eq: dict[str, str], sample: list[str]) -> None:
    """For a module whose sample is not all decided: the score over its first N draws (in
    the order they were drawn), N the largest multiple of :data:`BLOCK` for which they are
    all decided. The draw is uniform and in random order, so these N are a uniform random
    sample too, when they were chosen before the run (``make mutate SAMPLE=N`` with a
    smaller N draws its own sample; a run of the first N names of a larger one, as
    ``mutation_sample.py N SEED FIRST`` prints, decides exactly these). Whereas the decided
    mutants as a whole lean towards the quick ones mutmut runs first, and so would a prefix
    that ends wherever the first undecided draw happens to be."""
    draws: dict[str, list[str]] = defaultdict(list)
    for name in sample:
        draws[module_of(name)].append(name)
    rows = []
    for module, names in sorted(draws.items()):
        decided = [n in eq or status[n] in KILLED or status[n] in SURVIVED for n in names]
        if all(decided):
            continue
        first = decided.index(False) // BLOCK * BLOCK
        scored = [n for n in names[:first] if n not in eq]
        rows.append((module, first, sum(status[n] in KILLED for n in scored), len(scored)))
    if not rows:
        return
    print(f"\nModules whose sample is not all decided, scored on their first draws (a multiple "
          f"of {BLOCK}, all decided):")
    print(f"{'module':<32} {'draws':>6} {'killed':>7} {'survived':>9} {'score':>7}  95 % interval")
    for module, first, killed, n in rows:
        if not n:
            print(f"{module:<32} {first:>6} {'-':>7} {'-':>9} {'-':>7}")
            continue
        lo, hi = wilson(killed, n)
        print(f"{module:<32} {first:>6} {killed:>7} {n - killed:>9} "
              f"{100 * killed / n:>6.1f}%  {100 * lo:.1f}-{100 * hi:.1f}%")


def main() -> int:
    status, eq = statuses(), equivalents()
    survivors = table(status, eq, sorted(status), interval=False)
    out = ROOT / "mutants" / "survivors.txt"
    if out.parent.is_dir():
        out.write_text("\n".join(survivors) + ("\n" if survivors else ""))
        print(f"{len(survivors)} survivors listed in {out.relative_to(ROOT)} "
              "(see one with: mutmut show NAME)")
    if SAMPLE.is_file():
        sample = [n for n in SAMPLE.read_text().split() if n in status]
        print(f"\nThe random sample of {SAMPLE.relative_to(ROOT)} ({len(sample)} mutants); a "
              "module's score is an estimate of the whole module's once none is left to run:")
        table(status, eq, sample, interval=True)
        decided_prefixes(status, eq, sample)
    return 0


if __name__ == "__main__":
    sys.exit(main())
