"""Validates every message of MCAP recordings against the schema its channel registers, with
independent readers; used by crates/pm-daemon/tests/schemas.rs.

Usage: python validate_recording.py FILE...

JSON channels (`jsonschema` / `json`): each message against the channel's JSON Schema with the
`jsonschema` package, as written (a number without a value is left out, never null). Protobuf
channels (`protobuf` / `protobuf`): each message decoded by `mcap-protobuf-support` from the
FileDescriptorSet in the file, as the channel's schema name, with no field the descriptor
lacks; NaN doubles (the rule for "no value") are counted.

Prints one JSON report per file: messages validated per topic, numbers left out (JSON) or NaN
(protobuf), the /controller states seen, and the failures (at most 5, with the first one's
message). Exits non-zero if any message failed.
"""

import json
import math
import sys

import jsonschema
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

try:
    from google.protobuf.unknown_fields import UnknownFieldSet
except ImportError:  # older protobuf: the message's own method
    UnknownFieldSet = None


def repeated(field):
    """Whether a field descriptor is repeated (upb's ``is_repeated``, older protobuf's label)."""
    return field.is_repeated if hasattr(field, "is_repeated") else field.label == field.LABEL_REPEATED


def unknown_fields(message):
    fields = UnknownFieldSet(message) if UnknownFieldSet is not None else message.UnknownFields()
    n = len(fields)
    for field, value in message.ListFields():
        if field.message_type is None:
            continue
        for v in value if repeated(field) else [value]:
            n += unknown_fields(v)
    return n


def nan_doubles(message):
    n = 0
    for field in message.DESCRIPTOR.fields:
        value = getattr(message, field.name)
        if field.message_type is not None:
            items = value if repeated(field) else [value]
            n += sum(nan_doubles(v) for v in items)
        elif field.type == field.TYPE_DOUBLE and isinstance(value, float) and math.isnan(value):
            n += 1
    return n


def absent_numbers(value, schema):
    if isinstance(value, list):
        return sum(absent_numbers(v, schema.get("items", {})) for v in value)
    if not isinstance(value, dict):
        return 0
    n = 0
    for name, field in schema.get("properties", {}).items():
        if name in value:
            n += absent_numbers(value[name], field)
        elif field.get("type") == "number":
            n += 1
    return n


def validate(path):
    report = {"file": path, "validated": {}, "absent": 0, "nan": 0, "states": [], "failures": []}
    states = set()
    validators = {}
    factory = DecoderFactory()
    decoders = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            topic = channel.topic
            try:
                if schema.encoding == "jsonschema" and channel.message_encoding == "json":
                    if topic not in validators:
                        spec = json.loads(schema.data)
                        jsonschema.Draft7Validator.check_schema(spec)
                        validators[topic] = jsonschema.Draft7Validator(spec)
                    data = json.loads(message.data)
                    error = jsonschema.exceptions.best_match(validators[topic].iter_errors(data))
                    if error is not None:
                        raise ValueError(f"{error.message} in {data}")
                    report["absent"] += absent_numbers(data, validators[topic].schema)
                    state = data.get("state") if topic == "/controller" else None
                elif schema.encoding == "protobuf" and channel.message_encoding == "protobuf":
                    if topic not in decoders:
                        decoders[topic] = factory.decoder_for(channel.message_encoding, schema)
                    decoded = decoders[topic](message.data)
                    if decoded.DESCRIPTOR.full_name != schema.name:
                        raise ValueError(f"decoded as {decoded.DESCRIPTOR.full_name}, not {schema.name}")
                    if unknown_fields(decoded):
                        raise ValueError("fields the descriptor does not have")
                    report["nan"] += nan_doubles(decoded)
                    state = decoded.state if topic == "/controller" else None
                else:
                    raise ValueError(f"encodings {schema.encoding}/{channel.message_encoding}")
            except Exception as e:  # noqa: BLE001 - every failure is reported
                if len(report["failures"]) < 5:
                    report["failures"].append(f"{topic} #{message.sequence}: {e}")
                report["failed"] = report.get("failed", 0) + 1
                continue
            report["validated"][topic] = report["validated"].get(topic, 0) + 1
            if state is not None:
                states.add(state.split(" ")[0])
    report["states"] = sorted(states)
    return report


def main():
    reports = [validate(path) for path in sys.argv[1:]]
    for r in reports:
        print(json.dumps(r))
    sys.exit(1 if any(r["failures"] for r in reports) else 0)


if __name__ == "__main__":
    main()
