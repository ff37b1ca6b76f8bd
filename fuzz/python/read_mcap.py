"""Coverage-guided fuzzing (atheris) of the Python package's MCAP reader.

Invariant: ``pmech.recording.read_mcap`` of any bytes returns a Recording
whose arrays agree in length, or raises one of its documented errors
(``OSError``, ``ValueError``); anything else is a finding.

Run by ``scripts/fuzz.sh`` (``fuzz/.venv`` with atheris, mcap, numpy):
    fuzz/.venv/bin/python fuzz/python/read_mcap.py fuzz/corpus/read_mcap -runs=1000000

``pmech/recording.py`` is loaded by path, so the fuzzer needs neither the
compiled extension nor a wheel.
"""

import importlib.util
import os
import sys
import tempfile

import atheris

with atheris.instrument_imports():
    import mcap.reader  # noqa: F401  (instrumented for coverage)

_HERE = os.path.dirname(os.path.abspath(__file__))
_SPEC = importlib.util.spec_from_file_location(
    "pmech_recording", os.path.join(_HERE, "..", "..", "python", "pmech", "recording.py")
)
recording = importlib.util.module_from_spec(_SPEC)
sys.modules["pmech_recording"] = recording
_SPEC.loader.exec_module(recording)
atheris.instrument_func(recording.read_mcap)
atheris.instrument_func(recording._read)
atheris.instrument_func(recording._collect)
atheris.instrument_func(recording._column)

_FD, _PATH = tempfile.mkstemp(suffix=".mcap", dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
os.close(_FD)


def test_one(data: bytes) -> None:
    with open(_PATH, "wb") as f:
        f.write(data)
    try:
        r = recording.read_mcap(_PATH)
    except (OSError, ValueError):
        return
    n = len(r.t)
    assert r.task.shape == (n, 3) and r.lengths.shape == (n, 4), r
    assert r.command.shape == (n, 4) and r.measured_force.shape == (n,), r


if __name__ == "__main__":
    try:
        atheris.Setup(sys.argv, test_one)
        atheris.Fuzz()
    finally:
        os.unlink(_PATH)
