"""Third-party clients are part of the contract (issue 22): the official ``iceoryx2``
Python package (the daemon's version, 0.9.3) with the ``ctypes`` mirrors that
docs/clients.md documents subscribes to a live daemon's cycle, status and command
services; and the mirrors are checked field by field against the Rust layouts
(``pmech._native.wire_layouts``: iceoryx2's type name, size, alignment, offsets).

The layout check is pure ``ctypes`` and runs without the ``iceoryx2`` package; only
the live client needs it (``needs.module``: skipped without it, failed under ``CI=true``)."""

from __future__ import annotations

import ctypes
import re
import time
from pathlib import Path
from typing import Any

import pmech
from test_live import Daemon

import needs

DOCS = Path(__file__).resolve().parents[2] / "docs" / "clients.md"


def mirrors() -> dict[str, Any]:
    """The first Python block of docs/clients.md, executed: the ctypes mirrors."""
    block = re.findall(r"```python\n(.*?)```", DOCS.read_text(encoding="utf-8"), re.S)[0]
    namespace: dict[str, Any] = {}
    exec(compile(block, str(DOCS), "exec"), namespace)  # noqa: S102
    return namespace


def differences(mirror: Any, layout: dict[str, Any]) -> list[str]:
    """How a ctypes mirror differs from a Rust layout (empty: it matches)."""
    found = []
    if mirror.type_name() != layout["type_name"]:
        found.append(f"type name {mirror.type_name()} != {layout['type_name']}")
    if ctypes.sizeof(mirror) != layout["size"]:
        found.append(f"size {ctypes.sizeof(mirror)} != {layout['size']}")
    if ctypes.alignment(mirror) != layout["alignment"]:
        found.append(f"alignment {ctypes.alignment(mirror)} != {layout['alignment']}")
    fields = [(name, getattr(mirror, name).offset) for name, *_ in mirror._fields_]
    if fields != [tuple(f) for f in layout["fields"]]:
        found.append(f"fields {fields} != {layout['fields']}")
    return found


def test_the_documented_mirrors_match_the_rust_frames() -> None:
    ns = mirrors()
    layouts = pmech._native.wire_layouts()
    assert {layout["name"] for layout in layouts} == {"CycleFrame", "DaemonStatus", "Rejection", "DriveCommand", "AxesSetpoint"}
    for layout in layouts:
        assert differences(ns[layout["name"]], layout) == [], layout["name"]
    # The check can fail: a mirror with two fields swapped, or one missing, is reported.
    cycle = next(layout for layout in layouts if layout["name"] == "CycleFrame")
    fields = list(ns["CycleFrame"]._fields_)
    swapped = type("Swapped", (ctypes.Structure,), {"_fields_": [fields[1], fields[0], *fields[2:]]})
    swapped.type_name = staticmethod(ns["CycleFrame"].type_name)
    assert any("fields" in d for d in differences(swapped, cycle))
    short = type("Short", (ctypes.Structure,), {"_fields_": [f for f in fields if f[0] != "estimates"]})
    short.type_name = staticmethod(lambda: "pm::CycleFrame::v1")
    found = differences(short, cycle)
    assert any("size" in d for d in found) and any("type name" in d for d in found)


def _subscriber(iox: Any, node: Any, prefix: str, leaf: str, payload: Any, history: int, buffer: int) -> Any:
    """A subscriber of ``pm/<prefix>/<leaf>`` with the daemon's limits (docs/clients.md)."""
    return (
        node.service_builder(iox.ServiceName.new(f"pm/{prefix}/{leaf}"))
        .publish_subscribe(payload)
        .max_publishers(1)
        .max_subscribers(8)
        .history_size(history)
        .subscriber_max_buffer_size(buffer)
        .enable_safe_overflow(True)
        .open()
        .subscriber_builder()
        .create()
    )


def _drain(sub: Any, into: list[Any]) -> None:
    while (sample := sub.receive()) is not None:
        frame = sample.payload().contents
        into.append(type(frame).from_buffer_copy(frame))


def test_the_official_client_reads_a_live_daemon(daemon_exe: Path, tmp_path: Path) -> None:
    iox = needs.module("iceoryx2")
    ns = mirrors()
    daemon = Daemon(daemon_exe, tmp_path, "iox-client", "[run]\nrate_hz = 500\n", "--duration", "3")
    try:
        config = iox.config.default()
        config.global_cfg.prefix = iox.FileName.new(daemon.domain)
        node = iox.NodeBuilder.new().config(config).create(iox.ServiceType.Ipc)
        subs: dict[str, Any] = {}
        until = time.monotonic() + 60
        while len(subs) < 3:
            assert time.monotonic() < until, f"services not up:\n{daemon.output()}"
            try:
                subs = {
                    "cycle": _subscriber(iox, node, daemon.prefix, "cycle", ns["CycleFrame"], 0, 256),
                    "status": _subscriber(iox, node, daemon.prefix, "status", ns["DaemonStatus"], 1, 16),
                    "command": _subscriber(
                        iox, node, daemon.prefix, "monitor/command", ns["DriveCommand"], 0, 16
                    ),
                }
            except Exception:  # noqa: BLE001 - not created yet: the daemon is starting
                time.sleep(0.05)
        frames: dict[str, list[Any]] = {k: [] for k in subs}
        while daemon.proc.poll() is None:
            assert time.monotonic() < until, f"the run did not end:\n{daemon.output()}"
            for key, sub in subs.items():
                _drain(sub, frames[key])
            time.sleep(0.01)
        for key, sub in subs.items():
            _drain(sub, frames[key])
        assert daemon.proc.returncode == 0, daemon.output()
    finally:
        daemon.close()
    cycle, status, command = frames["cycle"], frames["status"], frames["command"]
    assert len(cycle) >= 1000, len(cycle)
    assert all(b.sequence == a.sequence + 1 for a, b in zip(cycle, cycle[1:]))
    assert all(f.version == 1 for f in cycle + status + command)
    # The values decode: a running cycle's limbs are inside the stroke, its time advances.
    running = [f for f in cycle if pmech.Live.state_name(f.state) == "running" and f.feedback_sequence]
    assert len(running) >= 900, len(running)
    assert all(0.45 <= d <= 1.05 for f in running for d in f.lengths)
    assert all(b.t > a.t for a, b in zip(running, running[1:]))
    # Each command the drives got is the one the cycle frame reports.
    by_sequence = {c.sequence: c for c in command}
    matched = [f for f in running if f.command_sequence in by_sequence]
    assert len(matched) >= 0.9 * len(running), (len(matched), len(running))
    for f in matched:
        c = by_sequence[f.command_sequence]
        assert list(c.force) == list(f.command_force) and c.reply_to == f.feedback_sequence
    # The status counts the cycles; connecting mid-run cost the loop nothing (the relay's ports).
    assert status and max(s.cycles for s in status) >= cycle[-1].sequence - 256
    assert status[-1].loop_allocations == 0, status[-1].loop_allocations
    assert status[-1].relay_dropped == 0 and status[-1].steering_dropped == 0
