"""Shared test set-up: headless EGL for pyrender, paths to the reference fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

REPO = Path(__file__).resolve().parents[1]
UVDAR_DATA = REPO / "uvdar" / "data"
SHARED_REFERENCE = REPO.parent / "shared" / "reference" / "uvdar_core"


@pytest.fixture
def uvdar_data() -> Path:
    """Folder of the real uvdar_core files shipped with the package."""
    return UVDAR_DATA
