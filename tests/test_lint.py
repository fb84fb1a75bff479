"""The code keeps to [tool.ruff] and [tool.mypy] of pyproject.toml (`make lint` runs the same two)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LINTED = ["renderer", "service", "tests", "api_tests", "bench"]


def _run(command: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=600)


def test_ruff():
    ruff = Path(sys.executable).with_name("ruff")
    result = _run([str(ruff), "check", "--no-cache", *LINTED])
    assert result.returncode == 0, result.stdout + result.stderr


def test_mypy():
    # the files checked ([tool.mypy] files) and the settings come from pyproject.toml
    mypy = Path(sys.executable).with_name("mypy")
    result = _run([str(mypy), "--cache-dir", "/dev/null"])
    assert result.returncode == 0, result.stdout + result.stderr
