"""The examples of the README and of docs/ run and print what the pages say: each ```python block
followed by a ```text block, and each ```bash block of `uvdar-escape` commands followed by
one (the commands' last lines)."""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```\n", re.S | re.M)


def examples():
    """(kind, code, expected output) of each python/bash block whose next block is ```text."""
    for page in PAGES:
        blocks = [(m.group(1), m.group(2)) for m in FENCE.finditer(page.read_text())]
        for k, ((kind, code), (after, output)) in enumerate(zip(blocks, blocks[1:])):
            if kind in ("python", "bash") and after == "text":
                yield pytest.param(kind, code, output, id=f"{page.stem}-{k}")


@pytest.mark.parametrize(("kind", "code", "output"), list(examples()))
def test_documented_example_prints_what_the_page_says(kind, code, output, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name in ("uvdar", "examples"):  # the pages' paths are the repository's
        (tmp_path / name).symlink_to(REPO / name)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        if kind == "python":
            exec(compile(code, "<docs>", "exec"), {})
        else:
            from sim.cli import main

            for command in code.replace("\\\n", " ").strip().splitlines():
                words = shlex.split(command)
                assert words[0].endswith("uvdar-escape")
                assert main([*words[1:], "--quiet"] if "--quiet" not in words else words[1:]) == 0
    expected = output.strip().splitlines()
    got = printed.getvalue().strip().splitlines()
    assert got[-len(expected):] == expected
    assert os.getcwd() == str(tmp_path)
