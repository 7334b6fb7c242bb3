"""The callbacks a run's own arguments ask for: its lineage recorder and checkpointer."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from qdmod.callbacks import Callback, in_order
from qdmod.lineage.recorder import LineageRecorder
from qdmod.run.checkpoint_callback import Checkpointer

#: The run config's entries that the run's own callbacks decide, as they are when the
#: run has none (no lineage, no checkpoints); each callback's ``config`` fills them in.
ABSENT: dict[str, Any] = {"checkpoint_every": None, "lineage": None}


def own_callbacks(
    callbacks: list[Callback],
    run_dir: str | Path | None,
    lineage: bool | str | Path,
    lineage_genomes: bool | None,
    checkpoint_every: int | None,
) -> list[Callback]:
    """The user's ``callbacks`` with the lineage recorder and checkpointer, in order.

    The recorder and checkpointer are those ``lineage=`` and ``checkpoint_every=`` ask
    for (see :class:`~qdmod.Optimizer`), unless ``callbacks`` holds one already; the
    order is :func:`~qdmod.callbacks.in_order`'s.

    Raises
    ------
    ValueError
        For a recorder or checkpointer given twice, or both as a callback and as an
        argument, or a checkpointer without a ``run_dir``.
    """
    recorders = [c for c in callbacks if isinstance(c, LineageRecorder)]
    checkpointers = [c for c in callbacks if isinstance(c, Checkpointer)]
    if len(recorders) > 1 or len(checkpointers) > 1:
        raise ValueError("callbacks may hold at most one LineageRecorder and one "
                         "Checkpointer")
    if recorders and lineage is not True:
        raise ValueError(f"callbacks hold a LineageRecorder but lineage={lineage!r}: "
                         "give one or the other")
    if checkpointers and checkpoint_every is not None:
        raise ValueError("callbacks hold a Checkpointer and checkpoint_every is given: "
                         "give one or the other")
    if checkpointers and run_dir is None:
        raise ValueError("a Checkpointer needs a run_dir to write checkpoints to")
    own: list[Callback] = []
    if lineage is not False and not recorders:
        path = None if lineage is True else Path(lineage)
        own.append(LineageRecorder(path, genomes=lineage_genomes))
    if checkpoint_every is not None:
        own.append(Checkpointer(checkpoint_every))
    return in_order(own + callbacks)
