"""UVDAR: camera models, LED layouts and blink codes, and (later) the decoding pipeline."""

from pathlib import Path

DATA = Path(__file__).resolve().parent / "data"
"""Real uvdar_core files shipped with the package (BSD 3-Clause, see data/LICENSE.uvdar_core)."""
