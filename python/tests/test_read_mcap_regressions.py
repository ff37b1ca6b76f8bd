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


def test_a_message_missing_a_field_is_a_value_error() -> None:
    """A /task message whose JSON lacks a field ('alpha' mutated by one byte)
    used to raise KeyError from _column."""
    path = _REGRESSIONS / "missing-field-keyerror.mcap"
    assert path.is_file()
    with pytest.raises(ValueError, match="lacks the field"):
        pmech.read_mcap(path)
