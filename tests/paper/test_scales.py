"""The scales of ``qdmod bench paper`` keep the paper's ratios, and the docs say so."""

from __future__ import annotations

from pathlib import Path

import pytest

from qdmod.paper.plan import all_runs, scales_markdown
from qdmod.paper.scales import SCALES, Scale

PAPER = SCALES["paper"]


@pytest.mark.parametrize("name", [n for n in SCALES if n != "smoke"])
def test_every_scale_but_smoke_keeps_the_papers_ratios(name: str) -> None:
    scale = SCALES[name]
    assert scale.elitism / scale.init_size["ga"] == PAPER.elitism / PAPER.init_size["ga"] == 0.05
    for strategy in scale.init_size:
        assert (scale.init_size[strategy] / scale.batch_size
                == PAPER.init_size[strategy] / PAPER.batch_size)
    assert (scale.sim_seconds, scale.warmup_seconds) == (PAPER.sim_seconds,
                                                         PAPER.warmup_seconds) == (20.0, 2.0)
    # As many generations as the budget allows: the batch is the paper's, or the
    # smallest with a whole 5 % elite.
    assert scale.batch_size in (PAPER.batch_size, 20)
    assert scale.strategy_params("ga") == {"batch_size": scale.batch_size,
                                           "init_size": scale.batch_size,
                                           "elitism": scale.elitism}


def test_the_paper_scale_is_the_papers_budget() -> None:
    assert (PAPER.repetitions, PAPER.evaluations, PAPER.batch_size) == (30, 100_000, 200)
    assert PAPER.init_size == {"ga": 200, "nsga2": 200, "map-elites": 1000}
    assert PAPER.elitism == 10 and PAPER.generations == 500


def test_the_medium_scale_is_sized_for_a_cluster() -> None:
    medium = SCALES["medium"]
    assert (medium.repetitions, medium.evaluations, medium.batch_size) == (10, 30_000, 200)
    assert medium.init_size == PAPER.init_size
    evaluations = sum(run.evaluations for run in all_runs(medium))
    assert 1.5e6 < evaluations < 2.2e6       # ~350 core-hours at ~0.7 s an evaluation


def test_an_initial_population_as_big_as_a_budget_is_refused() -> None:
    with pytest.raises(ValueError, match=r"initial population \(500\).*smallest is 400"):
        Scale(name="bad", repetitions=1, evaluations=800, batch_size=100,
              sweep_evaluations=400)


def test_the_docs_table_is_the_scales() -> None:
    docs = (Path(__file__).parents[2] / "docs" / "reproducing-the-paper.md").read_text()
    assert scales_markdown(SCALES) in docs
