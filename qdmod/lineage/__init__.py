"""Genealogy: every evaluated individual and its membership events, in SQLite."""

from qdmod.errors import LineageError
from qdmod.lineage.recorder import LineageRecorder
from qdmod.lineage.store import LineageStore

__all__ = ["LineageError", "LineageRecorder", "LineageStore"]
