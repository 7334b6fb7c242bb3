"""A pyribs emitter that varies genomes through a Representation, with curiosity selection."""

from __future__ import annotations

from collections.abc import Collection
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from ribs.archives import ArchiveBase
from ribs.emitters import EmitterBase

from qdmod.checks import check_int, is_real
from qdmod.errors import CallOrderError
from qdmod.individuals import NO_PARENT, Individuals, filled
from qdmod.representation import Representation
from qdmod.state_encoding import (
    StateError,
    generator_from_state,
    generator_state,
    genomes_from_state,
    genomes_state,
)
from qdmod.strategies.archive_reads import ArchiveReader, follows_batch_rule
from qdmod.strategies.base import initial_genomes

SELECTIONS = ("curiosity", "uniform")


class _Draw(NamedTuple):
    """The parents of the last asked batch, as drawn from the archive."""

    #: ``(n, 2)`` archive index of each parent's cell, NO_PARENT where there is none.
    cells: np.ndarray
    #: ``(n, 2)`` qdmod id of each parent, NO_PARENT where there is none or the archive
    #: stores no ids.
    ids: np.ndarray
    #: Whether any child has a second parent (``cells[:, 1]`` is not all NO_PARENT).
    crossed: bool = False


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
    on any pyribs archive that stores elites (``GridArchive``, ``CVTArchive``,
    ``CategoricalArchive``, ``SlidingBoundariesArchive``, ``ProximityArchive``, ...),
    as well as in :class:`~qdmod.strategies.MapElites`. For real-valued solutions it is
    built as pyribs' ``GaussianEmitter`` is, with no qdmod representation::

        from ribs.archives import GridArchive
        from ribs.schedulers import Scheduler
        from qdmod.strategies import CuriosityEmitter

        archive = GridArchive(solution_dim=10, dims=(20, 20), ranges=[(-1, 1)] * 2)
        emitter = CuriosityEmitter(archive, sigma=0.1, x0=np.zeros(10), batch_size=36)
        scheduler = Scheduler(archive, [emitter])
        solutions = scheduler.ask()                 # calls emitter.ask()
        scheduler.tell(objective, measures)         # adds, then calls emitter.tell()

    Children are then ``parent + N(0, sigma^2)`` clipped to the bounds (the initial ones
    ``x0 + N(0, sigma^2)``, or ``initial_solutions`` while the archive is empty) and
    crossover is uniform; with ``selection="uniform"`` and ``p_crossover=0`` the
    solutions asked are exactly those of a ``GaussianEmitter`` given the same archive,
    parameters and seed. Any other genome type is varied by a qdmod
    :class:`~qdmod.Representation` given as ``representation``.

    A pyribs batch carries no parents, so the emitter remembers the elites it drew for
    its last :meth:`ask` (their cells, :attr:`parent_cells`, and their ids when the
    archive stores them) and credits those in :meth:`tell`. Asks and tells must
    therefore alternate, one tell per ask, as a ``Scheduler`` does. The emitter only
    sees its own children: in a ``Scheduler`` with several emitters on one archive, a
    cell taken by another emitter's child keeps the score of the elite it replaced, and
    without ids a child that lost its cell to another emitter's counts as inserted.
    Scores belong to archive indices: in an archive that moves elites between indices
    (a ``SlidingBoundariesArchive`` when it remaps) they stay with the index.

    Parameters
    ----------
    archive : ribs.archives.ArchiveBase
        The archive to select from. With qdmod's ``id`` field (an archive of
        :meth:`~qdmod.DescriptorSpace.make_archive`) the outcome of each child is read
        from the archive by id, and :meth:`ask_offspring` gives parent ids; any other
        pyribs archive works with :meth:`ask` and :meth:`tell`.
    sigma : float or array-like, optional
        Standard deviation of the Gaussian noise (per solution dimension if an array),
        as in ``GaussianEmitter``. Required unless ``representation`` is given.
    x0 : array-like, optional
        Centre of the solutions asked while the archive is empty.
    initial_solutions : array-like, optional
        ``(n, solution_dim)`` solutions asked, all of them, while the archive is empty
        (instead of ``x0``; exactly one of the two without ``representation``).
    bounds, lower_bounds, upper_bounds : optional
        Bounds of the solution space that every solution is clipped to, as in pyribs'
        emitters (``bounds``: one ``(low, high)`` per dimension, None for none).
    batch_size : int
        Children per :meth:`ask` (pyribs' default, 64).
    representation : Representation, optional
        Creates and varies genomes of any type instead of the Gaussian noise (then
        ``sigma``, ``x0``, ``initial_solutions`` and the bounds are not given).
    init_size : int, optional
        Random individuals in the first batch (default ``batch_size``).
    selection : {"curiosity", "uniform"}
    tournament_size : int
    p_crossover : float
    reward, penalty : float
        Curiosity change of a parent whose child is / is not inserted.
    seed : numpy.random.SeedSequence or int, optional
    initial_genomes : numpy.ndarray, optional
        With ``representation``: genomes of the first batch instead of random ones
        (cycled to ``init_size``).

    Raises
    ------
    ValueError
        For a parameter out of its range, neither or both of ``representation`` and
        ``sigma``, or neither or both of ``x0`` and ``initial_solutions``.
    """

    #: The parents of the batch awaiting :meth:`tell` (None: no batch is pending).
    _pending: _Draw | None = None
    #: ``(n,)`` bool, which children of the last told batch are now elites.
    last_inserted: np.ndarray = np.empty(0, dtype=bool)

    def __init__(
        self,
        archive: ArchiveBase,
        *,
        sigma: float | ArrayLike | None = None,
        x0: ArrayLike | None = None,
        initial_solutions: ArrayLike | None = None,
        bounds: Collection[tuple[float | None, float | None]] | None = None,
        lower_bounds: ArrayLike | None = None,
        upper_bounds: ArrayLike | None = None,
        batch_size: int = 64,
        representation: Representation | None = None,
        init_size: int | None = None,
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
            bounds=bounds,
            lower_bounds=lower_bounds,
            upper_bounds=upper_bounds,
        )
        self._initial_solutions: np.ndarray | None = None
        if representation is None:
            representation, self._initial_solutions = self._gaussian(
                archive, sigma, x0, initial_solutions, initial_genomes)
        else:
            given = [name for name, value in (
                ("sigma", sigma), ("x0", x0), ("initial_solutions", initial_solutions),
                ("bounds", bounds), ("lower_bounds", lower_bounds),
                ("upper_bounds", upper_bounds)) if value is not None]
            if given:
                raise ValueError(f"{', '.join(given)} configure the Gaussian noise of an "
                                 "emitter without a representation; with representation= "
                                 "the representation varies the genomes")
        self.representation = representation
        self.batch_size = check_int("batch_size", batch_size, 1)
        self.init_size = self.batch_size if init_size is None \
            else check_int("init_size", init_size, 1)
        if not isinstance(selection, str) or selection not in SELECTIONS:
            raise ValueError(f"selection must be one of {SELECTIONS}, got {selection!r}")
        self.selection = selection
        self.tournament_size = check_int("tournament_size", tournament_size, 1)
        if not is_real(p_crossover) or not 0.0 <= p_crossover <= 1.0:
            raise ValueError(f"p_crossover must be a probability in [0, 1], got "
                             f"{p_crossover!r}")
        self.p_crossover = p_crossover
        for name, value in (("reward", reward), ("penalty", penalty)):
            if not is_real(value) or not np.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        self.reward = reward
        self.penalty = penalty
        self._rng = np.random.default_rng(seed)
        #: ``(cells,)`` curiosity of each cell's current elite.
        self.curiosity = np.zeros(_cells(archive))
        self._pending = None
        self._initialised = False
        self._initial_genomes = initial_genomes
        self.last_inserted = np.empty(0, dtype=bool)
        self._batch_rule = follows_batch_rule(archive)
        self._stores_ids = "id" in archive.field_list  # an archive's fields never change
        self._reader = ArchiveReader(archive)

    def _gaussian(self, archive: ArchiveBase, sigma: Any, x0: Any, initial_solutions: Any,
                  initial_genomes: Any) -> tuple[Representation, np.ndarray | None]:
        """The Gaussian noise of a pyribs-style construction, and its initial solutions."""
        if sigma is None:
            raise ValueError("give sigma (and x0 or initial_solutions) for real-valued "
                             "solutions, or a qdmod representation=")
        if initial_genomes is not None:
            raise ValueError("initial_genomes go with representation=; without one, give "
                             "initial_solutions")
        if (x0 is None) == (initial_solutions is None):
            raise ValueError("give exactly one of x0 and initial_solutions")
        dtype = archive.dtypes["solution"]
        if dtype == np.dtype(object) or not np.issubdtype(dtype, np.floating):
            raise ValueError(f"sigma/x0 make real-valued solutions; the archive's solution "
                             f"dtype is {dtype}: give a representation= for other genomes")
        shape = _shape(archive.solution_dim)
        sigma = np.asarray(sigma, dtype=dtype)
        if np.any(~np.isfinite(sigma)) or np.any(sigma < 0):
            raise ValueError(f"sigma must be finite and non-negative, got {sigma!r}")
        noise = GaussianNoise(shape, sigma, dtype, self.lower_bounds, self.upper_bounds,
                              None if x0 is None else np.asarray(x0, dtype=dtype))
        if noise.x0 is not None and noise.x0.shape != shape:
            raise ValueError(f"x0 must have shape {shape} (the archive's solution_dim), "
                             f"got {np.shape(x0)}")
        if initial_solutions is None:
            return noise, None
        solutions = np.asarray(initial_solutions, dtype=dtype)
        if solutions.ndim != len(shape) + 1 or solutions.shape[1:] != shape or \
                len(solutions) == 0:
            raise ValueError(f"initial_solutions must have shape (n, {', '.join(map(str, shape))}"
                             f") with n >= 1, got {solutions.shape}")
        return noise, solutions.copy()

    @property
    def archive(self) -> Any:
        """The pyribs archive the emitter draws from and tells."""
        return self._archive

    @property
    def stores_ids(self) -> bool:
        """Whether the archive stores qdmod's ``id`` field."""
        return self._stores_ids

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

        The tree is :mod:`qdmod.state_encoding`'s.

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
        qdmod.state_encoding.StateError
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

    def _grown(self) -> np.ndarray:
        """:attr:`curiosity`, first extended with zeros if the archive has grown.

        An archive of fixed cells never grows; a ``ProximityArchive`` adds cells as it
        fills.
        """
        if self._reader.private:  # GridArchive, CVTArchive, CategoricalArchive: fixed
            return self.curiosity
        cells = _cells(self.archive)
        if cells > len(self.curiosity):
            self.curiosity = np.concatenate([self.curiosity,
                                             np.zeros(cells - len(self.curiosity))])
        return self.curiosity

    def _select(self, n: int) -> dict[str, np.ndarray]:
        """``n`` parents: the ``index``, ``solution`` and (if stored) ``id`` of each.

        They are drawn as ``archive.sample_elites`` draws them; from an archive whose
        storage :mod:`~qdmod.strategies.archive_reads` knows, only the cells are drawn
        and only the winners' fields gathered.
        """
        k = 1 if self.selection == "uniform" else self.tournament_size
        names = ("solution", "id") if self._stores_ids else ("solution",)
        reader = self._reader
        if reader.private:
            cells = reader.sample_cells(n * k)
            if k > 1:
                cells = cells[self._tournament_rows(cells, n, k)]
            return {"index": cells, **{name: reader.field_at(name, cells) for name in names}}
        drawn = self.archive.sample_elites(n * k)
        rows = self._tournament_rows(np.asarray(drawn["index"]), n, k) if k > 1 \
            else slice(None)
        return {name: np.asarray(drawn[name])[rows] for name in ("index", *names)}

    def _tournament_rows(self, cells: np.ndarray, n: int, k: int) -> np.ndarray:
        """The winner of each of ``n`` tournaments of ``k`` consecutive ``cells``."""
        curiosity = self._grown()[cells].reshape(n, k)
        rows: np.ndarray = np.arange(0, n * k, k) + np.argmax(curiosity, axis=1)
        return rows

    def _vary(self, operators: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """The next batch's genomes and operators; remembers its parents for :meth:`tell`.

        The operators are None with ``operators=False`` (pyribs' :meth:`ask` has no use
        for them).
        """
        if self.archive.empty:
            if self._initial_solutions is not None:  # pyribs': all of them, every time
                genomes = np.clip(self._initial_solutions, self.lower_bounds,
                                  self.upper_bounds)
                n = len(genomes)
            else:
                n = self.batch_size if self._initialised else self.init_size
                seeds, self._initial_genomes = self._initial_genomes, None
                genomes = initial_genomes(seeds, self.representation, n, self._rng)
            self._initialised = True
            none = np.full((n, 2), NO_PARENT, dtype=np.int64)
            self._pending = _Draw(none, none.copy())
            return genomes, filled(n, "init") if operators else None
        self._initialised = True
        n = self.batch_size
        ids = self.stores_ids
        first = self._select(n)
        genomes = first["solution"]
        parent_cells = np.full((n, 2), NO_PARENT, dtype=np.int64)
        parent_cells[:, 0] = first["index"]
        parents = parent_cells
        if ids:
            parents = np.full((n, 2), NO_PARENT, dtype=np.int64)
            parents[:, 0] = first["id"]
        names = filled(n, "mutation") if operators else None
        # no draw at all without crossover (the generator then makes only the noise)
        crossed = np.flatnonzero(self._rng.random(n) < self.p_crossover) \
            if self.p_crossover > 0 else np.empty(0, dtype=np.intp)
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
            if names is not None:
                names[crossed] = "crossover"
        genomes = self.representation.mutate(genomes, self._rng)
        # without ids the draw's ids are never read (only tell_inserted reads them)
        self._pending = _Draw(parent_cells, parents, bool(len(crossed)))
        return genomes, names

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
        assert self._pending is not None and operators is not None
        return Individuals.offspring(genomes, self._pending.ids, operators)

    def ask(self) -> np.ndarray:
        """The pyribs ask: the genomes of the next batch (as :meth:`ask_offspring` makes them).

        Returns
        -------
        numpy.ndarray
            ``(n, ...)`` genomes; the parents drawn are remembered for :meth:`tell`.
        """
        return self._vary(operators=False)[0]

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
        kept in the parent's cell. An archive whose ``add`` follows another rule
        (ProximityArchive, SlidingBoundariesArchive, ...) is read after the add: a child
        with a positive status was kept if its cell's elite has its objective and
        solution (:meth:`~ribs.archives.ArchiveBase.retrieve`).

        Parameters
        ----------
        solution : array-like
            ``(n, ...)`` the genomes of the last :meth:`ask`, in order (read only for an
            archive that is read back after the add).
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
        if self._batch_rule and not self.stores_ids:
            self._tell_by_batch_rule(added, objective, measures)
            return
        cells = np.full(len(status), NO_PARENT, dtype=np.int64)
        if len(added) and self.stores_ids:
            cells[added] = self._reader.cells_of(np.asarray(measures)[added])
        self._grown()
        if self.stores_ids:
            outcome = self._outcome_by_id(self._pending, added, cells, np.asarray(fields["id"]))
        else:
            outcome = self._outcome_read_back(self._pending, added, cells, solution,
                                              objective, measures)
        self._credit(*outcome, cells)

    def _tell_by_batch_rule(self, added: np.ndarray, objective: ArrayLike,
                            measures: ArrayLike) -> None:
        """:meth:`tell` without ids, on an archive that follows pyribs' batch rule.

        Of the children with a positive status (``added``) in one cell, the first of
        highest objective was kept; a parent stays its cell's elite unless a child was
        kept in its cell. Few NumPy calls: this is most of the emitter's own cost.
        """
        draw = self._pending
        assert draw is not None
        self._pending = None
        curiosity = self._grown()
        inserted = np.zeros(len(draw.cells), dtype=bool)
        self.last_inserted = inserted
        if len(added) == 0:
            kept = added
        else:
            cells = self._reader.cells_of(np.asarray(measures)[added])
            if len(added) == 1:
                rows, kept = added, cells
            else:
                value = np.asarray(objective, dtype=self.archive.dtypes["objective"])[added]
                # By cell, then highest objective, then batch order: the first of each cell.
                order = np.lexsort((added, -value, cells))
                ranked = cells[order]
                first = np.empty(len(order), dtype=bool)
                first[0] = True
                np.not_equal(ranked[1:], ranked[:-1], out=first[1:])
                rows, kept = added[order[first]], ranked[first]
            inserted[rows] = True
        if draw.cells[0, 0] != NO_PARENT:  # a batch of mutations and crossovers
            credit = np.where(inserted, self.reward, self.penalty)
            first_parents = draw.cells[:, 0]
            # A parent replaced in this batch is credited too, but its cell is reset
            # to 0 below for the new elite: the same as not crediting it.
            np.add.at(curiosity, first_parents, credit)
            if draw.crossed:
                second = draw.cells[:, 1]
                rows = (second != NO_PARENT) & (second != first_parents)
                np.add.at(curiosity, second[rows], credit[rows])
        # New elites start with no curiosity.
        curiosity[kept] = 0.0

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
        self._grown()
        self._credit(np.asarray(inserted, dtype=bool), alive, cells)

    def _credit(self, inserted: np.ndarray, alive: np.ndarray, cells: np.ndarray) -> None:
        """Credits the pending batch's parents: inserted children, surviving parents."""
        assert self._pending is not None
        draw = self._pending
        self._pending = None
        self.last_inserted = inserted
        curiosity = self.curiosity
        # New elites start with no curiosity.
        if inserted.any():
            curiosity[cells[inserted]] = 0.0
        # Credit each parent that is still the elite of the cell it was drawn from; a
        # child of one parent crossed with itself (one cell drawn twice) credits it once.
        credit = np.where(inserted, self.reward, self.penalty)
        rows = alive[:, 0]
        np.add.at(curiosity, draw.cells[rows, 0], credit[rows])
        if draw.crossed:
            rows = alive[:, 1] & (draw.cells[:, 1] != draw.cells[:, 0])
            np.add.at(curiosity, draw.cells[rows, 1], credit[rows])

    def elite_ids(self) -> np.ndarray:
        """The id of every cell's elite, from the archive.

        Returns
        -------
        numpy.ndarray
            ``(cells,)`` int64, :data:`~qdmod.individuals.NO_PARENT` for an empty cell.
        """
        return self._reader.cell_values("id", NO_PARENT)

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

    def _outcome_read_back(
        self, draw: _Draw, added: np.ndarray, cells: np.ndarray, solution: ArrayLike,
        objective: ArrayLike, measures: ArrayLike,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Inserted children and surviving parents, read from the archive after the add.

        A child with a positive status was kept if the elite of its cell now has its
        objective (when the archive stores one) and solution; of several such children
        in one cell, the first. ``cells`` is set to the cells the archive gives.
        """
        inserted = np.zeros(len(cells), dtype=bool)
        if len(added):
            occupied, elites = self.archive.retrieve(np.asarray(measures)[added])
            cells[added] = elites["index"]
            n = len(added)
            same = np.asarray(occupied, dtype=bool) & np.all(
                (np.asarray(elites["solution"]) == np.asarray(solution)[added]).reshape(n, -1),
                axis=1)
            if "objective" in elites and objective is not None:
                mine = np.asarray(objective, dtype=self.archive.dtypes["objective"])[added]
                same &= np.all((np.asarray(elites["objective"]) == mine).reshape(n, -1),
                               axis=1)
            kept = added[same]
            _, first = np.unique(cells[kept], return_index=True)
            inserted[kept[first]] = True
        return inserted, self._alive(draw, cells[inserted])

    def _alive(self, draw: _Draw, taken_cells: np.ndarray) -> np.ndarray:
        """Which parents are still their cell's elite: no child was kept in their cell."""
        taken = np.zeros(len(self.curiosity), dtype=bool)
        taken[taken_cells] = True
        has = draw.cells != NO_PARENT
        alive: np.ndarray = has & ~taken[np.where(has, draw.cells, 0)]
        return alive


class GaussianNoise(Representation):
    """The variation of pyribs' ``GaussianEmitter``, as a qdmod representation.

    What :class:`CuriosityEmitter` varies real-valued solutions with when it is built
    pyribs-style (``sigma``, ``x0``, bounds): ``random`` is ``x0 + N(0, sigma^2)``,
    ``mutate`` adds ``N(0, sigma^2)``, both cast to the archive's dtype and clipped to
    the bounds, drawing from the generator exactly as ``GaussianEmitter.ask`` does;
    crossover is uniform (each entry from either parent with probability one half).

    Parameters
    ----------
    shape : tuple of int
        The shape of one solution.
    sigma : numpy.ndarray
        Standard deviation, a scalar or one per entry.
    dtype : numpy.dtype
        The archive's solution dtype.
    lower, upper : numpy.ndarray
        Clip bounds (-inf / inf for none).
    x0 : numpy.ndarray, optional
        Centre of :meth:`random` (None: the emitter has initial solutions instead).
    """

    store_genomes = False

    def __init__(self, shape: tuple[int, ...], sigma: np.ndarray, dtype: Any,
                 lower: np.ndarray, upper: np.ndarray, x0: np.ndarray | None) -> None:
        self.shape = shape
        self.solution_dim = shape[0] if len(shape) == 1 else shape
        self.solution_dtype = np.dtype(dtype)
        self.sigma = sigma
        self.lower, self.upper = lower, upper
        self.x0 = x0
        #: Whether any bound is finite (clipping to none changes nothing, so is skipped).
        self.bounded = bool(np.any(np.isfinite(lower)) or np.any(np.isfinite(upper)))

    def _clip(self, solutions: np.ndarray) -> np.ndarray:
        return np.clip(solutions, self.lower, self.upper) if self.bounded else solutions

    def _noise(self, n: int, rng: np.random.Generator) -> np.ndarray:
        noise = rng.normal(scale=self.sigma, size=(n, *self.shape))
        return noise.astype(self.solution_dtype, copy=False)

    def random(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``(n, ...)`` solutions ``x0 + N(0, sigma^2)``, clipped."""
        if self.x0 is None:
            raise ValueError("this emitter has initial_solutions, not x0: it makes no "
                             "random solutions")
        return self._clip(self.x0[None] + self._noise(n, rng))

    def mutate(self, genomes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``genomes + N(0, sigma^2)``, clipped."""
        return self._clip(genomes + self._noise(len(genomes), rng))

    def crossover(self, first: np.ndarray, second: np.ndarray,
                  rng: np.random.Generator) -> np.ndarray:
        """Uniform crossover, one child per row."""
        return np.where(rng.random(np.shape(first)) < 0.5, first, second)

    def config(self) -> dict[str, Any]:
        """The noise's parameters."""
        return {"name": "gaussian-noise", "shape": list(self.shape),
                "sigma": np.asarray(self.sigma).tolist()}


def _cells(archive: Any) -> int:
    """The archive's number of cells (indices), which every elite-storing archive has."""
    try:
        return int(archive.cells)
    except (AttributeError, NotImplementedError):
        raise TypeError(f"CuriosityEmitter needs an archive of cells (with 'cells' and "
                        f"'index_of'), got a {type(archive).__name__}") from None


def _shape(solution_dim: Any) -> tuple[int, ...]:
    """``solution_dim`` (an int or a tuple) as a shape."""
    return tuple(int(d) for d in solution_dim) if isinstance(solution_dim, tuple) \
        else (int(solution_dim),)


def _described(value: Any) -> str:
    """An array by its dtype and shape, anything else by its type."""
    if isinstance(value, np.ndarray):
        return f"dtype {value.dtype} shape {value.shape}"
    return f"a {type(value).__name__}"
