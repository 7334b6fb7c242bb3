"""Reference tasks against independent computations."""

from __future__ import annotations

import numpy as np
import pytest

import qdmod


def test_sphere_optimum_scores_100_and_measures_sum_halves() -> None:
    task = qdmod.tasks.Sphere(dim=4)
    optimum = np.full((1, 4), 0.4 * 5.12)
    ev = task.evaluate(optimum)
    assert ev.fitness[0] == pytest.approx(100.0)
    assert ev.descriptors[0] == pytest.approx([2 * 2.048, 2 * 2.048])


def test_sphere_worst_corner_scores_0_and_out_of_box_values_are_folded() -> None:
    task = qdmod.tasks.Sphere(dim=4)
    ev = task.evaluate(np.array([[-5.12, -5.12, -5.12, -5.12], [10.0, -20.0, 1.0, 6.4]]))
    assert ev.fitness[0] == pytest.approx(0.0)
    # 10 -> 5.12/10, -20 -> 5.12/-20, 1 stays, 6.4 -> 5.12/6.4.
    assert ev.descriptors[1] == pytest.approx([0.512 - 0.256, 1.0 + 0.8])
    raw = (10 - 2.048) ** 2 + (-20 - 2.048) ** 2 + (1 - 2.048) ** 2 + (6.4 - 2.048) ** 2
    worst = 4 * (5.12 + 2.048) ** 2
    assert ev.fitness[1] == pytest.approx((raw - worst) / -worst * 100)


def test_sphere_grid_matches_pyribs_example() -> None:
    space = qdmod.tasks.Sphere(dim=100).descriptor_space
    assert space.resolution == (100, 100)
    assert space.lower == (-256.0, -256.0) and space.upper == (256.0, 256.0)


def test_arm_positions_and_objective_by_hand() -> None:
    task = qdmod.tasks.Arm(dof=3)
    angles = np.array([[0.0, 0.0, 0.0], [np.pi / 2, 0.0, -np.pi / 2]])
    ev = task.evaluate(angles)
    assert ev.descriptors[0] == pytest.approx([3.0, 0.0])
    # Links point up, up, then right: (1, 2).
    assert ev.descriptors[1] == pytest.approx([1.0, 2.0], abs=1e-12)
    assert ev.fitness[0] == 0.0
    assert ev.fitness[1] == pytest.approx(-np.var([np.pi / 2, 0, -np.pi / 2]))


def test_arm_representation_stays_within_joint_limits() -> None:
    task = qdmod.tasks.Arm(dof=5, sigma=3.0)
    rng = np.random.default_rng(0)
    genomes = task.representation.mutate(task.representation.random(200, rng), rng)
    assert np.abs(genomes).max() <= np.pi


@pytest.mark.parametrize("bad", [{"dim": 1}, {"dim": 0}])
def test_sphere_rejects_bad_dimension(bad: dict) -> None:
    with pytest.raises(ValueError, match="dim"):
        qdmod.tasks.Sphere(**bad)


def test_wrong_genome_shape_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match=r"shape \(n, 4\)"):
        qdmod.tasks.Sphere(dim=4).evaluate(np.zeros((2, 3)))


def test_gaussian_vector_noise_has_the_configured_sigma() -> None:
    rep = qdmod.representations.GaussianVector(50, sigma=0.5, x0=1.0)
    rng = np.random.default_rng(1)
    init = rep.random(400, rng)
    assert init.mean() == pytest.approx(1.0, abs=0.01)
    assert init.std() == pytest.approx(0.5, rel=0.02)
    parents = np.zeros((400, 50))
    assert (rep.mutate(parents, rng) - parents).std() == pytest.approx(0.5, rel=0.02)
    a, b = np.zeros((400, 50)), np.ones((400, 50))
    child = rep.crossover(a, b, rng)
    assert set(np.unique(child)) == {0.0, 1.0}
    assert child.mean() == pytest.approx(0.5, abs=0.01)
