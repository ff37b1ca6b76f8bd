"""Shared fixtures."""

from __future__ import annotations

import pmech
import pytest


@pytest.fixture(scope="session")
def params() -> pmech.Params:
    return pmech.Params.paper()
