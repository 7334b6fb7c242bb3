"""Genomes in the lineage store: their text, zlib-compressed.

A robot's genome is about 1 KB of JSON and compresses to about a third of that, which
makes it most of a robot run's store. zlib (not a shared dictionary) keeps every row
readable on its own, from any language: in Python ``zlib.decompress(blob).decode()``.
"""

from __future__ import annotations

import zlib

#: zlib's level: 9 gains under 1 % over 6 on robot genomes, at twice the time.
LEVEL = 6


def compress_genome(text: str) -> bytes:
    """The stored form of one genome's text."""
    return zlib.compress(text.encode(), LEVEL)


def genome_text(blob: bytes | None) -> str | None:
    """The text of a stored genome (None for none stored).

    Raises
    ------
    ValueError
        If ``blob`` is not a zlib stream of UTF-8 text.
    """
    if blob is None:
        return None
    try:
        return zlib.decompress(blob).decode()
    except (zlib.error, UnicodeDecodeError, TypeError) as exc:
        raise ValueError(f"a stored genome is not compressed text ({exc})") from None
