"""RerunLogger: a run, live in the Rerun viewer or saved as an .rrd recording.

See :class:`RerunLogger` for what is logged, where, and how its cost is kept down.
"""

from __future__ import annotations

import json
import time
import uuid
import warnings
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from qdmod.optional import optional_import

with optional_import("rerun", extra="rerun", purpose="the Rerun viewer (qdmod.viewer)"):
    import rerun as rr

from qdmod.callbacks import Callback
from qdmod.checks import check_int
from qdmod.individuals import Individuals
from qdmod.viewer.blueprint import default_blueprint
from qdmod.viewer.colours import SERIES_STYLE, FitnessRange, lookup_table
from qdmod.viewer.heatmap import (
    axis_labels,
    cell_pixel,
    descriptor_pixels,
    fitness_grid,
    heatmap_image,
)
from qdmod.viewer.view import DEFAULT_BIND, spawn_viewer

if TYPE_CHECKING:
    from qdmod.optimizer import Optimizer
    from qdmod.run.result import Result
    from qdmod.task import GenomeView, Task

#: Application id of every qdmod recording.
APPLICATION_ID = "qdmod"
#: Metric columns logged as time series (``metrics/<column>``); batch and evaluations
#: are the timelines themselves.
SERIES = ("best_fitness", "mean_fitness", "coverage", "coverage_reachable", "qd_score",
          "num_elites", "batch_size", "batch_failed", "batch_best_fitness", "elapsed_s")
#: Colour of the heatmap's axis and colour-bar labels.
LABEL_COLOUR = (40, 40, 40)
#: Default port of a spawned viewer (Rerun's own default).
DEFAULT_PORT = 9876


def _genome_view(task: Task, **options: Any) -> GenomeView | None:
    """The task's drawing hook (:meth:`qdmod.Task.genome_view`), None if it has none."""
    hook = getattr(task, "genome_view", None)
    return None if hook is None else hook(**options)


def _finalise(recording: rr.RecordingStream) -> None:
    """Flushes a recording and closes its sinks (writes the .rrd footer)."""
    try:
        recording.flush()
        recording.disconnect()
    except Exception:  # interpreter shutdown: the bindings may be gone already
        pass


class RerunLogger(Callback):
    """Shows a run in the Rerun viewer, live, and/or saves it as an ``.rrd`` recording.

    Hand it to the Optimizer (``callbacks=[qdmod.RerunLogger(save="run.rrd")]``), or
    call :meth:`on_batch` yourself after each ``tell`` when driving ask/tell by hand.
    The constructor only stores its parameters; the recording (application id
    ``"qdmod"``, named after the strategy, task and seed) is created by
    :meth:`on_start` or, failing that, by the first :meth:`on_batch`.

    Timelines: ``evaluations`` and ``batch`` for the run, ``sim_time`` (seconds) for
    replays of a genome (the robot's gait). Entities:

    * ``metrics/<column>``: every metric of the batch (:data:`SERIES`), as scalars,
      each with its name and colour (:data:`qdmod.viewer.colours.SERIES_STYLE`, a static
      ``rr.SeriesLines``);
    * ``archive/fitness``: the archive as a tensor, one fitness per cell, NaN where
      empty, dimensions named after the descriptors (:mod:`qdmod.viewer.heatmap`);
      ``archive/heatmap``: its picture in a fixed colour range (empty cells grey,
      unreachable cells transparent); ``archive/new_elites``: the batch's individuals
      that are in the archive after it, as white dots in descriptor space;
    * ``lineage``: the ancestry of the current best individual as a directed graph
      (``rr.GraphNodes`` / ``rr.GraphEdges``, :mod:`qdmod.viewer.lineage_graph`),
      nodes (node ids: the individuals' ids) coloured by fitness and labelled
      ``@birth``, edges through small nodes marking crossover and body (or cell)
      change; needs the lineage store;
    * the best genome, drawn by the task, for a task with a drawing hook
      (:meth:`qdmod.Task.genome_view` returns a :class:`~qdmod.task.GenomeView`): its
      scene once, then the best genome whenever it changes, under the view's entity,
      shown in the layout. The robot task draws ``robot/...``: the best robot's boxes
      per link on its terrain and its gait, re-simulated (the simulation is
      deterministic) and logged as link transforms over ``sim_time``
      (:mod:`qdmod.robots.rerun_view`). A task without the hook draws nothing;
    * ``best`` (a text summary of the best) and ``events`` (a log line per new best).

    The archive, the lineage and the drawn genome also carry ``sim_time = 0``, so that
    they stay in view while the ``sim_time`` timeline replays the gait.

    Cost and throttling
    -------------------
    The metrics are logged after every batch (tens of microseconds). Everything else
    runs under a wall-time budget: the logger adds up the time it spends, and

    * the archive (tensor, picture, new elites) is logged after a batch only while the
      time spent so far is at most ``budget`` times the run's elapsed time
      (``elapsed_s`` of the metrics);
    * the lineage graph and the drawn best genome are logged only when the best
      individual changed since they were last logged, at most once every
      ``min_interval`` seconds, and only if their cost (the last one measured; before
      the first, one evaluation's mean wall time for a task that draws its genomes,
      which may replay them) still fits in the budget;
    * :meth:`on_end` (or :meth:`log_final`) logs the final archive, lineage and best
      genome whatever the budget, once, so a recording always ends on the final state.

    So logging costs at most about ``budget`` of a run's wall time, plus a one-off
    setup (well under a second with a file sink; a spawned viewer takes its own start)
    and one final replay; ``benchmarks/rerun_overhead.py`` measures it on a robot
    run. Pass ``budget=None`` to log everything after every batch (best updates still
    at most every ``min_interval`` s). An error while logging the lineage or drawing
    the best genome never stops the run: it becomes an ERROR line in ``events`` and a
    warning.

    Parameters
    ----------
    spawn : bool
        Start a local viewer (on ``port``) and stream to it.
    connect : str, optional
        Stream to a running viewer or server, e.g. ``"rerun+http://127.0.0.1:9876/proxy"``.
    save : str or Path, optional
        Write the recording to this ``.rrd`` file (parent directories are created).
        Any combination of ``spawn``, ``connect`` and ``save`` is allowed; with none
        of them (and no ``recording``) the logger spawns a viewer.
    recording : rerun.RecordingStream, optional
        Log into this stream instead, with its own sinks (e.g. a notebook's).
    name : str, optional
        Recording name; default ``"<strategy> on <task> (seed <seed>)"``.
    fitness_range : tuple of float, optional
        Fitness at the two ends of the colour scale, for the whole run. Default: the
        task's ``fitness_range`` attribute if it has one, else the first batch's
        fitness range widened by twice its width below and once above, but not below
        the task's QD-score offset (:meth:`FitnessRange.from_values`). Values outside
        are clipped to the end colours.
    budget : float or None
        Largest fraction of the run's wall time to spend logging batches (default 3 %,
        which leaves room within 5 % for the one-off setup and the final replay).
    min_interval : float
        Seconds between two updates of the lineage and the drawn best genome.
    max_lineage_nodes : int
        Draw at most this many individuals of the lineage, the nearest to the best.
    replay_fps : float
        Recorded frames per simulated second of a replay (given to the task's
        :meth:`~qdmod.Task.genome_view`; the robot task's gait).
    terrain_view : float
        Half side (m) of the square of terrain drawn around the start (given to the
        task's :meth:`~qdmod.Task.genome_view`; the robot task's terrain).
    port : int
        Port of a spawned viewer.
    bind : str
        Address a spawned viewer listens on: 127.0.0.1 (this machine only) by default,
        ``"0.0.0.0"`` for every interface.
    blueprint : bool
        Send the default layout (:func:`qdmod.viewer.blueprint.default_blueprint`).
    """

    def __init__(
        self,
        spawn: bool = False,
        connect: str | None = None,
        save: str | Path | None = None,
        *,
        recording: rr.RecordingStream | None = None,
        name: str | None = None,
        fitness_range: tuple[float, float] | None = None,
        budget: float | None = 0.03,
        min_interval: float = 2.0,
        max_lineage_nodes: int = 300,
        replay_fps: float = 30.0,
        terrain_view: float = 2.5,
        port: int = DEFAULT_PORT,
        bind: str = DEFAULT_BIND,
        blueprint: bool = True,
    ) -> None:
        if budget is not None and not 0 < budget <= 1:
            raise ValueError(f"budget must be in (0, 1] or None, got {budget!r}")
        if fitness_range is not None:
            low, high = map(float, fitness_range)
            FitnessRange(low, high)  # fail now on a bad range
        self.spawn = bool(spawn) or (connect is None and save is None and recording is None)
        self.connect = connect
        self.save = None if save is None else Path(save)
        self.name = name
        self.fitness_range = fitness_range
        self.budget = budget
        self.min_interval = float(min_interval)
        self.max_lineage_nodes = check_int("max_lineage_nodes", max_lineage_nodes, 1)
        self.replay_fps = float(replay_fps)
        self.terrain_view = float(terrain_view)
        self.port = check_int("port", port, 1, 65535)
        if not (isinstance(bind, str) and bind.strip()):
            raise TypeError(f"bind must be an address (a non-empty str), got {bind!r}")
        self.bind = bind
        self.blueprint = bool(blueprint)
        self._given = recording
        self._spent = 0.0
        self._reset()

    def _reset(self) -> None:
        self._rec: rr.RecordingStream | None = None
        self._finalizer: weakref.finalize[[rr.RecordingStream], RerunLogger] | None = None
        self._range: FitnessRange | None = None
        self._view: GenomeView | None = None   # the task's drawing of its genomes
        self._best_seen: int | None = None       # best id of the last batch
        self._best_logged: int | None = None     # best id whose lineage and drawing are logged
        self._heavy_cost: float | None = None
        self._heavy_at = -np.inf
        self._archive_logged = -1                # batch of the last archive logged
        self._last_batch = -1
        self._last_time = (0, 0)                 # (batch, evaluations) being logged
        self._batch: Individuals | None = None   # the last batch seen
        self._workers = 1

    # -- recording -----------------------------------------------------------------

    @property
    def recording(self) -> rr.RecordingStream | None:
        """The recording stream (None before the first batch or after :meth:`close`)."""
        return self._rec

    @property
    def spent(self) -> float:
        """Wall time (s) spent logging batches into the current (or last) recording.

        Setting up the recording (sinks, blueprint, imports, a spawned viewer) is not
        counted; it is what the budget compares with the run's elapsed time.
        """
        return self._spent

    @property
    def colour_range(self) -> FitnessRange | None:
        """The run's fixed colour range (None until chosen)."""
        return self._range

    def _open(self, optimizer: Optimizer) -> rr.RecordingStream:
        """Creates the recording, attaches the sinks, sends blueprint and scene."""
        task = optimizer.task
        config = optimizer.config
        lookup_table()  # the one-off imports, outside the logging budget
        if optimizer.lineage is not None:
            import qdmod.analysis.runs  # noqa: F401
        self._workers = int(config.get("workers", 1))
        self._spent = 0.0
        self._view = _genome_view(task, replay_fps=self.replay_fps,
                                  terrain_view=self.terrain_view)
        if self._given is not None:
            rec = self._given
        else:
            rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
            rec.set_log_time_enabled(False)
            sinks: list[Any] = []
            if self.spawn:
                sinks.append(rr.GrpcSink(spawn_viewer(self.port, self.bind)))
            if self.connect is not None:
                sinks.append(rr.GrpcSink(self.connect))
            if self.save is not None:
                self.save.parent.mkdir(parents=True, exist_ok=True)
                sinks.append(rr.FileSink(str(self.save)))
            rec.set_sinks(*sinks)
            self._finalizer = weakref.finalize(self, _finalise, rec)
        name = self.name or f"{optimizer.strategy.name} on {task.name} (seed {optimizer.seed})"
        rec.send_recording_name(name)
        rec.send_property("run", rr.AnyValues(
            strategy=optimizer.strategy.name, seed=str(optimizer.seed),
            task=json.dumps(config["task"], default=str),
            strategy_params=json.dumps(config["strategy_params"], default=str),
        ))
        if self.blueprint:
            rec.send_blueprint(default_blueprint(
                task.descriptor_space, None if self._view is None else self._view.blueprint()))
        for column in SERIES:
            style = SERIES_STYLE[column]
            rec.log(f"metrics/{column}", rr.SeriesLines(colors=[style.rgb], names=[style.name],
                                                        widths=[style.width]), static=True)
        space = task.descriptor_space
        positions, texts = axis_labels(space)
        rec.log("archive/axes", rr.Points2D(positions, radii=0.01, labels=texts,
                                            colors=[LABEL_COLOUR], show_labels=True),
                static=True)
        if self.fitness_range is not None:
            low, high = map(float, self.fitness_range)
            self._range = FitnessRange(low, high, source="given")
        elif (task_range := getattr(task, "fitness_range", None)) is not None:
            low, high = map(float, task_range)  # an optional attribute of a task
            self._range = FitnessRange(low, high, source="task")
        if self._range is not None:
            self._log_colour_bar(rec, space.resolution[0])
        if self._view is not None:
            self._view.log_scene(rec)
        return rec

    def _ensure(self, optimizer: Optimizer) -> rr.RecordingStream:
        if self._rec is None:
            self._rec = self._open(optimizer)
        return self._rec

    def _log_colour_bar(self, rec: rr.RecordingStream, width: int) -> None:
        """A colour bar under the heatmap, labelled with the range's ends."""
        assert self._range is not None
        bar = np.repeat(lookup_table()[None, :, :], 4, axis=0)
        rec.log("archive/colour_bar", rr.Image(bar), rr.Transform3D(
            translation=(0.0, -4.0, 0.0), scale=(width / 256, 0.5, 1.0)), static=True)
        low, high = self._range.low, self._range.high
        rec.log("archive/colour_bar/labels", rr.Points2D(
            [(-0.5, 2.0), (256.5, 2.0)], radii=0.01, colors=[LABEL_COLOUR],
            labels=[f"{low:.3g}", f"{high:.3g}  (fitness colour range, {self._range.source})"],
            show_labels=True), static=True)

    def close(self) -> None:
        """Flushes and closes the sinks (writes the .rrd footer); safe to call twice.

        The recording is also closed when the logger is garbage-collected or the
        interpreter exits. A logger used again afterwards starts a new recording (and
        overwrites ``save``).
        """
        if self._finalizer is not None:
            self._finalizer()
        elif self._rec is not None:
            try:
                self._rec.flush()
            except RuntimeError as exc:
                warnings.warn(f"RerunLogger: {exc}", RuntimeWarning, stacklevel=2)
        self._reset()

    def __enter__(self) -> RerunLogger:
        """The logger, closed on leaving a ``with`` block."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Closes the logger (:meth:`close`) on leaving a ``with`` block."""
        self.close()

    # -- callback hooks ----------------------------------------------------------------

    def on_start(self, optimizer: Optimizer) -> None:
        """Creates the recording (if not done yet)."""
        self._ensure(optimizer)

    def on_batch(self, optimizer: Optimizer, batch: Individuals, metrics: dict[str, Any]) -> None:
        """Logs the metrics, and within the budget the archive, lineage and best genome."""
        rec = self._ensure(optimizer)
        started = time.perf_counter()
        self._set_time(rec, metrics)
        for column in SERIES:
            if column in metrics:
                rec.log(f"metrics/{column}", rr.Scalars(float(metrics[column])))
        rec.set_time("sim_time", duration=0.0)
        if self._range is None:
            ok = batch.ok
            assert batch.fitness is not None  # a told batch is evaluated
            self._range = FitnessRange.from_values(
                batch.fitness[ok], floor=optimizer.task.descriptor_space.qd_offset)
            if self._range is not None:
                self._log_colour_bar(rec, optimizer.task.descriptor_space.resolution[0])
        elapsed = float(metrics.get("elapsed_s", 0.0))
        archive = optimizer.strategy.archive
        data = archive.data(["index", "objective", "id"])
        within = self.budget is None or self._spent <= self.budget * elapsed
        if within or self._archive_logged < 0:
            self._log_archive(rec, optimizer, batch, data)
            self._archive_logged = int(metrics["batch"])
        best = self._log_best_event(rec, data, int(metrics["batch"]))
        if best is not None and best != self._best_logged and self._heavy_allowed(
                optimizer, elapsed, started):
            self._log_best(rec, optimizer, archive, data)
        rec.disable_timeline("sim_time")
        self._last_batch = int(metrics["batch"])
        self._batch = batch
        self._spent += time.perf_counter() - started

    def on_end(self, optimizer: Optimizer, result: Result) -> None:
        """Logs the final state (:meth:`log_final`) and flushes."""
        self.log_final(optimizer)

    def log_final(self, optimizer: Optimizer) -> None:
        """Logs whatever the budget skipped of the last batch, then flushes.

        The archive of the last batch, and the lineage and drawing of the final best
        if they are not logged yet. Call it (or :meth:`close`) after driving
        ask/tell by hand; :meth:`on_end` calls it after :meth:`Optimizer.run`.
        """
        if self._rec is None or self._last_batch < 0:
            return
        rec = self._rec
        started = time.perf_counter()
        batch, evaluations = self._last_time
        self._set_time(rec, {"batch": batch, "evaluations": evaluations})
        rec.set_time("sim_time", duration=0.0)
        archive = optimizer.strategy.archive
        data = archive.data(["index", "objective", "id"])
        if self._archive_logged != self._last_batch and self._batch is not None:
            self._log_archive(rec, optimizer, self._batch, data)
            self._archive_logged = self._last_batch
        if len(data["index"]):
            best = int(data["id"][int(np.argmax(data["objective"]))])
            if best != self._best_logged:
                self._log_best(rec, optimizer, archive, data)
        rec.disable_timeline("sim_time")
        try:
            rec.flush()
        except RuntimeError as exc:  # e.g. a viewer that cannot be reached
            warnings.warn(f"RerunLogger: {exc}", RuntimeWarning, stacklevel=2)
        self._spent += time.perf_counter() - started

    # -- what is logged ------------------------------------------------------------

    def _set_time(self, rec: rr.RecordingStream, metrics: dict[str, Any]) -> None:
        self._last_time = (int(metrics["batch"]), int(metrics["evaluations"]))
        rec.set_time("batch", sequence=self._last_time[0])
        rec.set_time("evaluations", sequence=self._last_time[1])

    def _log_archive(self, rec: rr.RecordingStream, optimizer: Optimizer, batch: Individuals,
                     data: dict[str, np.ndarray]) -> None:
        """The fitness tensor, its picture and the batch's new elites."""
        space = optimizer.task.descriptor_space
        grid = fitness_grid(data, space)
        value_range = None if self._range is None else (self._range.low, self._range.high)
        rec.log("archive/fitness", rr.Tensor(grid, dim_names=list(space.names),
                                             value_range=value_range))
        rec.log("archive/heatmap", rr.Image(heatmap_image(grid, space, self._range)))
        new = np.zeros(len(batch), dtype=bool)
        assert batch.descriptors is not None  # a told batch is evaluated
        if len(batch) and batch.ids is not None:
            new = np.isin(batch.ids, data["id"])
        positions = descriptor_pixels(batch.descriptors[new], space) if new.any() else \
            np.empty((0, 2))
        rec.log("archive/new_elites", rr.Points2D(positions, radii=rr.Radius.ui_points(3.0),
                                                  colors=[(255, 255, 255)], draw_order=20.0))
        if len(data["index"]):
            corner = cell_pixel(data["index"][int(np.argmax(data["objective"]))], space)
            rec.log("archive/best", rr.Boxes2D(mins=[corner], sizes=[(1.0, 1.0)],
                                               colors=[(255, 64, 64)], draw_order=30.0,
                                               radii=rr.Radius.ui_points(1.5)))

    def _log_best_event(self, rec: rr.RecordingStream, data: dict[str, np.ndarray],
                        batch: int) -> int | None:
        """A log line when the best changed; returns the best id (None when empty)."""
        if not len(data["index"]):
            return None
        k = int(np.argmax(data["objective"]))
        best = int(data["id"][k])
        if best != self._best_seen:
            self._best_seen = best
            rec.log("events", rr.TextLog(
                f"batch {batch}: new best #{best}, fitness {float(data['objective'][k]):.6g}, "
                f"cell {int(data['index'][k])}", level="INFO"))
        return best

    def _heavy_allowed(self, optimizer: Optimizer, elapsed: float, now: float) -> bool:
        """Whether a lineage / best-genome update fits the interval and the budget now."""
        if now - self._heavy_at < self.min_interval:
            return False
        if self.budget is None:
            return True
        cost = self._heavy_cost
        if cost is None:
            per_eval = elapsed / max(1, optimizer.evaluations)
            cost = per_eval * self._workers if self._view is not None else 0.0
        return self._spent + cost <= self.budget * elapsed

    def _log_best(self, rec: rr.RecordingStream, optimizer: Optimizer, archive: Any,
                  data: dict[str, np.ndarray]) -> None:
        """The lineage graph and the task's drawing of the archive's best."""
        started = time.perf_counter()
        k = int(np.argmax(data["objective"]))
        best = int(data["id"][k])
        summary = [f"## Best: #{best}", "",
                   f"* fitness: {float(data['objective'][k]):.6g}",
                   f"* cell: {int(data['index'][k])}"]
        try:
            summary += self._log_lineage(rec, optimizer, best)
            if self._view is not None:
                batch, evaluations = self._last_time
                lines = self._view.log_genome(archive.data("solution")[k], rec,
                                              {"batch": batch, "evaluations": evaluations})
                summary += list(lines or [])
        except Exception as exc:  # a view must never end a run
            message = f"could not log the best #{best}: {type(exc).__name__}: {exc}"
            rec.log("events", rr.TextLog(message, level="ERROR"))
            warnings.warn(f"RerunLogger: {message}", RuntimeWarning, stacklevel=3)
            summary.append(f"* error: {message}")
        rec.log("best", rr.TextDocument("\n".join(summary), media_type="text/markdown"))
        self._best_logged = best
        self._heavy_at = time.perf_counter()
        self._heavy_cost = self._heavy_at - started

    def _log_lineage(self, rec: rr.RecordingStream, optimizer: Optimizer, best: int) -> list[str]:
        store = optimizer.lineage_store
        if store is None:
            return ["* lineage: not recorded"]
        import pandas as pd

        from qdmod.analysis.runs import Run, ancestry_graph
        from qdmod.viewer.lineage_graph import lineage_graph

        run = Run(path=store.path.parent, config={}, strategy=optimizer.strategy.name,
                  metrics=pd.DataFrame(), lineage=store, _task=optimizer.task)
        ancestry = ancestry_graph(run, individual=best, max_nodes=self.max_lineage_nodes)
        graph = lineage_graph(ancestry.nodes, ancestry.edges, self._range,
                              basis=ancestry.basis, total=ancestry.total)
        rec.log("lineage", rr.GraphNodes(graph.node_ids, positions=graph.positions,
                                         colors=graph.colours, labels=graph.labels,
                                         radii=graph.radii, show_labels=graph.show_labels),
                rr.GraphEdges(graph.edges, graph_type="directed"))
        shown = f"{graph.individuals} of {graph.total}" if graph.total > graph.individuals \
            else f"{graph.total}"
        return [f"* lineage: {shown} individuals; red edge dots: "
                f"{'body' if graph.basis == 'structure' else 'cell'} changed, "
                "\u00d7: crossover"]
