"""Shared pieces of the validated YAML files (scenarios, parameter files)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError, model_validator


class Strict(BaseModel):
    """A config section: unknown keys are errors, values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class OneOf(Strict):
    """A section that takes exactly one of its (optional) fields."""

    @model_validator(mode="after")
    def _exactly_one(self) -> OneOf:
        names = list(type(self).model_fields)
        given = [k for k in names if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one of {', '.join(names)} (got {given})")
        return self


def format_error(exc: ValidationError) -> str:
    """One line for the first error: the dotted key and what is wrong with it."""
    err = exc.errors()[0]
    where = ".".join(str(x) for x in err["loc"])
    if err["type"] == "extra_forbidden":
        return f"unknown key '{where}'"
    if err["type"] == "missing":
        return f"missing key '{where}'"
    msg = err["msg"].removeprefix("Value error, ")
    return f"'{where}': {msg}" if where else msg


def builtin_or_file(name_or_path: str | Path, folder: Path, names: list[str], what: str) -> Path:
    """The YAML of a built-in ``name`` in ``folder``, or the file ``name_or_path``."""
    p = Path(name_or_path)
    if not p.suffix and str(name_or_path) in names:
        p = folder / f"{name_or_path}.yaml"
    if not p.is_file():
        raise ValueError(f"{name_or_path}: neither a built-in {what} ({', '.join(names)}) nor a file")
    return p


def read_mapping(path: Path, what: str) -> dict[str, Any]:
    """A YAML file that must hold a mapping; ValueError naming the file otherwise."""
    if not path.is_file():
        raise ValueError(f"{path}: no such {what}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ValueError(f"{path}: invalid YAML{where}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a {what} must be a mapping")
    return data


def read_spec(path: Path, model: type[Strict], what: str) -> Any:
    """A YAML ``what`` file validated by ``model``; ValueError naming the file and the key."""
    data = read_mapping(path, what)
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ValueError(f"{path}: {format_error(exc)}") from None
