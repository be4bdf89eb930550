"""Shared fixtures and settings of the test suite."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data" / "opencv"

settings.register_profile(
    "course",
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
settings.load_profile("course")


@pytest.fixture
def rng():
    """A seeded generator: every test that draws numbers draws the same ones."""
    return np.random.default_rng(20261214)


@pytest.fixture(scope="session")
def opencv_samples() -> Path:
    """Folder of OpenCV's sample chessboard photos (``make data`` fetches them).

    Missing photos skip the test on a developer's machine, and fail it in CI
    (``CI=true``), where ``make test`` must have fetched them.
    """
    if not (DATA / "left01.jpg").exists() or not (DATA / "left_intrinsics.yml").exists():
        msg = f"OpenCV's sample photos are not in {DATA.relative_to(ROOT)}; run `make data`"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    return DATA
