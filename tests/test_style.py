"""The code is ruff-clean: `ruff check` and `ruff format --check` on src, tests, bench and examples.

The rules are pyproject.toml's ``[tool.ruff]``. Ruff is pinned in the ``test`` extra; without it the test fails
(it does not skip), saying how to install it.
"""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATHS = ["src", "tests", "bench", "examples"]


def _ruff() -> list[str]:
    """The command that runs ruff: the executable next to this interpreter, else ``python -m ruff``."""
    exe = Path(sys.executable).with_name("ruff.exe" if os.name == "nt" else "ruff")
    if exe.is_file():
        return [str(exe)]
    if importlib.util.find_spec("ruff") is not None:
        return [sys.executable, "-m", "ruff"]
    pytest.fail(
        f"ruff is not installed next to {sys.executable} (nor importable): pip install -e .[test]", pytrace=False
    )


@pytest.mark.parametrize(
    "args", [["check", "--no-cache"], ["format", "--check", "--no-cache"]], ids=["check", "format"]
)
def test_ruff(args):
    cmd = [*_ruff(), *args, *PATHS]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"`ruff {' '.join(args)}` found problems:\n{r.stdout}{r.stderr}"
