"""Reading pm-sim's MCAP recordings back into arrays (pure Python, ``mcap``).

A recording (``pm-sim paper --out run.mcap``) holds one JSON message per
sample on each of ``/task``, ``/joints``, ``/forces`` and ``/tcp`` (field
names of pm-sim's ``recording::messages``: ``z, alpha, beta, z_d, ...``,
``d1 .. d4, d1_d .. d4_d``, ``f1 .. f4, f1_d .. f4_d, f4_meas``,
``x, y, z, x_d, y_d, z_d, tip_error, axis_error``), for a machine-tool test
(``--trajectory circle|cone``) also on ``/contour`` (``phase_d, phase,
contour, deviation``), on ``/controller`` the compensations' terms
(``friction_f1 .. friction_f4``, ``drive_lead_f1 .. drive_lead_f4``,
``disturbance_z, disturbance_alpha, disturbance_beta``), for a run of the
adaptive law on ``/estimates`` its estimates theta (nested objects
``platform.m``, ``platform.inertia.ixx``, ..., ``limb4.offset``, whose
leaves in document order are theta's 34 entries, the layout of
``pmech.structured_parameters``) and, once finished,
a ``metrics`` metadata record
``{"json": <the metrics JSON>}``.
``read_mcap`` returns the arrays under the names of ``SimulationResult``.
JSON round-trips float64 exactly, so a recording reads back bit for bit
equal to the run. A number without a value (a cycle without a command, a
diverged run's NaN or infinity) is left out of its JSON message (the
channel's JSON Schema requires every field but the numbers) and reads back
as NaN, as does a ``null`` (older files).

A recording in the compact encoding (``pm-sim paper --encoding protobuf``:
MCAP message and schema encoding ``protobuf``, the schema a
``FileDescriptorSet``) holds the same fields as protobuf messages;
``read_mcap`` decodes each channel by its encoding (``google.protobuf``,
through the descriptor in the file) into the same field names, so both
read to the same arrays (protobuf keeps non-finite values as they are: NaN
is "no value").
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any, BinaryIO, Callable

import numpy as np
from numpy.typing import NDArray

__all__ = ["Recording", "read_mcap"]

_TOPICS = ("/task", "/joints", "/forces")
_TOOL_TOPICS = ("/tcp", "/contour")
_CONTROLLER = "/controller"
_ESTIMATES = "/estimates"
_STRUCTURED = 34
_LIMBS = range(1, 5)
_AXES = ("z", "alpha", "beta")


@dataclass(frozen=True)
class Recording:
    """A run read from an MCAP file; the arrays of ``SimulationResult``.

    Attributes:
        t: sample times (s), (N,).
        task: task coordinates [z, alpha, beta] (m, rad, rad), (N, 3).
        task_d: the reference X_d, (N, 3).
        lengths: limb lengths d (m), (N, 4).
        lengths_d: desired lengths d_d (m), (N, 4).
        command: commanded forces Gamma (N), (N, 4).
        desired_forces: desired forces tau_d (N), (N, 4).
        measured_force: limb 4's force reading (N), (N,).
        friction_feed_forward: the controller's friction feed-forward (N), (N, 4).
        drive_lead: the controller's lead through the drives' lag and delay (N), (N, 4).
        disturbance: the disturbance observer's estimate (N, N m, N m), (N, 3).
            These three are NaN for a recording without them (written
            before the compensations were recorded).
        metrics: the run's metrics (the ``metrics`` metadata record), or None
            if the file has none (a recording that was not finished).
        stopped: always None (a recording does not say why a run stopped).
        tip: the tool tip of the pose (B frame, m), (N, 3); ``read_mcap``
            fills it with NaN for a recording without ``/tcp`` (one written
            before the tool tip was recorded).
        tip_d: the reference's tool tip (m), (N, 3).
        tip_error: tool-tip error (m), (N,).
        axis_error: tool-axis error (rad), (N,).
        phase_d: a machine-tool test's reference phase (rad), (N,); None
            without ``/contour``.
        phase: phase of the path point nearest the tip (rad), (N,), or None.
        contour: contour error (m), (N,), or None.
        deviation: its signed outward-normal component (m), (N,), or None.
        estimates: the adaptive law's estimates theta after each sample's
            update, (N, 34) in ``pmech.structured_parameters``' layout; None
            for a run of another law.
    """

    t: NDArray[np.float64]
    task: NDArray[np.float64]
    task_d: NDArray[np.float64]
    lengths: NDArray[np.float64]
    lengths_d: NDArray[np.float64]
    command: NDArray[np.float64]
    desired_forces: NDArray[np.float64]
    measured_force: NDArray[np.float64]
    friction_feed_forward: NDArray[np.float64]
    drive_lead: NDArray[np.float64]
    disturbance: NDArray[np.float64]
    metrics: dict[str, Any] | None
    stopped: str | None
    tip: NDArray[np.float64]
    tip_d: NDArray[np.float64]
    tip_error: NDArray[np.float64]
    axis_error: NDArray[np.float64]
    phase_d: NDArray[np.float64] | None
    phase: NDArray[np.float64] | None
    contour: NDArray[np.float64] | None
    deviation: NDArray[np.float64] | None
    estimates: NDArray[np.float64] | None


def _leaves(value: Any) -> list[Any]:
    """The leaves of a JSON value in document order."""
    if isinstance(value, dict):
        return [leaf for v in value.values() for leaf in _leaves(v)]
    return [value]


def _estimates(rows: list[dict[str, Any]], n: int) -> NDArray[np.float64] | None:
    """theta (n, 34) of the first n ``/estimates`` messages, or None without them.

    Raises:
        ValueError: a message is not an object of 34 numbers besides ``t``.
    """
    if not rows:
        return None
    out = np.full((n, _STRUCTURED), np.nan)
    for k, row in enumerate(rows[:n]):
        if not isinstance(row, dict):
            raise ValueError("not a pm-sim recording: an /estimates message is not an object")
        leaves = _leaves({key: v for key, v in row.items() if key != "t"})
        if len(leaves) != _STRUCTURED or not all(v is None or isinstance(v, (int, float)) for v in leaves):
            raise ValueError(f"not a pm-sim recording: an /estimates message holds {len(leaves)} values, not {_STRUCTURED} numbers")
        out[k] = [np.nan if v is None else v for v in leaves]
    return out


def _protobuf_fields(message: Any) -> dict[str, Any]:
    """A protobuf message as the JSON encoding's object: every field by name, in field order, nested messages as dicts."""
    out: dict[str, Any] = {}
    for field in message.DESCRIPTOR.fields:
        value = getattr(message, field.name)
        repeated = field.is_repeated if hasattr(field, "is_repeated") else field.label == field.LABEL_REPEATED
        if field.message_type is not None:
            value = [_protobuf_fields(v) for v in value] if repeated else _protobuf_fields(value)
        elif repeated:
            value = list(value)
        out[field.name] = value
    return out


def _protobuf_decoder(schema: Any) -> Callable[[bytes], dict[str, Any]]:
    """The decoder of a ``protobuf`` channel: its message class from the schema's FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    files = {f.name: f for f in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file}
    pool = descriptor_pool.DescriptorPool()

    def add(name: str) -> None:  # dependencies first
        proto = files.pop(name, None)
        if proto is not None:
            for dependency in proto.dependency:
                add(dependency)
            pool.Add(proto)

    while files:
        add(next(iter(files)))
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    return lambda data: _protobuf_fields(cls.FromString(data))


def _with_absent_numbers(value: Any, schema: Any) -> Any:
    """``value`` with every number property of its JSON Schema that it leaves out set to None
    (NaN when read: the writers leave out a number that has no value), nested objects included."""
    if not isinstance(value, dict) or not isinstance(schema, dict):
        return value
    properties = schema.get("properties")
    if not isinstance(properties, dict):
        return value
    out = dict(value)
    for name, field in properties.items():
        if not isinstance(field, dict):
            continue
        if name in out:
            out[name] = _with_absent_numbers(out[name], field)
        elif field.get("type") == "number":
            out[name] = None
    return out


def _json_decoder(schema: Any) -> Callable[[bytes], Any]:
    """The decoder of a ``json`` channel: ``json.loads``, the numbers its schema lets a message
    leave out filled in as None (``_with_absent_numbers``)."""
    try:
        spec = json.loads(schema.data) if schema is not None and schema.encoding == "jsonschema" else None
    except ValueError:
        spec = None
    return lambda data: _with_absent_numbers(json.loads(data), spec)


def _decoder(schema: Any, channel: Any) -> Callable[[bytes], Any]:
    """How the channel's messages decode: JSON, or protobuf through its schema.

    Raises:
        ValueError: any other message encoding.
    """
    if channel.message_encoding == "json":
        return _json_decoder(schema)
    if channel.message_encoding == "protobuf" and schema is not None and schema.encoding == "protobuf":
        return _protobuf_decoder(schema)
    raise ValueError(f"not a pm-sim recording: {channel.topic} has {channel.message_encoding!r} messages")


def _collect(reader: Any, messages: dict[str, list[dict[str, Any]]], metrics: list[dict[str, Any]]) -> None:
    """Appends every message of the run's topics and /controller, and the metrics record, in file order."""
    decoders: dict[int, Callable[[bytes], Any]] = {}
    for schema, channel, message in reader.iter_messages(topics=[*_TOPICS, *_TOOL_TOPICS, _CONTROLLER, _ESTIMATES], log_time_order=False):
        if channel.id not in decoders:
            decoders[channel.id] = _decoder(schema, channel)
        messages[channel.topic].append(decoders[channel.id](message.data))
    for record in reader.iter_metadata():
        if record.name == "metrics" and "json" in record.metadata:
            metrics.append(json.loads(record.metadata["json"]))


def _read(stream: BinaryIO) -> tuple[dict[str, list[dict[str, Any]]], dict[str, Any] | None]:
    from mcap.reader import NonSeekingReader, make_reader

    messages: dict[str, list[dict[str, Any]]] = {topic: [] for topic in (*_TOPICS, *_TOOL_TOPICS, _CONTROLLER, _ESTIMATES)}
    metrics: list[dict[str, Any]] = []
    try:
        _collect(make_reader(stream), messages, metrics)
    except Exception:  # noqa: BLE001 - a truncated file has no summary: read it front to back
        messages = {topic: [] for topic in (*_TOPICS, *_TOOL_TOPICS, _CONTROLLER, _ESTIMATES)}
        metrics = []
        stream.seek(0)
        try:
            _collect(NonSeekingReader(stream, validate_crcs=False), messages, metrics)
        except Exception:  # noqa: BLE001 - keep what precedes the point of truncation
            pass
    return messages, (metrics[-1] if metrics else None)


def _column(rows: list[dict[str, Any]], fields: list[str]) -> NDArray[np.float64]:
    """The named fields of every row as float64 (N, len(fields)); null reads as NaN.

    Raises:
        ValueError: a message lacks one of the fields, is not a JSON object, or
            holds a value that is not a number.
    """
    try:
        values = [[np.nan if row[f] is None else row[f] for f in fields] for row in rows]
        return np.array(values, dtype=np.float64).reshape(len(rows), len(fields))
    except KeyError as e:
        raise ValueError(f"not a pm-sim recording: a message lacks the field {e}") from e
    except TypeError as e:
        raise ValueError(f"not a pm-sim recording: a message is malformed ({e})") from e


def _optional_column(rows: list[dict[str, Any]], n: int, fields: list[str]) -> NDArray[np.float64]:
    """``_column`` of the first n rows, or NaN (n, len(fields)) if fewer rows have the fields."""
    first = rows[:n]
    if len(first) == n and all(isinstance(row, dict) and fields[0] in row for row in first):
        return _column(first, fields)
    return np.full((n, len(fields)), np.nan)


def read_mcap(path: str | os.PathLike[str]) -> Recording:
    """Reads a pm-sim recording (``pm-sim paper --out FILE``) into arrays.

    A truncated file (a killed run) is read up to its last complete sample,
    with ``metrics`` None.

    Args:
        path: the MCAP file.

    Returns:
        Recording with the array names of ``SimulationResult``.

    Raises:
        OSError: the file cannot be opened.
        ValueError: the file holds none of the channels /task, /joints, /forces.
    """
    with open(path, "rb") as stream:
        messages, metrics = _read(stream)
    if not any(messages[topic] for topic in _TOPICS):
        raise ValueError(f"{os.fspath(path)}: no /task, /joints or /forces messages (not a pm-sim recording?)")
    present = [topic for topic in _TOPICS + _TOOL_TOPICS if messages[topic] or topic in _TOPICS]
    n = min(len(messages[topic]) for topic in present)
    task, joints, forces, tcp, contour = (messages[topic][:n] for topic in _TOPICS + _TOOL_TOPICS)
    if tcp:
        tip, tip_d = _column(tcp, ["x", "y", "z"]), _column(tcp, ["x_d", "y_d", "z_d"])
        tip_error, axis_error = _column(tcp, ["tip_error", "axis_error"]).T
    else:
        tip = tip_d = np.full((n, 3), np.nan)
        tip_error = axis_error = np.full(n, np.nan)
    paths: list[NDArray[np.float64] | None] = [None] * 4
    if contour:
        paths = list(_column(contour, ["phase_d", "phase", "contour", "deviation"]).T)
    controller = messages[_CONTROLLER]
    return Recording(
        t=_column(task, ["t"])[:, 0],
        task=_column(task, ["z", "alpha", "beta"]),
        task_d=_column(task, ["z_d", "alpha_d", "beta_d"]),
        lengths=_column(joints, [f"d{i}" for i in _LIMBS]),
        lengths_d=_column(joints, [f"d{i}_d" for i in _LIMBS]),
        command=_column(forces, [f"f{i}" for i in _LIMBS]),
        desired_forces=_column(forces, [f"f{i}_d" for i in _LIMBS]),
        measured_force=_column(forces, ["f4_meas"])[:, 0],
        tip=tip,
        tip_d=tip_d,
        tip_error=tip_error,
        axis_error=axis_error,
        phase_d=paths[0],
        phase=paths[1],
        contour=paths[2],
        deviation=paths[3],
        friction_feed_forward=_optional_column(controller, n, [f"friction_f{i}" for i in _LIMBS]),
        drive_lead=_optional_column(controller, n, [f"drive_lead_f{i}" for i in _LIMBS]),
        disturbance=_optional_column(controller, n, [f"disturbance_{a}" for a in _AXES]),
        metrics=metrics,
        stopped=None,
        estimates=_estimates(messages[_ESTIMATES], n),
    )
