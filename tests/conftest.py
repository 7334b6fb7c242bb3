"""Test-session setup: runs without a run directory keep their lineage in pytest's tmp;
Rerun's analytics are off.

rerun-sdk 0.41's CLI and viewer turn their analytics off when the environment variable
``CI`` is set (to any value) and ``FORCE_RERUN_ANALYTICS`` is not; set here, it reaches
every ``rerun`` process a test starts, so the test run writes no analytics files under
the home directory (``rerun analytics config`` says where they go).
"""

from __future__ import annotations

import os
import tempfile

import pytest

os.environ.setdefault("CI", "1")
os.environ.pop("FORCE_RERUN_ANALYTICS", None)


@pytest.fixture(autouse=True, scope="session")
def _temporary_lineage_files(tmp_path_factory: pytest.TempPathFactory):
    previous = tempfile.tempdir
    tempfile.tempdir = str(tmp_path_factory.mktemp("runs"))
    yield
    tempfile.tempdir = previous
