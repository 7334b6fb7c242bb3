"""The original-framework benchmark's qdmod side (``benchmarks/original_framework.py``).

Only what runs without gym-rem: the robots drawn per band, their JSON, the qdmod
orientations the worker re-implements, its axis correspondences and the table.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from benchmarks import original_framework_worker as worker
from benchmarks.original_framework import (
    band_robots,
    draw_robots,
    engine_order,
    facts_table,
    genome_of,
    parse_band,
    read_robots,
    realised_part,
    summary_table,
    write_robots,
)
from qdmod.robots.controller import WaveController
from qdmod.robots.encoding import to_json
from qdmod.robots.geometry import realise
from qdmod.robots.morphology import Module, Morphology
from qdmod.robots.operators import MorphologyRepresentation


@pytest.mark.parametrize("band", ["2/1", "5/2"])
def test_band_robots_are_seeded_and_realise_the_band(band: str) -> None:
    modules, servos = parse_band(band)
    first = band_robots(band, 3, seed=7)
    assert first == band_robots(band, 3, seed=7)
    assert first != band_robots(band, 3, seed=8)
    assert [r["robot"] for r in first] == [f"{band}-{i}" for i in range(3)]
    for record in first:
        realisation = realise(genome_of(record))
        assert realisation.counts == (modules - servos, servos)
        assert not realisation.unrealised
        assert record["genome_modules"] >= modules
    draws = [r["draw"] for r in first]
    assert draws == sorted(set(draws))


def test_a_bands_robots_do_not_depend_on_the_other_bands_or_the_count() -> None:
    alone = band_robots("5/2", 2, seed=3)
    assert draw_robots(["2/1", "5/2"], 2, seed=3)[2:] == alone
    assert band_robots("5/2", 3, seed=3)[:2] == alone


def test_the_drawn_robots_are_random_one_trees_cut_to_what_realises() -> None:
    rng = np.random.default_rng(0)
    representation = MorphologyRepresentation()
    genome = next(g for g in (representation.random_one(rng) for _ in range(500))
                  if realise(g).unrealised)
    part = realised_part(genome)
    assert part.size() == len(realise(genome).modules) < genome.size()
    assert realise(part).counts == realise(genome).counts
    assert not realise(part).unrealised
    frames = [m.frame.rotation for m in realise(part).modules]
    assert all(np.array_equal(a, m.frame.rotation)
               for a, m in zip(frames, realise(genome).modules, strict=True))


def test_the_robots_file_round_trips(tmp_path) -> None:
    records = draw_robots(["2/1", "5/2"], 2, seed=1)
    path = tmp_path / "robots.jsonl"
    write_robots(records, path)
    assert read_robots(path) == records
    for line, record in zip(path.read_text().splitlines(), records, strict=True):
        assert json.loads(line)["genome"] == json.loads(to_json(genome_of(record)))
    assert genome_of(read_robots(path)[3]) == genome_of(records[3])


def test_the_workers_qdmod_orientations_are_qdmods() -> None:
    rng = np.random.default_rng(2)
    representation = MorphologyRepresentation()
    for _ in range(40):
        genome = realised_part(representation.random_one(rng))
        document = json.loads(to_json(genome))
        rotations = worker.qdmod_rotations(document["root"])
        paths: list[str] = []
        for placed in realise(genome).modules:
            paths.append("root" if placed.parent is None
                         else f"{paths[placed.parent]}.{placed.face}")
            assert np.array_equal(rotations[paths[-1]], placed.frame.rotation)
        assert len(rotations) == len(paths)


def servo_with(face: str) -> Morphology:
    servo = Module("servo", 0, WaveController(0.5, 1.0, 0.0, 0.0))
    servo.children[face] = Module("rect")
    root = Module("rect")
    root.children["front"] = servo
    return Morphology(root)


def test_the_axis_correspondences() -> None:
    e = np.eye(3)
    turn = worker.rotation_about_x(1) @ worker.rotation_about_x(2)  # any rotation
    # a Rect's gym-rem z is qdmod's X (away from the parent), x its Y, y its Z
    rect = worker.gym_rotation("rect", False, turn, False, "shape")
    assert np.array_equal(rect @ e[2], turn @ e[0])
    assert np.array_equal(rect @ e[0], turn @ e[1])
    assert np.array_equal(worker.gym_rotation("rect", True, turn, False, "shape"), turn)
    # a servo keeps its axes (the joint turns about z in both) unless it must give up
    # its joint axis for a side child: then gym-rem's +z (z+ face) is qdmod's +Y (left)
    assert np.array_equal(worker.gym_rotation("servo", False, turn, False, "shape"), turn)
    assert np.array_equal(worker.gym_rotation("servo", False, turn, True, "axis"), turn)
    shape = worker.gym_rotation("servo", False, turn, True, "shape")
    assert np.array_equal(shape @ e[2], turn @ e[1])
    assert np.array_equal(shape @ e[0], turn @ e[0])


@pytest.mark.parametrize(("face", "along"), [("left", 2), ("right", -2)])
def test_keeping_the_axis_turns_a_side_branch_onto_the_joint_axis(face: str, along: int
                                                                  ) -> None:
    document = json.loads(to_json(servo_with(face)))
    kept = worker.qdmod_rotations(document["root"])
    turned = worker.qdmod_rotations(document["root"], "axis")
    child = f"root.front.{face}"
    servo_z = kept["root.front"][:, 2]
    assert np.array_equal(turned[child][:, 0], np.sign(along) * servo_z)
    assert not np.array_equal(kept[child][:, 0], turned[child][:, 0])
    assert np.array_equal(kept["root.front"], turned["root.front"])


def test_the_engines_take_turns() -> None:
    names = ("a", "b", "c")
    assert engine_order(names, 0, 0) == ["a", "b", "c"]
    assert engine_order(names, 1, 0) == ["b", "c", "a"]
    assert engine_order(names, 2, 1) == ["a", "b", "c"]
    firsts = {engine_order(names, i, 0)[0] for i in range(3)}
    assert firsts == set(names)


def test_bad_bands_are_rejected() -> None:
    for band in ("10", "5/5", "21/3", "a/b"):
        with pytest.raises(ValueError, match="band"):
            parse_band(band)


def test_the_tables_take_each_robots_fastest_round() -> None:
    rows = []
    for robot, scale in (("2/1-0", 1.0), ("2/1-1", 3.0)):
        for r, slow in enumerate((1.0, 2.0)):
            for engine, us, modules in (("original", 300.0, 2), ("qdmod-pybullet", 100.0, 2),
                                        ("qdmod-mujoco", 20.0, 2)):
                if robot == "2/1-1" and engine == "original":
                    modules = 1
                rows.append({"round": r, "robot": robot, "band": "2/1", "engine": engine,
                             "us_per_step": us * scale * slow, "cpu_us_per_step": us,
                             "wall_time": slow, "modules": modules, "servos": 1,
                             "fitness": 0.1 * r})
    table = summary_table(pd.DataFrame(rows)).iloc[0]
    assert table["robots"] == 2
    assert table["original"] == 600.0  # median of 300 and 900
    assert table["qdmod-mujoco"] == 40.0
    assert table["original / qdmod-pybullet"] == 3.0
    assert table["qdmod-pybullet / qdmod-mujoco"] == 5.0
    cpu = summary_table(pd.DataFrame(rows), "cpu_us_per_step").iloc[0]
    assert cpu["original"] == 300.0 and cpu["original / qdmod-mujoco"] == 15.0
    facts = facts_table(pd.DataFrame(rows)).iloc[0]
    assert facts["original drops"] == "1 robots, 1 modules"
    assert facts["original s/eval"] == 1.0 and facts["spread"] == 2.0
    assert facts["qdmod-mujoco fitness"] == pytest.approx(0.05)
