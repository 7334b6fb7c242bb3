"""Starting a run again in place: a run folder stopped before its first checkpoint.

Such a folder holds the ``config.json`` the run wrote as it started (and maybe part of
its lineage) but no checkpoint; :meth:`qdmod.Optimizer.resume` then starts the run again
from the beginning with the arguments :func:`restart_settings` reads from that config.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from qdmod.checks import is_integer
from qdmod.run.checkpoint_format import (
    CHECKPOINT_NAME,
    LEGACY_NAME,
    LEGACY_PREVIOUS_NAME,
    PREVIOUS_NAME,
)

__all__ = ["has_checkpoint", "restart_settings"]


def has_checkpoint(run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a checkpoint (good or not): the latest, previous or legacy."""
    return any((run_dir / name).exists() or (run_dir / name).is_symlink()
               for name in (CHECKPOINT_NAME, PREVIOUS_NAME, LEGACY_NAME, LEGACY_PREVIOUS_NAME))


def restart_settings(config: dict[str, Any]) -> dict[str, Any]:
    """The Optimizer arguments that a run's ``config.json`` records (for a restart).

    Raises
    ------
    ValueError
        Naming the first entry that is missing or of the wrong type.
    """
    for key in ("strategy", "strategy_params", "task", "seed", "initial_genomes",
                "checkpoint_every", "lineage"):
        if key not in config:
            raise ValueError(f"no {key!r}: written by an older qdmod")
    strategy, params, task = config["strategy"], config["strategy_params"], config["task"]
    if not isinstance(strategy, str) or not isinstance(params, dict) \
            or not isinstance(task, dict):
        raise ValueError("its 'strategy', 'strategy_params' and 'task' must be a name and "
                         "two objects")
    seed = config["seed"]
    if not is_integer(seed) or seed < 0:
        raise ValueError(f"its 'seed' must be an int >= 0, got {seed!r}")
    if config["initial_genomes"] != 0:
        raise ValueError("the run started from given genomes, which it does not hold")
    every, budget = config["checkpoint_every"], config.get("budget")
    if every is not None and (not is_integer(every) or every < 1):
        raise ValueError(f"its 'checkpoint_every' must be an int >= 1 or null, got {every!r}")
    if budget is not None and (not is_integer(budget) or budget < 1):
        raise ValueError(f"its 'budget' must be an int >= 1 or null, got {budget!r}")
    lineage = config["lineage"]
    if lineage is None:
        path, genomes = False, None
    elif isinstance(lineage, dict) and isinstance(lineage.get("path"), str | None) \
            and isinstance(lineage.get("genomes"), bool | None):
        path, genomes = lineage.get("path") or True, lineage.get("genomes")
    else:
        raise ValueError(f"its 'lineage' must be null or hold a path and genomes, "
                         f"got {lineage!r}")
    return {"strategy": strategy, "strategy_params": params, "task": task, "seed": int(seed),
            "checkpoint_every": every, "lineage": path, "lineage_genomes": genomes,
            "budget": budget}
