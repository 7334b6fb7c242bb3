"""Test-session setup: runs without a run directory keep their lineage in pytest's tmp."""

from __future__ import annotations

import tempfile

import pytest


@pytest.fixture(autouse=True, scope="session")
def _temporary_lineage_files(tmp_path_factory: pytest.TempPathFactory):
    previous = tempfile.tempdir
    tempfile.tempdir = str(tmp_path_factory.mktemp("runs"))
    yield
    tempfile.tempdir = previous
