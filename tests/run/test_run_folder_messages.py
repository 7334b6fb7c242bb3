"""What resume and the checkpoint reader say about a run folder that lost its files."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

import qdmod
from qdmod.run.checkpoint_format import CHECKPOINT_NAME, PREVIOUS_NAME, read_checkpoint


def _finished(run_dir: Path, checkpoint_every: int | None) -> None:
    opt = qdmod.Optimizer("ga", qdmod.tasks.Sphere(dim=2, resolution=4), seed=1,
                          run_dir=run_dir, checkpoint_every=checkpoint_every, lineage=False,
                          strategy_params={"init_size": 4, "batch_size": 4, "elitism": 1})
    opt.run(8).save(run_dir)
    opt.close()


def test_deleted_checkpoints_are_named_as_deleted_not_as_never_written(
        tmp_path: Path) -> None:
    _finished(tmp_path / "every", checkpoint_every=1)
    for name in (CHECKPOINT_NAME, PREVIOUS_NAME):
        (tmp_path / "every" / name).unlink(missing_ok=True)
    with pytest.raises(qdmod.CheckpointError, match="wrote one every 1 batches") as info:
        qdmod.Optimizer.resume(tmp_path / "every")
    assert "no checkpoint_every" not in str(info.value)
    _finished(tmp_path / "none", checkpoint_every=None)
    with pytest.raises(qdmod.CheckpointError, match=r"without checkpoints \(no "
                                                    r"checkpoint_every\)"):
        qdmod.Optimizer.resume(tmp_path / "none")


@pytest.mark.parametrize("content", ["text", "object-array"])
def test_a_garbage_checkpoint_passes_on_no_advice_to_unpickle_it(
        tmp_path: Path, content: str) -> None:
    run_dir = tmp_path / "run"
    _finished(run_dir, checkpoint_every=1)
    data = b"garbage"
    if content == "object-array":
        buffer = io.BytesIO()
        np.savez(buffer, state=np.array([object()], dtype=object))
        data = buffer.getvalue()
    (run_dir / CHECKPOINT_NAME).write_bytes(data)
    (run_dir / PREVIOUS_NAME).unlink(missing_ok=True)
    with pytest.raises(qdmod.CheckpointError, match="is corrupt or unreadable") as info:
        read_checkpoint(run_dir)
    message = str(info.value)
    assert "allow_pickle" not in message and "unsafely" not in message
    assert "pickled Python objects, which a qdmod state file never does" in message
