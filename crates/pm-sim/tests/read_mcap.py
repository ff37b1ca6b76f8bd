"""Reads an MCAP file written by pm-sim's Recorder with the independent Python
`mcap` package and checks it against expectations; used by
crates/pm-sim/tests/recording.rs.

Usage: python read_mcap.py FILE EXPECT.json

EXPECT.json:
  complete     true for a finished file; false for a truncated one (read
               linearly up to the first damaged record)
  topics       {topic: {"schema": name, "count": n, "messages":
               [{"log_time": ns, "data": {...}}, ...]}}: the messages written,
               of which the first `count` must be read back, equal
  metadata     {name: {key: value}} (complete files)
  check_pose   compare /tf with /task by SPEC section 1 (same count), and
               /tcp with /task by SPEC section 7 (tool length tool_length)
  published    {topic: path}: a published JSON Schema (Foxglove's, vendored in
               tests/foxglove/) that every message of the topic must also
               satisfy, beside the schema its channel registers

Prints a JSON report: counts per topic, messages validated against their
channel's JSON Schema (as it is: a number without a value is left out, never
null) and against a published schema, number fields left out ("absent"),
and the error that ended a truncated file. Exits non-zero on the first failed check.
"""

import json
import math
import sys

import jsonschema
from mcap.reader import NonSeekingReader, make_reader

# The field types Foxglove's JSON Schema parser accepts for plain fields
# (@foxglove/mcap-support parseJsonSchema): anything else, a missing "type"
# (e.g. a "$ref") or a list of types, makes it reject the channel. An array's
# items are one of the scalar types or an object (no arrays of arrays).
SCALAR_TYPES = {"boolean", "string", "number", "integer"}
FOXGLOVE_TYPES = SCALAR_TYPES | {"object", "array"}


def check_foxglove_schema(schema, where):
    assert schema.get("type") == "object", f"{where}: not an object schema"
    for name, field in schema["properties"].items():
        path = f"{where}.{name}"
        kind = field.get("type")
        assert isinstance(kind, str) and kind in FOXGLOVE_TYPES, f"{path}: type {kind!r}"
        assert "description" in field, f"{path}: no description (units)"
        if kind == "object":
            check_foxglove_schema(field, path)
        elif kind == "array":
            items = field.get("items")
            assert isinstance(items, dict), f"{path}: items {items!r}"
            if items.get("type") == "object":
                check_foxglove_schema(items, f"{path}[]")
            else:
                assert items.get("type") in SCALAR_TYPES, f"{path}[]: type {items.get('type')!r}"
    # Every field is required but the numbers, which a message leaves out when they have no value.
    numbers = {name for name, field in schema["properties"].items() if field.get("type") == "number"}
    assert sorted(schema["required"]) == sorted(set(schema["properties"]) - numbers), f"{where}: required"


def absent_numbers(value, schema):
    """How many number properties of the (object) schema the value leaves out, nested objects and
    arrays of objects included."""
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


def check_pose(task, tf):
    """/tf against /task: p = [0, -z tan(alpha), z] and R = Rot(x, alpha) Rot(y, beta),
    i.e. q = (cos a/2 + sin a/2 i)(cos b/2 + sin b/2 j)."""
    assert len(task) == len(tf), "check_pose needs as many /tf as /task messages"
    for (_, _, x), (log_time, _, f) in zip(task, tf):
        z, a, b = x["z"], x["alpha"], x["beta"]
        assert f["parent_frame_id"] == "base" and f["child_frame_id"] == "platform"
        stamp = f["timestamp"]
        assert stamp["sec"] * 1_000_000_000 + stamp["nsec"] == log_time
        assert abs(stamp["sec"] + stamp["nsec"] * 1e-9 - x["t"]) < 1e-9
        p = f["translation"]
        assert abs(p["x"]) < 1e-15 and abs(p["y"] + z * math.tan(a)) < 1e-12 and abs(p["z"] - z) < 1e-12, p
        q = f["rotation"]
        ca, sa, cb, sb = math.cos(a / 2), math.sin(a / 2), math.cos(b / 2), math.sin(b / 2)
        want = {"w": ca * cb, "x": sa * cb, "y": ca * sb, "z": sa * sb}
        sign = 1.0 if q["w"] * want["w"] >= 0 else -1.0
        for k in "wxyz":
            assert abs(q[k] - sign * want[k]) < 1e-12, (q, want)
        # Errors are desired minus actual, computed in the same double arithmetic.
        for e, d, v in (("e_z", "z_d", "z"), ("e_alpha", "alpha_d", "alpha"), ("e_beta", "beta_d", "beta")):
            assert x[e] == x[d] - x[v], (e, x)


def check_tcp(task, tcp, length):
    """/tcp against /task: the tool tip t = [0, -z tan(alpha), z] + L [sin b, -sin a cos b, cos a cos b]
    of the pose and of the reference, their distance and the angle between the tool axes."""
    assert len(task) == len(tcp), "check_tcp needs as many /tcp as /task messages"

    def tip_and_axis(z, a, b):
        axis = (math.sin(b), -math.sin(a) * math.cos(b), math.cos(a) * math.cos(b))
        return (length * axis[0], -z * math.tan(a) + length * axis[1], z + length * axis[2]), axis

    for (_, _, x), (_, _, c) in zip(task, tcp):
        assert c["t"] == x["t"]
        tip, axis = tip_and_axis(x["z"], x["alpha"], x["beta"])
        tip_d, axis_d = tip_and_axis(x["z_d"], x["alpha_d"], x["beta_d"])
        for got, want in zip((c["x"], c["y"], c["z"], c["x_d"], c["y_d"], c["z_d"]), tip + tip_d):
            assert abs(got - want) < 1e-12, (c, tip, tip_d)
        assert abs(c["tip_error"] - math.dist(tip, tip_d)) < 1e-12, c
        chord = math.dist(axis, axis_d)
        assert abs(c["axis_error"] - 2 * math.asin(chord / 2)) < 1e-12, c


def main():
    path, expect_path = sys.argv[1], sys.argv[2]
    with open(expect_path, encoding="utf-8") as f:
        expect = json.load(f)
    topics = expect["topics"]
    report = {"counts": {}, "validated": 0, "published_validated": 0, "absent": 0, "error": None}
    seen = {topic: [] for topic in topics}
    validators = {}
    published = {}
    for topic, schema_path in expect.get("published", {}).items():
        with open(schema_path, encoding="utf-8") as f:
            schema_json = json.load(f)
        jsonschema.Draft7Validator.check_schema(schema_json)
        published[topic] = jsonschema.Draft7Validator(schema_json)

    with open(path, "rb") as f:
        if expect["complete"]:
            reader = make_reader(f)
            summary = reader.get_summary()
            assert summary is not None, "no summary section"
            assert sorted(c.topic for c in summary.channels.values()) == sorted(topics)
            for channel in summary.channels.values():
                schema = summary.schemas[channel.schema_id]
                assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
                assert schema.name == topics[channel.topic]["schema"], (channel.topic, schema.name)
            total = sum(t["count"] for t in topics.values())
            assert summary.statistics.message_count == total, summary.statistics
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            assert metadata == expect["metadata"], metadata
        else:
            # Without a footer the seeking reader cannot find the summary ...
            try:
                make_reader(f).get_summary()
                report["seeking_reader"] = "read a summary"
            except Exception as e:  # noqa: BLE001 - report whatever it raises
                report["seeking_reader"] = type(e).__name__
            f.seek(0)
            # ... so read the data section linearly, as far as it goes.
            reader = NonSeekingReader(f)

        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                assert schema is not None and schema.encoding == "jsonschema", channel.topic
                assert channel.message_encoding == "json", channel.topic
                assert schema.name == topics[channel.topic]["schema"], (channel.topic, schema.name)
                if channel.topic not in validators:
                    schema_json = json.loads(schema.data)
                    jsonschema.Draft7Validator.check_schema(schema_json)
                    check_foxglove_schema(schema_json, channel.topic)
                    assert schema_json["title"] == schema.name
                    validators[channel.topic] = jsonschema.Draft7Validator(schema_json)
                data = json.loads(message.data)
                validators[channel.topic].validate(data)
                report["validated"] += 1
                if channel.topic in published:
                    published[channel.topic].validate(data)
                    report["published_validated"] += 1
                report["absent"] += absent_numbers(data, validators[channel.topic].schema)
                seen[channel.topic].append((message.log_time, message.sequence, data))
        except Exception as e:  # noqa: BLE001
            if expect["complete"] or isinstance(e, AssertionError):
                raise
            report["error"] = type(e).__name__
    if not expect["complete"]:
        assert report["error"] is not None, "a truncated file read to its end"

    for topic, want in topics.items():
        got = seen[topic]
        report["counts"][topic] = len(got)
        assert len(got) == want["count"], (topic, len(got), want["count"])
        for i, ((log_time, sequence, data), w) in enumerate(zip(got, want["messages"])):
            assert sequence == i, (topic, i, sequence)
            assert log_time == w["log_time"], (topic, i, log_time, w["log_time"])
            assert data == w["data"], (topic, i, data, w["data"])
    if expect.get("check_pose"):
        check_pose(seen["/task"], seen["/tf"])
        check_tcp(seen["/task"], seen["/tcp"], expect["tool_length"])
    print(json.dumps(report))


if __name__ == "__main__":
    main()
