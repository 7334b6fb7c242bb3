"""All three strategies through one unchanged Optimizer call."""

from __future__ import annotations

import hashlib
import pickle

import numpy as np
import pandas as pd
import pytest
from ribs.archives import GridArchive

import qdmod
from qdmod.individuals import operators_from_parents

STRATEGIES = ("map-elites", "nsga2", "ga")
PAPER_NAMES = {"qdsa": "map-elites", "mofd": "nsga2", "sofo": "ga"}


class Sizes(qdmod.Callback):
    def __init__(self) -> None:
        self.sizes: list[int] = []
        self.operators: set[str] = set()

    def on_batch(self, optimizer, batch, metrics) -> None:
        self.sizes.append(len(batch))
        self.operators |= set(batch.operators)


def run(strategy: str, task: qdmod.Task, evaluations: int, seed: int = 1):
    sizes = Sizes()
    result = qdmod.Optimizer(strategy=strategy, task=task, seed=seed, callbacks=[sizes]).run(
        evaluations=evaluations
    )
    return result, sizes


@pytest.mark.parametrize("strategy", STRATEGIES)
@pytest.mark.parametrize("task", [qdmod.tasks.Sphere(dim=10), qdmod.tasks.Arm(dof=8)],
                         ids=["sphere", "arm"])
def test_every_strategy_runs_and_improves_through_the_same_call(strategy, task) -> None:
    result, sizes = run(strategy, task, evaluations=6000)
    init = result.config["strategy_params"]["init_size"]
    batch = result.config["strategy_params"]["batch_size"]
    # Paper defaults, exact batch sizes.
    assert (init, batch) == ((1000, 200) if strategy == "map-elites" else (200, 200))
    assert sizes.sizes == [init] + [batch] * (len(sizes.sizes) - 1)
    assert sizes.operators == {"init", "mutation", "crossover"}
    assert isinstance(result.archive, GridArchive)
    first, last = result.metrics.iloc[0], result.metrics.iloc[-1]
    assert last.qd_score > 1.3 * first.qd_score
    assert last.best_fitness >= first.best_fitness
    if isinstance(task, qdmod.tasks.Sphere):  # Arm starts next to its optimum
        assert last.best_fitness > first.best_fitness + 1.0
    assert np.isfinite(result.metrics[["best_fitness", "mean_fitness", "qd_score"]]).all().all()
    assert 0 < last.coverage <= 1
    assert len(result.population) == (last.num_elites if strategy == "map-elites" else init)


@pytest.mark.parametrize(("alias", "name"), sorted(PAPER_NAMES.items()))
def test_paper_names_run_the_same_algorithm(alias: str, name: str) -> None:
    task = qdmod.tasks.Sphere(dim=6)
    a, _ = run(alias, task, 1600, seed=3)
    b, _ = run(name, task, 1600, seed=3)
    assert a.config["strategy"] == name
    pd.testing.assert_frame_equal(a.metrics.drop(columns="elapsed_s"),
                                  b.metrics.drop(columns="elapsed_s"))


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_same_seed_same_run_for_every_strategy(strategy: str) -> None:
    task = qdmod.tasks.Arm(dof=6)
    first, _ = run(strategy, task, 1800, seed=5)
    run(strategy, task, 1800, seed=6)
    again, _ = run(strategy, task, 1800, seed=5)
    pd.testing.assert_frame_equal(first.metrics.drop(columns="elapsed_s"),
                                  again.metrics.drop(columns="elapsed_s"))
    assert np.array_equal(np.stack(first.population["genome"]),
                          np.stack(again.population["genome"]))


@pytest.mark.parametrize("strategy", ["nsga2", "ga"])
def test_population_strategies_project_their_population_into_the_grid(strategy) -> None:
    result, _ = run(strategy, qdmod.tasks.Sphere(dim=6), 1000)
    pop = result.population
    cells = result.archive.index_of(pop[["measure_0", "measure_1"]].to_numpy())
    best_per_cell = pop.assign(cell=cells).groupby("cell")["fitness"].max()
    elites = result.archive.data(return_type="pandas")
    assert len(elites) == len(best_per_cell)
    assert np.allclose(np.sort(elites["objective"]), np.sort(best_per_cell.to_numpy()))


@pytest.mark.parametrize("strategy", ["nsga2", "ga"])
def test_population_strategies_build_one_projection_per_tell(strategy, monkeypatch) -> None:
    from qdmod.strategies import population_strategy

    built = []

    def counting(*args):
        built.append(args[0])
        return project_population(*args)

    project_population = population_strategy.project_population
    monkeypatch.setattr(population_strategy, "project_population", counting)
    opt = qdmod.Optimizer(strategy, qdmod.tasks.Sphere(dim=6), seed=4, lineage=False,
                          strategy_params={"init_size": 30, "batch_size": 30})
    assert isinstance(opt.strategy, population_strategy.PopulationStrategy)
    empty = opt.strategy.archive
    assert len(empty) == 0 and opt.strategy.archive is empty and not built
    for step in range(1, 4):
        opt.step()  # its metrics read the archive
        archive = opt.strategy.archive
        assert archive is opt.strategy.archive is not empty
        assert len(built) == step and built[-1] is opt.strategy.population()
        empty = archive
    # A checkpoint leaves the projection out; the loaded strategy builds the same one.
    clone = pickle.loads(pickle.dumps(opt.strategy))
    assert "_projection" not in vars(clone)
    pd.testing.assert_frame_equal(clone.archive.data(return_type="pandas"),
                                  archive.data(return_type="pandas"))


#: Digests of seeded runs (see :func:`run_digests`) as qdmod made them before the
#: pyribs seam (issue 14: CuriosityEmitter.tell, ids read from the archive, the cached
#: projection, copied result archives), which changed no run. A change that is meant to
#: change runs updates them, and says so in the changelog. The MAP-Elites events digest
#: changed with the lineage store's schema 3, which stores a batch's events in id order
#: (they were in the order the archive reported them); the events are the same.
RECORDED_DIGESTS = {
    "map-elites": {"archive": "47db4d8d9f3357ce", "metrics": "f859f74e63f8343e",
                   "population": "1e210dc8cfd22705", "genomes": "befc288c9c3894c9",
                   "individuals": "12e61030166131f1", "events": "ac6a6c79232876b4"},
    "nsga2": {"archive": "551206ef690be893", "metrics": "72f22ad9218d35ba",
              "population": "cfca548edea79641", "genomes": "c10ba4a7e032fd64",
              "individuals": "e11a111f5826a306", "events": "67316d3c685fcafc"},
    "ga": {"archive": "822b85497f718d37", "metrics": "f05b7037bf0cc6a3",
           "population": "e6fb8362d3a09bc4", "genomes": "0040acc4a4b7a93f",
           "individuals": "656d725cc2f26b9d", "events": "f8bcb190e3ad6efe"},
}


def run_digests(strategy: str, run_dir) -> dict[str, str]:
    """Short sha256 digests of a seeded Sphere run's archive, metrics, final population
    and lineage, with floats written to 10 significant digits."""
    opt = qdmod.Optimizer(strategy, qdmod.tasks.Sphere(dim=6), seed=21, run_dir=run_dir,
                          strategy_params={"init_size": 60, "batch_size": 60})
    result = opt.run(1200)
    archive = result.archive.data(return_type="pandas").sort_values("index")
    # The archive stored each elite's operator until 2026-12-24; it is
    # derived from the parents now, in the column it had, so the digests stand.
    archive.insert(list(archive.columns).index("birth") + 1, "operator",
                   operators_from_parents(archive[["parents_0", "parents_1"]].to_numpy()))
    frames = {
        "archive": archive,
        "metrics": result.metrics.drop(columns="elapsed_s"),
        "population": result.population.drop(columns="genome"),
        "genomes": pd.DataFrame(np.stack(result.population["genome"])),
        "individuals": result.lineage.individuals(),
        "events": result.lineage.events(),
    }
    opt.close()
    return {name: hashlib.sha256(frame.to_csv(index=False, float_format="%.10g").encode())
            .hexdigest()[:16] for name, frame in frames.items()}


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_seeded_runs_are_the_recorded_ones(strategy: str, tmp_path) -> None:
    assert run_digests(strategy, tmp_path) == RECORDED_DIGESTS[strategy]
