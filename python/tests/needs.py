"""What a test needs from the machine, and what happens when it is missing.

One rule for every test of ``python/tests``: outside CI a test whose tool (a
Python package, cargo) is missing skips, with the reason in pytest's
summary; with ``CI=true`` it fails instead, so that CI cannot stay green
with the check never run. The Rust tests follow the same rule (README,
*Checks and what they need*).
"""

from __future__ import annotations

import importlib
import os
import shutil
from pathlib import Path
from types import ModuleType
from typing import NoReturn

import pytest

ROOT = Path(__file__).resolve().parents[2]


def in_ci() -> bool:
    """Whether this run is CI's (``CI=true``), where nothing may be skipped for a missing tool."""
    return os.environ.get("CI") == "true"


def missing(reason: str) -> NoReturn:
    """Skips the calling test (or module) for ``reason``; fails it under ``CI=true``."""
    if in_ci():
        pytest.fail(f"{reason}, and CI=true requires this check to run", pytrace=False)
    pytest.skip(reason)


def module(name: str) -> ModuleType:
    """The module ``name``, imported; ``missing`` if it cannot be (``pytest.importorskip`` that fails in CI)."""
    try:
        return importlib.import_module(name)
    except ImportError as e:
        missing(f"needs the Python package {name!r} ({e}; scripts/venv.sh installs it)")


def cargo_and_pm_sim() -> None:
    """``missing`` unless cargo and the repository's crates/pm-sim are here."""
    if shutil.which("cargo") is None or not (ROOT / "crates" / "pm-sim").is_dir():
        missing("needs cargo and the repository's crates/pm-sim")
