"""The Task protocol: what a benchmark gives the Optimizer."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from qdmod.descriptor_space import DescriptorSpace
from qdmod.individuals import concat_info
from qdmod.representation import Representation


@dataclass(frozen=True, eq=False)
class Evaluations:
    """What a task returns for a batch of genomes.

    Attributes
    ----------
    fitness : numpy.ndarray
        ``(n,)`` float64, higher is better.
    descriptors : numpy.ndarray
        ``(n, d)`` float64.
    status : numpy.ndarray, optional
        ``(n,)`` str; None means every evaluation is "ok" (the evaluation layer still
        marks non-finite values as failed).
    errors : numpy.ndarray, optional
        ``(n,)`` object, an error text per row or None.
    info : dict of str to numpy.ndarray, optional
        Per-evaluation information beyond fitness and descriptors: named numeric
        columns, each ``(n,)`` or ``(n, k)`` (stored as float64), e.g. a robust
        fitness's ``{"fitness_samples": (n, 3), "fitness_iqr": (n,)}``. The lineage
        store keeps every row's values (``LineageStore.evaluation_info()``); rows
        marked failed or unstable keep theirs (NaN is allowed). Strategies and archives
        do not see it. None (the default) or empty: no information.
    """

    fitness: np.ndarray
    descriptors: np.ndarray
    status: np.ndarray | None = None
    errors: np.ndarray | None = None
    info: dict[str, np.ndarray] | None = None

    def __len__(self) -> int:
        """The number of evaluations."""
        return len(self.fitness)


def concat_evaluations(parts: list[Evaluations]) -> Evaluations:
    """Concatenates checked evaluations row-wise, in order (chunks of one batch).

    Every part must have ``status`` and ``errors`` (as
    :func:`~qdmod.evaluation.validate_evaluations` makes them). ``info`` is kept if any
    part has it: a part without a column (a chunk that failed whole) gets NaN rows for
    it, of the column's trailing shape (:func:`qdmod.individuals.concat_info`).

    Parameters
    ----------
    parts : list of Evaluations
        At least one.

    Returns
    -------
    Evaluations
        The rows of every part, in order.

    Raises
    ------
    ValueError
        If ``parts`` is empty, or an info column has different trailing shapes in two
        parts.
    """
    if not parts:
        raise ValueError("cannot concatenate an empty list of evaluations")
    if len(parts) == 1:
        return parts[0]
    return Evaluations(
        fitness=np.concatenate([p.fitness for p in parts]),
        descriptors=np.concatenate([p.descriptors for p in parts]),
        status=np.concatenate([p.status for p in parts]),
        errors=np.concatenate([p.errors for p in parts]),
        info=concat_info([p.info for p in parts], [len(p) for p in parts]),
    )


class Task(ABC):
    """A problem to illuminate: a genome space, a descriptor space and an evaluation.

    A task must be picklable and cheap to pickle: worker processes receive it once and
    build any expensive state (a simulator, a terrain) lazily, on first use, then keep
    it across evaluations.

    Subclasses set :attr:`name`, :attr:`representation` and :attr:`descriptor_space`,
    and implement either :meth:`evaluate` (a whole batch, vectorised) or
    :meth:`evaluate_one` (one genome; the default :meth:`evaluate` loops over it).
    Optionally, :meth:`genome_view` draws genomes in the Rerun viewer.

    Registered under its :attr:`name` (:func:`qdmod.tasks.register_task`), a task is
    made by name (:func:`qdmod.tasks.make`) and rebuilt from a run's ``config.json``
    (:func:`qdmod.tasks.from_config`): :meth:`config` records the constructor's
    keyword parameters, so ``qdmod.tasks.make(**task.config())`` is the same task. A
    class whose recorded configs its constructor cannot take as they are (older
    versions' configs) defines a ``from_config(config)`` classmethod, which
    :func:`qdmod.tasks.from_config` then uses.
    """

    #: Short name used in configurations and on the command line.
    name: str = "task"
    #: The unit of the fitness ("m"), shown by ``qdmod run``; empty when it has none.
    fitness_unit: ClassVar[str] = ""
    #: What the fitness measures ("distance walked"), shown by ``qdmod run``.
    fitness_description: ClassVar[str] = ""
    #: Opt-in for a task that is not registered under its name (so its :meth:`config`
    #: cannot rebuild it): its runs' checkpoints then hold it as a pickle, and loading
    #: one needs ``trust_checkpoint=True``. Off by default; registered tasks are stored as
    #: their config.
    pickled_state: ClassVar[bool] = False
    #: What qdmod's tools can do with this task's runs besides running and analysing
    #: them (:data:`REPLAYABLE`, :data:`AUDITABLE`): the command line and the reports
    #: ask the task, never its name. A task draws itself in the viewer through
    #: :meth:`genome_view`.
    capabilities: ClassVar[frozenset[str]] = frozenset()
    #: Parameters this task is made with by default for a strategy (by the strategy's
    #: registered name), as ``qdmod run --task NAME --strategy S`` makes it; an option
    #: given on the command line wins. Empty for most tasks.
    strategy_params: ClassVar[dict[str, dict[str, Any]]] = {}
    #: Independent simulations per evaluation: 1 for a task whose evaluation is one;
    #: more for a robust fitness (see :meth:`evaluate_samples`).
    samples: int = 1
    #: Random / mutate / crossover for this task's genome type.
    representation: Representation
    #: Descriptor bounds and grid.
    descriptor_space: DescriptorSpace

    def evaluate(self, genomes: np.ndarray) -> Evaluations:
        """Evaluates a batch of genomes, in order.

        Parameters
        ----------
        genomes : numpy.ndarray
            ``(n, ...)`` genomes of this task's representation.
        """
        results = [self.evaluate_one(g) for g in genomes]
        fitness = np.array([r[0] for r in results], dtype=np.float64)
        descriptors = np.array([r[1] for r in results], dtype=np.float64).reshape(
            len(results), self.descriptor_space.dim
        )
        return Evaluations(fitness, descriptors)

    def evaluate_one(self, genome: Any) -> tuple[float, np.ndarray]:
        """Evaluates one genome into ``(fitness, descriptors)``."""
        raise NotImplementedError(
            f"{type(self).__name__} must implement evaluate() or evaluate_one()"
        )

    def evaluate_samples(self, genomes: np.ndarray, samples: np.ndarray) -> Evaluations:
        """Evaluates one sample per row: sample ``samples[i]`` of ``genomes[i]``.

        Only for a task with :attr:`samples` > 1, whose evaluation of a genome is
        several independent simulations (a robust fitness, e.g. the robot task's median
        over jittered starts). The evaluation layer then spreads the *samples* of a
        batch over its workers, not only its genomes, and joins them with
        :meth:`combine_samples`; ``evaluate(genomes)`` must equal
        ``combine_samples(genomes, evaluate_samples(repeated genomes, samples))``.

        Parameters
        ----------
        genomes : numpy.ndarray
            ``(m, ...)`` genomes, each repeated for each of its samples.
        samples : numpy.ndarray
            ``(m,)`` int, which sample of its genome each row is, in ``[0, samples)``.
        """
        raise NotImplementedError(f"{type(self).__name__} does not evaluate samples")

    def combine_samples(self, genomes: np.ndarray, per_sample: Evaluations) -> Evaluations:
        """Joins the :attr:`samples` evaluations of each genome into one row.

        Parameters
        ----------
        genomes : numpy.ndarray
            ``(n, ...)`` genomes.
        per_sample : Evaluations
            ``n * samples`` rows, genome-major: rows ``i * samples`` to
            ``(i + 1) * samples - 1`` are samples ``0 ... samples - 1`` of genome ``i``,
            checked as any evaluation is (failed rows have NaN values).
        """
        raise NotImplementedError(f"{type(self).__name__} does not evaluate samples")

    def config(self) -> dict[str, Any]:
        """The task's name and constructor parameters, as JSON-serialisable values.

        Saved with every run; ``qdmod.tasks.make(**config)`` makes the task again.
        """
        return {"name": self.name}

    def genome_view(self, **options: Any) -> GenomeView | None:
        """How the Rerun viewer draws this task's genomes, or None (the default).

        With None, the viewer draws no genomes.

        The optional drawing hook, as gymnasium's ``Env.render``:
        :class:`~qdmod.viewer.RerunLogger` calls it once per recording and, if it gets
        a :class:`GenomeView`, shows that view's entity in its layout and has it draw
        the best genome whenever the best changes. The robot task draws the robot
        walking on its terrain (:mod:`qdmod.robots.rerun_view`).

        Parameters
        ----------
        **options
            The viewer's drawing settings, for a view that uses them (the
            RerunLogger's ``replay_fps`` and ``terrain_view``); ignore the others.
        """
        return None

    @abstractmethod
    def __repr__(self) -> str:
        """The task as its constructor call, e.g. ``Sphere(dim=2, resolution=50, sigma=0.1)``."""


#: The capability of a task whose individuals ``qdmod replay`` renders (its genomes are
#: robots that can be simulated and drawn), and that the best-robots figure pictures.
REPLAYABLE = "replayable"
#: The capability of a task whose fitness is a physics simulation that ``qdmod audit``
#: and ``qdmod reevaluate`` repeat from fresh starts (its config records the physics).
AUDITABLE = "auditable"


class GenomeView:
    """Draws a task's genomes in a Rerun recording; what :meth:`Task.genome_view` returns.

    Subclass it and override what you draw (every method has a do-nothing default);
    only the viewer calls these methods, so they may import ``rerun`` freely. Log
    everything under :attr:`entity_path`. A replay over time goes on the ``sim_time``
    timeline (seconds; the viewer holds everything else at ``sim_time = 0``).
    """

    #: The Rerun entity everything is logged under, and the origin of the view of it.
    entity_path: str = "genome"
    #: The title of that view in the viewer's layout.
    title: str = "best genome"

    def blueprint(self) -> Any:
        """The viewer's view of :attr:`entity_path` (a ``rerun.blueprint`` view).

        By default a 3D view.
        """
        from qdmod.optional import require

        rrb = require("rerun.blueprint", extra="rerun", purpose="the Rerun viewer")
        return rrb.Spatial3DView(origin=self.entity_path, name=self.title)

    def log_scene(self, recording: Any) -> None:
        """Logs what every genome is drawn in (static), once per recording; default none.

        Parameters
        ----------
        recording : rerun.RecordingStream
        """

    def log_genome(self, genome: Any, recording: Any, timelines: dict[str, int]
                   ) -> list[str]:
        """Draws ``genome`` (replacing the previous one); default draws nothing.

        Parameters
        ----------
        genome
            A genome of the task's representation (the archive's best).
        recording : rerun.RecordingStream
            The run's recording, its timelines set to the current batch.
        timelines : dict of str to int
            The current ``batch`` and ``evaluations``, for rows sent with
            ``recording.send_columns``.

        Returns
        -------
        list of str
            Markdown lines for the viewer's summary of the best (may be empty).
        """
        return []
