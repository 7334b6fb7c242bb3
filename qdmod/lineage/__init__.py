"""Genealogy: every evaluated individual and its membership events, in SQLite."""

from qdmod.lineage.recorder import LineageRecorder
from qdmod.lineage.store import LineageError, LineageStore

__all__ = ["LineageError", "LineageRecorder", "LineageStore"]
