"""Run directories as tidy pandas tables, grouped by strategy.

A run directory (written by :meth:`qdmod.Result.save`) holds ``config.json``,
``metrics.csv``, ``archive.csv``, ``population.csv`` and, when lineage was recorded,
``lineage.sqlite``. :func:`load_run` reads one, :func:`load_runs` several, grouped by
the strategy each recorded; the table functions turn the groups into long tables with
``strategy`` and ``run`` columns, ready for plots and tests.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from ribs.archives import GridArchive

from qdmod.analysis.ancestry import ancestry_over_time, cell_index
from qdmod.descriptor_space import DescriptorSpace
from qdmod.errors import (
    MissingRunFolderError,
    RunFolderError,
    UnknownIndividualError,
    UnknownTaskError,
)
from qdmod.individuals import NO_PARENT, object_array
from qdmod.lineage.store import LineageStore
from qdmod.representation import Representation
from qdmod.run.files import read_csv, read_json, read_run_table
from qdmod.run.manifest import verify
from qdmod.task import AUDITABLE, Task
from qdmod.tasks import available_tasks, from_config, task_capabilities, task_spec


@dataclass
class Run:
    """One run directory, loaded.

    Attributes
    ----------
    path : Path
        The directory.
    config : dict
        ``config.json`` (empty if missing).
    strategy : str
        The recorded strategy name (config, else lineage meta, else ``"unknown"``).
    metrics : pandas.DataFrame
        ``metrics.csv``: one row per batch.
    archive : pandas.DataFrame or None
        ``archive.csv`` (the final archive, or population projected into the grid), in
        today's names whatever qdmod wrote it (:func:`qdmod.run.files.read_run_table`:
        descriptor columns under the task's names where the lineage gives them,
        ``parent_0``/``parent_1`` nullable, <NA> for none). :meth:`grid_archive`
        rebuilds it as a pyribs ``GridArchive``.
    population : pandas.DataFrame or None
        ``population.csv``, its parent columns nullable (<NA> for none; the ``-1`` of
        files of earlier versions read as <NA>).
    lineage : LineageStore or None
        ``lineage.sqlite`` opened read-only, if present.
    name : str
        A short label (the directory name; made unique by :func:`load_runs`).
    """

    path: Path
    config: dict[str, Any]
    strategy: str
    metrics: pd.DataFrame
    archive: pd.DataFrame | None = None
    population: pd.DataFrame | None = None
    lineage: LineageStore | None = None
    name: str = ""
    _task: Task | None = field(default=None, repr=False)

    @property
    def seed(self) -> int | None:
        """The recorded seed, if any."""
        seed = self.config.get("seed")
        return None if seed is None else int(seed)

    @property
    def task_name(self) -> str | None:
        """The recorded task name, if any."""
        return (self.config.get("task") or {}).get("name")

    def task(self) -> Task:
        """The run's task, rebuilt from its config with :func:`qdmod.tasks.from_config`.

        Raises
        ------
        KeyError
            The task is not registered (see :func:`qdmod.tasks.register_task`).
        """
        if self._task is None:
            params = dict(self.config.get("task") or {})
            name: Any = params.get("name")  # any JSON value: task_spec refuses a non-str
            try:
                task_spec(name)
            except (TypeError, ValueError):
                known = ", ".join(sorted(available_tasks()))
                raise UnknownTaskError(
                    f"cannot rebuild task {name!r} of run {self.path} (known: {known}); "
                    "register it with qdmod.tasks.register_task or pass a space"
                ) from None
            self._task = from_config(params)
        return self._task

    def grid_archive(self, space: DescriptorSpace | None = None) -> GridArchive:
        """``archive.csv`` rebuilt as the pyribs ``GridArchive`` the run returned.

        The archive of :meth:`qdmod.DescriptorSpace.make_archive` over the run's grid,
        holding every elite of ``archive.csv`` with its solution (real-vector genomes
        from ``solution_0`` ...; object genomes, a robot's morphology, read back by the
        task's representation), objective, descriptors and the ``id``, ``parents``
        and ``birth`` fields (-1 for no parent, as in ``Result.archive``). Files of
        earlier qdmod versions (``measures_0`` ..., ``parents_0``, ``-1`` for none)
        load alike. A new archive on each call.

        Parameters
        ----------
        space : DescriptorSpace, optional
            The run's descriptor space; default: rebuilt from its config (the task
            must be registered).

        Raises
        ------
        MissingRunFolderError
            The run has no ``archive.csv``.
        KeyError
            The run's task cannot be rebuilt and no ``space`` is given (or its object
            genomes need the task's representation).
        RunFolderError
            ``archive.csv`` lacks a column the archive needs, or holds elites that
            do not fit the grid (two in one cell); the message names the file.
        """
        if self.archive is None:
            raise MissingRunFolderError(f"{self.path} has no archive.csv to rebuild an archive "
                                    f"from")
        where = self.path / "archive.csv"
        space = descriptor_space(self, space)
        frame = self.archive
        measures = frame[archive_descriptor_columns(frame, space, self)].to_numpy(np.float64)
        if "objective" not in frame:
            raise RunFolderError(f"{where} lacks the column objective")
        objective = frame["objective"].to_numpy(np.float64)
        vector = sorted((c for c in frame.columns if str(c).startswith("solution_")),
                        key=lambda c: int(str(c).rsplit("_", 1)[1]))
        if "solution" in frame:  # an object genome as its representation's text
            rep = self.task().representation
            solutions = object_array([rep.deserialize(str(text)) for text in frame["solution"]])
            archive = space.make_archive(rep.solution_dim, rep.solution_dtype)
        elif vector:
            solutions = frame[vector].to_numpy(np.float64)
            archive = space.make_archive(len(vector), np.float64)
        else:
            raise RunFolderError(f"{where} has no solution column(s)")
        n = len(frame)

        def ids(column: str, default: int) -> np.ndarray:
            if column not in frame:
                return np.full(n, default, dtype=np.int64)
            return frame[column].astype("Int64").fillna(NO_PARENT).to_numpy(np.int64)

        parents = np.stack([ids("parent_0", NO_PARENT), ids("parent_1", NO_PARENT)], axis=1)
        if n:
            archive.add(solutions, objective, measures, id=ids("id", -1), parents=parents,
                        birth=ids("birth", 0))
        if len(archive) != n:
            raise RunFolderError(f"{where} holds {n} elites, of which {len(archive)} fit "
                                 f"the grid one per cell: the file does not match the "
                                 f"run's descriptor space")
        return archive

    def close(self) -> None:
        """Closes the lineage store."""
        if self.lineage is not None:
            self.lineage.close()


#: The files of a run directory that :func:`load_run` reads and checks against the
#: manifest (for the lineage store, that it is there: it checks its own batches).
RUN_FILES = ("config.json", "metrics.csv", "archive.csv", "population.csv",
             "lineage.sqlite")

#: The columns of ``metrics.csv`` that the analysis reads.
METRICS_READ = ("evaluations", "best_fitness", "coverage", "qd_score")


def _read_csv(path: Path, required: tuple[str, ...] = ()) -> pd.DataFrame | None:
    """The table in ``path`` if the file exists, else None (see :func:`read_csv`)."""
    return read_csv(path, required) if path.is_file() else None


def _read_table(path: Path, descriptor_names: Sequence[str] | None) -> pd.DataFrame | None:
    """``archive.csv`` or ``population.csv`` in today's names (None: no such file).

    Raises
    ------
    RunFolderError
        Naming the file, if a parent column holds something other than ids.
    """
    frame = _read_csv(path)
    if frame is None:
        return None
    try:
        return read_run_table(frame, descriptor_names)
    except (ValueError, TypeError) as exc:
        raise RunFolderError(f"{path} has a parent column that does not hold ids: "
                             f"{exc}") from None


def load_run(directory: str | Path, required_metrics: Sequence[str] = ("evaluations",)
             ) -> Run:
    """Loads a run directory.

    Parameters
    ----------
    directory : str or Path
        A directory written by :meth:`qdmod.Result.save` (``metrics.csv`` required).
    required_metrics : sequence of str
        The columns ``metrics.csv`` must have (:func:`load_runs`, for the analysis,
        asks for :data:`METRICS_READ`).

    Returns
    -------
    Run

    Raises
    ------
    FileNotFoundError
        Not a directory, or no ``metrics.csv`` in it.
    qdmod.run.files.RunFolderError
        A file of the run that cannot be read: the message names it and the problem
        (``config.json`` that is not valid JSON, ``metrics.csv`` without its columns,
        ...); or one of :data:`RUN_FILES` that differs from what the run wrote, by the
        folder's manifest (:func:`qdmod.run.manifest.verify`).
    qdmod.lineage.LineageError
        ``lineage.sqlite`` cannot be opened; its batches are checked as they are read.
    """
    path = Path(directory)
    if not path.is_dir():
        raise MissingRunFolderError(f"no run directory {path}")
    verify(path, RUN_FILES)
    metrics = _read_csv(path / "metrics.csv", tuple(required_metrics))
    if metrics is None:
        raise MissingRunFolderError(f"{path} is not a qdmod run directory (no metrics.csv)")
    config: dict[str, Any] = {}
    if (path / "config.json").is_file():
        config = read_json(path / "config.json")
    lineage = None
    if (path / "lineage.sqlite").is_file():
        lineage = LineageStore(path / "lineage.sqlite", readonly=True)
    strategy = config.get("strategy")
    if strategy is None and lineage is not None:
        strategy = lineage.meta.get("strategy")
    if not config and lineage is not None:
        config = dict(lineage.meta.get("config") or {})
    names = None if lineage is None else lineage.descriptor_names
    return Run(
        path=path, config=config, strategy=str(strategy or "unknown"), metrics=metrics,
        archive=_read_table(path / "archive.csv", names),
        population=_read_table(path / "population.csv", names), lineage=lineage,
        name=path.resolve().name,
    )


#: Runs grouped by strategy, in the order strategies first appear.
RunGroups = dict[str, list[Run]]


def load_runs(directories: Iterable[str | Path]) -> RunGroups:
    """Loads run directories and groups them by their recorded strategy.

    Strategies keep the order in which they first appear; runs keep theirs. Run names
    are the directory names, made unique (``parent/name``) where two coincide.
    """
    runs = [load_run(d, METRICS_READ) for d in directories]
    if not runs:
        raise ValueError("no run directories given")
    check_same_physics(runs)
    names = [run.name for run in runs]
    for run in runs:
        if names.count(run.name) > 1:
            run.name = f"{run.path.resolve().parent.name}/{run.name}"
    groups: RunGroups = {}
    for run in runs:
        groups.setdefault(run.strategy, []).append(run)
    return groups


def run_physics(run: Run) -> Any:
    """The robot physics settings a run was simulated under, or None for a run of another task.

    The task's class reads them (its ``recorded_physics(config)``, as
    :meth:`qdmod.robots.Locomotion.recorded_physics`): a :class:`qdmod.robots.Physics`,
    or for a run on the MuJoCo engine a :class:`qdmod.robots.MujocoPhysics` (never equal
    to a Physics, so runs of the two engines are never pooled). Robot runs of qdmod 0.1
    recorded none: they used :data:`qdmod.robots.LEGACY_PHYSICS`.
    """
    task = run.config.get("task") or {}
    if AUDITABLE not in task_capabilities(task):
        return None
    recorded = getattr(task_spec(str(task["name"])).load(), "recorded_physics", None)
    if recorded is None:  # an auditable task that records no physics settings
        return None
    try:
        return recorded(task)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{run.path / 'config.json'}: bad physics settings: {exc}") from None


def check_same_physics(runs: Sequence[Run]) -> None:
    """Refuses to pool robot runs simulated under different physics settings.

    Raises
    ------
    ValueError
        Naming each distinct setting and the runs made under it.
    """
    by_physics: dict[Any, list[str]] = {}
    for run in runs:
        physics = run_physics(run)
        if physics is not None:
            by_physics.setdefault(physics, []).append(str(run.path))
    if len(by_physics) > 1:
        parts = "; ".join(f"{', '.join(paths)}: {physics.describe()}"
                          for physics, paths in by_physics.items())
        raise ValueError(f"these runs were simulated under different physics settings and "
                         f"cannot be pooled: {parts}")


def descriptor_space(run: Run, space: DescriptorSpace | None = None) -> DescriptorSpace:
    """The descriptor space of a run: ``space`` if given, else rebuilt from its config.

    Raises
    ------
    KeyError
        The run's task is not registered (:func:`qdmod.tasks.register_task`) and no
        ``space`` is given.
    ValueError
        The space's descriptor names differ from those the lineage recorded.
    """
    space = space if space is not None else run.task().descriptor_space
    if run.lineage is not None and list(space.names) != run.lineage.descriptor_names:
        raise ValueError(
            f"descriptor space names {list(space.names)} differ from the lineage's "
            f"{run.lineage.descriptor_names} in {run.path}"
        )
    return space


def representation(run: Run) -> Representation | None:
    """The run's representation (rebuilt with its task), or None if it cannot be."""
    try:
        return run.task().representation
    except (KeyError, TypeError, ValueError, ImportError, OSError):
        return None


def _iter_runs(groups: Mapping[str, Sequence[Run]]) -> Iterable[tuple[str, Run]]:
    for strategy, runs in groups.items():
        for run in runs:
            yield strategy, run


def _labelled(frame: pd.DataFrame, strategy: str, run: Run) -> pd.DataFrame:
    frame = frame.copy()
    frame.insert(0, "strategy", strategy)
    frame.insert(1, "run", run.name)
    frame.insert(2, "seed", run.seed)
    return frame


def metrics_table(groups: Mapping[str, Sequence[Run]]) -> pd.DataFrame:
    """Every run's ``metrics.csv`` in one long table (``strategy``, ``run``, ``seed`` first)."""
    return pd.concat([_labelled(run.metrics, s, run) for s, run in _iter_runs(groups)],
                     ignore_index=True)


def final_table(groups: Mapping[str, Sequence[Run]]) -> pd.DataFrame:
    """One row per run: its last metrics row (best fitness, coverage, QD-score ...)."""
    return pd.concat(
        [_labelled(run.metrics.tail(1), s, run) for s, run in _iter_runs(groups)
         if len(run.metrics)],
        ignore_index=True,
    )


def archive_table(
    groups: Mapping[str, Sequence[Run]], space: DescriptorSpace | None = None
) -> pd.DataFrame:
    """Every run's final archive in one long table, with its flat grid ``cell``.

    Columns ``strategy``, ``run``, ``seed``, ``cell``, ``objective`` and the
    descriptors under the space's names. ``cell`` is pyribs' ``index`` column, or
    computed from the descriptors when the file lacks it. Runs without
    ``archive.csv`` are left out.
    """
    frames = []
    for strategy, run in _iter_runs(groups):
        if run.archive is None:
            continue
        grid = descriptor_space(run, space)
        archive = run.archive
        measures = archive[archive_descriptor_columns(archive, grid, run)].to_numpy(
            np.float64)
        cells = (archive["index"].to_numpy(np.int64) if "index" in archive
                 else cell_index(measures, grid))
        frame = pd.DataFrame({"cell": cells, "objective": archive["objective"].to_numpy()})
        for j, name in enumerate(grid.names):
            frame[name] = measures[:, j]
        frames.append(_labelled(frame, strategy, run))
    columns = ["strategy", "run", "seed", "cell", "objective"]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=columns)


def archive_descriptor_columns(archive: pd.DataFrame, space: DescriptorSpace,
                               run: Run | None = None) -> list[str]:
    """The descriptor columns of an ``archive.csv`` table: the space's names.

    Or pyribs' ``measures_0`` ..., which earlier qdmod versions wrote to
    ``archive.csv`` (and which it keeps, read by :func:`load_run`, when no lineage
    gave the names).

    Raises
    ------
    RunFolderError
        Naming the file (of ``run``) if it has neither.
    """
    names = list(space.names)
    if all(name in archive.columns for name in names):
        return names
    numbered = [f"measures_{j}" for j in range(space.dim)]
    if all(name in archive.columns for name in numbered):
        return numbered
    where = "archive.csv" if run is None else str(run.path / "archive.csv")
    raise RunFolderError(f"{where} lacks the descriptor column(s) {', '.join(names)}")


def step_values(evaluations: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """A recorded curve read at ``grid``: the last value at or before each point.

    NaN before the first recorded point and after the last (a run is not extended
    past its end).
    """
    evaluations = np.asarray(evaluations, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    grid = np.asarray(grid, dtype=np.float64)
    if not len(evaluations):
        return np.full(grid.shape, np.nan)
    pos = np.searchsorted(evaluations, grid, side="right") - 1
    inside = (pos >= 0) & (grid <= evaluations[-1])
    return np.where(inside, values[np.clip(pos, 0, None)], np.nan)


def curve_matrix(runs: Sequence[Run], column: str) -> tuple[np.ndarray, np.ndarray]:
    """The metric ``column`` of several runs on a shared evaluation grid.

    Returns
    -------
    grid : numpy.ndarray
        ``(t,)`` the union of the runs' recorded evaluation counts.
    values : numpy.ndarray
        ``(runs, t)``, each run read at ``grid`` with :func:`step_values`.
    """
    grid = np.unique(np.concatenate([run.metrics["evaluations"].to_numpy() for run in runs]))
    values = np.stack([
        step_values(run.metrics["evaluations"].to_numpy(), run.metrics[column].to_numpy(), grid)
        for run in runs
    ])
    return grid, values


def default_evaluations(groups: Mapping[str, Sequence[Run]], count: int = 10) -> list[int]:
    """``count`` evenly spaced evaluation counts that every run reached.

    From the latest first batch of any run to the earliest last batch.
    """
    firsts, lasts = [], []
    for _, run in _iter_runs(groups):
        if len(run.metrics):
            firsts.append(int(run.metrics["evaluations"].iloc[0]))
            lasts.append(int(run.metrics["evaluations"].iloc[-1]))
    if not firsts:
        return []
    lo, hi = max(firsts), min(lasts)
    if hi <= lo:
        return [hi]
    return sorted(set(np.rint(np.linspace(lo, hi, count)).astype(np.int64).tolist()))


#: Columns of :func:`ancestry_table`.
ANCESTRY_COLUMNS = ("strategy", "run", "seed", "evaluations", "population", "fitness",
                    "max_fitness", "age", "num_ancestors", "num_ancestors_multiplicity",
                    "log10_ancestors_multiplicity", "ancestry_cells",
                    "ancestry_coverage", "ancestry_coverage_reachable", "ancestry_qd_score")


def ancestry_table(
    groups: Mapping[str, Sequence[Run]],
    evaluations: Sequence[int] | None = None,
    space: DescriptorSpace | None = None,
) -> pd.DataFrame:
    """Population means of the stepping-stone metrics per run and evaluation count.

    Uses :func:`qdmod.analysis.ancestry_over_time` on every run with a lineage store
    (others are left out). ``max_fitness`` is the run's best fitness then (its
    ``best_fitness`` metric, read with :func:`step_values`); ``fitness`` the
    population's mean fitness. The ancestors are counted both ways (population means of
    ``num_ancestors``, distinct, and of ``num_ancestors_multiplicity`` and
    ``log10_ancestors_multiplicity``, with multiplicity; see
    :mod:`qdmod.analysis.ancestry`).

    Parameters
    ----------
    groups : mapping of str to sequence of Run
    evaluations : sequence of int, optional
        Evaluation counts; default :func:`default_evaluations`.
    space : DescriptorSpace, optional
        Overrides the spaces rebuilt from the runs' configs.
    """
    ks = list(evaluations) if evaluations is not None else default_evaluations(groups)
    frames = []
    for strategy, run in _iter_runs(groups):
        if run.lineage is None or not ks:
            continue
        frame = ancestry_over_time(run.lineage, descriptor_space(run, space), ks)
        frame["max_fitness"] = step_values(run.metrics["evaluations"].to_numpy(),
                                           run.metrics["best_fitness"].to_numpy(),
                                           frame["evaluations"].to_numpy())
        frames.append(_labelled(frame, strategy, run))
    if not frames:
        return pd.DataFrame(columns=list(ANCESTRY_COLUMNS))
    table = pd.concat(frames, ignore_index=True)
    return table[[c for c in ANCESTRY_COLUMNS if c in table]]


@dataclass(frozen=True)
class AncestryGraph:
    """An individual's ancestry as nodes and parent -> child edges.

    Attributes
    ----------
    root : int
        The individual whose ancestry this is.
    nodes : pandas.DataFrame
        One row per individual (the root included): ``id``, ``batch`` (generation),
        ``birth``, ``operator``, ``fitness``, ``cell`` (flat grid index, -1 if none),
        ``depth`` (generations back from the root along the shortest path) and the
        descriptors under the space's names.
    edges : pandas.DataFrame
        ``parent``, ``child``, ``changed`` (bool), ``crossover`` (the child has two
        parents).
    basis : str
        What ``changed`` means: ``"structure"`` (the representation's
        ``structure_changed`` on the stored genomes) or ``"cell"`` (the descriptor cell
        changed from parent to child).
    total : int
        Individuals in the full ancestry (``nodes`` holds fewer if truncated).
    """

    root: int
    nodes: pd.DataFrame
    edges: pd.DataFrame
    basis: str
    total: int


def _ancestry_depths(parents: dict[int, tuple[int, int]], root: int) -> dict[int, int]:
    """Breadth-first depth of every ancestor of ``root`` (root at 0)."""
    depth = {root: 0}
    frontier = [root]
    while frontier:
        following = []
        for child in frontier:
            for parent in parents[child]:
                if parent != NO_PARENT and parent in parents and parent not in depth:
                    depth[parent] = depth[child] + 1
                    following.append(parent)
        frontier = following
    return depth


def _structure_changes(
    edges: pd.DataFrame, genomes: dict[int, Any], rep: Representation | None
) -> np.ndarray | None:
    """``structure_changed`` per edge, or None when genomes or the notion are missing."""
    if rep is None or not len(edges):
        return None
    needed = set(edges["parent"]) | set(edges["child"])
    if any(genomes.get(i) is None for i in needed):
        return None
    decoded = {i: rep.deserialize(genomes[i]) for i in needed}
    changed = [rep.structure_changed(decoded[p], decoded[c])
               for p, c in zip(edges["parent"], edges["child"], strict=True)]
    if not all(isinstance(v, bool | np.bool_) for v in changed):
        return None
    return np.array(changed, dtype=bool)


def ancestry_graph(
    run: Run,
    individual: int | None = None,
    space: DescriptorSpace | None = None,
    rep: Representation | None = None,
    max_nodes: int | None = None,
) -> AncestryGraph:
    """The ancestry of one individual of a run, for the ancestry tree figure.

    Parameters
    ----------
    run : Run
        A run with a lineage store.
    individual : int, optional
        Its id; default the best (highest fitness) member of the final population.
    space : DescriptorSpace, optional
        Overrides the space rebuilt from the config.
    rep : Representation, optional
        Judges body changes between stored genomes; default the run's representation.
        Edges are classified by descriptor cell instead when genomes are not stored or
        ``structure_changed`` returns None.
    max_nodes : int, optional
        Keep only the individuals nearest the root (by depth) up to this many.

    Raises
    ------
    ValueError
        The run has no lineage, or its final population is empty.
    KeyError
        ``individual`` was never recorded.
    """
    if run.lineage is None:
        raise ValueError(f"run {run.path} has no lineage store")
    grid = descriptor_space(run, space)
    store = run.lineage
    if individual is None:
        final = store.final_population()
        if not len(final) or final["fitness"].isna().all():
            raise ValueError(f"run {run.path} has no evaluated final population")
        # pandas-stubs type idxmax() as Hashable, which .loc does not take
        individual = int(final.loc[final["fitness"].idxmax(), "id"])  # type: ignore[index, call-overload]
    frame = store.individuals(genomes=True).set_index("id", drop=False)
    if int(individual) not in frame.index:
        raise UnknownIndividualError(f"individual {individual} is not in {store.path}")
    parents = dict(zip(frame["id"].tolist(),
                       zip(frame["parent_0"].tolist(), frame["parent_1"].tolist(), strict=True),
                       strict=True))
    depth = _ancestry_depths(parents, int(individual))
    kept = sorted(depth, key=lambda i: (depth[i], i))
    if max_nodes is not None:
        kept = kept[: max(1, int(max_nodes))]
    nodes = frame.loc[kept, ["id", "batch", "birth", "operator", "fitness", *grid.names]]
    nodes = nodes.reset_index(drop=True)
    nodes["cell"] = cell_index(nodes[list(grid.names)].to_numpy(np.float64), grid)
    nodes["depth"] = [depth[i] for i in nodes["id"].tolist()]
    edges = _edges(nodes, parents)
    genomes = dict(zip(frame.loc[kept, "id"].tolist(), frame.loc[kept, "genome"].tolist(),
                       strict=True))
    changed = _structure_changes(edges, genomes, rep if rep is not None else representation(run))
    basis = "structure"
    if changed is None:
        cell = dict(zip(nodes["id"].tolist(), nodes["cell"].tolist(), strict=True))
        changed = np.array([cell[p] != cell[c] for p, c in
                            zip(edges["parent"], edges["child"], strict=True)], dtype=bool)
        basis = "cell"
    edges["changed"] = changed
    return AncestryGraph(root=int(individual), nodes=nodes, edges=edges, basis=basis,
                         total=len(depth))


def _edges(nodes: pd.DataFrame, parents: dict[int, tuple[int, int]]) -> pd.DataFrame:
    """Parent -> child edges between the kept nodes."""
    kept = set(nodes["id"].tolist())
    rows = []
    for child in nodes["id"].tolist():
        both = [p for p in parents[child] if p != NO_PARENT]
        for parent in dict.fromkeys(both):
            if parent in kept:
                rows.append({"parent": parent, "child": child, "crossover": len(both) == 2})
    return pd.DataFrame(rows, columns=["parent", "child", "crossover"]).astype(
        {"parent": np.int64, "child": np.int64, "crossover": bool})


__all__ = [
    "ANCESTRY_COLUMNS",
    "AncestryGraph",
    "Run",
    "RunGroups",
    "ancestry_graph",
    "ancestry_table",
    "archive_table",
    "curve_matrix",
    "default_evaluations",
    "descriptor_space",
    "final_table",
    "load_run",
    "load_runs",
    "metrics_table",
    "representation",
    "step_values",
]
