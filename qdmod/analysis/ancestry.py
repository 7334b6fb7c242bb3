"""Stepping-stone metrics: the genealogical ancestry of a population, as in the paper.

For an individual ``x`` of a population at evaluation ``k``:

* *number of ancestors*: the number of distinct individuals reachable from ``x``
  through parent links (both parents of a crossover), ``x`` itself excluded;
* *age*: ``k`` minus the evaluation count at which ``x`` entered the population;
* *ancestry coverage* and *ancestry QD-score*: the ancestors projected into the
  task's descriptor grid (an "ancestor repertoire" holding, per cell, the best
  ancestor): the fraction of the *reachable* cells it covers (as population coverage
  is counted; ``ancestry_coverage_reachable``; over all cells:
  ``ancestry_coverage``) and the sum over its cells of ``fitness - qd_offset``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import sparse

from qdmod.checks import check_int
from qdmod.descriptor_space import DescriptorSpace
from qdmod.individuals import NO_PARENT
from qdmod.lineage.store import LineageStore


def cell_index(descriptors: np.ndarray, space: DescriptorSpace) -> np.ndarray:
    """Flat grid-cell index of each row, as ``GridArchive.index_of`` computes it.

    Values are clipped into the edge cells; rows with a non-finite value get -1.
    """
    descriptors = np.asarray(descriptors, dtype=np.float64)
    lower = np.array(space.lower)
    upper = np.array(space.upper)
    res = np.array(space.resolution)
    finite = np.isfinite(descriptors).all(axis=1)
    safe = np.where(finite[:, None], descriptors, lower)
    scaled = (np.clip(safe, lower, upper) - lower) / (upper - lower) * res
    grid = np.minimum(np.floor(scaled + 1e-9).astype(np.int64), res - 1)
    flat = np.ravel_multi_index(tuple(grid.T), space.resolution)
    return np.where(finite, flat, -1)


class Genealogy:
    """All individuals of a run as arrays, for fast ancestry queries.

    Parameters
    ----------
    individuals : pandas.DataFrame
        Columns ``id``, ``parent_0``, ``parent_1``, ``fitness`` and the descriptor
        columns named by ``space.names`` (as :meth:`LineageStore.individuals` returns).
    space : DescriptorSpace
        The grid ancestors are projected into.
    """

    def __init__(self, individuals: pd.DataFrame, space: DescriptorSpace) -> None:
        frame = individuals.sort_values("id")
        self.space = space
        self.ids = frame["id"].to_numpy(np.int64)
        self._row = {int(i): r for r, i in enumerate(self.ids)}
        self.parents = np.stack(
            [self._rows(frame["parent_0"].to_numpy(np.int64)),
             self._rows(frame["parent_1"].to_numpy(np.int64))], axis=1
        )
        self.fitness = frame["fitness"].to_numpy(np.float64)
        self.cells = cell_index(frame[list(space.names)].to_numpy(np.float64), space)
        flat = (np.ones(space.cells, dtype=bool) if space.reachable is None
                else np.asarray(space.reachable, dtype=bool).ravel())
        self.reachable = np.where(self.cells >= 0, flat[np.maximum(self.cells, 0)], False)

    @classmethod
    def from_store(cls, store: LineageStore, space: DescriptorSpace) -> Genealogy:
        """Loads every individual of ``store``."""
        return cls(store.individuals(), space)

    def _rows(self, ids: np.ndarray) -> np.ndarray:
        """Row of each id; -1 for no parent or an unrecorded one."""
        pos = np.searchsorted(self.ids, ids)
        pos = np.clip(pos, 0, len(self.ids) - 1)
        found = (ids != NO_PARENT) & (self.ids[pos] == ids)
        return np.where(found, pos, -1)

    def ancestor_rows(self, id_: int) -> np.ndarray:
        """Rows of every ancestor of ``id_`` (itself excluded), each once."""
        seen = np.zeros(len(self.ids), dtype=bool)
        frontier = np.array([self._row[int(id_)]])
        while len(frontier):
            parents = self.parents[frontier].ravel()
            parents = np.unique(parents[parents >= 0])
            frontier = parents[~seen[parents]]
            seen[frontier] = True
        return np.flatnonzero(seen)

    def ancestor_matrix(self, member_ids: Sequence[int]) -> sparse.csr_matrix:
        """The ``(members, individuals)`` 0/1 ancestor matrix.

        Entry ``(i, r)`` is 1 when row ``r`` is an ancestor of member ``i`` (itself
        excluded).

        All members are walked back together, one generation per sparse product, so
        the cost grows with the total size of the ancestries, not with Python loops.
        """
        n = len(self.ids)
        child, slot = np.nonzero(self.parents >= 0)
        parent_of = sparse.csr_matrix(
            (np.ones(len(child), dtype=np.int8), (child, self.parents[child, slot])),
            shape=(n, n),
        )
        start = [self._row[int(i)] for i in member_ids]
        frontier = sparse.csr_matrix(
            (np.ones(len(start), dtype=np.int8), (np.arange(len(start)), start)),
            shape=(len(start), n),
        )
        seen = sparse.csr_matrix((len(start), n), dtype=np.int8)
        while frontier.nnz:
            step = frontier @ parent_of
            step.data[:] = 1
            step = (step - step.multiply(seen)).tocsr()
            step.eliminate_zeros()
            seen = seen + step
            frontier = step
        return seen

    def metrics(self, member_ids: Sequence[int]) -> pd.DataFrame:
        """Number of ancestors, ancestry coverage and ancestry QD-score per member."""
        member_ids = [int(i) for i in member_ids]
        ancestors = self.ancestor_matrix(member_ids).tocoo()
        member, row = ancestors.row, ancestors.col
        counts = np.bincount(member, minlength=len(member_ids))
        cells, fitness = self.cells[row], self.fitness[row]
        keep = (cells >= 0) & np.isfinite(fitness)
        best = (
            pd.DataFrame({"member": member[keep], "cell": cells[keep], "fitness": fitness[keep],
                          "reachable": self.reachable[row][keep]})
            .groupby(["member", "cell"]).agg(fitness=("fitness", "max"),
                                            reachable=("reachable", "first"))
        )
        projected = best["fitness"].groupby(level="member")
        everyone = range(len(member_ids))
        n_cells = projected.size().reindex(everyone, fill_value=0).to_numpy()
        n_reachable = (best["reachable"].groupby(level="member").sum()
                       .reindex(everyone, fill_value=0).to_numpy())
        qd = (
            projected.apply(lambda best: (best - self.space.qd_offset).sum())
            .reindex(range(len(member_ids)), fill_value=0.0)
            .to_numpy(np.float64)
        )
        return pd.DataFrame({
            "id": member_ids,
            "num_ancestors": counts,
            "ancestry_cells": n_cells,
            "ancestry_coverage": n_cells / self.space.cells,
            "ancestry_coverage_reachable": n_reachable / self.space.reachable_cells,
            "ancestry_qd_score": qd,
        })


def population_ancestry(
    store: LineageStore,
    space: DescriptorSpace,
    evaluation: int | None = None,
    genealogy: Genealogy | None = None,
) -> pd.DataFrame:
    """Stepping-stone metrics of every member of the population at ``evaluation``.

    One row per member: ``id``, ``fitness``, ``age``, ``num_ancestors``,
    ``ancestry_cells``, ``ancestry_coverage`` (over all cells),
    ``ancestry_coverage_reachable`` (over the reachable cells), ``ancestry_qd_score``.
    ``evaluation``
    defaults to the end of the run.
    """
    k = store.evaluations if evaluation is None else check_int("evaluation", evaluation)
    genealogy = genealogy or Genealogy.from_store(store, space)
    members = store.population_at(k)
    out = genealogy.metrics(members["id"].tolist())
    out.insert(1, "fitness", members["fitness"].to_numpy())
    out.insert(2, "age", k - members["entered"].to_numpy(np.int64))
    return out


def ancestry_over_time(
    store: LineageStore, space: DescriptorSpace, evaluations: Sequence[int]
) -> pd.DataFrame:
    """Population means of the stepping-stone metrics at each of ``evaluations``."""
    genealogy = Genealogy.from_store(store, space)
    rows = []
    for k in evaluations:
        per_member = population_ancestry(store, space, k, genealogy)
        means = per_member.drop(columns=["id"]).mean(numeric_only=True)
        rows.append({"evaluations": int(k), "population": len(per_member), **means.to_dict()})
    return pd.DataFrame(rows)
