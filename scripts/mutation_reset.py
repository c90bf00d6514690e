#!/usr/bin/env python3
"""Prepare ``mutants/`` for a run with a fresh test mapping (``make mutate FRESH=1``).

mutmut records which tests reach each function once, and afterwards only adds tests that are
new: when the code moves on (a reader that now calls another helper), the mapping goes stale
and a mutant is run against too few tests. This removes the recording
(``mutants/mutmut-stats.json``), so that the next run makes it again, and resets every verdict
that such a mapping could have got wrong (survived, no tests, suspicious, interrupted) to "not
checked"; kills and timeouts stand, since a test did fail on them.

Usage: ``python scripts/mutation_reset.py``; prints how many verdicts it reset.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# mutmut's exit codes whose verdict stands: killed (1, 3), timeout (36, +-24, 152, 255),
# segfault or killed by the CPU limit (-11, -9), caught by the type checker (37).
DECIDED = {1, 3, 36, 24, -24, 152, 255, -11, -9, 37}


def main() -> int:
    mutants = ROOT / "mutants"
    if not mutants.is_dir():
        print("no mutants/ folder: nothing to reset")
        return 0
    (mutants / "mutmut-stats.json").unlink(missing_ok=True)
    reset = 0
    for meta in sorted(mutants.rglob("*.py.meta")):
        data = json.loads(meta.read_text())
        codes = data.get("exit_code_by_key", {})
        for key, code in codes.items():
            if code is not None and code not in DECIDED:
                codes[key] = None
                reset += 1
        meta.write_text(json.dumps(data, indent=4))
    print(f"test mapping removed; {reset} verdicts reset to not checked")
    return 0


if __name__ == "__main__":
    sys.exit(main())
