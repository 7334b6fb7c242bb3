"""MAP-Elites on a pyribs GridArchive, with the paper's curiosity selection (QDSA)."""

from __future__ import annotations

from typing import Any

import numpy as np
from ribs.archives import GridArchive

from qdmod.checks import check_int, is_real
from qdmod.descriptor_space import archive_fields
from qdmod.errors import CallOrderError
from qdmod.individuals import NO_PARENT, OK, Individuals, operators_from_parents
from qdmod.state_encoding import StateError, genomes_from_state, genomes_state
from qdmod.strategies.archive_state import archive_state, load_archive_state
from qdmod.strategies.base import Strategy
from qdmod.strategies.curiosity_emitter import SELECTIONS, CuriosityEmitter
from qdmod.strategies.registry import register_strategy
from qdmod.task import Task


@register_strategy("map-elites", aliases=("qdsa", "mapelites", "me"))
class MapElites(Strategy):
    """MAP-Elites: an archive of the best individual per descriptor cell.

    The archive is a real ``ribs.archives.GridArchive`` over the task's descriptor
    grid; offspring come from a :class:`~qdmod.strategies.curiosity_emitter.CuriosityEmitter`.
    Defaults are the paper's QDSA: initial population 1000, batches of 200, crossover
    probability 0.2, tournament of 2 on curiosity (+1.0 / -0.5).

    With ``selection="uniform"``, ``init_size=batch_size=540``, ``p_crossover=0`` and
    the Sphere task's Gaussian representation this is pyribs' own MAP-Elites
    (``GaussianEmitter``, sigma 0.5, x0 = 0) on its sphere example.

    Parameters
    ----------
    batch_size : int
    init_size : int
    selection : {"curiosity", "uniform"}
    tournament_size : int
        Elites drawn per curiosity tournament.
    p_crossover : float
        Probability that a child is a crossover of two parents (then mutated).
    curiosity_reward, curiosity_penalty : float
        Curiosity change of a parent whose child is / is not inserted.
    """

    membership = "archive"
    #: Ids that entered and left the archive in the last told batch.
    _entered: np.ndarray = np.empty(0, dtype=np.int64)
    _left: np.ndarray = np.empty(0, dtype=np.int64)
    #: The archive's stats object and every cell's elite id after the last tell.
    _known_elites: tuple[Any, np.ndarray] | None = None

    def __init__(
        self,
        *,
        batch_size: int = 200,
        init_size: int = 1000,
        selection: str = "curiosity",
        tournament_size: int = 2,
        p_crossover: float = 0.2,
        curiosity_reward: float = 1.0,
        curiosity_penalty: float = -0.5,
    ) -> None:
        super().__init__(batch_size=batch_size, init_size=init_size)
        self.selection = selection
        self.tournament_size = tournament_size
        self.p_crossover = p_crossover
        self.curiosity_reward = curiosity_reward
        self.curiosity_penalty = curiosity_penalty

    def _validate(self) -> None:
        super()._validate()
        if not isinstance(self.selection, str) or self.selection not in SELECTIONS:
            raise ValueError(f"selection must be one of {SELECTIONS}, got {self.selection!r}")
        check_int("tournament_size", self.tournament_size, 1)
        p = self.p_crossover
        if not is_real(p) or not 0.0 <= p <= 1.0:
            raise ValueError(f"p_crossover must be a probability in [0, 1], got {p!r}")
        for name in ("curiosity_reward", "curiosity_penalty"):
            value = getattr(self, name)
            if not is_real(value) or not np.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")

    def setup(self, task: Task, seed: np.random.SeedSequence) -> None:
        """Builds the archive and the emitter for ``task``."""
        self._validate()
        self._known_elites = None
        archive_seed, emitter_seed = seed.spawn(2)
        rep = task.representation
        self._archive = task.descriptor_space.make_archive(
            rep.solution_dim,
            rep.solution_dtype,
            seed=int(archive_seed.generate_state(1)[0]),
        )
        self._emitter = CuriosityEmitter(
            self._archive,
            representation=rep,
            batch_size=self.batch_size,
            init_size=self.init_size,
            selection=self.selection,
            tournament_size=self.tournament_size,
            p_crossover=self.p_crossover,
            reward=self.curiosity_reward,
            penalty=self.curiosity_penalty,
            seed=emitter_seed,
            initial_genomes=self._initial_genomes,
        )
        self._initial_genomes = None

    def _require_setup(self) -> CuriosityEmitter:
        """The emitter; raises ``RuntimeError`` before :meth:`setup`."""
        emitter: CuriosityEmitter | None = vars(self).get("_emitter")
        if emitter is None:
            raise CallOrderError(f"call {type(self).__name__}.setup(task, seed) first")
        return emitter

    @property
    def emitter(self) -> CuriosityEmitter:
        """The emitter (its ``curiosity`` array holds every cell's score)."""
        return self._emitter

    def ask(self) -> Individuals:
        """Offspring of the archive's elites (random genomes while it is empty)."""
        return self._emitter.ask_offspring()

    def tell(self, batch: Individuals) -> None:
        """Adds the successful rows to the archive and credits the parents' curiosity.

        The emitter is told which children are elites now and in which cells, as read
        from the archive by id (:meth:`CuriosityEmitter.tell_inserted
        <qdmod.strategies.curiosity_emitter.CuriosityEmitter.tell_inserted>`: what its
        pyribs ``tell`` finds out, without computing it again).
        """
        ok = batch.ok
        # a told batch is evaluated and has ids (the Optimizer fills them in)
        assert batch.fitness is not None and batch.descriptors is not None
        assert batch.ids is not None
        # Which children became elites, and whom they replaced, is read from the
        # archive's ids before and after the add: only ids and cells, never whole elites
        # (retrieving those would copy the batch's worth of genomes for nothing).
        before = self._elite_ids_before()
        if ok.any():
            good = batch if ok.all() else batch.take(ok)
            assert good.fitness is not None and good.descriptors is not None
            self._archive.add(
                good.genomes, good.fitness, good.descriptors, **archive_fields(good)
            )
        after = self._emitter.elite_ids()
        self._known_elites = (self._archive.stats, after)
        # Only this batch's children can have become elites: a changed cell holds one.
        changed = np.flatnonzero(after != before)
        rows = _rows_of(batch.ids, after[changed])
        order = np.argsort(rows, kind="stable")  # batch order
        rows, changed = rows[order], changed[order]
        n = len(batch)
        inserted = np.zeros(n, dtype=bool)
        inserted[rows] = True
        cells = np.full(n, NO_PARENT, dtype=np.int64)
        cells[rows] = changed
        self._emitter.tell_inserted(inserted, cells, after)
        left = before[changed]
        self._entered, self._left = batch.ids[rows], left[left != NO_PARENT]

    def _elite_ids_before(self) -> np.ndarray:
        """Every cell's elite id now: the last tell's, if the archive is as it left it.

        pyribs makes a new ``archive.stats`` whenever the archive changes (an add that
        inserts, a clear; a restored checkpoint sets its own), so the same object means
        the same elites, and reading them from the archive again can be skipped.
        """
        known = self._known_elites
        if known is not None and known[0] is self._archive.stats:
            return known[1]
        return self._emitter.elite_ids()

    def state_dict(self) -> dict[str, Any]:
        """The archive, the emitter and the last membership changes, as data.

        The entries are ``archive`` (:func:`~qdmod.strategies.archive_state.archive_state`:
        every array of its store, its sampling generator, best elite and statistics),
        ``emitter`` (:meth:`CuriosityEmitter.state_dict
        <qdmod.strategies.curiosity_emitter.CuriosityEmitter.state_dict>`: curiosity,
        its generator, the initial genomes not asked yet), ``entered`` and ``left``
        (:meth:`membership_changes`) and ``initial_genomes`` (genomes given to
        :meth:`seed_population` after :meth:`setup`, normally None). Genomes that are
        objects are stored as their representation's JSON.

        Raises
        ------
        RuntimeError
            Before :meth:`setup`, or with a batch asked but not told.
        """
        emitter = self._require_setup()
        representation = emitter.representation
        return {
            "archive": archive_state(self._archive, representation),
            "emitter": emitter.state_dict(),
            "entered": np.array(self._entered, dtype=np.int64),
            "left": np.array(self._left, dtype=np.int64),
            "initial_genomes": None if self._initial_genomes is None
            else genomes_state(self._initial_genomes.copy(), representation),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restores :meth:`state_dict` into this strategy, just set up with the same task.

        The archive that :meth:`setup` built is overwritten in place (its construction
        parameters, from the task, must match the saved ones), so it continues exactly
        as the saved one. After an error, set the strategy up again before using it.

        Raises
        ------
        qdmod.state_encoding.StateError
            A missing or malformed entry, or an archive of another shape (named).
        RuntimeError
            Before :meth:`setup`.
        """
        emitter = self._require_setup()
        representation = emitter.representation
        if not isinstance(state, dict):
            raise StateError(f"the map-elites state must be a dict, got {type(state).__name__}")
        missing = [k for k in ("archive", "emitter", "entered", "left", "initial_genomes")
                   if k not in state]
        if missing:
            raise StateError(f"the map-elites state has no {', '.join(map(repr, missing))}")
        changes = {}
        for key in ("entered", "left"):
            ids = state[key]
            if not isinstance(ids, np.ndarray) or ids.dtype != np.int64 or ids.ndim != 1:
                raise StateError(f"the map-elites state's {key!r} must be a 1-d int64 array "
                                 f"of ids, got {ids!r}")
            changes[key] = ids.copy()
        seeds = state["initial_genomes"]
        try:
            genomes = None if seeds is None else genomes_from_state(seeds, representation)
        except (TypeError, ValueError, KeyError) as exc:  # StateError is a ValueError
            raise StateError(f"the map-elites state's 'initial_genomes' do not load: "
                             f"{exc}") from None
        try:
            load_archive_state(self._archive, state["archive"], representation)
        except StateError as exc:
            raise StateError(f"the map-elites state's 'archive': {exc}") from None
        try:
            emitter.load_state_dict(state["emitter"])
        except StateError as exc:
            raise StateError(f"the map-elites state's 'emitter': {exc}") from None
        self._entered, self._left = changes["entered"], changes["left"]
        self._known_elites = None
        self._initial_genomes = genomes

    @property
    def archive(self) -> GridArchive:
        """The MAP-Elites archive itself."""
        return self._archive

    def population(self) -> Individuals:
        """The archive's elites (their operators follow from their parents)."""
        data = self._archive.data()
        n = len(data["index"])
        return Individuals(
            genomes=data["solution"],
            parents=data["parents"],
            operators=operators_from_parents(data["parents"]),
            ids=data["id"],
            births=data["birth"],
            fitness=data["objective"],
            descriptors=data["measures"],
            status=np.full(n, OK, dtype=object),
            errors=np.full(n, None, dtype=object),
        )

    def membership_changes(self) -> tuple[np.ndarray, np.ndarray]:
        """Children inserted by the last batch, and the elites they replaced.

        Returns
        -------
        tuple of numpy.ndarray
            ``(entered, left)`` int64 ids, in batch order of the inserted children.
        """
        return self._entered, self._left

    def population_extras(self) -> dict[str, np.ndarray]:
        """Each elite's curiosity score."""
        return {"curiosity": self._emitter.curiosity[self._archive.data("index")]}


def _rows_of(ids: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """The row of each of ``wanted`` in ``ids`` (unique ids; every wanted one is there)."""
    if len(wanted) == 0:
        return np.empty(0, dtype=np.intp)
    sorter = np.argsort(ids, kind="stable")
    return sorter[np.searchsorted(ids, wanted, sorter=sorter)]
