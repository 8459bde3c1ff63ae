"""Shared fixtures of the detector tests."""

from __future__ import annotations

import pytest

from synth_data.randomise import SpriteBank


@pytest.fixture(scope="session")
def bank_file(tmp_path_factory):
    """A small sprite bank (12 drones, seed 5) on disk, rendered once for the session."""
    return SpriteBank.render(12, 5, progress=False).save(tmp_path_factory.mktemp("sprites") / "bank.npz")
