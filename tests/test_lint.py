"""``make lint`` as part of the test suite, so CI (which runs the tests) checks style and types."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


@pytest.mark.parametrize(
    "command",
    [["ruff", "check", "."], ["ruff", "format", "--check", "."], ["mypy"]],
    ids=["ruff-check", "ruff-format", "mypy"],
)
def test_lint_is_clean(command):
    tool = BIN / command[0]
    assert tool.is_file(), f"{tool} is missing: install the dev extra (make setup)"
    out = subprocess.run([str(tool), *command[1:]], cwd=REPO, capture_output=True, text=True,
                         timeout=900)  # fmt: skip
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
