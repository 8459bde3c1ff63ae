"""Shared by the benchmark scripts: where results go and how they are written."""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def machine() -> dict:
    """What the figures were measured on: the machine and the versions of what ran."""
    import os
    from importlib.metadata import PackageNotFoundError, version

    info = {"processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
            "system": platform.platform(), "python": sys.version.split()[0]}
    for pkg in ("uvdar-escape", "numpy", "scipy", "opencv-python-headless", "torch", "onnxruntime",
                "filterpy", "pyrender", "dask"):
        try:
            info[pkg] = version(pkg)
        except PackageNotFoundError:
            info[pkg] = None
    return info


def write_result(path: Path, result: dict) -> None:
    """Write ``result`` (plus the machine) as JSON to ``path`` and print it."""
    result = {**result, "machine": machine()}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


def save_figure(fig, path: Path) -> None:
    """Lay out, save (110 dpi) and close a matplotlib figure."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
