"""A custom strategy registered as a plugin, then used by name like the built-in ones.

`EliteMutation` is MAP-Elites at its simplest: parents drawn uniformly from the archive,
mutation only. It is one class: it makes batches of offspring (`ask`) and takes their
evaluations (`tell`); the Optimizer does everything else (ids, evaluation, lineage,
metrics, checkpoints). `@register_strategy` makes it available by name to
`qdmod.Optimizer`. From an installed package, register it with an entry point instead,
in the package's `pyproject.toml`:

    [project.entry-points."qdmod.strategies"]
    elite-mutation = "my_package.my_module:EliteMutation"

which also makes it available to `qdmod run --strategy elite-mutation`.

    python examples/custom_strategy.py                              # 20 000 evaluations
    QDMOD_EXAMPLE_BUDGET=smoke python examples/custom_strategy.py   # 2 000 evaluations
"""

from __future__ import annotations

import os

import numpy as np
from ribs.archives import GridArchive

import qdmod
from qdmod.descriptor_space import archive_fields
from qdmod.individuals import operators_from_parents
from qdmod.strategies import Strategy, available_strategies, register_strategy

SMOKE = os.environ.get("QDMOD_EXAMPLE_BUDGET") == "smoke"
EVALUATIONS = 2_000 if SMOKE else 20_000


# --8<-- [start:strategy]
@register_strategy("elite-mutation", aliases=("em",))
class EliteMutation(Strategy):
    """Uniform selection from a grid archive, mutation only.

    Parameters
    ----------
    batch_size : int
        Offspring per batch after the first.
    init_size : int
        Random genomes in the first batch.
    """

    membership = "archive"  # lineage events are "inserted" / "replaced"

    def __init__(self, *, batch_size: int = 100, init_size: int = 100) -> None:
        super().__init__(batch_size=batch_size, init_size=init_size)  # only store them

    def setup(self, task: qdmod.Task, seed: np.random.SeedSequence) -> None:
        self._validate()  # batch_size and init_size are positive integers
        self._task = task
        self._rng = np.random.default_rng(seed)
        rep = task.representation
        self._archive = task.descriptor_space.make_archive(rep.solution_dim, rep.solution_dtype)

    def ask(self) -> qdmod.Individuals:
        rep = self._task.representation
        if self._archive.empty:
            return qdmod.Individuals.offspring(rep.random(self.init_size, self._rng))
        elites = self._archive.data()
        chosen = self._rng.integers(len(elites["id"]), size=self.batch_size)
        children = rep.mutate(elites["solution"][chosen], self._rng)
        return qdmod.Individuals.offspring(children, parents=elites["id"][chosen],
                                           operators="mutation")

    def tell(self, batch: qdmod.Individuals) -> None:
        good = batch.take(batch.ok)  # failed evaluations never enter the archive
        self._archive.add(good.genomes, good.fitness, good.descriptors, **archive_fields(good))

    @property
    def archive(self) -> GridArchive:
        return self._archive

    def population(self) -> qdmod.Individuals:
        elites = self._archive.data()
        n = len(elites["id"])
        return qdmod.Individuals(
            genomes=elites["solution"], parents=elites["parents"],
            operators=operators_from_parents(elites["parents"]), ids=elites["id"],
            births=elites["birth"],
            fitness=elites["objective"], descriptors=elites["measures"],
            status=np.full(n, "ok", dtype=object), errors=np.full(n, None, dtype=object),
        )
# --8<-- [end:strategy]


def main() -> None:
    print("registered:", ", ".join(available_strategies()))
    task = qdmod.tasks.Sphere(dim=20)
    for strategy in ("elite-mutation", "map-elites"):
        with qdmod.Optimizer(strategy, task, seed=1,
                             strategy_params={"init_size": 100, "batch_size": 100}) as opt:
            result = opt.run(EVALUATIONS)
        last = result.metrics.iloc[-1]
        print(f"{strategy:<15} best fitness {last.best_fitness:.3f}  "
              f"coverage {last.coverage:.3f}  QD-score {last.qd_score:.1f}")


if __name__ == "__main__":
    main()
