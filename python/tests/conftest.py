"""Shared fixtures."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pmech
import pytest


@pytest.fixture(scope="session")
def params() -> pmech.Params:
    return pmech.Params.paper()


@pytest.fixture(scope="session")
def daemon_exe() -> Path:
    """The pm-daemon binary for the live tests: $PMECH_DAEMON, else cargo's debug build of
    pm-daemon (built here; quick when cached), else whatever pmech.live.find_daemon finds."""
    if os.environ.get("PMECH_DAEMON"):
        return pmech.live.find_daemon()
    repo = Path(__file__).resolve().parents[2]
    try:
        subprocess.run(["cargo", "build", "--quiet", "-p", "pm-daemon"], cwd=repo, check=True)
        meta = subprocess.run(
            ["cargo", "metadata", "--format-version", "1", "--no-deps"], cwd=repo, check=True, capture_output=True
        )
    except FileNotFoundError:
        return pmech.live.find_daemon()
    path = Path(json.loads(meta.stdout)["target_directory"]) / "debug" / "pm-daemon"
    assert path.is_file(), path
    return path
