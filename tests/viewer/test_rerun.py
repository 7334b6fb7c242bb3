"""RerunLogger: real runs saved to .rrd, verified by rerun's CLI and read back with rerun.chunk."""

from __future__ import annotations

import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

import qdmod
from qdmod.strategies.registry import available_strategies
from qdmod.task import GenomeView
from qdmod.viewer import SERIES, FitnessRange, RerunLogger, find_recording
from qdmod.viewer.heatmap import fitness_grid

from helpers import ctrl_c_reaches_it

ROW_ID = "rerun.controls.RowId"


def style_only(row: dict[str, Any]) -> bool:
    """Whether a row only styles a series (the static ``SeriesLines`` of a metric)."""
    return all(key == ROW_ID or key.startswith("SeriesLines:") or value is None
               for key, value in row.items())


def read_rows(path: Path) -> dict[str, list[dict[str, Any]]]:
    """Every row of the recording, by entity path, in logging order (row ids are TUIDs).

    Without the series' style rows (tests/viewer/test_viewer_style.py reads those).
    """
    rows: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        rows[chunk.entity_path].extend(row for row in chunk.to_record_batch().to_pylist()
                                       if not style_only(row))
    for entity_rows in rows.values():
        entity_rows.sort(key=lambda row: row[ROW_ID])
    return rows


def tensor(row: dict[str, Any]) -> tuple[np.ndarray, list[str]]:
    """The ndarray and dimension names of a logged ``Tensor:data``."""
    data = row["Tensor:data"][0]
    return np.array(data["buffer"], dtype=np.float64).reshape(data["shape"]), data["names"]


def blueprint_views(path: Path) -> set[tuple[str, str, str]]:
    """(class, name, origin) of every view of the recording's blueprint."""
    reader = RrdReader(path)
    (blueprint,) = reader.blueprints()
    views = set()
    for chunk in reader.stream(store=blueprint):
        for row in chunk.to_record_batch().to_pylist():
            if row.get("ViewBlueprint:class_identifier"):
                views.add((row["ViewBlueprint:class_identifier"][0],
                           row["ViewBlueprint:display_name"][0],
                           row["ViewBlueprint:space_origin"][0]))
    return views


def best_of(archive: Any) -> tuple[int, Any]:
    """Id and genome of the archive's best elite (first of the maxima)."""
    data = archive.data(["objective", "id", "solution"])
    k = int(np.argmax(data["objective"]))
    return int(data["id"][k]), data["solution"][k]


def verify(path: Path) -> subprocess.CompletedProcess[str]:
    """``rerun rrd verify PATH`` with the rerun CLI of this environment."""
    rerun = Path(sys.executable).with_name("rerun")
    command = [str(rerun)] if rerun.exists() else [sys.executable, "-m", "rerun"]
    return subprocess.run([*command, "rrd", "verify", str(path)], capture_output=True,
                          text=True, timeout=60)


def run(task: qdmod.Task, directory: Path, evaluations: int, strategy: str = "map-elites",
        size: int = 8, **logger: Any) -> tuple[qdmod.Optimizer, qdmod.Result, Path]:
    """A real run saved to ``directory/run.rrd`` (no budget: every batch logged)."""
    path = directory / "run.rrd"
    log = RerunLogger(save=path, **{"min_interval": 0.0, "budget": None, **logger})
    opt = qdmod.Optimizer(strategy, task, seed=3, callbacks=[log], run_dir=directory,
                          strategy_params={"batch_size": size, "init_size": size})
    result = opt.run(evaluations)
    log.close()
    return opt, result, path


@pytest.fixture(scope="module")
def arm(tmp_path_factory: pytest.TempPathFactory) -> tuple[qdmod.Optimizer, qdmod.Result, Path]:
    opt, result, path = run(qdmod.tasks.Arm(dof=4, resolution=12),
                            tmp_path_factory.mktemp("arm"), 96)
    yield opt, result, path
    opt.close()


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory) -> tuple[qdmod.Optimizer, qdmod.Result, Path]:
    from qdmod.robots import Locomotion

    task = Locomotion("flat", sim_seconds=1.0, warmup_seconds=0.25)
    opt, result, path = run(task, tmp_path_factory.mktemp("robot"), 24)
    yield opt, result, path
    opt.close()
    task.close()


def test_constructor_only_stores_parameters(tmp_path: Path) -> None:
    log = RerunLogger(save=tmp_path / "x.rrd", connect="rerun+http://127.0.0.1:1/proxy")
    assert log.recording is None and not (tmp_path / "x.rrd").exists()
    assert not log.spawn
    assert RerunLogger().spawn  # no sink given: spawn a viewer
    with pytest.raises(ValueError):
        RerunLogger(save=tmp_path / "x.rrd", fitness_range=(1.0, 0.0))
    # a third value was taken as the range's source, and failed only in on_start
    with pytest.raises(ValueError):
        RerunLogger(save=tmp_path / "x.rrd", fitness_range=(0.0, 1.0, 2.0))
    with pytest.raises(ValueError):
        RerunLogger(save=tmp_path / "x.rrd", budget=0.0)


@pytest.mark.parametrize("fixture", ["arm", "robot"])
def test_rerun_verifies_the_recording(fixture: str, request: pytest.FixtureRequest) -> None:
    _, _, path = request.getfixturevalue(fixture)
    checked = verify(path)
    assert checked.returncode == 0, checked.stderr
    reader = RrdReader(path)
    (recording,) = reader.recordings()
    assert recording.application_id == "qdmod"
    assert reader.blueprints(), "the default blueprint is sent with the recording"
    name = read_rows(path)["/__properties"]
    assert any("map-elites on" in str(row.get("RecordingInfo:name")) for row in name)


def test_heatmap_is_the_final_archive(arm: tuple) -> None:
    opt, result, path = arm
    rows = read_rows(path)["/archive/fitness"]
    assert len(rows) == len(result.metrics)  # no budget: every batch
    grid, names = tensor(rows[-1])
    space = opt.task.descriptor_space
    expected = fitness_grid(result.archive, space)
    assert names == list(space.names)
    assert grid.shape == space.resolution
    np.testing.assert_array_equal(np.isnan(grid), np.isnan(expected))
    np.testing.assert_array_equal(grid, expected)  # NaN where empty, cell by cell
    assert np.isnan(grid).any() and np.isfinite(grid).sum() == result.metrics.num_elites.iloc[-1]
    ranges = {tuple(row["Tensor:value_range"][0]) for row in rows}
    assert len(ranges) == 1, "one colour range for the whole run"
    picture = read_rows(path)["/archive/heatmap"][-1]
    assert picture["Image:format"][0]["width"] == space.resolution[0]


def test_metric_series_are_result_metrics(arm: tuple) -> None:
    _, result, path = arm
    rows = read_rows(path)
    for column in SERIES:
        series = sorted(rows[f"/metrics/{column}"], key=lambda row: row["evaluations"])
        np.testing.assert_array_equal([row["evaluations"] for row in series],
                                      result.metrics["evaluations"])
        np.testing.assert_array_equal([row["batch"] for row in series], result.metrics["batch"])
        np.testing.assert_array_equal([row["Scalars:scalars"][0] for row in series],
                                      result.metrics[column].to_numpy(np.float64))


def graph_of(rows: list[dict[str, Any]]) -> tuple[set[int], set[tuple[int, int]], dict]:
    """Individuals and parent -> child edges of the last logged lineage graph."""
    last = rows[-1]
    ids = last["GraphNodes:node_ids"]
    individuals = {int(i) for i in ids if ">" not in i}
    hops = [(e["first"], e["second"]) for e in last["GraphEdges:edges"]]
    edges = set()
    for first, second in hops:
        if ">" in second:
            parent, child = second.split(">")
            assert first == parent and (second, child) in hops
            edges.add((int(parent), int(child)))
    labels = dict(zip(ids, last["GraphNodes:labels"], strict=True))
    return individuals, edges, labels


def test_lineage_graph_is_the_stored_ancestry_of_the_best(arm: tuple) -> None:
    opt, result, path = arm
    best, _ = best_of(result.archive)
    ancestry = opt.lineage_store.ancestry(best)
    individuals, edges, labels = graph_of(read_rows(path)["/lineage"])
    assert individuals == set(ancestry["id"].tolist())
    expected = {(int(p), int(c)) for c, p0, p1 in
                zip(ancestry["id"], ancestry["parent_0"], ancestry["parent_1"], strict=True)
                for p in {p0, p1} if p != -1}
    assert edges == expected
    births = dict(zip(ancestry["id"].tolist(), ancestry["birth"].tolist(), strict=True))
    assert all(labels[str(i)] == f"@{births[i]}" for i in individuals)
    two_parents = dict(zip(ancestry["id"].tolist(),
                           ((ancestry["parent_0"] != -1) & (ancestry["parent_1"] != -1)).tolist(),
                           strict=True))
    for parent, child in edges:
        assert labels[f"{parent}>{child}"].startswith("\u00d7") == two_parents[child]


def test_robot_boxes_one_per_realised_module(robot: tuple) -> None:
    from qdmod.robots.geometry import realise

    _, result, path = robot
    _, genome = best_of(result.archive)
    realisation = realise(genome)
    rows = read_rows(path)
    boxes = {entity: entity_rows[-1] for entity, entity_rows in rows.items()
             if entity.startswith("/robot/links/") and entity.endswith("/boxes")}
    last = max(row["evaluations"] for row in boxes.values())
    current = [row for row in boxes.values() if row["evaluations"] == last]
    assert len(current) == len(realisation.links)
    labels = [label.split() for row in current for label in row["Boxes3D:labels"]]
    modules = {int(index) for index, _ in labels}
    assert modules == set(range(len(realisation.modules)))  # a servo: one module, two boxes
    parts = [part for _, part in labels]
    rects, servos = realisation.counts
    assert parts.count("rect") == rects
    assert parts.count("servo_base") == parts.count("servo_moving") == servos
    centres = sum(len(row["Boxes3D:centers"]) for row in current)
    assert centres == rects + 2 * servos
    assert rows["/robot/terrain"] and rows["/robot/terrain"][0]["Boxes3D:centers"]
    assert ("3D", "best robot", "robot") in blueprint_views(path)


def test_robot_gait_on_sim_time(robot: tuple) -> None:
    opt, result, path = robot
    _, genome = best_of(result.archive)
    replay = opt.task.simulate(genome, record_every=8)  # deterministic: the logged replay
    rows = read_rows(path)
    for link in range(replay.trajectory.link_poses.shape[1]):
        frames = [row for row in rows[f"/robot/links/{link}"]
                  if row.get("Transform3D:translation")]
        frames = frames[-len(replay.trajectory.times):]
        times = np.array([row["sim_time"].total_seconds() for row in frames])
        np.testing.assert_allclose(times, replay.trajectory.times, atol=1e-6)
        positions = np.array([row["Transform3D:translation"][0] for row in frames])
        np.testing.assert_allclose(positions, replay.trajectory.link_poses[:, link, :3],
                                   atol=1e-6)
    assert times[0] == 0.0 and times[-1] == pytest.approx(1.25)


def arm_joints(angles: np.ndarray) -> np.ndarray:
    """The joint positions (z = 0) of a planar arm of unit links, base first."""
    turns = np.cumsum(angles)
    steps = np.stack([np.cos(turns), np.sin(turns), np.zeros(len(turns))], axis=1)
    return np.vstack([np.zeros((1, 3)), np.cumsum(steps, axis=0)])


class ArmView(GenomeView):
    """Draws an arm's joints; remembers every call."""

    entity_path = "arm"
    title = "best arm"

    def __init__(self) -> None:
        self.scenes = 0
        self.calls: list[tuple[np.ndarray, dict[str, int]]] = []

    def log_scene(self, recording: rr.RecordingStream) -> None:
        self.scenes += 1
        recording.log("arm/base", rr.Points3D([(0.0, 0.0, 0.0)]), static=True)

    def log_genome(self, genome: Any, recording: rr.RecordingStream,
                   timelines: dict[str, int]) -> list[str]:
        self.calls.append((np.array(genome), dict(timelines)))
        recording.log("arm/joints", rr.LineStrips3D([arm_joints(np.asarray(genome))]))
        return [f"* joints: {len(genome)}"]


class DrawnArm(qdmod.tasks.Arm):
    """The arm task with the drawing hook."""

    def __init__(self, dof: int, resolution: int, broken: bool = False) -> None:
        super().__init__(dof=dof, resolution=resolution)
        self.broken = broken
        self.options: list[dict[str, Any]] = []
        self.view = ArmView()
        if broken:
            self.view.log_genome = lambda *args: 1 / 0  # type: ignore[method-assign]

    def genome_view(self, **options: Any) -> GenomeView:
        self.options.append(options)
        return self.view


def test_the_viewer_calls_the_tasks_drawing_hook_for_the_best(tmp_path: Path) -> None:
    task = DrawnArm(dof=4, resolution=12)
    opt, result, path = run(task, tmp_path, 96, replay_fps=12.0)
    opt.close()
    assert task.options == [{"replay_fps": 12.0, "terrain_view": 2.5}]  # once per recording
    assert task.view.scenes == 1 and task.view.calls
    best_id, best = best_of(result.archive)
    genome, _ = task.view.calls[-1]
    np.testing.assert_array_equal(genome, best)  # the final best, drawn
    rows = read_rows(path)
    assert len(rows["/arm/base"]) == 1
    joints = rows["/arm/joints"]
    assert len(joints) == len(task.view.calls)
    for row, (_, timelines) in zip(joints, task.view.calls, strict=True):
        assert timelines == {"batch": row["batch"], "evaluations": row["evaluations"]}
        assert row["evaluations"] in result.metrics["evaluations"].tolist()
    np.testing.assert_allclose(np.array(joints[-1]["LineStrips3D:strips"][0]),
                               arm_joints(best), atol=1e-6)
    summary = rows["/best"][-1]["TextDocument:text"][0]
    assert f"## Best: #{best_id}" in summary and "* joints: 4" in summary
    assert "/robot/terrain" not in rows and not any(e.startswith("/robot") for e in rows)
    assert ("3D", "best arm", "arm") in blueprint_views(path)  # the view's own view
    assert verify(path).returncode == 0


def test_a_failing_hook_never_ends_the_run_and_a_task_without_one_draws_nothing(
        tmp_path: Path) -> None:
    task = DrawnArm(dof=3, resolution=8, broken=True)
    with pytest.warns(RuntimeWarning, match="could not log the best .*ZeroDivisionError"):
        opt, result, path = run(task, tmp_path / "broken", 48)
    opt.close()
    rows = read_rows(path)
    assert len(rows["/metrics/best_fitness"]) == len(result.metrics)
    assert any("ERROR" in str(row) for row in rows["/events"])
    assert rows["/arm/base"] and "/arm/joints" not in rows
    plain = qdmod.tasks.Arm(dof=3, resolution=8)
    assert plain.genome_view(replay_fps=30.0) is None  # the default hook: no drawing
    opt, result, path = run(plain, tmp_path / "plain", 48)
    opt.close()
    rows = read_rows(path)
    assert rows["/best"] and rows["/lineage"] and not any(
        e.startswith(("/arm", "/robot", "/genome")) for e in rows)
    assert not any(kind == "3D" for kind, _, _ in blueprint_views(path))


def test_every_strategy(tmp_path: Path) -> None:
    task = qdmod.tasks.Sphere(dim=4, resolution=10)
    for strategy in available_strategies():
        opt, result, path = run(task, tmp_path / strategy, 36, strategy=strategy, size=12)
        rows = read_rows(path)
        grid, _ = tensor(rows["/archive/fitness"][-1])
        np.testing.assert_array_equal(grid, fitness_grid(result.archive,
                                                         task.descriptor_space))
        assert len(rows["/metrics/best_fitness"]) == len(result.metrics)
        assert "/lineage" in rows and "/robot/terrain" not in rows
        opt.close()


def test_ask_tell_by_hand_without_lineage_and_within_a_budget(tmp_path: Path) -> None:
    """A tiny budget skips archives but never metrics; log_final logs the final state."""
    path = tmp_path / "hand.rrd"
    log = RerunLogger(save=path, budget=1e-9, min_interval=0.0, fitness_range=(-10.0, 0.0))
    task = qdmod.tasks.Arm(dof=3, resolution=8)
    opt = qdmod.Optimizer("ga", task, seed=1, lineage=False, callbacks=[log],
                          strategy_params={"batch_size": 6, "init_size": 6, "elitism": 2})
    for _ in range(5):
        batch = opt.ask()
        evaluation = task.evaluate(batch.genomes)
        opt.tell(evaluation.fitness, evaluation.descriptors)
    assert log.recording is not None  # created lazily by the first batch
    assert log.colour_range == FitnessRange(-10.0, 0.0, "given")
    log.log_final(opt)
    log.close()
    assert log.spent > 0
    assert verify(path).returncode == 0
    rows = read_rows(path)
    assert len(rows["/metrics/best_fitness"]) == 5
    assert 2 <= len(rows["/archive/fitness"]) < 5  # the first batch, then the final one
    grid, _ = tensor(rows["/archive/fitness"][-1])
    np.testing.assert_array_equal(grid, fitness_grid(opt.strategy.archive,
                                                     task.descriptor_space))
    assert "/lineage" not in rows and rows["/best"]
    assert find_recording(path) == path
    opt.close()


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # what `rerun --save` wrote
def test_connect_and_save_at_once(tmp_path: Path) -> None:
    """Streams to a running Rerun server (``rerun --save``) and saves a file, together."""
    import os
    import signal
    import socket
    import time

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    received = tmp_path / "received.rrd"
    rerun = Path(sys.executable).with_name("rerun")
    command = [str(rerun)] if rerun.exists() else [sys.executable, "-m", "rerun"]
    # A session of its own, so that SIGINT reaches the whole group as a Ctrl-C would:
    # `.venv/bin/rerun` is a Python wrapper around the real binary, which must get it too.
    server = subprocess.Popen([*command, "--save", str(received), "--port", str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                              start_new_session=True, preexec_fn=ctrl_c_reaches_it)
    try:
        for _ in range(600):  # until the server listens (up to a minute on a busy machine)
            with socket.socket() as probe:
                if probe.connect_ex(("127.0.0.1", port)) == 0:
                    break
            server.poll()
            assert server.returncode is None, server.stderr.read()
            time.sleep(0.1)
        saved = tmp_path / "saved.rrd"
        log = RerunLogger(connect=f"rerun+http://127.0.0.1:{port}/proxy", save=saved,
                          min_interval=0.0, budget=None)
        opt = qdmod.Optimizer("map-elites", qdmod.tasks.Arm(dof=3, resolution=8), seed=2,
                              callbacks=[log], strategy_params={"batch_size": 8, "init_size": 8})
        result = opt.run(40)
        log.close()
        opt.close()
    finally:
        os.killpg(server.pid, signal.SIGINT)
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            # A server that ignores the SIGINT still wrote received.rrd as data arrived
            # (only the footer is written at exit), so what it received is checked below.
            os.killpg(server.pid, signal.SIGKILL)
            server.wait(timeout=30)
    for path in (saved, received):
        rows = read_rows(path)
        assert len(rows["/metrics/best_fitness"]) == len(result.metrics)
        assert rows["/lineage"] and rows["/archive/fitness"]
