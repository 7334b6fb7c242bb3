"""Strategy names, aliases and the plugin hook."""

from __future__ import annotations

import numpy as np
import pytest

import qdmod
from qdmod.descriptor_space import archive_fields
from qdmod.individuals import operators_from_parents
from qdmod.strategies import register_strategy, strategy_class
from qdmod.strategies.map_elites import MapElites


def test_paper_names_are_aliases() -> None:
    assert strategy_class("qdsa") is strategy_class("map-elites") is MapElites
    assert strategy_class("MAP_Elites") is MapElites


def test_unknown_name_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError) as err:
        strategy_class("novelty")
    message = str(err.value)
    assert "unknown strategy 'novelty'" in message
    for name in ("map-elites", "qdsa"):
        assert name in message


def test_a_plugin_registered_with_the_decorator_runs_through_the_optimizer() -> None:
    @register_strategy("random-search-test", aliases=("rs-test",))
    class RandomSearch(qdmod.strategies.Strategy):
        """Samples fresh random genomes every batch; keeps the best per cell."""

        def __init__(self, *, batch_size: int = 50, init_size: int = 50) -> None:
            super().__init__(batch_size=batch_size, init_size=init_size)

        def setup(self, task, seed):
            self._validate()
            self._task, self._rng = task, np.random.default_rng(seed)
            rep = task.representation
            self._archive = task.descriptor_space.make_archive(rep.solution_dim,
                                                               rep.solution_dtype)
            self._n = self.init_size

        def ask(self):
            batch = qdmod.Individuals.offspring(
                self._task.representation.random(self._n, self._rng))
            self._n = self.batch_size
            return batch

        def tell(self, batch):
            ok = batch.take(batch.ok)
            self._archive.add(ok.genomes, ok.fitness, ok.descriptors, **archive_fields(ok))

        @property
        def archive(self):
            return self._archive

        def population(self):
            data = self._archive.data()
            return qdmod.Individuals(
                genomes=data["solution"], parents=data["parents"],
                operators=operators_from_parents(data["parents"]), ids=data["id"],
                births=data["birth"],
                fitness=data["objective"], descriptors=data["measures"],
                status=np.full(len(data["id"]), "ok", dtype=object),
                errors=np.full(len(data["id"]), None, dtype=object),
            )

    assert "random-search-test" in qdmod.strategies.available_strategies()
    result = qdmod.Optimizer("rs-test", qdmod.tasks.Sphere(dim=4), seed=1).run(200)
    assert result.metrics["num_elites"].iloc[-1] > 0
    with pytest.raises(ValueError, match="already registered"):
        register_strategy("random-search-test")(MapElites)


def test_instance_and_parameters_are_not_mixed() -> None:
    with pytest.raises(ValueError, match="strategy parameters"):
        qdmod.Optimizer(MapElites(), qdmod.tasks.Sphere(dim=4),
                        strategy_params={"batch_size": 3})
