#!/usr/bin/env python3
"""A uniform random sample of each module's mutants (``make mutate SAMPLE=N [SEED=S]``).

The full campaign is an overnight job (about 15,000 mutants); a sample of N mutants per module,
drawn uniformly from all of its mutants (already decided ones included, so the sample is not
biased towards the quick mutants that mutmut runs first), gives an unbiased estimate of each
module's score in an hour or two. The sample is written to ``mutants/sample.txt`` (read by
``scripts/mutation_report.py``); the names of its mutants that have no verdict yet are printed,
space-separated, for ``mutmut run``. The same seed and N give the same sample. With FIRST,
only the first FIRST draws of each module are printed: a uniform sample as well, decided
sooner, which the report scores on its own while the rest of the sample waits (a later run
with a larger FIRST goes on from there).

Usage: ``python scripts/mutation_sample.py N [SEED [FIRST]]``.
"""

from __future__ import annotations

import json
import random
import sys
from collections import defaultdict
from pathlib import Path

from mutation_report import module_of

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    n = int(sys.argv[1])
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    first = int(sys.argv[3]) if len(sys.argv) > 3 else n
    verdict: dict[str, int | None] = {}
    for meta in sorted((ROOT / "mutants").rglob("*.py.meta")):
        verdict.update(json.loads(meta.read_text()).get("exit_code_by_key", {}))
    if not verdict:
        print("no mutants yet: run `make mutate` once first (it generates them)", file=sys.stderr)
        return 2
    by_module: dict[str, list[str]] = defaultdict(list)
    for name in sorted(verdict):
        by_module[module_of(name)].append(name)
    rng = random.Random(seed)
    sample: list[str] = []
    run: list[str] = []
    for module in sorted(by_module):
        names = by_module[module]
        drawn = rng.sample(names, min(n, len(names)))
        sample += drawn
        run += drawn[:first]
    (ROOT / "mutants" / "sample.txt").write_text("\n".join(sample) + "\n")
    print(" ".join(name for name in run if verdict[name] is None))
    return 0


if __name__ == "__main__":
    sys.exit(main())
