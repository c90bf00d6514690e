#!/usr/bin/env python3
"""Per-module mutation score from mutmut's results, equivalent mutants left out.

Usage: ``python scripts/mutation_report.py`` (after ``mutmut run``; ``make mutate`` runs both).
Reads ``mutmut results --all true`` and ``mutation-equivalents.txt`` (one mutant name per line,
then `` # `` and the reason it cannot be killed), prints a table per module (killed, survived,
equivalent, not yet run, score = killed / (killed + survived)) and writes the survivors to
``mutants/survivors.txt`` for review.
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KILLED = {"killed", "timeout", "segfault", "caught by type check"}
# A mutant that no test reaches is as alive as one that every test lets through.
SURVIVED = {"survived", "suspicious", "no tests"}


def equivalents() -> dict[str, str]:
    path = ROOT / "mutation-equivalents.txt"
    out = {}
    if path.exists():
        for line in path.read_text().splitlines():
            name, _, reason = line.partition("#")
            if name.strip():
                out[name.strip()] = reason.strip()
    return out


def main() -> int:
    mutmut = Path(sys.executable).with_name("mutmut")
    proc = subprocess.run([str(mutmut), "results", "--all", "true"], cwd=ROOT,
                          capture_output=True, text=True)
    if proc.returncode:
        print(proc.stderr, file=sys.stderr)
        return proc.returncode
    eq = equivalents()
    rows: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    survivors = []
    for line in proc.stdout.splitlines():
        m = re.match(r"\s*(\S+__mutmut_\d+):\s*(.+?)\s*$", line)
        if not m:
            continue
        name, status = m.group(1), m.group(2)
        # mutmut names functions "pkg.mod.x_func__mutmut_N", methods "pkg.mod.xǁClassǁm__mutmut_N"
        module = re.split(r"\.x(?:_|ǁ)", name, maxsplit=1)[0]
        if name in eq:
            rows[module]["equivalent"] += 1
        elif status in KILLED:
            rows[module]["killed"] += 1
        elif status in SURVIVED:
            rows[module]["survived"] += 1
            survivors.append(name)
        else:
            rows[module]["not run"] += 1
    print(f"{'module':<32} {'killed':>7} {'survived':>9} {'equiv.':>7} {'not run':>8} {'score':>7}")
    for module in sorted(rows):
        r = rows[module]
        done = r["killed"] + r["survived"]
        score = f"{100 * r['killed'] / done:.1f}%" if done else "-"
        print(f"{module:<32} {r['killed']:>7} {r['survived']:>9} {r['equivalent']:>7} "
              f"{r['not run']:>8} {score:>7}")
    out = ROOT / "mutants" / "survivors.txt"
    if out.parent.is_dir():
        out.write_text("\n".join(survivors) + ("\n" if survivors else ""))
        print(f"{len(survivors)} survivors listed in {out.relative_to(ROOT)} "
              "(see one with: mutmut show NAME)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
