"""Shared fixtures. Data tests need ``NAVLIT_DATA_DIR`` (the Makefile and .ci/run point it at
``../shared/data``); they skip only when it is unset, and fail when it is set but wrong."""

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def data_dir():
    d = os.environ.get("NAVLIT_DATA_DIR")
    if not d:
        if os.environ.get("CI"):
            pytest.fail("CI must set NAVLIT_DATA_DIR (../shared/data)")
        pytest.skip("NAVLIT_DATA_DIR is not set (make test sets it to ../shared/data)")
    path = Path(d)
    assert path.is_dir(), f"NAVLIT_DATA_DIR={d} is not a folder"
    return path
