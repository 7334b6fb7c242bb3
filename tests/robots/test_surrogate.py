"""The surrogate robot task: the real task's genomes and descriptors, a cheap fitness
that is deterministic, rugged, with plateaus and epistasis, and a working pipeline."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import qdmod
from qdmod.analysis.report import analyse
from qdmod.analysis.runs import load_run
from qdmod.cli import main
from qdmod.paper import paper_task
from qdmod.robots import Locomotion, Module, Morphology, SurrogateLocomotion, WaveController
from qdmod.robots.geometry import realise
from qdmod.robots.surrogate import surrogate_fitness


def walker(phase_1: float = 0.0, phase_2: float = np.pi, frequency_1: float = 1.0,
           amplitude_1: float = 0.8, offset_1: float = 0.0) -> Morphology:
    """Two pitching servos on the root's front and back, each carrying a Rect. Their axes
    are mirrored, so they push the same way half a period apart (the default phases)."""
    def leg(controller: WaveController) -> Module:
        return Module("servo", 1, controller, {"front": Module("rect")})

    return Morphology(Module("rect", children={
        "front": leg(WaveController(amplitude_1, frequency_1, phase_1, offset_1)),
        "back": leg(WaveController(0.8, 1.0, phase_2, 0.0))}))


def fitness(morphology: Morphology) -> float:
    return surrogate_fitness(realise(morphology), 20.0)


@pytest.fixture(scope="module")
def random_genomes() -> list[Morphology]:
    task = SurrogateLocomotion()
    rng = np.random.default_rng(7)
    return [task.representation.random_one(rng) for _ in range(60)]


def test_same_genome_operators_descriptors_and_cells_as_the_robot_task(random_genomes) -> None:
    surrogate, real = paper_task("map-elites", "surrogate"), paper_task("map-elites")
    assert surrogate.descriptor_space == real.descriptor_space
    assert surrogate.representation.config() == real.representation.config()
    genomes = np.array(random_genomes[:8], dtype=object)
    cheap = surrogate.evaluate(genomes)
    simulated = Locomotion(sim_seconds=0.5, warmup_seconds=0.0).evaluate(genomes)
    np.testing.assert_array_equal(cheap.descriptors, simulated.descriptors)
    real.close()


def test_the_fitness_is_deterministic_and_finite(random_genomes) -> None:
    task = SurrogateLocomotion()
    genomes = np.array(random_genomes, dtype=object)
    first, second = task.evaluate(genomes), task.evaluate(genomes)
    np.testing.assert_array_equal(first.fitness, second.fitness)
    assert np.isfinite(first.fitness).all() and (first.fitness >= 0).all()
    assert set(first.status) == {"ok"}
    assert len(set(np.round(first.fitness, 3))) > 20      # not a few constant values


def test_a_robot_without_servos_stands_still() -> None:
    rects = Morphology(Module("rect", children={"front": Module("rect")}))
    assert fitness(rects) == 0.0


def test_servos_interact_through_their_phases_epistasis() -> None:
    # The effect of one servo's phase depends on the other's: half a period apart the
    # mirrored pair adds up, in phase it cancels.
    together, cancelled = fitness(walker(0.0, np.pi)), fitness(walker(0.0, 0.0))
    assert together > 0.0 and cancelled < 0.2 * together
    assert fitness(walker(np.pi, 0.0)) == together
    # ... and only where their frequencies agree.
    assert fitness(walker(0.0, 0.0, frequency_1=1.6)) > 0.5 * together


def test_amplitude_saturates_at_the_joint_limit_a_plateau() -> None:
    assert fitness(walker(amplitude_1=1.0, offset_1=1.0)) == \
        fitness(walker(amplitude_1=1.5, offset_1=1.0))
    assert fitness(walker(amplitude_1=0.3)) < fitness(walker(amplitude_1=0.8))


def test_the_frequency_landscape_is_rugged_with_plateaus() -> None:
    scan = np.array([fitness(walker(frequency_1=w)) for w in np.linspace(0.2, 2.0, 181)])
    levels = scan[np.r_[True, np.diff(scan) != 0]]        # plateaus as one value each
    assert len(levels) < len(scan)                          # there are plateaus
    peaks = np.flatnonzero((levels[1:-1] > levels[:-2]) & (levels[1:-1] > levels[2:]))
    assert len(peaks) >= 2, levels                          # and more than one peak


def test_a_surrogate_run_is_recorded_analysed_and_run_from_the_cli(tmp_path) -> None:
    task = paper_task("map-elites", "surrogate")
    result = qdmod.Optimizer("map-elites", task, seed=5,
                             strategy_params={"batch_size": 50, "init_size": 100}).run(600)
    assert result.metrics["best_fitness"].iloc[-1] > result.metrics["best_fitness"].iloc[0]
    result.save(tmp_path / "run")
    run = load_run(tmp_path / "run")
    assert run.config["task"]["name"] == "surrogate-locomotion"
    assert isinstance(run.task(), SurrogateLocomotion)
    run.close()
    report = analyse([tmp_path / "run"], tmp_path / "report", formats=("png",))
    assert report.read_text().startswith("# qdmod analysis — surrogate robot task")
    out = tmp_path / "cli"
    assert main(["run", "--task", "surrogate", "--evaluations", "300", "--init-size", "100",
                 "--batch-size", "50", "--no-progress", "--out", str(out)]) == 0
    assert '"name": "surrogate-locomotion"' in (out / "config.json").read_text()


def test_the_config_round_trips() -> None:
    task = SurrogateLocomotion(sim_seconds=8.0, p_morph=0.1)
    again = SurrogateLocomotion.from_config(task.config())
    assert again.config() == task.config()
    assert dataclasses.asdict(again.physics) == dataclasses.asdict(task.physics)
