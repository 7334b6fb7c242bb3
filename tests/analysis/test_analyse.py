"""Stepping-stone metrics on a hand-built lineage, run loading, and ``analyse`` on real runs."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import shutil
from typing import NoReturn

import numpy as np
import pandas as pd
import pytest

import qdmod
from qdmod.analysis import (
    Run,
    ancestry_graph,
    ancestry_over_time,
    ancestry_table,
    load_run,
    load_runs,
    population_ancestry,
)
from qdmod.analysis.report import add_analyse_command, analyse, run_analyse
from qdmod.analysis.runs import default_evaluations, descriptor_space, step_values
from qdmod.analysis.statistics import FITNESS_MODELS
from qdmod.lineage import LineageStore
from qdmod.representations import GaussianVector

from helpers import as_before_manifests, registered_task

# A 4 x 4 grid over [0, 4]^2 with a QD offset of -1: cell (i, j) holds [i, i+1) x [j, j+1).
SPACE = qdmod.DescriptorSpace(("x", "y"), (0.0, 0.0), (4.0, 4.0), (4, 4), qd_offset=-1.0)

#     0      1      2        batch 0 (init), evaluation 3
#    /|\\    |      |
#   / | \\   |      |
#  4  5  3=cx(0,1)  |        batch 1, evaluation 6: 4 = mut(0), 5 = mut(0)
#  |  |  |          |
#  6=cx(3,4)  7=mut(5)  8=mut(2)    batch 2, evaluation 9
#  |  \\      /
# 10   9=cx(6,7)                    batch 3, evaluation 11: 10 = mut(6)
# Individual 0 is an ancestor shared by 3, 4, 5, 6, 7, 9 and 10.
PARENTS = {0: (-1, -1), 1: (-1, -1), 2: (-1, -1), 3: (0, 1), 4: (0, -1), 5: (0, -1),
           6: (3, 4), 7: (5, -1), 8: (2, -1), 9: (6, 7), 10: (6, -1)}
# id: (cell i, cell j, fitness)
CELLS = {0: (0, 0, 1.0), 1: (1, 0, 2.0), 2: (3, 3, 0.5), 3: (0, 0, 3.0), 4: (1, 1, 1.5),
         5: (0, 0, 0.2), 6: (1, 1, 4.0), 7: (2, 1, 2.5), 8: (3, 3, 5.0), 9: (2, 2, 6.0),
         10: (1, 1, 4.5)}
BATCHES = [  # (ids, evaluation, entered, left)
    ([0, 1, 2], 3, [0, 1, 2], []),
    ([3, 4, 5], 6, [3, 4, 5], [0, 2]),
    ([6, 7, 8], 9, [6, 7, 8], [3, 4, 5]),
    ([9, 10], 11, [9, 10], [6, 7]),
]


def hand_lineage(path, genomes: dict[int, str] | None = None) -> LineageStore:
    """The lineage drawn above, written batch by batch as a run would."""
    store = LineageStore(path, list(SPACE.names))
    for index, (ids, evaluation, entered, left) in enumerate(BATCHES):
        n = len(ids)
        operators = ["init" if PARENTS[i] == (-1, -1) else
                     "crossover" if PARENTS[i][1] >= 0 else "mutation" for i in ids]
        batch = qdmod.Individuals(
            genomes=np.zeros((n, 1)), parents=np.array([PARENTS[i] for i in ids]),
            operators=np.array(operators, dtype=object), ids=np.array(ids),
            births=np.full(n, evaluation - n),
            fitness=np.array([CELLS[i][2] for i in ids]),
            descriptors=np.array([[CELLS[i][0] + 0.5, CELLS[i][1] + 0.5] for i in ids]),
            status=np.full(n, "ok", dtype=object), errors=np.full(n, None, dtype=object),
        )
        store.write_batch(batch, index, evaluation, entered=np.array(entered),
                          left=np.array(left, dtype=np.int64), membership="population",
                          genomes=None if genomes is None else [genomes[i] for i in ids])
    return store


def test_stepping_stone_metrics_of_a_hand_built_lineage(tmp_path) -> None:
    store = hand_lineage(tmp_path / "hand.sqlite")
    final = population_ancestry(store, SPACE).set_index("id")
    assert sorted(final.index) == [1, 8, 9, 10]
    # Ancestors: 9 <- 6, 7 <- 3, 4, 5 <- 0, 1 (0 reached four ways, counted once).
    assert final["num_ancestors"].to_dict() == {1: 0, 8: 1, 9: 7, 10: 5}
    # With multiplicity (each path once): m(3) = 2, m(4) = m(5) = 1, m(6) = (1 + 2) +
    # (1 + 1) = 5, m(7) = 2, so m(9) = (1 + 5) + (1 + 2) = 9 (0 three times) and
    # m(10) = 1 + 5 = 6 (0 twice).
    assert final["num_ancestors_multiplicity"].to_dict() == {1: 0, 8: 1, 9: 9, 10: 6}
    np.testing.assert_allclose(final.loc[[1, 8, 9, 10], "log10_ancestors_multiplicity"],
                               np.log10([1, 2, 10, 7]))
    # Age at evaluation 11: 1 entered at 3, 8 at 9, 9 and 10 at 11.
    assert final["age"].to_dict() == {1: 8, 8: 2, 9: 0, 10: 0}
    # Ancestry of 9 projected, best ancestor per cell: (0,0) max(1, 3, 0.2) = 3,
    # (1,0) 2, (1,1) max(1.5, 4) = 4, (2,1) 2.5; QD-score sum(f + 1) = 4 + 3 + 5 + 3.5.
    # Ancestry of 10: (0,0) 3, (1,0) 2, (1,1) 4 -> 4 + 3 + 5 = 12.
    # Ancestry of 8: (3,3) 0.5 -> 1.5. Individual 1 has no ancestors.
    assert final["ancestry_cells"].to_dict() == {1: 0, 8: 1, 9: 4, 10: 3}
    np.testing.assert_allclose(final.loc[[1, 8, 9, 10], "ancestry_coverage"],
                               [0, 1 / 16, 4 / 16, 3 / 16])
    # Every cell is reachable in SPACE: the same over the reachable cells.
    assert final["ancestry_coverage_reachable"].equals(final["ancestry_coverage"])
    # With cells i + j > 4 unreachable (10 of 16 reachable, (3, 3) among those out),
    # 8's only ancestor cell does not count, 9's (0,0), (1,0), (1,1), (2,1) all do.
    i, j = np.indices((4, 4))
    masked = dataclasses.replace(SPACE, reachable=i + j <= 4)
    assert masked.reachable_cells == 13
    reach = population_ancestry(store, masked).set_index("id")
    np.testing.assert_allclose(reach.loc[[1, 8, 9, 10], "ancestry_coverage_reachable"],
                               [0, 0, 4 / 13, 3 / 13])
    assert reach["ancestry_coverage"].equals(final["ancestry_coverage"])
    np.testing.assert_allclose(final.loc[[1, 8, 9, 10], "ancestry_qd_score"],
                               [0.0, 1.5, 15.5, 12.0])
    # At evaluation 6 the population is {1, 3, 4, 5}.
    early = population_ancestry(store, SPACE, evaluation=6).set_index("id")
    assert early["num_ancestors"].to_dict() == {1: 0, 3: 2, 4: 1, 5: 1}
    assert early["age"].to_dict() == {1: 3, 3: 0, 4: 0, 5: 0}
    over_time = ancestry_over_time(store, SPACE, [6, 11]).set_index("evaluations")
    assert over_time.loc[6, "num_ancestors"] == pytest.approx(1.0)
    assert over_time.loc[11, "num_ancestors"] == pytest.approx(13 / 4)
    assert over_time.loc[11, "num_ancestors_multiplicity"] == pytest.approx(16 / 4)
    assert over_time.loc[11, "ancestry_qd_score"] == pytest.approx((1.5 + 15.5 + 12) / 4)
    assert over_time.loc[11, "age"] == pytest.approx(10 / 4)
    # The SQL ancestry query agrees on the shared ancestor and the crossover parents.
    assert set(store.ancestry(9)["id"]) == {9, 6, 7, 3, 4, 5, 0, 1}


def _hand_run(tmp_path, genomes: dict[int, str] | None = None) -> Run:
    tmp_path.mkdir(parents=True, exist_ok=True)
    store = hand_lineage(tmp_path / "lineage.sqlite", genomes)
    metrics = pd.DataFrame({"evaluations": [3, 6, 9, 11], "best_fitness": [2.0, 3.0, 5.0, 6.0]})
    return Run(path=tmp_path, config={}, strategy="hand", metrics=metrics, lineage=store,
               name="hand")


def test_ancestry_graph_marks_cell_changes_and_crossover(tmp_path) -> None:
    graph = ancestry_graph(_hand_run(tmp_path), space=SPACE)
    assert graph.root == 9  # best of the final population (fitness 6)
    assert graph.basis == "cell"  # no genomes stored
    assert set(graph.nodes["id"]) == {9, 6, 7, 3, 4, 5, 0, 1} and graph.total == 8
    depth = dict(zip(graph.nodes["id"], graph.nodes["depth"], strict=True))
    assert depth == {9: 0, 6: 1, 7: 1, 3: 2, 4: 2, 5: 2, 0: 3, 1: 3}
    edges = {(p, c): (ch, cx) for p, c, ch, cx in graph.edges[
        ["parent", "child", "changed", "crossover"]].itertuples(index=False)}
    assert edges == {
        (6, 9): (True, True), (7, 9): (True, True),      # (1,1), (2,1) -> (2,2)
        (3, 6): (True, True), (4, 6): (False, True),     # (0,0) -> (1,1); same cell
        (5, 7): (True, False),                           # (0,0) -> (2,1)
        (0, 3): (False, True), (1, 3): (True, True),     # (0,0) -> (0,0); (1,0) -> (0,0)
        (0, 4): (True, False), (0, 5): (False, False),
    }
    nearest = ancestry_graph(_hand_run(tmp_path / "again"), individual=9, space=SPACE,
                             max_nodes=3)
    assert set(nearest.nodes["id"]) == {9, 6, 7} and nearest.total == 8
    assert set(zip(nearest.edges["parent"], nearest.edges["child"], strict=True)) == {
        (6, 9), (7, 9)}


class LengthBodies(GaussianVector):
    """Genomes whose body is their length (a stand-in for a robot's module tree)."""

    def structure_changed(self, parent, child) -> bool:
        return len(parent) != len(child)


def test_ancestry_graph_uses_structure_changed_on_stored_genomes(tmp_path) -> None:
    lengths = {0: 1, 1: 2, 2: 1, 3: 1, 4: 1, 5: 3, 6: 1, 7: 3, 8: 1, 9: 3, 10: 1}
    genomes = {i: json.dumps([0.0] * k) for i, k in lengths.items()}
    graph = ancestry_graph(_hand_run(tmp_path, genomes), space=SPACE, rep=LengthBodies(3))
    assert graph.basis == "structure"
    changed = {(p, c) for p, c, ch in graph.edges[["parent", "child", "changed"]]
               .itertuples(index=False) if ch}
    assert changed == {(6, 9), (1, 3), (0, 5)}
    # A representation without a notion of body falls back on the descriptor cell.
    plain = ancestry_graph(_hand_run(tmp_path / "plain", genomes), space=SPACE,
                           rep=GaussianVector(3))
    assert plain.basis == "cell"


def test_step_values_and_default_evaluations() -> None:
    grid = np.array([0, 60, 90, 120, 180, 200])
    np.testing.assert_array_equal(
        step_values(np.array([60, 120, 180]), np.array([1.0, 2.0, 3.0]), grid),
        [np.nan, 1.0, 1.0, 2.0, 3.0, np.nan])


# -- real runs ------------------------------------------------------------------------

def _make_run(directory, strategy: str, seed: int, lineage: bool = True):
    params = {"init_size": 60, "batch_size": 60}
    opt = qdmod.Optimizer(strategy, qdmod.tasks.Arm(dof=4), seed=seed, run_dir=directory,
                          strategy_params=params, lineage=lineage)
    result = opt.run(1200)
    result.save(directory)
    opt.close()
    return directory


@pytest.fixture(scope="module")
def run_dirs(tmp_path_factory) -> list:
    root = tmp_path_factory.mktemp("analyse-runs")
    dirs = [_make_run(root / f"{s}-{seed}", s, seed)
            for s in ("map-elites", "nsga2") for seed in (1, 2)]
    dirs.append(_make_run(root / "ga-no-lineage", "ga", 3, lineage=False))
    return dirs


def test_runs_load_grouped_by_their_recorded_strategy(run_dirs) -> None:
    groups = load_runs(reversed(run_dirs))
    assert list(groups) == ["ga", "nsga2", "map-elites"]
    assert [len(v) for v in groups.values()] == [1, 2, 2]
    run = groups["nsga2"][0]
    assert run.seed == 2 and run.task_name == "arm" and run.lineage is not None
    assert groups["ga"][0].lineage is None
    space = descriptor_space(run)
    assert space == qdmod.tasks.Arm(dof=4).descriptor_space
    assert default_evaluations(groups, count=5) == [60, 345, 630, 915, 1200]
    table = ancestry_table(groups, [600, 1200])
    assert set(table["strategy"]) == {"nsga2", "map-elites"}  # ga has no lineage
    assert len(table) == 8 and table["ancestry_coverage"].between(0, 1).all()
    final = load_run(run_dirs[0]).metrics.iloc[-1]
    row = table[(table["run"] == "map-elites-1") & (table["evaluations"] == 1200)]
    assert float(row["max_fitness"].iloc[0]) == final["best_fitness"]
    with pytest.raises(FileNotFoundError, match="not a qdmod run directory"):
        load_run(run_dirs[0].parent)


FIGURES = ("fitness", "final_fitness", "qd_metrics", "niches_max_fitness",
           "niches_mean_fitness", "niches_runs", "ancestors_age", "ancestry_qd",
           "fitness_prediction", "ancestry_tree_map-elites", "ancestry_tree_nsga2")


def _table_after(text: str, heading: str) -> list[list[str]]:
    """Body rows (cells) of the first Markdown table after ``heading``."""
    lines = text.split(heading, 1)[1].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    block = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        block.append([cell.strip() for cell in line.strip("|").split("|")])
    return block[2:]


def _mean(cell: str) -> float:
    return float(cell.split(" ")[0])


def test_analyse_writes_every_figure_and_a_report_with_sane_numbers(run_dirs, tmp_path) -> None:
    out = tmp_path / "report"
    path = analyse(run_dirs, out)
    assert path == out / "report.md"
    for name in FIGURES:
        for fmt in ("png", "pdf"):
            file = out / f"{name}.{fmt}"
            assert file.is_file() and file.stat().st_size > 10_000, file
        assert f"({name}.png)" in path.read_text()
    assert not list(out.glob("ancestry_tree_ga.*"))
    text = path.read_text()
    final = _table_after(text, "## Final performance and diversity")
    assert [row[0] for row in final] == ["map-elites", "nsga2", "ga"]
    for _, best, coverage, qd in final:
        assert -math.pi**2 <= _mean(best) <= 0  # the arm's objective range
        assert 0 < _mean(coverage) <= 1
        assert _mean(qd) > 0
    tests = _table_after(text, "## Pairwise tests")
    assert len(tests) == 9  # 3 pairs x 3 metrics
    for row in tests:
        p, p_holm = float(row[6]), float(row[7])
        assert 0 < p <= p_holm <= 1
    assert ("| strategy | distinct ancestors | log10 ancestors with multiplicity | age "
            "(evaluations) | ancestry coverage of reachable cells | ancestry QD-score |") in text
    stones = _table_after(text, "## Stepping stones")
    assert [row[0] for row in stones] == ["map-elites", "nsga2"]
    for row in stones:
        assert _mean(row[1]) >= 1 and _mean(row[2]) >= math.log10(2)  # one ancestor at least
        assert 0 <= _mean(row[4]) <= 1  # ancestry coverage
    r2 = float(re.search(r"R² = ([0-9.]+) over (\d+) observations", text).group(1))
    assert 0 <= r2 <= 1
    model = _table_after(text, "The paper reports")
    assert [row[0] for row in model] == ["intercept", "log(ancestry coverage)",
                                         "ancestry QD-score"]
    assert all(math.isfinite(float(row[1])) for row in model)
    variants = _table_after(text, "Every specification of the model")
    assert [row[0] for row in variants] == [f"`{spec.formula}`" for spec in FITNESS_MODELS]
    assert [row[1] for row in variants] == [spec.points for spec in FITNESS_MODELS]
    assert [row[5] for row in variants].count("the paper's (verdict)") == 1
    assert variants[0][5] == "the paper's (verdict)"
    assert float(variants[0][3]) == pytest.approx(r2, abs=1e-4)  # the model above
    assert all(0 <= float(row[3]) <= 1 for row in variants)
    assert "\"logarithmic\" qualifies coverage alone" in text
    assert "Strategy `ga` has no lineage store" in text


class OneLineParser(argparse.ArgumentParser):
    """Like the qdmod command's parser: errors are one line."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def test_analyse_command_on_a_single_run(run_dirs, tmp_path, capsys) -> None:
    parser = OneLineParser(prog="qdmod")
    add_analyse_command(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["analyse", str(run_dirs[0]), str(run_dirs[2]), "--out", "o",
                              "--evaluations", "1200,600,600"])
    assert args.evaluations == [600, 1200] and args.run_dirs == [run_dirs[0], run_dirs[2]]
    args = parser.parse_args(["analyse", str(run_dirs[2]), "--out", str(tmp_path / "one"),
                              "--evaluations", "300,600,900,1200"])
    assert run_analyse(args) == 0
    assert "report.md" in capsys.readouterr().out
    text = (tmp_path / "one" / "report.md").read_text()
    assert "| nsga2 | 1 |" in text and "(n=1)" in text
    assert "evaluations 300, 600, 900, 1200 (every run and count in `ancestry.csv`)" in text
    ancestry = pd.read_csv(tmp_path / "one" / "ancestry.csv")
    assert ancestry["evaluations"].tolist() == [300, 600, 900, 1200]
    assert set(ancestry["run"]) == {run_dirs[2].name}
    assert "R² = " in text  # 4 observations of one run
    assert (tmp_path / "one" / "ancestry_tree_nsga2.pdf").stat().st_size > 10_000
    assert (tmp_path / "one" / "final_fitness.png").stat().st_size > 10_000
    for bad in (["--evaluations", "10,x"], ["--evaluations", "0"]):
        with pytest.raises(SystemExit) as exit_info:
            parser.parse_args(["analyse", str(run_dirs[0]), "--out", "o", *bad])
        assert exit_info.value.code == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1
    with pytest.raises(SystemExit):
        parser.parse_args(["analyse", str(tmp_path), "--out", "o"])
    assert "not a qdmod run directory" in capsys.readouterr().err


def test_runs_of_an_unregistered_task_need_a_space_or_a_factory(run_dirs, tmp_path) -> None:
    copy = tmp_path / "maze-run"
    shutil.copytree(run_dirs[2], copy)
    as_before_manifests(copy)  # a folder of qdmod 0.1: config.json is not checked
    config = json.loads((copy / "config.json").read_text())
    config["task"] = {"name": "maze", "dof": 4}
    (copy / "config.json").write_text(json.dumps(config))
    run = load_run(copy)
    with pytest.raises(KeyError, match="register_task"):
        descriptor_space(run)
    arm_space = qdmod.tasks.Arm(dof=4).descriptor_space
    assert descriptor_space(run, arm_space) == arm_space
    with pytest.raises(ValueError, match="differ from the lineage"):
        descriptor_space(run, SPACE.__class__(("a", "b"), (0, 0), (1, 1), (2, 2)))
    with registered_task("maze", lambda dof: qdmod.tasks.Arm(dof=dof)):
        assert descriptor_space(load_run(copy)) == arm_space
    text = analyse([copy], tmp_path / "report", formats=("png",)).read_text()
    assert "Grid figures and stepping-stone metrics skipped: cannot rebuild task " \
           "'maze'" in text
    assert "One strategy only" in text
    assert sorted(p.name for p in (tmp_path / "report").glob("*.png")) == [
        "final_fitness.png", "fitness.png", "qd_metrics.png"]
