"""A custom task with its own genome type: walks on a grid, illuminated by MAP-Elites.

A genome is a `Walk`, a string of moves N, E, S, W of length 1 to `max_length`. The
descriptors are where the walk ends, (x, y); the fitness is minus its length, so each
cell of the archive should end up holding a shortest walk to its point. The
representation (`WalkOperators`) says how walks are created, mutated and crossed; the
task (`Walks`) says how they are scored and what the descriptor grid is. No strategy
knows what a walk is: swap "map-elites" for "nsga2" or "ga" and it runs unchanged.
Registered by name, the task is made with `qdmod.tasks.make("walks", ...)` and rebuilt
from a saved run's `config.json` (as `qdmod.analysis` does).

    python examples/custom_task.py [OUT_DIR]                              # 20 000 walks
    QDMOD_EXAMPLE_BUDGET=smoke python examples/custom_task.py [OUT_DIR]   # 2 000 walks

The run is saved to OUT_DIR (default `runs/examples/custom_task`).
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import qdmod

SMOKE = os.environ.get("QDMOD_EXAMPLE_BUDGET") == "smoke"
EVALUATIONS = 2_000 if SMOKE else 20_000
STEPS = {"N": (0, 1), "E": (1, 0), "S": (0, -1), "W": (-1, 0)}


# --8<-- [start:genome]
@dataclass(frozen=True)
class Walk:
    """A walk on the integer grid from (0, 0)."""

    moves: str

    def end(self) -> tuple[int, int]:
        """Where the walk ends."""
        x = sum(STEPS[m][0] for m in self.moves)
        y = sum(STEPS[m][1] for m in self.moves)
        return x, y
# --8<-- [end:genome]


# --8<-- [start:representation]
class WalkOperators(qdmod.ObjectRepresentation):
    """Random walks, one-move mutations and one-point crossover.

    Genomes are Python objects, so the archive stores them in an object array
    (`ObjectRepresentation` sets `solution_dim=()` and `solution_dtype=object`) and
    only the per-genome methods need writing.
    """

    def __init__(self, max_length: int) -> None:
        self.max_length = max_length

    def random_one(self, rng: np.random.Generator) -> Walk:
        length = int(rng.integers(1, self.max_length + 1))
        return Walk("".join(rng.choice(list(STEPS), size=length)))

    def mutate_one(self, genome: Walk, rng: np.random.Generator) -> Walk:
        moves = list(genome.moves)
        where = int(rng.integers(len(moves) + 1))
        kind = rng.choice(["insert", "delete", "replace"])
        if kind == "insert" and len(moves) < self.max_length:
            moves.insert(where, str(rng.choice(list(STEPS))))
        elif kind == "delete" and len(moves) > 1:
            del moves[min(where, len(moves) - 1)]
        else:
            moves[min(where, len(moves) - 1)] = str(rng.choice(list(STEPS)))
        return Walk("".join(moves))

    def crossover_one(self, first: Walk, second: Walk, rng: np.random.Generator) -> Walk:
        cut = int(rng.integers(1, len(first.moves) + 1))
        return Walk((first.moves[:cut] + second.moves[cut:])[: self.max_length])

    # Text form for Result.save (population_genomes.jsonl) and the lineage store.
    def serialize(self, genome: Walk) -> str:
        return json.dumps(genome.moves)

    def deserialize(self, text: str) -> Walk:
        return Walk(json.loads(text))

    def config(self) -> dict[str, Any]:
        return {"name": "walk-operators", "max_length": self.max_length}
# --8<-- [end:representation]


# --8<-- [start:task]
class Walks(qdmod.Task):
    """Reach every point within `max_length` steps with the shortest walk."""

    name = "walks"

    def __init__(self, max_length: int = 10) -> None:
        self.max_length = max_length
        self.representation = WalkOperators(max_length)
        n = max_length
        x, y = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1), indexing="ij")
        self.descriptor_space = qdmod.DescriptorSpace(
            names=("x", "y"),
            lower=(-n - 0.5, -n - 0.5),
            upper=(n + 0.5, n + 0.5),
            resolution=(2 * n + 1, 2 * n + 1),  # one cell per grid point
            reachable=np.abs(x) + np.abs(y) <= n,
            qd_offset=-(n + 1.0),  # below the worst fitness, -max_length
        )

    def evaluate_one(self, genome: Walk) -> tuple[float, np.ndarray]:
        return -float(len(genome.moves)), np.array(genome.end(), dtype=np.float64)

    def config(self) -> dict[str, Any]:
        return {"name": self.name, "max_length": self.max_length}

    def __repr__(self) -> str:
        return f"Walks(max_length={self.max_length})"
# --8<-- [end:task]


# --8<-- [start:register]
qdmod.tasks.register_task("walks", Walks)   # the name its config() records
# --8<-- [end:register]


def main(out: Path) -> None:
    task = qdmod.tasks.make("walks", max_length=10)
    with qdmod.Optimizer("map-elites", task, seed=1,
                         strategy_params={"init_size": 200, "batch_size": 100}) as opt:
        result = opt.run(EVALUATIONS)
        result.save(out)
    elites = result.population
    shortest = np.abs(elites["x"]) + np.abs(elites["y"])
    shortest[shortest == 0] = 2  # the origin needs two moves
    optimal = int((-elites["fitness"] == shortest).sum())
    last = result.metrics.iloc[-1]
    print(f"{len(elites)} of {task.descriptor_space.reachable_cells} reachable cells filled, "
          f"{optimal} with a shortest walk; best fitness {last.best_fitness:.1f}; "
          f"saved to {out}")
    print("a longest elite:", elites.loc[elites["fitness"].idxmin(), "genome"])
    recorded = json.loads((out / "config.json").read_text())["task"]
    print("rebuilt from config.json:", qdmod.tasks.from_config(recorded))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("runs/examples/custom_task"))
