"""A task's per-evaluation info: checked, and kept through every path of the evaluation
layer (the whole batch, the per-genome fallback, chunks from workers, a dead worker)."""

from __future__ import annotations

import os

import numpy as np
import pytest

import qdmod
from qdmod.evaluation import Evaluator, evaluate_safely, validate_evaluations
from qdmod.evaluation.validate import failed_evaluations
from qdmod.task import concat_evaluations

from helpers import InfoSphere, WorkerKillingSphere, info_of


class InfoKillingSphere(WorkerKillingSphere):
    """:class:`WorkerKillingSphere` with the info of :func:`info_of`."""

    def evaluate(self, genomes: np.ndarray) -> qdmod.Evaluations:
        result = super().evaluate(genomes)
        return qdmod.Evaluations(result.fitness, result.descriptors, info=info_of(genomes))


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    nan = np.isnan(a)
    return a.shape == b.shape and np.array_equal(nan, np.isnan(b)) \
        and a[~nan].tobytes() == b[~nan].tobytes()


def genomes_with_a_crash_and_an_unstable_one() -> np.ndarray:
    genomes = np.random.default_rng(3).normal(scale=0.4, size=(10, 4))
    genomes[:, :2] = np.clip(genomes[:, :2], -0.9, 0.9)
    genomes[4, 0] = 1.5  # raises
    genomes[7, 1] = 1.5  # unstable
    genomes[2, 2] = 0.7  # a NaN sample
    return genomes


def test_the_per_genome_fallback_keeps_the_others_info() -> None:
    genomes = genomes_with_a_crash_and_an_unstable_one()
    out = evaluate_safely(InfoSphere(dim=4), genomes)
    assert out.status.tolist() == ["failed" if i == 4 else "unstable" if i == 7 else "ok"
                                   for i in range(10)]
    assert out.info is not None and list(out.info) == ["spread", "samples"]
    expected = info_of(genomes)
    others = np.arange(10) != 4
    for name in ("spread", "samples"):
        assert out.info[name].dtype == np.float64
        assert same_bits(out.info[name][others], expected[name][others])
        assert np.isnan(out.info[name][4]).all()
    assert out.info["samples"].shape == (10, 3)
    assert np.isnan(out.fitness[7]) and not np.isnan(out.info["spread"][7])


def test_chunks_from_workers_are_concatenated_in_order_and_a_dead_one_gets_nan_rows() -> None:
    genomes = np.random.default_rng(5).normal(scale=0.3, size=(12, 4))
    genomes[[3, 8], 0] = 2.0  # these two kill whichever worker evaluates them
    task = InfoKillingSphere(dim=4, main_pid=os.getpid())
    with Evaluator(task, workers=2, chunks_per_worker=2) as evaluator:
        out = evaluator.evaluate(genomes)
    assert out.status.tolist() == ["failed" if i in (3, 8) else "ok" for i in range(12)]
    expected = info_of(genomes)
    ok = out.status == "ok"
    assert out.info is not None
    for name in ("spread", "samples"):
        assert same_bits(out.info[name][ok], expected[name][ok])
        assert np.isnan(out.info[name][~ok]).all()
    assert out.info["samples"].shape == (12, 3)


def test_one_concatenation_fills_in_nan_rows_of_the_right_shape() -> None:
    with_info = validate_evaluations(qdmod.Evaluations(
        np.ones(2), np.zeros((2, 2)), info={"a": [1, 2], "b": np.ones((2, 3))}), 2, 2)
    failed = failed_evaluations(3, 2, "gone")
    assert failed.info is None
    out = concat_evaluations([failed, with_info])
    assert out.info is not None
    assert out.info["b"].shape == (5, 3) and np.isnan(out.info["b"][:3]).all()
    assert out.info["a"].tolist()[3:] == [1.0, 2.0]
    assert concat_evaluations([failed, failed]).info is None
    other = validate_evaluations(qdmod.Evaluations(
        np.ones(1), np.zeros((1, 2)), info={"b": np.ones((1, 4))}), 1, 2)
    with pytest.raises(ValueError, match="info column 'b'"):
        concat_evaluations([with_info, other])


@pytest.mark.parametrize(("info", "message"), [
    ({"spread": np.ones(5), "samples": np.ones((4, 3))},
     r"info column 'samples' of shape \(4, 3\), expected \(5,\) or \(5, k\)"),
    ({"spread": np.ones((5, 2, 2))}, r"info column 'spread' of shape \(5, 2, 2\)"),
    ({"label": np.array(["a"] * 5)}, r"info column 'label' of dtype <U1, expected numbers"),
    ({3: np.ones(5)}, "an info column named 3"),
    ([np.ones(5)], "info of type list"),
])
def test_validate_rejects_a_bad_info_column_naming_it(info, message) -> None:
    bad = qdmod.Evaluations(np.ones(5), np.zeros((5, 2)), info=info)
    with pytest.raises(ValueError, match=message):
        validate_evaluations(bad, 5, 2)


def test_validate_keeps_the_info_of_failed_and_unstable_rows_as_float64() -> None:
    status = np.array(["ok", "failed", "unstable", "ok"], dtype=object)
    fitness = np.array([1.0, 2.0, 3.0, np.inf])
    out = validate_evaluations(qdmod.Evaluations(
        fitness, np.zeros((4, 2)), status=status,
        info={"n": np.arange(4), "x": np.full((4, 2), np.nan), "flag": np.ones(4, bool)}), 4, 2)
    assert out.status.tolist() == ["ok", "failed", "unstable", "failed"]
    assert out.info is not None
    assert out.info["n"].tolist() == [0.0, 1.0, 2.0, 3.0]
    assert all(column.dtype == np.float64 for column in out.info.values())
    assert np.isnan(out.info["x"]).all() and out.info["flag"].tolist() == [1.0] * 4
    assert validate_evaluations(qdmod.Evaluations(
        np.ones(1), np.zeros((1, 2)), info={}), 1, 2).info is None
