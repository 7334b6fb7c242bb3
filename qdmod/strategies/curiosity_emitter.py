"""A pyribs emitter that varies genomes through a Representation, with curiosity selection."""

from __future__ import annotations

from typing import Any, NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike
from ribs.archives import GridArchive
from ribs.emitters import EmitterBase

from qdmod.errors import CallOrderError
from qdmod.individuals import NO_PARENT, Individuals, filled
from qdmod.representation import Representation
from qdmod.run.state_encoding import (
    StateError,
    generator_from_state,
    generator_state,
    genomes_from_state,
    genomes_state,
)
from qdmod.strategies.archive_reads import cell_values, field_at, sample_cells
from qdmod.strategies.base import initial_genomes

SELECTIONS = ("curiosity", "uniform")


class _Draw(NamedTuple):
    """The parents of the last asked batch, as drawn from the archive."""

    #: ``(n, 2)`` archive index of each parent's cell, NO_PARENT where there is none.
    cells: np.ndarray
    #: ``(n, 2)`` qdmod id of each parent, NO_PARENT where there is none or the archive
    #: stores no ids.
    ids: np.ndarray


class CuriosityEmitter(EmitterBase):
    """Emits offspring of the archive's elites, chosen uniformly or by curiosity.

    Every elite has a curiosity score, starting at 0 when it enters the archive. When a
    child is inserted into the archive, each of its parents that is still an elite gains
    ``reward``; when a child is not inserted (it lost to the cell's elite, lost to a
    sibling in the same cell and batch, or failed to evaluate), each such parent gains
    ``penalty``. "Inserted" is the real outcome after the batch is added: of two
    children landing in one cell in one batch, only the one the archive kept counts.
    Scores are kept per cell, for the cell's current elite.

    With ``selection="curiosity"`` each parent is the most curious of
    ``tournament_size`` elites drawn uniformly (ties go to the first drawn, so an
    all-zero archive is sampled uniformly); with ``selection="uniform"`` parents are
    drawn uniformly, which with ``p_crossover=0`` and a Gaussian representation is
    exactly pyribs' ``GaussianEmitter``.

    Each child is, with probability ``p_crossover``, the crossover of two selected
    parents, then mutated (operator "crossover"); otherwise a mutation of one
    selected parent (operator "mutation").

    It follows pyribs' emitter protocol, so it runs in a ``ribs.schedulers.Scheduler``
    as well as in :class:`~qdmod.strategies.MapElites`::

        scheduler = Scheduler(archive, [emitter])
        solutions = scheduler.ask()                 # calls emitter.ask()
        scheduler.tell(objective, measures)         # adds, then calls emitter.tell()

    A pyribs batch carries no parents, so the emitter remembers the elites it drew for
    its last :meth:`ask` (their cells, :attr:`parent_cells`, and their ids when the
    archive stores them) and credits those in :meth:`tell`. Asks and tells must
    therefore alternate, one tell per ask, as a ``Scheduler`` does. The emitter only
    sees its own children: in a ``Scheduler`` with several emitters on one archive, a
    cell taken by another emitter's child keeps the score of the elite it replaced, and
    without ids a child that lost its cell to another emitter's counts as inserted.

    Parameters
    ----------
    archive : ribs.archives.GridArchive
        The archive to select from. With qdmod's ``id`` field (an archive of
        :meth:`~qdmod.DescriptorSpace.make_archive`) the outcome of each child is read
        from the archive by id, and :meth:`ask_offspring` gives parent ids; a plain
        pyribs archive works with :meth:`ask` and :meth:`tell` only.
    representation : Representation
        Creates and varies genomes.
    batch_size, init_size : int
        Children per :meth:`ask`; random individuals in the first one.
    selection : {"curiosity", "uniform"}
    tournament_size : int
    p_crossover : float
    reward, penalty : float
        Curiosity change of a parent whose child is / is not inserted.
    seed : numpy.random.SeedSequence or int, optional
    initial_genomes : numpy.ndarray, optional
        Genomes of the first batch instead of random ones (cycled to ``init_size``).
    """

    #: The parents of the batch awaiting :meth:`tell` (None: no batch is pending).
    _pending: _Draw | None = None
    #: ``(n,)`` bool, which children of the last told batch are now elites.
    last_inserted: np.ndarray = np.empty(0, dtype=bool)

    def __init__(
        self,
        archive: GridArchive,
        *,
        representation: Representation,
        batch_size: int,
        init_size: int,
        selection: str = "curiosity",
        tournament_size: int = 2,
        p_crossover: float = 0.0,
        reward: float = 1.0,
        penalty: float = -0.5,
        seed: np.random.SeedSequence | int | None = None,
        initial_genomes: np.ndarray | None = None,
    ) -> None:
        super().__init__(
            archive,
            solution_dim=archive.solution_dim,
            bounds=None,
            lower_bounds=None,
            upper_bounds=None,
        )
        self.representation = representation
        self.batch_size = batch_size
        self.init_size = init_size
        self.selection = selection
        self.tournament_size = tournament_size
        self.p_crossover = p_crossover
        self.reward = reward
        self.penalty = penalty
        self._rng = np.random.default_rng(seed)
        #: ``(cells,)`` curiosity of each cell's current elite.
        self.curiosity = np.zeros(archive.cells)
        self._pending = None
        self._initialised = False
        self._initial_genomes = initial_genomes
        self.last_inserted = np.empty(0, dtype=bool)

    @property
    def archive(self) -> GridArchive:
        """The archive the emitter draws from and tells (a ``GridArchive``)."""
        return cast(GridArchive, self._archive)  # pyribs types it as its ArchiveBase

    @property
    def stores_ids(self) -> bool:
        """Whether the archive stores qdmod's ``id`` field."""
        return "id" in self.archive.field_list

    @property
    def parent_cells(self) -> np.ndarray | None:
        """The parents of the batch awaiting :meth:`tell`, as archive indices.

        Returns
        -------
        numpy.ndarray or None
            ``(n, 2)`` int64 archive index of the cell of each child's parents when
            they were drawn, -1 where there is none (random genomes have none, a
            mutation has one); None when no batch is pending.
        """
        return None if self._pending is None else self._pending.cells

    def state_dict(self) -> dict[str, Any]:
        """The emitter's own state between two batches, as data (a state tree).

        The tree is :mod:`qdmod.run.state_encoding`'s.

        That is every cell's curiosity, the generator's state, whether the first batch
        was asked, the inserted mask of the last told batch and any initial genomes not
        asked yet (as their JSON for object genomes). The archive is not part of it (it
        is shared: :func:`~qdmod.strategies.archive_state.archive_state` records it), nor
        are the constructor's parameters. Nothing in it is shared with the emitter.

        Raises
        ------
        RuntimeError
            With a batch asked but not told (its drawn parents are not recorded).
        """
        if self._pending is not None:
            raise CallOrderError("the emitter's state is taken between batches, not with a "
                               "batch asked but not told")
        seeds = self._initial_genomes
        return {
            "curiosity": self.curiosity.copy(),
            "rng": generator_state(self._rng),
            "initialised": bool(self._initialised),
            "last_inserted": self.last_inserted.copy(),
            "initial_genomes": None if seeds is None
            else genomes_state(seeds.copy(), self.representation),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restores :meth:`state_dict` into this emitter, built with the same parameters.

        The emitter must be on an archive of the same cells (the archive's own state is
        restored separately); no batch may be pending.

        Raises
        ------
        qdmod.run.state_encoding.StateError
            A missing or malformed entry, named.
        RuntimeError
            With a batch asked but not told.
        """
        if self._pending is not None:
            raise CallOrderError("load_state_dict() with a batch asked but not told")
        if not isinstance(state, dict):
            raise StateError(f"the emitter's state must be a dict, got {type(state).__name__}")
        missing = [k for k in ("curiosity", "rng", "initialised", "last_inserted",
                               "initial_genomes") if k not in state]
        if missing:
            raise StateError(f"the emitter's state has no {', '.join(map(repr, missing))}")
        curiosity = state["curiosity"]
        if not isinstance(curiosity, np.ndarray) or curiosity.dtype != self.curiosity.dtype \
                or curiosity.shape != self.curiosity.shape:
            raise StateError(f"the emitter's 'curiosity' must be a {self.curiosity.dtype} "
                             f"array of shape {self.curiosity.shape}, got {_described(curiosity)}")
        inserted = state["last_inserted"]
        if not isinstance(inserted, np.ndarray) or inserted.dtype != np.bool_ or \
                inserted.ndim != 1:
            raise StateError(f"the emitter's 'last_inserted' must be a 1-d bool array, got "
                             f"{_described(inserted)}")
        initialised = state["initialised"]
        if not isinstance(initialised, bool | np.bool_):
            raise StateError(f"the emitter's 'initialised' must be a bool, got {initialised!r}")
        seeds = state["initial_genomes"]
        try:
            genomes = None if seeds is None else genomes_from_state(seeds, self.representation)
        except StateError as exc:
            raise StateError(f"the emitter's 'initial_genomes': {exc}") from None
        except (TypeError, ValueError, KeyError) as exc:
            raise StateError(f"the emitter's 'initial_genomes' do not load: "
                             f"{type(exc).__name__}: {exc}") from None
        if genomes is not None and len(genomes) == 0:
            raise StateError("the emitter's 'initial_genomes' must be None or not empty")
        rng = generator_from_state(state["rng"])
        self.curiosity = curiosity.copy()
        self._rng = rng
        self._initialised = bool(initialised)
        self.last_inserted = inserted.copy()
        self._initial_genomes = None if genomes is None else genomes.copy()

    def _select(self, n: int) -> dict[str, np.ndarray]:
        """``n`` parents: the ``index``, ``solution`` and (if stored) ``id`` of each.

        They are drawn as ``archive.sample_elites`` draws them, but only these fields
        are gathered (:mod:`~qdmod.strategies.archive_reads`).
        """
        k = 1 if self.selection == "uniform" else self.tournament_size
        cells = sample_cells(self.archive, n * k)
        if k > 1:
            winners = np.argmax(self.curiosity[cells].reshape(n, k), axis=1)
            cells = cells[np.arange(n) * k + winners]
        names = ("solution", "id") if self.stores_ids else ("solution",)
        return {"index": cells, **{name: field_at(self.archive, name, cells) for name in names}}

    def _vary(self) -> tuple[np.ndarray, np.ndarray]:
        """The next batch's genomes and operators; remembers its parents for :meth:`tell`."""
        if self.archive.empty:
            n = self.batch_size if self._initialised else self.init_size
            self._initialised = True
            none = np.full((n, 2), NO_PARENT, dtype=np.int64)
            self._pending = _Draw(none, none.copy())
            seeds, self._initial_genomes = self._initial_genomes, None
            genomes = initial_genomes(seeds, self.representation, n, self._rng)
            return genomes, filled(n, "init")
        self._initialised = True
        n = self.batch_size
        ids = self.stores_ids
        first = self._select(n)
        genomes = first["solution"]
        parents = np.full((n, 2), NO_PARENT, dtype=np.int64)
        parent_cells = np.full((n, 2), NO_PARENT, dtype=np.int64)
        parent_cells[:, 0] = first["index"]
        if ids:
            parents[:, 0] = first["id"]
        operators = filled(n, "mutation")
        crossed = np.flatnonzero(self._rng.random(n) < self.p_crossover)
        if len(crossed):
            second = self._select(len(crossed))
            children = self.representation.crossover(
                genomes[crossed], second["solution"], self._rng
            )
            genomes = genomes.copy()
            genomes[crossed] = children
            parent_cells[crossed, 1] = second["index"]
            if ids:
                parents[crossed, 1] = second["id"]
            operators[crossed] = "crossover"
        genomes = self.representation.mutate(genomes, self._rng)
        self._pending = _Draw(parent_cells, parents)
        return genomes, operators

    def ask_offspring(self) -> Individuals:
        """The next batch as :class:`~qdmod.individuals.Individuals` (no ids yet).

        The first call returns ``init_size`` random genomes (or the ``initial_genomes``
        given, cycled to ``init_size``); so does any call while the
        archive is still empty (with ``batch_size`` rows).

        Raises
        ------
        ValueError
            If the archive stores no ``id`` field, so parents have no ids (use
            :meth:`ask` then).
        """
        if not self.stores_ids:
            raise ValueError(
                "ask_offspring() gives parent ids, but the archive has no 'id' field: make "
                "it with DescriptorSpace.make_archive, or use ask()"
            )
        genomes, operators = self._vary()
        assert self._pending is not None
        return Individuals.offspring(genomes, self._pending.ids, operators)

    def ask(self) -> np.ndarray:
        """The pyribs ask: the genomes of the next batch (as :meth:`ask_offspring` makes them).

        Returns
        -------
        numpy.ndarray
            ``(n, ...)`` genomes; the parents drawn are remembered for :meth:`tell`.
        """
        return self._vary()[0]

    def tell(
        self,
        solution: ArrayLike,
        objective: ArrayLike,
        measures: ArrayLike,
        add_info: dict[str, np.ndarray],
        **fields: ArrayLike,
    ) -> None:
        """The pyribs tell: updates curiosity from the outcome of the last asked batch.

        Call it after the batch was added to the archive, row for row, as
        ``Scheduler.tell`` does. New elites start at 0; each parent that is still an
        elite gains ``reward`` per inserted child and ``penalty`` per other child.

        A child counts as inserted if its ``add_info["status"]`` is positive and it is
        its cell's elite after the add. With qdmod's ``id`` field the archive decides
        (the child's ``id`` is the elite's), and so does it for whether a parent is
        still an elite. Without ids the emitter applies pyribs' batch rule itself: of
        its children with a positive status in one cell, the one of highest objective
        (the first on ties) was kept, and a parent stays an elite unless one of them was
        kept in the parent's cell.

        Parameters
        ----------
        solution : array-like
            ``(n, ...)`` the genomes of the last :meth:`ask`, in order (unused).
        objective : array-like
            ``(n,)`` objective of each child (any value where its status is 0).
        measures : array-like
            ``(n, d)`` measures of each child (any value where its status is 0).
        add_info : dict
            What the archive's ``add`` returned for these rows; ``"status"`` (``(n,)``
            int, 0 for a child not added, e.g. one that failed to evaluate) is read.
        **fields : array-like
            The other fields given to the archive; ``id`` (``(n,)``) is required when
            the archive stores ids.

        Raises
        ------
        RuntimeError
            If no batch is pending (tell without ask).
        ValueError
            If the rows do not match the last batch, or ``id`` is missing.
        """
        if self._pending is None:
            raise CallOrderError("tell() called without a pending ask()")
        status = np.asarray(add_info["status"])
        if len(status) != len(self._pending.cells):
            raise ValueError(f"told {len(status)} children, asked {len(self._pending.cells)}")
        if self.stores_ids and "id" not in fields:
            raise ValueError("the archive stores ids: tell() needs the batch's 'id' field")
        added = np.flatnonzero(status > 0)
        cells = np.full(len(status), NO_PARENT, dtype=np.int64)
        if len(added):
            cells[added] = self.archive.index_of(np.asarray(measures)[added])
        if self.stores_ids:
            outcome = self._outcome_by_id(self._pending, added, cells, np.asarray(fields["id"]))
        else:
            outcome = self._outcome_by_cell(self._pending, added, cells, objective)
        self._credit(*outcome, cells)

    def tell_inserted(self, inserted: np.ndarray, cells: np.ndarray,
                      elite: np.ndarray) -> None:
        """:meth:`tell` for a caller that knows the outcome already (archives with ids).

        What :class:`~qdmod.strategies.MapElites` calls: it reads from the archive which
        children became elites while adding the batch, so nothing is computed twice.

        Parameters
        ----------
        inserted : numpy.ndarray
            ``(n,)`` bool, which children of the last :meth:`ask` are elites now.
        cells : numpy.ndarray
            ``(n,)`` int64 archive index of each inserted child's cell (any value
            elsewhere).
        elite : numpy.ndarray
            ``(cells,)`` int64 id of every cell's elite after the add
            (:meth:`elite_ids`).

        Raises
        ------
        RuntimeError
            If no batch is pending (tell without ask).
        ValueError
            If the rows do not match the last batch.
        """
        if self._pending is None:
            raise CallOrderError("tell() called without a pending ask()")
        draw = self._pending
        if len(inserted) != len(draw.cells):
            raise ValueError(f"told {len(inserted)} children, asked {len(draw.cells)}")
        has = draw.cells != NO_PARENT
        alive = has & (elite[np.where(has, draw.cells, 0)] == draw.ids)
        self._credit(np.asarray(inserted, dtype=bool), alive, cells)

    def _credit(self, inserted: np.ndarray, alive: np.ndarray, cells: np.ndarray) -> None:
        """Credits the pending batch's parents: inserted children, surviving parents."""
        assert self._pending is not None
        draw = self._pending
        self._pending = None
        self.last_inserted = inserted
        # New elites start with no curiosity.
        self.curiosity[cells[inserted]] = 0.0
        # Credit each parent that is still the elite of the cell it was drawn from; a
        # child of one parent crossed with itself (one cell drawn twice) credits it once.
        alive[:, 1] &= draw.cells[:, 1] != draw.cells[:, 0]
        credit = np.where(inserted, self.reward, self.penalty)
        for slot in range(2):
            rows = alive[:, slot]
            np.add.at(self.curiosity, draw.cells[rows, slot], credit[rows])

    def elite_ids(self) -> np.ndarray:
        """The id of every cell's elite, from the archive.

        Returns
        -------
        numpy.ndarray
            ``(cells,)`` int64, :data:`~qdmod.individuals.NO_PARENT` for an empty cell.
        """
        return cell_values(self.archive, "id", NO_PARENT)

    def _outcome_by_id(
        self, draw: _Draw, added: np.ndarray, cells: np.ndarray, ids: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Inserted children and surviving parents, read from the archive's ids."""
        elite = self.elite_ids()
        inserted = np.zeros(len(cells), dtype=bool)
        inserted[added] = elite[cells[added]] == ids[added]
        has = draw.cells != NO_PARENT
        alive = has & (elite[np.where(has, draw.cells, 0)] == draw.ids)
        return inserted, alive

    def _outcome_by_cell(
        self, draw: _Draw, added: np.ndarray, cells: np.ndarray, objective: ArrayLike
    ) -> tuple[np.ndarray, np.ndarray]:
        """Inserted children and surviving parents by pyribs' batch rule, without ids."""
        inserted = np.zeros(len(cells), dtype=bool)
        if len(added):
            value = np.asarray(objective, dtype=self.archive.dtypes["objective"])[added]
            # By cell, then highest objective, then batch order: the first of each cell.
            order = np.lexsort((added, -value, cells[added]))
            ranked = cells[added][order]
            first = np.ones(len(order), dtype=bool)
            first[1:] = ranked[1:] != ranked[:-1]
            inserted[added[order[first]]] = True
        taken = np.zeros(self.archive.cells, dtype=bool)
        taken[cells[inserted]] = True
        has = draw.cells != NO_PARENT
        alive = has & ~taken[np.where(has, draw.cells, 0)]
        return inserted, alive


def _described(value: Any) -> str:
    """An array by its dtype and shape, anything else by its type."""
    if isinstance(value, np.ndarray):
        return f"dtype {value.dtype} shape {value.shape}"
    return f"a {type(value).__name__}"
