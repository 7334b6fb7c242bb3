"""The Strategy protocol: how an algorithm meets the Optimizer."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from qdmod.checks import check_int
from qdmod.individuals import Individuals
from qdmod.task import Task

if TYPE_CHECKING:  # pyribs is imported on first use, not with qdmod
    from ribs.archives import GridArchive


class Strategy(ABC):
    """An optimisation algorithm in ask/tell form, blind to genomes and evaluation.

    A strategy never evaluates and never assigns ids. The Optimizer calls, in order::

        strategy.setup(task, seed)          # once
        batch = strategy.ask()              # Individuals: genomes, parents, operators
        ...                                 # Optimizer assigns ids, evaluates
        strategy.tell(evaluated_batch)      # same rows, with ids, fitness, descriptors,
                                            # status; failed rows have status != "ok"

    Constructors only store parameters (scikit-learn style); :meth:`setup` builds the
    state. A new strategy is one file: subclass this, implement the four abstract
    members, and decorate it with :func:`qdmod.strategies.register_strategy`.

    Parameters
    ----------
    batch_size : int
        Individuals per batch after the first.
    init_size : int
        Individuals in the first batch (the random initial population).
    """

    #: Registered name; set by :func:`~qdmod.strategies.register_strategy`.
    name: ClassVar[str] = "strategy"
    #: "archive" (members enter by insertion, leave when replaced) or "population"
    #: (members survive selection or are removed); names the lineage events.
    membership: ClassVar[str] = "population"
    #: Genomes the first batch is drawn from instead of random ones (:meth:`seed_population`).
    _initial_genomes: np.ndarray | None = None
    #: Opt-in for a strategy whose state is not data (no :meth:`state_dict`): its
    #: checkpoints then hold it as a pickle, and loading one needs
    #: ``trust_checkpoint=True`` (``qdmod resume --trust-checkpoint``), since unpickling
    #: can run code. Off by default, and for every built-in strategy.
    pickled_state: ClassVar[bool] = False

    def __init__(self, *, batch_size: int, init_size: int) -> None:
        self.batch_size = batch_size
        self.init_size = init_size

    def _validate(self) -> None:
        """Checks the parameters; called by :meth:`setup`.

        Raises ``TypeError`` (a wrong type) or ``ValueError`` (a wrong value).
        """
        for name in ("batch_size", "init_size"):
            check_int(name, getattr(self, name), 1)

    def fit_initial_population(self, budget: int) -> None:
        """Shrinks the initial population to ``budget`` individuals.

        For a first budget smaller than :attr:`init_size`.
        The :class:`~qdmod.Optimizer` calls it before the first batch when the run's
        budget is smaller than a *default* initial population, then calls :meth:`setup`
        again; a strategy whose other parameters depend on the initial population (the
        GA's ``elitism``) overrides it to keep them consistent.
        """
        self.init_size = check_int("budget", budget, 1)

    @abstractmethod
    def setup(self, task: Task, seed: np.random.SeedSequence) -> None:
        """Binds the strategy to a task; every random generator derives from ``seed``.

        The Optimizer calls this once, with a ``SeedSequence`` of the strategy's own,
        which the strategy may spawn from.
        """

    @abstractmethod
    def ask(self) -> Individuals:
        """The next batch to evaluate: ``init_size`` rows first, then ``batch_size``."""

    @abstractmethod
    def tell(self, batch: Individuals) -> None:
        """Takes the evaluated batch returned by the last :meth:`ask`."""

    @property
    @abstractmethod
    def archive(self) -> GridArchive:
        """The elites over the task's descriptor grid (a real pyribs ``GridArchive``).

        Population-based strategies return their population projected into the grid
        (best fitness per cell), so all strategies are compared on the same metrics.
        """

    @abstractmethod
    def population(self) -> Individuals:
        """The current population (the archive's elites for archive-based strategies)."""

    def seed_population(self, genomes: np.ndarray) -> None:
        """Starts the run from ``genomes`` instead of random ones.

        For example, to continue a finished population on a new terrain (the paper's
        transfer runs).

        The first batch takes ``init_size`` genomes from ``genomes`` in order, cycling
        when there are fewer (so put the best first); they have no parents in the new
        run. Call before the first :meth:`ask`.

        Parameters
        ----------
        genomes : numpy.ndarray, shape (n, ...)
            At least one genome of the task's representation.
        """
        genomes = np.asarray(genomes) if not isinstance(genomes, np.ndarray) else genomes
        if len(genomes) == 0:
            raise ValueError("seed_population needs at least one genome")
        self._initial_genomes = genomes

    def _first_genomes(self, task: Task, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` genomes of an initial batch: the seeded ones (once), else random."""
        seeds, self._initial_genomes = self._initial_genomes, None
        return initial_genomes(seeds, task.representation, n, rng)

    def membership_changes(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Ids that entered and left the population at the last :meth:`tell`.

        Return None (the default) to let the lineage recorder compare populations.
        """
        return None

    def population_extras(self) -> dict[str, np.ndarray]:
        """Strategy-specific per-individual columns for :meth:`population` (e.g. curiosity)."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        """The strategy's state between two batches, as data (a state tree).

        The tree is :mod:`qdmod.state_encoding`'s.

        Everything :meth:`load_state_dict` needs to continue bit for bit: random
        generators (:func:`~qdmod.state_encoding.generator_state`), the archive or
        population, and the genomes as their JSON (:func:`~qdmod.state_encoding.genomes_state`).
        Checkpoints store it without pickle, so loading one can never run code.

        The default raises ``NotImplementedError``: a strategy that does not implement it
        cannot be checkpointed, unless it opts in to :attr:`pickled_state`.
        """
        raise NotImplementedError(
            f"{type(self).__name__} does not implement state_dict(), so its runs cannot be "
            "checkpointed; implement state_dict() and load_state_dict(), or set "
            "pickled_state = True to checkpoint it as a pickle")

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restores what :meth:`state_dict` returned, into a strategy just :meth:`setup`.

        The strategy was built with the same parameters and set up with the same task;
        after this call it continues exactly as the strategy that gave ``state``.

        Raises
        ------
        ValueError
            ``state`` lacks an entry or has one of the wrong kind (the message names it).
        """
        raise NotImplementedError(f"{type(self).__name__} does not implement load_state_dict()")

    def params(self) -> dict[str, Any]:
        """The constructor parameters (JSON-serialisable), as saved with a run."""
        return {k: v for k, v in vars(self).items() if not k.startswith("_")}

    def __repr__(self) -> str:
        """The strategy as its constructor call with the parameters of :meth:`params`."""
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"


def initial_genomes(seeds: np.ndarray | None, representation: Any, n: int,
                    rng: np.random.Generator) -> np.ndarray:
    """``n`` initial genomes: ``seeds`` in order, cycling, or random ones if None."""
    if seeds is None:
        drawn: np.ndarray = representation.random(n, rng)
        return drawn
    cycled: np.ndarray = seeds[np.arange(n) % len(seeds)]
    return cycled
