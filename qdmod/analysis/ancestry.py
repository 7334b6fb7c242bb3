"""Stepping-stone metrics: the genealogical ancestry of a population, as in the paper.

For an individual ``x`` of a population at evaluation ``k``:

* *number of ancestors*, counted two ways, reported side by side:

  - ``num_ancestors``: the number of *distinct* individuals reachable from ``x``
    through parent links (both parents of a crossover), ``x`` itself excluded (an
    ancestor reached along several paths counts once);
  - ``num_ancestors_multiplicity``: the ancestors counted *with multiplicity*, the
    number of nodes of the fully expanded ancestry tree, ``x`` excluded (an ancestor
    reached along ``k`` paths counts ``k`` times):
    ``m(x) = sum over the parents p of x of (1 + m(p))``, 0 for an individual without
    recorded parents. A crossover of one individual with itself has one parent. With
    two parents per crossover it grows exponentially with the depth of the ancestry,
    so it is computed by dynamic programming over the genealogy, in float64 (``inf``
    past about 1.8e308), and as ``log10_ancestors_multiplicity`` =
    ``log10(1 + m(x))`` (the log10 of the expanded tree's size with ``x`` itself; 0
    for an individual without ancestors) in log space, which never overflows. The
    paper (Nordmoen et al.) defines "the size of the ancestry" without saying which;
    ``docs/stepping-stones.md`` argues it most likely means this one;
* *age*: ``k`` minus the evaluation count at which ``x`` entered the population;
* *ancestry coverage* and *ancestry QD-score*: the ancestors projected into the
  task's descriptor grid (an "ancestor repertoire" holding, per cell, the best
  ancestor): the fraction of the *reachable* cells it covers (as population coverage
  is counted; ``ancestry_coverage_reachable``; over all cells:
  ``ancestry_coverage``) and the sum over its cells of ``fitness - qd_offset``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import sparse

from qdmod.checks import check_int
from qdmod.descriptor_space import DescriptorSpace
from qdmod.errors import UnknownIndividualError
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
        self._set(frame["id"].to_numpy(np.int64),
                  np.stack([frame["parent_0"].to_numpy(np.int64),
                            frame["parent_1"].to_numpy(np.int64)], axis=1),
                  frame["fitness"].to_numpy(np.float64),
                  frame[list(space.names)].to_numpy(np.float64), space)

    def _set(self, ids: np.ndarray, parent_ids: np.ndarray, fitness: np.ndarray,
             descriptors: np.ndarray, space: DescriptorSpace) -> None:
        """Fills the arrays from columns sorted by id."""
        self.space = space
        self.ids = ids
        self.parents = np.stack([self._rows(parent_ids[:, 0]), self._rows(parent_ids[:, 1])],
                                axis=1)
        self.fitness = fitness
        self.cells = cell_index(descriptors, space)
        flat = (np.ones(space.cells, dtype=bool) if space.reachable is None
                else np.asarray(space.reachable, dtype=bool).ravel())
        self._reachable_cells = flat
        self.reachable = np.where(self.cells >= 0, flat[np.maximum(self.cells, 0)], False)
        self._multiplicity: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def from_store(cls, store: LineageStore, space: DescriptorSpace) -> Genealogy:
        """Loads every individual of ``store`` (its batches checked as they are read).

        From the store's arrays (:meth:`LineageStore.columns`), without a DataFrame.
        """
        columns = store.columns()
        names = list(store.descriptor_names)
        wanted = [names.index(name) for name in space.names]
        genealogy = cls.__new__(cls)
        genealogy._set(columns.ids, columns.parents, columns.fitness,
                       columns.descriptors[:, wanted], space)
        return genealogy

    def _rows(self, ids: np.ndarray) -> np.ndarray:
        """Row of each id; -1 for no parent or an unrecorded one."""
        if not len(self.ids):
            return np.full(np.shape(ids), -1, dtype=np.intp)
        pos = np.searchsorted(self.ids, ids)
        pos = np.clip(pos, 0, len(self.ids) - 1)
        found = (ids != NO_PARENT) & (self.ids[pos] == ids)
        return np.where(found, pos, -1)

    def _rows_of_recorded(self, ids: Sequence[int]) -> np.ndarray:
        """Row of each of ``ids`` (a binary search: no dict of a million ints).

        Raises
        ------
        UnknownIndividualError
            Naming the first id that is not recorded (also a ``KeyError``).
        """
        wanted = np.asarray(ids, dtype=np.int64).reshape(-1)
        rows = self._rows(wanted)
        if (rows < 0).any():
            raise UnknownIndividualError(
                f"individual {int(wanted[rows < 0][0])} is not in the lineage")
        return rows

    def ancestor_rows(self, id_: int) -> np.ndarray:
        """Rows of every ancestor of ``id_`` (itself excluded), each once."""
        seen = np.zeros(len(self.ids), dtype=bool)
        frontier = self._rows_of_recorded([id_])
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

        First the union of the members' ancestries is found, one generation of all
        members at a time. Then, since a parent is always recorded before its child
        (a smaller id, so an earlier row), one pass over that union from the newest
        individual back gives each ancestor the set of members it is an ancestor of,
        as a bit set: the set of a child, and the child itself if it is a member,
        passes to its parents. The cost grows with the size of the union and the
        number of (member, ancestor) pairs, not with the depth of the ancestries.
        """
        n = len(self.ids)
        start = self._rows_of_recorded(member_ids).astype(np.int64)
        if np.any(self.parents >= np.arange(n)[:, None]):  # not recorded parent-first
            return self._ancestor_matrix_by_generations(start)
        reached = np.zeros(n, dtype=bool)
        reached[start] = True
        frontier = np.unique(start)
        while len(frontier):
            parents = self.parents[frontier].ravel()
            parents = np.unique(parents[parents >= 0])
            frontier = parents[~reached[parents]]
            reached[frontier] = True
        nodes = np.flatnonzero(reached)  # parents before children
        position = np.full(n, -1, dtype=np.int64)
        position[nodes] = np.arange(len(nodes))
        own = [0] * len(nodes)  # bit i: member i is this node
        for bit, row in enumerate(start.tolist()):
            own[position[row]] |= 1 << bit
        parent_positions = np.where(self.parents[nodes] >= 0,
                                    position[np.maximum(self.parents[nodes], 0)], -1).tolist()
        below = [0] * len(nodes)  # bit i: this node is an ancestor of member i
        for k in range(len(nodes) - 1, -1, -1):
            passed = below[k] | own[k]
            if passed:
                first, second = parent_positions[k]
                if first >= 0:
                    below[first] |= passed
                if second >= 0 and second != first:
                    below[second] |= passed
        members, columns = [], []
        width = (len(start) + 7) // 8
        for chunk in range(0, len(nodes), 8192):
            sets = below[chunk:chunk + 8192]
            packed = np.frombuffer(b"".join(b.to_bytes(width, "little") for b in sets),
                                   dtype=np.uint8).reshape(len(sets), width)
            node, member = np.nonzero(np.unpackbits(packed, axis=1, bitorder="little"))
            members.append(member)
            columns.append(nodes[chunk + node])
        member = np.concatenate(members) if members else np.empty(0, np.int64)
        column = np.concatenate(columns) if columns else np.empty(0, np.int64)
        return sparse.csr_matrix((np.ones(len(member), dtype=np.int8), (member, column)),
                                 shape=(len(start), n))

    def _ancestor_matrix_by_generations(self, start: np.ndarray) -> sparse.csr_matrix:
        """:meth:`ancestor_matrix` by sparse products, one generation per product.

        For a genealogy whose rows are not parent-first (hand-built ones).
        """
        n = len(self.ids)
        child, slot = np.nonzero(self.parents >= 0)
        parent_of = sparse.csr_matrix(
            (np.ones(len(child), dtype=np.int8), (child, self.parents[child, slot])),
            shape=(n, n),
        )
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

    def parent_first_order(self) -> np.ndarray:
        """The rows in an order that puts every parent before its children.

        The rows themselves when they already are (a recorded run: a parent has a
        smaller id than its child); else the rows by their generation depth (the
        longest path back to an individual without parents), found one generation of
        all rows at a time.

        Raises
        ------
        ValueError
            The parent links form a cycle (not a genealogy).
        """
        n = len(self.ids)
        if not np.any(self.parents >= np.arange(n)[:, None]):
            return np.arange(n)
        has = self.parents >= 0
        safe = np.maximum(self.parents, 0)
        depth = np.zeros(n, dtype=np.int64)
        for _ in range(n + 1):
            deeper = np.where(has, depth[safe] + 1, 0).max(axis=1)
            if np.array_equal(deeper, depth):
                return np.argsort(depth, kind="stable")
            depth = deeper
        raise ValueError("the parent links form a cycle: not a genealogy")

    def ancestors_with_multiplicity(self) -> tuple[np.ndarray, np.ndarray]:
        """Every row's ancestors counted with multiplicity, as a count and as log10.

        ``m(x) = sum over the distinct recorded parents p of x of (1 + m(p))``: the
        number of nodes of ``x``'s fully expanded ancestry tree, ``x`` excluded (each
        path to an ancestor counted), by dynamic programming in
        :meth:`parent_first_order`. Computed once per genealogy.

        Returns
        -------
        count : numpy.ndarray
            ``(individuals,)`` float64 ``m(x)``; exact below 2**53, ``inf`` where it
            exceeds the float64 range.
        log10_size : numpy.ndarray
            ``(individuals,)`` ``log10(1 + m(x))``, the log10 of the expanded tree's
            size with ``x`` itself, computed in log space (finite however deep the
            ancestry; 0 without ancestors).
        """
        if self._multiplicity is None:
            self._multiplicity = self._multiplicity_by_dynamic_programming()
        return self._multiplicity

    def _multiplicity_by_dynamic_programming(self) -> tuple[np.ndarray, np.ndarray]:
        """The two arrays of :meth:`ancestors_with_multiplicity`, one pass over the rows."""
        n = len(self.ids)
        count = [0.0] * n
        log_size = [0.0] * n  # natural log of 1 + count, from the parents' log sizes
        parents = self.parents.tolist()
        for row in self.parent_first_order().tolist():
            first, second = parents[row]
            linked = [p for p in dict.fromkeys((first, second)) if p >= 0]
            if not linked:
                continue
            count[row] = sum(1.0 + count[p] for p in linked)
            # 1 + m(x) = 1 + sum_p (1 + m(p)) = exp(0) + sum_p exp(log_size[p])
            top = max(log_size[p] for p in linked)
            log_size[row] = top + math.log(
                math.exp(-top) + sum(math.exp(log_size[p] - top) for p in linked))
        return (np.array(count, dtype=np.float64),
                np.array(log_size, dtype=np.float64) / math.log(10.0))

    def metrics(self, member_ids: Sequence[int]) -> pd.DataFrame:
        """Number of ancestors (distinct and with multiplicity), ancestry coverage and QD-score.

        One row per member: ``id``, ``num_ancestors`` (distinct),
        ``num_ancestors_multiplicity`` and ``log10_ancestors_multiplicity`` (see
        :meth:`ancestors_with_multiplicity`), ``ancestry_cells``, ``ancestry_coverage``,
        ``ancestry_coverage_reachable`` and ``ancestry_qd_score``.
        """
        member_ids = [int(i) for i in member_ids]
        ancestors = self.ancestor_matrix(member_ids).tocoo()
        member, row = ancestors.row, ancestors.col
        counts = np.bincount(member, minlength=len(member_ids))
        cells, fitness = self.cells[row], self.fitness[row]
        keep = (cells >= 0) & np.isfinite(fitness)
        # Each member's ancestor repertoire: the best fitness per (member, cell).
        key = member[keep].astype(np.int64) * self.space.cells + cells[keep]
        order = np.argsort(key, kind="stable")
        key, fitness = key[order], fitness[keep][order]
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]]) if len(key) else key
        best = np.maximum.reduceat(fitness, starts) if len(key) else fitness
        owner, cell = np.divmod(key[starts], self.space.cells)
        everyone = len(member_ids)
        n_cells = np.bincount(owner, minlength=everyone)
        n_reachable = np.bincount(owner, weights=self._reachable_cells[cell],
                                  minlength=everyone).astype(np.int64)
        qd = np.bincount(owner, weights=best - self.space.qd_offset, minlength=everyone)
        with_multiplicity, log10_size = self.ancestors_with_multiplicity()
        rows = self._rows_of_recorded(member_ids)
        return pd.DataFrame({
            "id": member_ids,
            "num_ancestors": counts,
            "num_ancestors_multiplicity": with_multiplicity[rows],
            "log10_ancestors_multiplicity": log10_size[rows],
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

    One row per member: ``id``, ``fitness``, ``age``, ``num_ancestors`` (distinct),
    ``num_ancestors_multiplicity``, ``log10_ancestors_multiplicity`` (with multiplicity:
    :meth:`Genealogy.ancestors_with_multiplicity`), ``ancestry_cells``,
    ``ancestry_coverage`` (over all cells), ``ancestry_coverage_reachable`` (over the
    reachable cells), ``ancestry_qd_score``. ``evaluation`` defaults to the end of the
    run.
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
