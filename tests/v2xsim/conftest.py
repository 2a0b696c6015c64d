"""Tiny synthetic datasets for the v2xsim tests (made once a session, copied when mutated)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from v2xsim_fixtures import make_dataset


@pytest.fixture(scope="session")
def dataset_dir(tmp_path_factory) -> Path:
    """A complete synthetic dataset; read-only for the tests (copy it to change it)."""
    return make_dataset(tmp_path_factory.mktemp("v2xsim") / "data")


@pytest.fixture()
def dataset_copy(dataset_dir, tmp_path) -> Path:
    """A private copy of the synthetic dataset that a test may damage."""
    dst = tmp_path / "copy"
    shutil.copytree(dataset_dir, dst)
    return dst
