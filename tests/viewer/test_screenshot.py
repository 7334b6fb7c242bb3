"""The web viewer in headless Chromium: a real run's recording, screenshotted with
``docs/images/screenshot_viewer.py``, shows the metric series in their own colours.

Skipped where there is no Chromium (Debian: ``apt-get install chromium``) or no
tornado (the ``dask`` extra). Set ``QDMOD_SCREENSHOT`` to a path to keep the picture.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
from pathlib import Path
from types import ModuleType

import pytest

import qdmod
from qdmod.viewer import RerunLogger
from qdmod.viewer.colours import SERIES_STYLE

SCRIPT = Path(__file__).parents[2] / "docs" / "images" / "screenshot_viewer.py"


def script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("screenshot_viewer", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_web_viewer_draws_every_fitness_series_in_its_colour(tmp_path: Path) -> None:
    pytest.importorskip("tornado", reason="the screenshot script talks DevTools over tornado")
    pytest.importorskip("PIL")
    shot = script()
    if shot.chromium() is None:
        pytest.skip("no Chromium on PATH (Debian: apt-get install chromium)")
    path = tmp_path / "run.rrd"
    log = RerunLogger(save=path, min_interval=0.0, budget=None)
    with qdmod.Optimizer("map-elites", qdmod.tasks.Arm(dof=4, resolution=10), seed=2,
                         callbacks=[log], run_dir=tmp_path,
                         strategy_params={"batch_size": 10, "init_size": 10}) as opt:
        opt.run(300)
    log.close()
    out = tmp_path / "viewer.png"
    colours = [SERIES_STYLE[c].rgb for c in ("best_fitness", "batch_best_fitness",
                                             "mean_fitness", "qd_score")]
    drawn = shot.screenshot(path, out, wait=300.0, until=colours)
    if keep := os.environ.get("QDMOD_SCREENSHOT"):
        shutil.copy(out, keep)
    assert drawn, f"the series' colours did not show within 300 s (last picture: {out})"
