"""Counted nouns for messages: ``count(1, "joint")`` is ``"1 joint"``, never ``"1 joints"``."""

from __future__ import annotations

IRREGULAR = {"vertex": "vertices", "matrix": "matrices", "index": "indices"}


def plural(n: int, word: str, many: str | None = None) -> str:
    """``word`` when ``n`` is 1, else its plural (``many``, an irregular form, or ``word + s``)."""
    if n == 1:
        return word
    if many is not None:
        return many
    if word in IRREGULAR:
        return IRREGULAR[word]
    if word.endswith(("s", "x", "sh", "ch")):
        return word + "es"
    return word + "s"


def count(n: int, word: str, many: str | None = None) -> str:
    """``"<n> <word>"`` with the noun agreeing with ``n`` (thousands separated by commas)."""
    return f"{n:,} {plural(n, word, many)}"
