"""The package's layers hold: ``lint-imports`` checks the contracts of pyproject.toml's
``[tool.importlinter]`` (docs/design.md, "Package layout"), so an import the wrong way fails ``make test``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import clipdecay

ROOT = Path(__file__).resolve().parents[1]


def test_import_contracts_are_kept() -> None:
    lint_imports = Path(sys.executable).parent / "lint-imports"
    assert lint_imports.exists(), f"{lint_imports} is missing: pip install -e '.[test]' (import-linter)"
    # the clipdecay these tests import (a worktree's src through PYTHONPATH, or the installed one)
    source = str(Path(clipdecay.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([source, os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run(
        [str(lint_imports), "--no-cache"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, f"an import breaks a layer contract:\n{done.stdout}\n{done.stderr}"
    assert "0 broken" in done.stdout
