"""Shared test fixtures: the path to the shared scene."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_SCENES = ROOT.parent / "shared" / "scenes"
MONASTERY = SHARED_SCENES / "samurai_monastry.obj"

@pytest.fixture(scope="session")
def monastery_obj() -> Path:
    """The shared 125k-triangle level; tests that need it skip cleanly when it is absent."""
    if not MONASTERY.is_file():
        pytest.skip(f"{MONASTERY} not present")
    return MONASTERY
