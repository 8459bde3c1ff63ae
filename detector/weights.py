"""Detector weights files: the state dict, the model config and metadata, loaded with
``torch.load(weights_only=True)``; the bundled weights ship in ``detector/data``."""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path

import torch

from detector.model import CenterNet, ModelConfig

BUNDLED_WEIGHTS = Path(__file__).parent / "data" / "detector.pt"
FORMAT = "uvdar-escape-detector/1"


def save_model(model, path: str | Path, meta: dict | None, fmt: str) -> Path:
    """Write a network with a ``config`` (its float32 state dict, config, ``meta``) to ``path``
    in the file format ``fmt``, atomically; returns the path."""
    path = Path(path)
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    blob = {"format": fmt, "config": model.config.to_dict(), "state_dict": state, "meta": meta or {}}
    tmp = path.with_suffix(path.suffix + ".partial")
    torch.save(blob, tmp)
    tmp.replace(path)
    return path


def load_model(path: Path, fmt: str, build, what: str, owner: str) -> tuple:
    """The network ``build(config dict)`` of a file of format ``fmt``, with its state, in eval
    mode, and its metadata; ValueError naming the file (a ``what`` file of the ``owner``) for
    a missing, corrupt or mismatched file."""
    if not path.is_file():
        raise ValueError(f"{path}: no such {what} file")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, pickle.UnpicklingError, zipfile.BadZipFile, EOFError, OSError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else exc.__class__.__name__
        raise ValueError(f"{path}: not a readable {what} file ({first[:120]})") from None
    if not isinstance(blob, dict) or blob.get("format") != fmt:
        raise ValueError(f"{path}: not a uvdar-escape {owner} file (format {fmt} expected)")
    try:
        model = build(blob["config"])
        model.load_state_dict(blob["state_dict"])
    except (KeyError, TypeError, RuntimeError) as exc:
        first = str(exc).strip().splitlines()[0]
        raise ValueError(f"{path}: weights do not match the {owner.split()[0]} ({first[:120]})") from None
    return model.eval(), dict(blob.get("meta", {}))


def save_weights(model: CenterNet, path: str | Path, meta: dict | None = None) -> Path:
    """Write ``model`` (float32 state dict, config, ``meta``) to ``path``; returns it."""
    return save_model(model, path, meta, FORMAT)


def load_weights(path: str | Path | None = None) -> tuple[CenterNet, dict]:
    """The model in eval mode and its metadata, from ``path`` (default: the bundled weights).

    Raises ValueError naming the file for a missing, corrupt or mismatched file.
    """
    path = Path(path) if path is not None else BUNDLED_WEIGHTS
    return load_model(path, FORMAT, lambda c: CenterNet(ModelConfig.from_dict(c)), "weights",
                      "detector weights")
