"""Issue 26: the linter is part of the test run (ruff, the rules in pyproject.toml)."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def test_ruff_finds_nothing_in_the_package_and_the_tests():
    result = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "pneumactl", "tests"], cwd=REPO,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
