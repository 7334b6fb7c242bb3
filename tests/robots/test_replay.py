"""Replaying a robot's evaluation to images, from Python and from a recorded run."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

import qdmod
from qdmod.cli import main
from qdmod.lineage.store import LineageStore
from qdmod.robots.encoding import to_json
from qdmod.robots.examples import two_servo_walker
from qdmod.robots.replay import render_frames, save_frames


def test_frames_follow_the_evaluation_and_change_as_the_robot_moves(tmp_path) -> None:
    frames, result = render_frames(two_servo_walker(), sim_seconds=2.0, warmup_seconds=0.5,
                                   fps=4, width=96, height=72)
    plain = qdmod.robots.evaluate(two_servo_walker(), sim_seconds=2.0, warmup_seconds=0.5)
    assert result.fitness == plain.fitness  # rendering does not change the physics
    assert len(frames) == 10 and frames[0].shape == (72, 96, 3)
    assert not np.array_equal(frames[0], frames[-1])
    gif = save_frames(frames, tmp_path / "walk.gif", fps=4)
    with Image.open(gif) as image:
        assert image.n_frames == 10
    folder = save_frames(frames, tmp_path / "frames")
    assert len(list(folder.glob("frame_*.png"))) == 10


def test_replay_command_renders_the_best_robot_of_a_run(tmp_path, capsys) -> None:
    run = tmp_path / "run"
    task = qdmod.robots.Locomotion(sim_seconds=1.0, warmup_seconds=0.25)
    with qdmod.Optimizer("map-elites", task, seed=2, run_dir=run,
                         strategy_params={"init_size": 6, "batch_size": 6}) as opt:
        result = opt.run(12)
        result.save(run)
    assert main(["replay", str(run), "--fps", "4", "--width", "64", "--height", "48"]) == 0
    best = int(result.population.loc[result.population["fitness"].idxmax(), "id"])
    gif = run / f"replay-{best}.gif"
    with Image.open(gif) as image:
        assert image.size == (64, 48) and image.n_frames == 5
    morphology_file = tmp_path / "walker.json"
    morphology_file.write_text(to_json(two_servo_walker()))
    assert main(["replay", str(morphology_file), "--fps", "1", "--out", str(tmp_path / "w")]) == 0
    assert len(list((tmp_path / "w").glob("*.png"))) == 22
    assert "frames" in capsys.readouterr().out
    assert main(["replay", str(tmp_path / "missing.json")]) == 1


def test_replay_of_a_run_without_population_csv_asks_for_an_id(tmp_path, capsys) -> None:
    # it fell on run.population being None with an AttributeError, not a qdmod error
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.csv").write_text("batch,evaluations\n0,6\n")
    (run / "config.json").write_text('{"strategy": "map-elites", "task": {"name": "locomotion"}}')
    LineageStore(run / "lineage.sqlite", ["rect_modules", "servo_modules"]).close()
    assert main(["replay", str(run)]) == 1
    assert "no population.csv" in capsys.readouterr().err


def test_terrain_params_are_only_terrain_parameters() -> None:
    # World's own keywords were filled from them: rebuild_every was taken silently
    for name in ("rebuild_every", "physics"):
        with pytest.raises(ValueError, match="unknown parameter"):
            render_frames(two_servo_walker(), sim_seconds=0.1, terrain_params={name: 1})
