"""The compact encoding (``pm-sim paper --encoding protobuf``) read independently: the
``mcap`` package with ``mcap-protobuf-support``'s decoder (``google.protobuf`` message
classes built from each channel's FileDescriptorSet) decodes every message of a protobuf
recording to the values of the JSON recording of the same run, and ``read_mcap`` reads
both to the same arrays."""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pmech
import pytest

import needs
from test_simulation import pm_sim

mcap_reader = needs.module("mcap.reader")
mcap_protobuf = needs.module("mcap_protobuf.decoder")

# Foxglove's JSON spelling {sec, nsec} of google.protobuf's {seconds, nanos}.
_TIME_TYPES = {"google.protobuf.Timestamp", "google.protobuf.Duration"}
_TIME_FIELDS = {"sec": "seconds", "nsec": "nanos"}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """One run (the adaptive law, realistic plant: every pm-sim channel) in both encodings."""
    tmp = tmp_path_factory.mktemp("encodings")
    run = ["paper", "--controller", "adaptive", "--preset", "realistic", "--duration", "1"]
    json_path, protobuf_path = tmp / "run.json.mcap", tmp / "run.protobuf.mcap"
    pm_sim(*run, "--out", str(json_path))
    pm_sim(*run, "--encoding", "protobuf", "--out", str(protobuf_path))
    return json_path, protobuf_path


def _json_messages(path: Path) -> dict[str, list[Any]]:
    with open(path, "rb") as f:
        out: dict[str, list[Any]] = {}
        for schema, channel, message in mcap_reader.make_reader(f).iter_messages(log_time_order=False):
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json", channel.topic
            out.setdefault(channel.topic, []).append(json.loads(message.data))
        return out


def _protobuf_messages(path: Path) -> dict[str, list[Any]]:
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_protobuf.DecoderFactory()])
        out: dict[str, list[Any]] = {}
        for schema, channel, _message, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf", channel.topic
            assert decoded.DESCRIPTOR.full_name == schema.name
            out.setdefault(channel.topic, []).append(decoded)
        return out


def _assert_same(expected: Any, actual: Any, path: str) -> int:
    """The JSON value ``expected`` equals the protobuf value ``actual``; returns the leaves compared."""
    if isinstance(expected, dict):
        full_name = actual.DESCRIPTOR.full_name
        n = 0
        for key, value in expected.items():
            name = _TIME_FIELDS.get(key, key) if full_name in _TIME_TYPES else key
            n += _assert_same(value, getattr(actual, name), f"{path}.{key}")
        return n
    if isinstance(expected, list):
        assert len(expected) == len(actual), path
        return sum(_assert_same(e, a, f"{path}[{i}]") for i, (e, a) in enumerate(zip(expected, actual)))
    if expected is None:  # JSON's non-finite value
        assert math.isnan(actual), path
    elif isinstance(actual, bytes):
        assert base64.b64decode(expected) == actual, path
    else:
        assert expected == actual and type(expected) is type(actual) or float(expected) == actual, path
    return 1


def test_an_independent_protobuf_reader_gets_the_json_recording_s_values(recordings):
    json_path, protobuf_path = recordings
    from_json, from_protobuf = _json_messages(json_path), _protobuf_messages(protobuf_path)
    assert set(from_json) == set(from_protobuf)
    assert {"/task", "/joints", "/forces", "/controller", "/tf", "/tcp", "/estimates", "/scene"} <= set(from_json)
    leaves = 0
    for topic, messages in from_json.items():
        assert len(messages) == len(from_protobuf[topic]), topic
        for k, (expected, actual) in enumerate(zip(messages, from_protobuf[topic])):
            leaves += _assert_same(expected, actual, f"{topic}[{k}]")
    assert leaves > 1000 * 60

    # The arrays read_mcap makes of the JSON recording, from the independent decoding.
    recording = pmech.read_mcap(json_path)
    task = from_protobuf["/task"]
    np.testing.assert_array_equal(recording.t, [m.t for m in task])
    np.testing.assert_array_equal(recording.task, [[m.z, m.alpha, m.beta] for m in task])
    joints = from_protobuf["/joints"]
    np.testing.assert_array_equal(recording.lengths, [[m.d1, m.d2, m.d3, m.d4] for m in joints])
    forces = from_protobuf["/forces"]
    np.testing.assert_array_equal(recording.command, [[m.f1, m.f2, m.f3, m.f4] for m in forces])
    estimates = from_protobuf["/estimates"]
    assert recording.estimates is not None
    np.testing.assert_array_equal(recording.estimates[:, 0], [m.platform.m for m in estimates])
    np.testing.assert_array_equal(recording.estimates[:, -1], [m.limb4.offset for m in estimates])


def test_read_mcap_reads_both_encodings_to_the_same_arrays(recordings):
    json_path, protobuf_path = recordings
    a, b = pmech.read_mcap(json_path), pmech.read_mcap(protobuf_path)
    for name, value in vars(a).items():
        other = getattr(b, name)
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, other, err_msg=name)
        else:
            assert value == other, name
    assert a.estimates is not None and a.metrics is not None
    ratio = json_path.stat().st_size / protobuf_path.stat().st_size
    assert ratio >= 1.25, f"protobuf only {ratio:.2f}x smaller"  # 1.33 measured, docs/foxglove.md
