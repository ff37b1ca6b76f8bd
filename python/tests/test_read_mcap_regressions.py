"""Regressions found by fuzzing ``read_mcap`` (``fuzz/python/read_mcap.py``, atheris).

Each input is kept under ``fuzz/regressions/read_mcap/``. ``read_mcap``
documents ``OSError`` and ``ValueError`` for bad files; anything else
escaping is a bug.
"""

from __future__ import annotations

from pathlib import Path

import pmech
import pytest

_REGRESSIONS = Path(__file__).resolve().parents[2] / "fuzz" / "regressions" / "read_mcap"


@pytest.mark.xfail(
    strict=True,
    raises=KeyError,
    reason="pmech.recording bug found by atheris (issue 12), reported, not fixed here: a /task "
    "message whose JSON lacks a field ('alpha' mutated by one byte) raises KeyError from "
    "_column instead of ValueError",
)
def test_a_message_missing_a_field_is_a_value_error() -> None:
    path = _REGRESSIONS / "missing-field-keyerror.mcap"
    try:
        pmech.read_mcap(path)
    except ValueError:
        pass
