"""Shared by the benchmark scripts: where results go and how they are written."""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def machine() -> dict:
    """What the figures were measured on."""
    return {"processor": platform.processor() or platform.machine(), "python": sys.version.split()[0],
            "numpy": np.__version__}


def write_result(path: Path, result: dict) -> None:
    """Write ``result`` (plus the machine) as JSON to ``path`` and print it."""
    result = {**result, "machine": machine()}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
