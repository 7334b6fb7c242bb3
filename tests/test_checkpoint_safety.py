"""Loading a checkpoint never runs code: checkpoints are data (JSON and arrays read with
``allow_pickle=False``); a pickle is read only when trusted, and a third-party strategy or
task that is not data must opt in to being pickled."""

from __future__ import annotations

import io
import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qdmod
from qdmod.cli import main
from qdmod.run.checkpoint_format import CHECKPOINT_NAME, LEGACY_NAME, PREVIOUS_NAME, read_checkpoint
from qdmod.state_encoding import StateError, decode, encode, read_state_file, write_state_file
from qdmod.strategies import GA, register_strategy
from qdmod.strategies.base import Strategy

TASK = qdmod.tasks.Sphere(dim=3, resolution=5)
PARAMS = {"batch_size": 10, "init_size": 10}


class _Touch:
    """Unpickling this creates ``path``: the payload of a crafted checkpoint."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self) -> tuple[Any, ...]:
        return (os.system, (f"touch {self.path}",))


def _finished_run(run_dir: Path, strategy: str = "ga", **kwargs: Any) -> None:
    opt = qdmod.Optimizer(strategy, TASK, seed=4, run_dir=run_dir, checkpoint_every=1,
                          strategy_params=PARAMS, **kwargs)
    opt.run(40)
    opt.close()


def test_a_crafted_pickle_checkpoint_is_not_loaded_without_trust(tmp_path, capsys) -> None:
    marker = tmp_path / "code-ran"
    run_dir = tmp_path / "run"
    _finished_run(run_dir)
    for name in (CHECKPOINT_NAME, PREVIOUS_NAME):
        (run_dir / name).unlink()
    (run_dir / LEGACY_NAME).write_bytes(pickle.dumps({"format": _Touch(marker)}))
    assert main(["resume", str(run_dir), "--no-progress"]) == 1
    line = capsys.readouterr().err.strip()
    assert "checkpoint.pkl is a pickle" in line and "--trust-checkpoint" in line
    assert "\n" not in line and not marker.exists()

    # The same bytes under the new name are not read either.
    (run_dir / LEGACY_NAME).rename(run_dir / CHECKPOINT_NAME)
    with pytest.raises(qdmod.UntrustedCheckpointError, match=r"checkpoint\.npz is a pickle"):
        qdmod.Optimizer.resume(run_dir)
    assert not marker.exists()


def test_a_crafted_object_array_in_a_checkpoint_is_never_unpickled(tmp_path) -> None:
    marker = tmp_path / "code-ran"
    run_dir = tmp_path / "run"
    _finished_run(run_dir)
    state = read_state_file(run_dir / CHECKPOINT_NAME)
    document, arrays = encode(state)
    evil = np.empty(1, dtype=object)
    evil[0] = _Touch(marker)
    arrays[next(iter(arrays))] = evil  # an object array, saved as a pickle inside the npz
    buffer = io.BytesIO()
    np.savez(buffer, state=np.frombuffer(
        __import__("json").dumps(document).encode(), dtype=np.uint8), **arrays)
    (run_dir / CHECKPOINT_NAME).write_bytes(buffer.getvalue())
    (run_dir / PREVIOUS_NAME).unlink()
    with pytest.raises(qdmod.CheckpointError, match=r"checkpoint\.npz is corrupt"):
        qdmod.Optimizer.resume(run_dir)
    assert not marker.exists()


def test_the_checkpoint_is_a_zip_of_json_and_arrays_only(tmp_path) -> None:
    run_dir = tmp_path / "run"
    _finished_run(run_dir)
    with zipfile.ZipFile(run_dir / CHECKPOINT_NAME) as archive:
        for name in archive.namelist():
            with archive.open(name) as member:
                version = np.lib.format.read_magic(member)
                read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                               else np.lib.format.read_array_header_2_0)
                _, _, dtype = read_header(member)
            assert not dtype.hasobject, name
    state = read_checkpoint(run_dir)
    assert state["strategy"]["name"] == "ga" and state["task"]["config"]["name"] == "sphere"


def test_state_trees_round_trip_exactly_and_refuse_objects() -> None:
    tree = {"int": 2**100, "nan": float("nan"), "inf": -float("inf"), "tuple": (1, (2, "x")),
            "keys": {1: "a", (2, 3): "b"}, "scalar": np.float32(1.5), "bool": np.bool_(True),
            "array": np.arange(6, dtype=np.int16).reshape(2, 3), "text": np.array(["a", "bc"]),
            "objects": np.array(["mutation", None, 3], dtype=object),
            "rng": np.random.default_rng(7).bit_generator.state, "tag": {"__qdmod__": 1},
            "bytes": b"\x00\x80pickle?"}
    buffer = io.BytesIO()
    write_state_file(buffer, tree)
    back = read_state_file(io.BytesIO(buffer.getvalue()))
    assert back["int"] == 2**100 and np.isnan(back["nan"]) and back["inf"] == -np.inf
    assert back["tuple"] == (1, (2, "x")) and back["keys"] == {1: "a", (2, 3): "b"}
    assert type(back["scalar"]) is np.float32 and back["scalar"] == 1.5
    assert type(back["bool"]) is np.bool_
    assert back["array"].dtype == np.int16 and back["array"].tolist() == [[0, 1, 2], [3, 4, 5]]
    assert back["text"].tolist() == ["a", "bc"]
    assert back["objects"].dtype == object and back["objects"].tolist() == ["mutation", None, 3]
    assert back["rng"] == tree["rng"] and back["tag"] == {"__qdmod__": 1}
    assert back["bytes"] == b"\x00\x80pickle?"
    for bad, where in [({"a": [1, object()]}, r"state\.a\[1\] is a builtins\.object"),
                       ({"b": np.array([TASK], dtype=object)}, r"state\.b\[0\] is a Sphere"),
                       ({"c": len}, "state.c is a builtins.builtin_function_or_method")]:
        with pytest.raises(StateError, match=where):
            encode(bad)
    with pytest.raises(StateError, match="unknown tag"):
        decode({"__qdmod__": "eval"}, {})


@register_strategy("test-opaque-ga")
class OpaqueGA(GA):
    """A third-party strategy whose state is not data, opted in to being pickled."""

    pickled_state = True
    state_dict = Strategy.state_dict
    load_state_dict = Strategy.load_state_dict


@register_strategy("test-stateless-ga")
class StatelessGA(GA):
    """A third-party strategy whose state is not data and that did not opt in."""

    state_dict = Strategy.state_dict
    load_state_dict = Strategy.load_state_dict


def test_a_strategy_that_is_not_data_must_opt_in_and_its_checkpoint_be_trusted(
        tmp_path) -> None:
    with pytest.raises(ValueError, match="cannot be checkpointed: the strategy StatelessGA "
                                         "implements no state_dict"):
        qdmod.Optimizer("test-stateless-ga", TASK, run_dir=tmp_path / "no", checkpoint_every=1,
                        strategy_params=PARAMS)
    assert not (tmp_path / "no" / CHECKPOINT_NAME).exists()
    StatelessGA(**PARAMS)  # without checkpoints it runs as any strategy

    run_dir = tmp_path / "opaque"
    _finished_run(run_dir, "test-opaque-ga")
    assert "pickle" in read_checkpoint(run_dir)["strategy"]
    with pytest.raises(qdmod.UntrustedCheckpointError, match="its strategy is stored as a "
                                                              "pickle"):
        qdmod.Optimizer.resume(run_dir)
    resumed = qdmod.Optimizer.resume(run_dir, trust_checkpoint=True)
    result = resumed.run(80)
    resumed.close()
    whole = qdmod.Optimizer("test-opaque-ga", TASK, seed=4, lineage=False,
                            strategy_params=PARAMS).run(80)
    assert result.metrics["qd_score"].tolist() == whole.metrics["qd_score"].tolist()
    assert (result.population["fitness"].tolist()
            == whole.population["fitness"].tolist())


class UnregisteredSphere(qdmod.tasks.Sphere):
    """A task class that is not the one registered under its name."""


def test_an_unregistered_task_must_opt_in(tmp_path) -> None:
    with pytest.raises(ValueError, match="the task UnregisteredSphere is not registered"):
        qdmod.Optimizer("ga", UnregisteredSphere(dim=3), run_dir=tmp_path / "r",
                        checkpoint_every=1, strategy_params=PARAMS)
