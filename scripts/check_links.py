"""Check that every relative link in README.md and docs/*.md points to a file that exists.

A link ``[text](path)`` or ``![alt](path)`` is resolved against the folder of the page it is
in; a ``#anchor`` (``path#anchor``, or ``#anchor`` alone for the page itself) must name a heading
of the target page, as GitHub makes anchors of headings (lower case, punctuation dropped, spaces
to hyphens, ``-1``, ``-2`` for repeats). Links with a scheme (``https:``, ``mailto:``) are not
followed. Links inside code (fenced blocks and inline ``code``) are not links.

    python scripts/check_links.py [ROOT]     # ROOT: the repository (default: this one)

Prints one line per broken link (``page:line: target: why``) and exits 1 if there is any.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from urllib.parse import unquote

LINK = re.compile(r"!?\[(?:[^\]\\]|\\.)*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
FENCE = re.compile(r"^\s*(```|~~~)")
INLINE_CODE = re.compile(r"(`+)(?:(?!\1).)+?\1")


def pages(root: Path) -> list[Path]:
    """README.md and every docs/*.md under ``root`` that exist."""
    found = [root / "README.md"] if (root / "README.md").is_file() else []
    return found + sorted((root / "docs").glob("*.md"))


def prose_lines(text: str) -> list[tuple[int, str]]:
    """(line number, line) of the lines outside fenced code blocks, inline code blanked."""
    out, fenced = [], False
    for number, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            out.append((number, INLINE_CODE.sub(lambda m: " " * len(m.group(0)), line)))
    return out


def slug(heading: str) -> str:
    """GitHub's anchor of a heading's text."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link's text stays
    text = text.replace("`", "").strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    """Every anchor GitHub gives the headings of ``page``."""
    seen: dict[str, int] = {}
    out = set()
    fenced = False
    for line in page.read_text(encoding="utf-8").splitlines():
        if FENCE.match(line):
            fenced = not fenced
            continue
        m = None if fenced else HEADING.match(line)
        if m:
            base = slug(m.group(2))
            n = seen.get(base, 0)
            seen[base] = n + 1
            out.add(base if n == 0 else f"{base}-{n}")
    return out


def broken_links(root: Path) -> list[str]:
    """One ``page:line: target: why`` line per broken link of the pages under ``root``."""
    problems = []
    for page in pages(root):
        for number, line in prose_lines(page.read_text(encoding="utf-8")):
            for target in LINK.findall(line):
                if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target):
                    continue
                why = check(page, target)
                if why:
                    problems.append(f"{page.relative_to(root)}:{number}: {target}: {why}")
    return problems


def check(page: Path, target: str) -> str | None:
    """Why ``target`` (a link on ``page``) is broken, or None."""
    path, _, anchor = target.partition("#")
    dest = (page.parent / unquote(path)).resolve() if path else page
    if not dest.exists():
        return "no such file"
    if anchor:
        if dest.suffix != ".md" or dest.is_dir():
            return "an anchor on a file that is not a Markdown page"
        if unquote(anchor) not in anchors(dest):
            return f"no heading with anchor #{anchor} in {dest.name}"
    return None


def main(argv: list[str]) -> int:
    root = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parents[1]
    problems = broken_links(root)
    for p in problems:
        print(p)
    checked = len(pages(root))
    print(f"{checked} pages checked, {len(problems)} broken links", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
