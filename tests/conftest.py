"""Shared test fixtures: where the data lives, and how to skip without it."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# CI lays ../shared beside the clone; SIMPLEX_SHARED_DATA overrides it.
SHARED_DATA = Path(os.environ.get("SIMPLEX_SHARED_DATA", REPO.parent / "shared" / "data"))
BUNDLED_DATA = REPO / "simplex_addon" / "data"


def shared_file(rel: str) -> Path:
    """Path of a file in ../shared/data, or skip the test with the reason."""
    p = SHARED_DATA / rel
    if not p.exists():
        pytest.skip(f"../shared/data is not here ({p} missing); this test needs the third-party data set")
    return p


@pytest.fixture
def shared():
    return shared_file
