"""A Foxglove WebSocket client for crates/pm-daemon/tests/foxglove_live.rs, written from
the protocol's specification (foxglove/ws-protocol, as the Foxglove SDK's server speaks
it), independent of the SDK.

Usage: python foxglove_client.py ws://127.0.0.1:PORT N SCENEUPDATE.json

Connects requesting the SDK's subprotocol `foxglove.sdk.v1` (inline schemas), reads
`serverInfo` and the `advertise` messages until /joints, /task, /forces, /controller and
/scene are advertised, checks their encodings and schema names against the recording's,
subscribes to every advertised channel; every message of every channel, in every kind of
cycle (running, without a command, stopped), must validate against the schema its channel
advertised (a number without a value is left out, never null: "validated" counts them per
topic, "absent" the numbers left out); every /scene message must also validate against
Foxglove's published SceneUpdate JSON schema (the file given) and draw the whole
mechanism; at least CONTROLLERS /controller messages of the running BP-PID must carry
every value, with gains >= 0; it decodes N
/joints binary `messageData` frames (opcode 0x01, u32 subscription id,
u64 log time, little-endian, then the JSON payload): each is validated against the
advertised JSON schema, its limb lengths lie within the stroke (0.45–1.05 m), and its
times (log time and `t`) strictly increase. Prints a JSON report last; exits non-zero on
the first failed check.
"""

import asyncio
import json
import struct
import sys

import jsonschema
import websockets

SUBPROTOCOL = "foxglove.sdk.v1"
EXPECTED = {
    "/joints": "pm.Joints",
    "/task": "pm.Task",
    "/forces": "pm.Forces",
    "/controller": "pm.Controller",
    "/scene": "foxglove.SceneUpdate",
}
# /scene messages to receive (it is sent at 50 Hz).
SCENES = 5
# Complete /controller messages of the running BP-PID to receive.
CONTROLLERS = 20
GAINS = [f"{k}_{c}" for c in ("z", "alpha", "beta") for k in ("kp", "ki", "kd")]
STROKE = (0.45, 1.05)
TIMEOUT = 60.0


def fail(why: str) -> None:
    print(json.dumps({"error": why}))
    sys.exit(1)


async def run(url: str, count: int, published: dict) -> dict:
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        if ws.subprotocol != SUBPROTOCOL:
            fail(f"negotiated {ws.subprotocol!r}")
        info = json.loads(await asyncio.wait_for(ws.recv(), TIMEOUT))
        if info.get("op") != "serverInfo":
            fail(f"first message {info!r}")
        channels: dict[str, dict] = {}
        while not all(t in channels for t in EXPECTED):
            msg = await asyncio.wait_for(ws.recv(), TIMEOUT)
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "advertise":
                    for c in m["channels"]:
                        channels[c["topic"]] = c
        for topic, schema_name in EXPECTED.items():
            c = channels[topic]
            got = (c["encoding"], c["schemaEncoding"], c["schemaName"])
            if got != ("json", "jsonschema", schema_name):
                fail(f"{topic} advertised as {got}")
        # Every advertised channel, by subscription id (its index), with its own schema's validator.
        subscribed = sorted(channels)
        validators = {}
        for i, topic in enumerate(subscribed):
            schema = json.loads(channels[topic]["schema"])
            jsonschema.Draft7Validator.check_schema(schema)
            validators[i] = (topic, jsonschema.Draft7Validator(schema))
        sub_id, scene_id, controller_id = (subscribed.index(t) for t in ("/joints", "/scene", "/controller"))
        # /scene against the schema Foxglove publishes for foxglove.SceneUpdate too.
        scene_validator = jsonschema.Draft7Validator(published)
        subscriptions = [{"id": i, "channelId": channels[t]["id"]} for i, t in enumerate(subscribed)]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        received = []
        scenes = 0
        controllers = 0
        validated: dict[str, int] = {}
        absent = 0
        while len(received) < count or scenes < SCENES or controllers < CONTROLLERS:
            msg = await asyncio.wait_for(ws.recv(), TIMEOUT)
            if isinstance(msg, str) or msg[0] != 0x01:
                continue
            sid, log_time = struct.unpack_from("<IQ", msg, 1)
            if sid not in validators:
                fail(f"subscription id {sid}, subscribed {sorted(validators)}")
            topic, validator = validators[sid]
            data = json.loads(msg[13:])
            errors = [e.message for e in validator.iter_errors(data)]
            if errors:
                fail(f"{topic} message fails its advertised schema: {errors[:3]} in {data}")
            validated[topic] = validated.get(topic, 0) + 1
            properties = validator.schema["properties"]
            absent += sum(1 for k, f in properties.items() if f.get("type") == "number" and k not in data)
            if sid == scene_id:
                scene = data
                scene_validator.validate(scene)
                if len(scene["entities"]) < 6:
                    fail(f"a scene of {len(scene['entities'])} entities")
                scenes += 1
                continue
            if sid == controller_id:
                c = data
                if c["controller"] != "bpnn":
                    fail(f"/controller of {c['controller']!r}")
                # The hand-shake's and a stop's cycles carry no step: their numbers are left out.
                if c["state"] == "running" and all(k in c for k in properties):
                    if not all(c[g] >= 0.0 for g in GAINS):
                        fail(f"negative gains {c}")
                    controllers += 1
                continue
            if sid != sub_id:
                continue
            for i in range(1, 5):
                d = data[f"d{i}"]
                if not STROKE[0] <= d <= STROKE[1]:
                    fail(f"d{i} = {d} m outside the stroke at t = {data['t']}")
            received.append((log_time, data["t"]))
        for (a, ta), (b, tb) in zip(received, received[1:]):
            if not (b > a and tb > ta):
                fail(f"times do not increase: {(a, ta)} then {(b, tb)}")
        return {
            "subprotocol": ws.subprotocol,
            "advertised": sorted(channels),
            "joints": len(received),
            "scenes": scenes,
            "controllers": controllers,
            "validated": validated,
            "absent": absent,
            "t": [received[0][1], received[-1][1]],
        }


def main() -> None:
    url, count, published = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    with open(published, encoding="utf-8") as f:
        schema = json.load(f)
    print(json.dumps(asyncio.run(run(url, count, schema))))


if __name__ == "__main__":
    main()
