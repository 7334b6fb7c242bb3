"""A pyribs emitter that varies genomes through a Representation, with curiosity selection."""

from __future__ import annotations

import numpy as np
from ribs.archives import GridArchive
from ribs.emitters import EmitterBase

from qdmod.individuals import NO_PARENT, Individuals
from qdmod.representation import Representation
from qdmod.strategies.base import initial_genomes

SELECTIONS = ("curiosity", "uniform")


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

    Parameters
    ----------
    archive : ribs.archives.GridArchive
        The archive to select from; it must store qdmod's ``id`` field.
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
        # Id of each cell's elite, kept in step with the archive by tell_outcome().
        self._occupant = np.full(archive.cells, NO_PARENT, dtype=np.int64)
        self._pending_parent_cells: np.ndarray | None = None
        self._initialised = False
        self._initial_genomes = initial_genomes
        #: Ids that entered and left the archive in the last told batch.
        self.last_entered = np.empty(0, dtype=np.int64)
        self.last_left = np.empty(0, dtype=np.int64)

    def _select(self, n: int) -> dict[str, np.ndarray]:
        """``n`` parents: the archive's fields of each, as ``sample_elites`` returns them."""
        k = 1 if self.selection == "uniform" else self.tournament_size
        drawn = self.archive.sample_elites(n * k)
        if k == 1:
            return drawn
        winners = np.argmax(self.curiosity[drawn["index"]].reshape(n, k), axis=1)
        rows = np.arange(n) * k + winners
        return {name: values[rows] for name, values in drawn.items()}

    def ask_offspring(self) -> Individuals:
        """The next batch as :class:`~qdmod.individuals.Individuals` (no ids yet).

        The first call returns ``init_size`` random genomes (or the ``initial_genomes``
        given, cycled to ``init_size``); so does any call while the
        archive is still empty (with ``batch_size`` rows).
        """
        if self.archive.empty:
            n = self.batch_size if self._initialised else self.init_size
            self._initialised = True
            self._pending_parent_cells = np.full((n, 2), NO_PARENT, dtype=np.int64)
            seeds, self._initial_genomes = self._initial_genomes, None
            return Individuals.offspring(initial_genomes(seeds, self.representation, n, self._rng))
        self._initialised = True
        n = self.batch_size
        first = self._select(n)
        genomes = first["solution"]
        parents = np.full((n, 2), NO_PARENT, dtype=np.int64)
        parent_cells = np.full((n, 2), NO_PARENT, dtype=np.int64)
        parents[:, 0], parent_cells[:, 0] = first["id"], first["index"]
        operators = np.full(n, "mutation", dtype=object)
        crossed = np.flatnonzero(self._rng.random(n) < self.p_crossover)
        if len(crossed):
            second = self._select(len(crossed))
            children = self.representation.crossover(
                genomes[crossed], second["solution"], self._rng
            )
            genomes = genomes.copy()
            genomes[crossed] = children
            parents[crossed, 1], parent_cells[crossed, 1] = second["id"], second["index"]
            operators[crossed] = "crossover"
        genomes = self.representation.mutate(genomes, self._rng)
        self._pending_parent_cells = parent_cells
        return Individuals.offspring(genomes, parents, operators)

    def ask(self) -> np.ndarray:
        """pyribs-style ask: the genomes of :meth:`ask_offspring` only."""
        return self.ask_offspring().genomes

    def tell_outcome(
        self,
        parents: np.ndarray,
        child_ids: np.ndarray,
        child_cells: np.ndarray,
        inserted: np.ndarray,
    ) -> None:
        """Updates curiosity from the real outcome of the last asked batch.

        Parameters
        ----------
        parents : numpy.ndarray
            ``(n, 2)`` parent ids of the batch, as asked.
        child_ids : numpy.ndarray
            ``(n,)`` ids the children were given.
        child_cells : numpy.ndarray
            ``(n,)`` archive index of each child's cell (any value where not inserted).
        inserted : numpy.ndarray
            ``(n,)`` bool, whether the child is the archive's elite after the add.
        """
        if self._pending_parent_cells is None:
            raise RuntimeError("tell_outcome() called without a pending ask_offspring()")
        parent_cells = self._pending_parent_cells
        self._pending_parent_cells = None
        if len(parents) != len(parent_cells):
            raise ValueError(f"told {len(parents)} children, asked {len(parent_cells)}")
        # New elites start with no curiosity.
        cells = child_cells[inserted]
        previous = self._occupant[cells]
        self.last_entered = child_ids[inserted]
        self.last_left = previous[previous != NO_PARENT]
        self.curiosity[cells] = 0.0
        self._occupant[cells] = self.last_entered
        # Credit each parent that is still the elite of the cell it was selected from.
        credit = np.where(inserted, self.reward, self.penalty)
        for slot in range(2):
            cell = parent_cells[:, slot]
            has = cell != NO_PARENT
            if slot == 1:  # a child of one parent crossed with itself credits it once
                has &= parents[:, 1] != parents[:, 0]
            alive = has.copy()
            alive[has] = self._occupant[cell[has]] == parents[has, slot]
            np.add.at(self.curiosity, cell[alive], credit[alive])
