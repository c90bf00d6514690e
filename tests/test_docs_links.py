"""The docs hold together: every relative link in README.md and docs/*.md leads to a file (and
heading) that exists, and the README stays a front page (at most 200 lines)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "check_links.py"


def run(root: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), str(root)], capture_output=True,
                          text=True, timeout=60)


def test_every_link_of_the_docs_leads_somewhere():
    done = run(ROOT)
    assert done.returncode == 0, done.stdout
    assert done.stdout == ""


def test_readme_is_a_front_page():
    assert len((ROOT / "README.md").read_text(encoding="utf-8").splitlines()) <= 200


def test_the_check_finds_broken_files_and_anchors(tmp_path):
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "a.md").write_text("# A page\n\n## Clip keys: `--resample FPS`\n",
                                            encoding="utf-8")
    (tmp_path / "docs" / "p.png").write_bytes(b"")
    (tmp_path / "README.md").write_text(
        "# R\n\n"
        "[fine](docs/a.md) [fine too](docs/a.md#clip-keys---resample-fps) ![pic](docs/p.png)\n"
        "[self](#r) [web](https://example.com/x.md) `[in code](nowhere.md)`\n"
        "```\n[in a block](nowhere.md)\n```\n"
        "[gone](docs/b.md)\n"
        "[no heading](docs/a.md#limits)\n",
        encoding="utf-8")
    done = run(tmp_path)
    assert done.returncode == 1
    assert done.stdout.splitlines() == [
        "README.md:8: docs/b.md: no such file",
        "README.md:9: docs/a.md#limits: no heading with anchor #limits in a.md",
    ]
