"""Regressions found by fuzzing ``read_mcap`` (``fuzz/python/read_mcap.py``, atheris).

Each input is kept under ``fuzz/regressions/read_mcap/``. ``read_mcap``
documents ``OSError`` and ``ValueError`` for bad files; anything else
escaping is a bug.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pmech
import pytest

_REGRESSIONS = Path(__file__).resolve().parents[2] / "fuzz" / "regressions" / "read_mcap"


def test_a_message_missing_a_number_reads_it_as_nan() -> None:
    """A /task message whose JSON lacks a field ('alpha' mutated by one byte)
    used to raise KeyError from _column. A number may be left out (the writers
    leave out one without a value; the channel's schema requires every field
    but the numbers), so that sample's alpha reads as NaN and the rest as written."""
    path = _REGRESSIONS / "missing-field-keyerror.mcap"
    assert path.is_file()
    recording = pmech.read_mcap(path)
    missing = np.isnan(recording.task)
    assert missing[:, 1].sum() == 1 and not missing[:, [0, 2]].any(), recording.task


def test_a_field_neither_written_nor_a_listed_number_is_a_value_error(tmp_path: Path) -> None:
    """A field the message lacks and its schema does not list as a number to fill in
    (here: every field but t and z) is an error, and read_mcap names it."""
    from mcap.writer import Writer

    path = tmp_path / "no-t.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        schema = {"type": "object", "properties": {"t": {"type": "number"}, "z": {"type": "number"}}, "required": []}
        sid = writer.register_schema("pm.Task", "jsonschema", json.dumps(schema).encode())
        for topic in ("/task", "/joints", "/forces"):
            cid = writer.register_channel(topic, "json", sid)
            writer.add_message(cid, log_time=0, data=b'{"z": 0.7}', publish_time=0)
        writer.finish()
    with pytest.raises(ValueError, match="lacks the field"):
        pmech.read_mcap(path)
