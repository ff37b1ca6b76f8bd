"""pmech.live against real processes: the pm-daemon binary with its drive emulator child,
its iceoryx2 services, and this process (or a second Python process) connected to them.

Each daemon gets a prefix and an iceoryx2 domain of its own (as crates/pm-daemon/tests/common
does), so nothing is shared with another test or run; the domain's files are removed after.
The daemon binary is conftest.py's ``daemon_exe``: ``$PMECH_DAEMON`` or cargo's debug build
of ``-p pm-daemon`` (built by the fixture, cached).
"""

from __future__ import annotations

import itertools
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pmech
import pytest
from pmech import live

_COUNTER = itertools.count()


def _sweep(domain: str) -> None:
    for root in (Path("/dev/shm"), Path("/tmp/iceoryx2")):
        if root.is_dir():
            for p in root.rglob(f"{domain}*"):
                if p.is_file():
                    p.unlink(missing_ok=True)


class Daemon:
    """A running ``pm-daemon`` (and its emulator child) with its output in a file."""

    def __init__(self, exe: Path, tmp: Path, name: str, config: str, *args: str) -> None:
        n = next(_COUNTER)
        self.prefix = f"py{os.getpid()}-{name}-{n}"
        self.domain = f"pmp{os.getpid()}x{n}_"
        cfg = tmp / f"{name}.toml"
        cfg.write_text(config)
        self.log = tmp / f"{name}.log"
        self._out = self.log.open("w")
        self.proc = subprocess.Popen(
            [str(exe), "--config", str(cfg), "--prefix", self.prefix, "--domain", self.domain, "--no-record", *args],
            cwd=tmp,
            stdout=self._out,
            stderr=subprocess.STDOUT,
        )

    def output(self) -> str:
        return self.log.read_text()

    def wait_line(self, pattern: str, timeout: float = 60.0) -> str:
        until = time.monotonic() + timeout
        while time.monotonic() < until:
            for line in self.output().splitlines():
                if pattern in line:
                    return line
            if self.proc.poll() is not None:
                break
            time.sleep(0.02)
        raise AssertionError(f"no line with {pattern!r}; output:\n{self.output()}")

    def wait_exit(self, timeout: float = 60.0) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"daemon did not exit; output:\n{self.output()}") from None

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._out.close()
        _sweep(self.domain)

    def connect(self, capacity: int = 20000) -> pmech.Live:
        return live.connect(self.prefix, domain=self.domain, capacity=capacity)


@pytest.fixture
def start(daemon_exe: Path, tmp_path: Path) -> Iterator:
    started: list[Daemon] = []

    def _start(name: str, config: str = "", *args: str) -> Daemon:
        d = Daemon(daemon_exe, tmp_path, name, config, *args)
        started.append(d)
        return d

    yield _start
    for d in started:
        d.close()


def wait_state(conn: pmech.Live, state: str, timeout: float = 30.0) -> dict:
    until = time.monotonic() + timeout
    st = conn.status(timeout=timeout)
    while st["state"] != state:
        assert time.monotonic() < until, f"state {st['state']!r}, waiting for {state!r}"
        st = conn.next_status(st["sequence"], timeout=timeout)
    return st


EXTERNAL = '[reference]\nsource = "external"\n'


def test_frames_have_increasing_sequences_and_match_the_feedback(start) -> None:
    d = start("frames", "", "--rate", "500", "--duration", "3")
    with d.connect() as conn:
        wait_state(conn, "running")
        batches = []
        it = conn.frames(timeout=2.0)
        for batch in it:
            batches.append(batch)
            if sum(len(b["sequence"]) for b in batches) >= 500:
                break
        seq = np.concatenate([b["sequence"] for b in batches])
        assert len(seq) >= 500
        assert np.all(np.diff(seq.astype(np.int64)) > 0), "cycle sequences must strictly increase"
        assert it.skipped == 0
        # Frames keep arriving: a snapshot of the ring is consistent with the counts read
        # just before and just after it when both are the same.
        for _ in range(50):
            before = conn.counts()["cycle"]
            ring = conn.latest()
            counts = conn.counts()["cycle"]
            if before == counts:
                break
        assert before == counts, "no quiet moment between two frames in 50 tries"
        # Every gap in the ring's sequences is a counted loss (the ring holds all frames so far).
        gaps = int(np.sum(np.diff(ring["sequence"].astype(np.int64)) - 1))
        assert counts["received"] == len(ring["sequence"])
        assert counts["lost"] == gaps
        # The cycle frames carry the feedback the daemon used: compare with the feedback stream.
        fb = conn.latest(source="feedback")
        by_seq = {int(s): i for i, s in enumerate(fb["sequence"])}
        rows = [(i, by_seq[int(s)]) for i, s in enumerate(ring["feedback_sequence"]) if int(s) in by_seq]
        assert len(rows) > 100
        ci, fi = map(list, zip(*rows))
        np.testing.assert_array_equal(ring["lengths"][ci], fb["lengths"][fi])
        np.testing.assert_array_equal(ring["rates"][ci], fb["rates"][fi])
        # ... and the command it sent: the command stream's force for that command sequence.
        cmd = conn.latest(source="command")
        by_cmd = {int(s): i for i, s in enumerate(cmd["sequence"])}
        rows = [(i, by_cmd[int(s)]) for i, s in enumerate(ring["command_sequence"]) if int(s) in by_cmd]
        assert len(rows) > 100
        ci, ki = map(list, zip(*rows))
        np.testing.assert_array_equal(ring["command_force"][ci], cmd["force"][ki])
        # The reference lengths are the inverse kinematics of the reference pose (pm-core's IK).
        params = pmech.Params.paper()
        np.testing.assert_allclose(
            ring["reference_lengths"][-50:], pmech.ik(params, ring["reference_position"][-50:]), atol=1e-12
        )
        # The controller's own values (pm::CycleFrame::v4): the BP networks' gains are
        # non-negative and change as they adapt, the desired forces are the distribution's
        # (within the drives' limits), all finite in the cycles that commanded.
        stepped = (ring["commanded"] == 1) & (ring["state"] == 2)
        assert stepped.sum() > 100
        gains, tau_d = ring["gains"][stepped], ring["desired_force"][stepped]
        assert gains.shape[1] == 9 and np.all(np.isfinite(gains)) and np.all(gains >= 0.0)
        assert np.ptp(gains, axis=0).max() > 0.0, "the gains never adapted"
        assert np.all(np.isfinite(tau_d)) and np.all(np.isfinite(ring["task_rate"][stepped]))
        assert np.all(ring["reason"][stepped] == 0)
        st = conn.status()
        assert st["version"] == 1 and st["cycles"] >= int(seq[-1]) - 50
    assert d.wait_exit() == 0


def test_a_small_ring_overwrites_without_losing_frames(start) -> None:
    d = start("ring", "", "--rate", "500", "--duration", "3")
    with d.connect(capacity=50) as conn:
        wait_state(conn, "running")
        it = conn.frames(timeout=2.0)
        first = next(it)
        time.sleep(0.5)  # a slow reader: 250 frames arrive, the ring keeps 50
        counts = conn.counts()["cycle"]
        held = conn.latest()
        assert len(held["sequence"]) == 50
        assert np.all(np.diff(held["sequence"].astype(np.int64)) == 1), "the ring holds the newest, in order"
        assert counts["received"] >= 200 and counts["lost"] == 0, counts
        batch = next(it)
        # The iterator continues where it stopped and says how many were overwritten meanwhile.
        assert it.skipped > 100
        assert batch["sequence"][0] - first["sequence"][-1] - 1 == it.skipped
        assert len(batch["sequence"]) <= 50


def smooth_move(x0: np.ndarray, dx: np.ndarray, duration: float, rate: float) -> tuple[np.ndarray, ...]:
    """x0 + dx·s(τ), s = (1 − cos πτ)/2, τ = t/duration: analytic velocity and acceleration."""
    t = np.arange(0.0, duration + 0.5 / rate, 1.0 / rate)
    tau = t / duration
    s = (1 - np.cos(np.pi * tau)) / 2
    ds = np.pi / (2 * duration) * np.sin(np.pi * tau)
    dds = np.pi**2 / (2 * duration**2) * np.cos(np.pi * tau)
    return t, x0 + np.outer(s, dx), np.outer(ds, dx), np.outer(dds, dx)


def test_reference_followed_and_bad_ones_rejected(start) -> None:
    d = start("reference", EXTERNAL, "--rate", "500", "--duration", "12")
    with d.connect() as conn:
        wait_state(conn, "running")
        x0 = conn.latest(1)["reference_position"][-1].copy()
        dx = np.array([0.01, 0.03, -0.02])
        t, pos, vel, acc = smooth_move(x0, dx, 1.5, 500.0)
        first = conn.send_reference(t, pos, vel, acc)
        sent = conn.wait_reference(timeout=20)
        assert sent + conn.reference_skipped == len(t) and sent >= len(t) // 2
        time.sleep(0.6)
        last = conn.latest(200)
        # The daemon took the reference (its X_d is the final sample) and the platform followed.
        np.testing.assert_allclose(last["reference_position"][-1], pos[-1], atol=1e-12)
        np.testing.assert_allclose(last["task"][-100:], np.tile(pos[-1], (100, 1)), atol=2e-4)
        # During the move the pose tracked the moving reference.
        during = conn.latest(1500)
        moving = (during["t"] > 0) & (np.linalg.norm(during["reference_velocity"], axis=1) > 1e-3)
        assert moving.sum() > 300
        err = np.abs(during["task"][moving] - during["reference_position"][moving])
        assert err.max() < 2e-3, err.max()
        st = conn.status()
        assert st["reference_accepted"] >= sent and st["reference_rejection"]["sequence"] < first

        here = last["reference_position"][-1]
        one = np.array([0.0])

        def refused(position, velocity=None, acceleration=None) -> pmech.live.ReferenceRejected:
            with pytest.raises(live.ReferenceRejected) as e:
                conn.send_reference(
                    one,
                    position[None, :],
                    None if velocity is None else velocity[None, :],
                    None if acceleration is None else acceleration[None, :],
                )
                conn.wait_reference(timeout=10)
            return e.value

        before = conn.status()["reference_rejected"]
        e = refused(here + [0.5, 0.0, 0.0])  # z 0.5 m higher: limbs beyond the stroke
        assert e.reason == "out-of-stroke", e
        assert 1 <= e.index <= 4 and e.value > e.limit
        e = refused(here, velocity=np.array([1.0, 0.0, 0.0]))  # 1 m/s: above max_velocity
        assert (e.reason, e.index, e.value) == ("velocity-limit", 0, 1.0)
        e = refused(here, acceleration=np.array([0.0, 50.0, 0.0]))
        assert (e.reason, e.index, e.value) == ("acceleration-limit", 1, 50.0)
        # A 5 mm jump between two samples 2 ms apart, velocity and acceleration given as zero
        # (within their limits): refused as discontinuous, at the jump (the first refusal of the
        # stream, however many samples after it the daemon refused before the stream stopped).
        ts = np.arange(20) * 0.002
        jump = np.tile(here, (20, 1))
        jump[10:, 0] += 0.005
        zeros = np.zeros_like(jump)
        with pytest.raises(live.ReferenceRejected) as caught:
            conn.send_reference(ts, jump, zeros, zeros, rate=500.0)
            conn.wait_reference(timeout=10)
        jumped = caught.value
        assert jumped.reason == "discontinuous" and jumped.index == 0 and jumped.value > jumped.limit
        if conn.reference_skipped == 0:
            assert jumped.t == pytest.approx(ts[10])
        else:  # a starved stream skipped samples: the first sent after the jump was refused
            assert ts[10] - 1e-9 <= jumped.t <= ts[-1] + 1e-9, (jumped, conn.reference_skipped)
        # Not finite: refused here, nothing sent (the daemon's count does not move).
        with pytest.raises(live.ReferenceRejected) as e:
            conn.send_reference(one, np.array([[np.nan, 0.0, 0.0]]))
        assert (e.value.reason, e.value.index) == ("not-finite", 0)
        with pytest.raises(live.ReferenceRejected) as e:
            conn.send_reference(one, here[None, :], np.array([[0.0, 0.0, np.inf]]))
        assert (e.value.reason, e.value.index) == ("not-finite", 5)  # the daemon's numbering: velocity β
        with pytest.raises(ValueError, match="shape"):
            conn.send_reference(one, here)
        # After the refusals the daemon still holds the last accepted reference.
        np.testing.assert_allclose(conn.latest(1)["reference_position"][-1], pos[-1], atol=1e-12)
        # The stream stopped when the client saw the refusal; on a loaded machine it may have
        # sent a few more samples by then, each refused too (discontinuous against the held
        # position) and counted: between 1 and the 10 samples from the jump on. (A status
        # after the current one: the daemon has seen all of them.)
        st = conn.next_status(conn.status()["sequence"])
        k = st["reference_rejected"] - before - 3
        assert 1 <= k <= 10, st
        # (Sequences follow the ticks, skipped ones included.)
        assert jumped.sequence <= st["reference_rejection"]["sequence"] < jumped.sequence + 10, st


def test_gain_change_takes_effect_at_one_cycle(start) -> None:
    d = start("gains", "", "--rate", "500", "--duration", "6")
    with d.connect() as conn:
        wait_state(conn, "running")
        time.sleep(1.0)
        seq = conn.set_parameters(force_kv=0.4, force_ki=40.0)
        cycle = conn.wait_parameters(seq, timeout=10)
        time.sleep(0.1)
        frames = conn.latest()
        switch = np.flatnonzero(frames["parameter_sequence"] == seq)
        assert switch.size > 0
        k = switch[0]
        # Applied at exactly one cycle boundary: every earlier frame has the old parameters,
        # every later one the new, and the switch is at the status' parameter_cycle.
        assert frames["sequence"][k] == cycle
        assert np.all(frames["parameter_sequence"][:k] != seq)
        assert np.all(frames["parameter_sequence"][k:] == seq)
        # Bumpless: the command's step at the switch is no larger than its usual step. A
        # watchdog wake-up without feedback (a loaded machine) has no command (commanded 0,
        # zero forces): steps are taken between commanded cycles, per cycle.
        cmd = frames["command_force"]
        commanded = np.flatnonzero(frames["commanded"] == 1)
        assert np.array_equal(cmd[frames["commanded"] == 0], np.zeros_like(cmd[frames["commanded"] == 0]))
        assert commanded.size and commanded[-1] >= k and k in commanded
        before = commanded[commanded < k][-21:]  # the 21 commanded cycles before the switch
        steps = np.abs(np.diff(cmd[before], axis=0)).max(axis=1) / np.diff(before)
        switch_step = np.abs(cmd[k] - cmd[before[-1]]).max() / (k - before[-1])
        print(f"\ngain switch at cycle {cycle}: |ΔΓ| {switch_step:.4f} N, the 20 steps before: max {steps.max():.4f} N")
        assert switch_step <= 2 * steps.max() + 0.5, (switch_step, steps)
        # A value out of the controller's range: refused, with the group named.
        bad = conn.set_parameters(force_kv=0.4, force_ki=-1.0)
        with pytest.raises(live.ParameterRejected) as e:
            conn.wait_parameters(bad, timeout=10)
        assert e.value.reason == "invalid-parameter" and e.value.index == 1
        assert conn.status()["parameter_sequence"] == seq
        with pytest.raises(ValueError, match="both"):
            conn.set_parameters(force_kv=0.4)
        with pytest.raises(ValueError, match="shape"):
            conn.set_parameters(force_limit=np.ones(3))


def test_friction_update_at_rest_adds_the_offsets(start) -> None:
    """The friction group over the wire: holding the start pose (no reference sent), the
    desired rates are zero, so from the cycle after the switch the command grows by the
    law's offsets f_0 (c_v 0 + F_c tanh 0 + f_0); a negative Coulomb force is refused by the
    controller with the group's bit (PARAM_FRICTION = 32)."""
    d = start("friction", EXTERNAL, "--rate", "500", "--duration", "4")
    law = np.array([[40.0, 15.0, 1.5], [40.0, 15.0, -2.0], [40.0, 15.0, 0.5], [40.0, 15.0, 3.0]])
    with d.connect() as conn:
        wait_state(conn, "running")
        time.sleep(0.5)
        cycle = conn.wait_parameters(conn.set_parameters(friction=law, friction_smoothing=2e-3), timeout=10)
        time.sleep(0.1)
        frames = conn.latest()
        cmd = frames["command_force"]
        commanded = np.flatnonzero(frames["commanded"] == 1)
        k = np.flatnonzero(frames["sequence"] == cycle)[0]
        before, at, after = commanded[commanded < k][-1], k, commanded[commanded > k][0]
        assert k in commanded
        print(f"\nfriction on at cycle {cycle}: steps {cmd[at] - cmd[before]}, {cmd[after] - cmd[at]} N")
        np.testing.assert_allclose(cmd[at] - cmd[before], 0.0, atol=1e-6)
        np.testing.assert_allclose(cmd[after] - cmd[at], law[:, 2], atol=1e-6)
        # The frame's friction feed-forward is that term: off before, the offsets after.
        np.testing.assert_allclose(frames["friction_feed_forward"][before], 0.0, atol=1e-12)
        np.testing.assert_allclose(frames["friction_feed_forward"][after], law[:, 2], atol=1e-9)
        bad = law.copy()
        bad[1, 1] = -1.0
        with pytest.raises(live.ParameterRejected) as e:
            conn.wait_parameters(conn.set_parameters(friction=bad), timeout=10)
        assert e.value.reason == "invalid-parameter" and e.value.index == 32
        with pytest.raises(ValueError, match="friction array"):
            conn.set_parameters(friction_smoothing=1e-3)
        with pytest.raises(ValueError, match="shape"):
            conn.set_parameters(friction=law[:, :2].copy())
        with pytest.raises(ValueError, match="finite"):
            conn.set_parameters(friction=np.full((4, 3), np.nan))


REMOTE = '[remote]\nstart = "on-request"\nallow_enable = {enable}\nallow_clear_fault = {clear}\n'


def test_requests_follow_the_remote_configuration(start) -> None:
    denied = start("denied", REMOTE.format(enable="false", clear="false"), "--rate", "200", "--duration", "30")
    allowed = start("allowed", REMOTE.format(enable="true", clear="true"), "--rate", "200", "--duration", "30")
    with denied.connect() as conn:
        wait_state(conn, "ready")
        with pytest.raises(live.RequestRejected) as e:
            conn.enable()
        assert e.value.reason == "not-allowed"
        with pytest.raises(live.RequestRejected) as e:
            conn.clear_fault()
        assert e.value.reason == "not-allowed"
        time.sleep(0.3)
        assert conn.status()["state"] == "ready"
        conn.stop()  # always allowed
        wait_state(conn, "safe-stop")
    with allowed.connect() as conn:
        wait_state(conn, "ready")
        conn.enable()
        wait_state(conn, "running")
        with pytest.raises(live.RequestRejected) as e:
            conn.enable()
        assert e.value.reason == "wrong-state"
        conn.stop()
        wait_state(conn, "safe-stop")
        conn.clear_fault()
        wait_state(conn, "ready")


def test_one_steering_client_and_close_leaves_the_daemon_running(start) -> None:
    d = start("close", EXTERNAL, "--rate", "500", "--duration", "5")
    watcher = d.connect()
    first = d.connect()
    wait_state(watcher, "running")
    here = first.latest(1)["reference_position"][-1]
    first.send_reference(np.array([0.0]), here[None, :])
    first.wait_reference(timeout=10)
    second = d.connect()
    with pytest.raises(live.LiveError, match="one steering client"):
        second.send_reference(np.array([0.0]), here[None, :])
    first.close()
    assert first.closed
    with pytest.raises(live.LiveError, match="closed"):
        first.status()
    # The daemon goes on, and the steering services are free again.
    st = watcher.status()
    later = watcher.next_status(st["sequence"], timeout=5)
    assert later["state"] == "running" and later["cycles"] > st["cycles"]
    second.send_reference(np.array([0.0]), here[None, :])
    assert second.wait_reference(timeout=10) == 1
    second.close()
    watcher.close()
    assert d.wait_exit() == 0


STATS = re.compile(r"^jitter\s+p50\s+([\d.]+) µs\s+p99\s+([\d.]+) µs", re.M)
OVERRUNS = re.compile(r"^overruns (\d+)", re.M)
CYCLES = re.compile(r"after (\d+) cycles")


def loop_statistics(output: str) -> dict[str, float]:
    jitter, overruns, cycles = STATS.search(output), OVERRUNS.search(output), CYCLES.search(output)
    assert jitter and overruns and cycles, output
    return {
        "jitter_p99_us": float(jitter.group(2)),
        "overruns": int(overruns.group(1)),
        "cycles": int(cycles.group(1)),
    }


READER = """
import os, signal, sys, pmech
conn = pmech.live.connect(sys.argv[1], domain=sys.argv[2], capacity=100)
conn.status(timeout=30)
print("connected", conn.counts()["cycle"]["received"], flush=True)
os.kill(os.getpid(), signal.SIGSTOP)
"""


def test_a_stalled_reader_does_not_slow_the_loop(start) -> None:
    seconds = "4"
    runs = {}
    for variant in ("without reader", "stalled reader", "without reader again"):
        d = start(variant.replace(" ", "-"), "", "--rate", "1000", "--duration", seconds)
        reader = None
        if variant == "stalled reader":
            reader = subprocess.Popen(
                [sys.executable, "-c", READER, d.prefix, d.domain], stdout=subprocess.PIPE, text=True
            )
            assert reader.stdout is not None
            assert reader.stdout.readline().startswith("connected")
            assert _wait_stopped(reader.pid), "the reader did not stop itself"
        try:
            assert d.wait_exit(120) == 0, d.output()
        finally:
            if reader is not None:
                reader.kill()
                reader.wait()
        runs[variant] = loop_statistics(d.output())
    print("\nloop statistics, 1 kHz, 4 s each:", runs)
    base = [runs["without reader"], runs["without reader again"]]
    stalled = runs["stalled reader"]
    worst_overruns = max(r["overruns"] for r in base)
    worst_p99 = max(r["jitter_p99_us"] for r in base)
    # Tolerant (a shared, loaded machine) but able to fail: a loop that waited for the stalled
    # reader would overrun on (nearly) every cycle and its jitter would grow without bound.
    assert stalled["overruns"] <= worst_overruns + 0.01 * stalled["cycles"] + 5, runs
    assert stalled["jitter_p99_us"] <= 3 * worst_p99 + 500, runs
    assert stalled["cycles"] >= 0.9 * min(r["cycles"] for r in base), runs


def _wait_stopped(pid: int, timeout: float = 30.0) -> bool:
    until = time.monotonic() + timeout
    while time.monotonic() < until:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        if state == "T":
            return True
        time.sleep(0.01)
    return False


def test_invalid_arguments() -> None:
    with pytest.raises(live.LiveError, match="prefix"):
        live.connect("no/slash allowed")
    with pytest.raises(ValueError, match="capacity"):
        live.connect("x", capacity=0)
    with pytest.raises(live.LiveError, match="domain"):
        live.connect("x", domain="d" * 40)


def test_plot_headless_draws_the_frames(start) -> None:
    d = start("plot", "", "--rate", "500", "--duration", "4")
    with d.connect() as conn:
        wait_state(conn, "running")
        time.sleep(0.5)
        fig = live.plot(conn, seconds=0.6, hz=5, window=0.5)
        frames = conn.latest(250)
    err_ax, force_ax, jitter_ax = fig.axes
    assert len(err_ax.lines) == 4 and len(force_ax.lines) == 8 and len(jitter_ax.lines) == 1
    # The plotted joint error is reference_lengths − lengths of the frames (µm).
    y = err_ax.lines[0].get_ydata()
    assert 100 <= len(y) <= 260
    x = np.asarray(err_ax.lines[0].get_xdata())
    # Rows of feedback frames (a watchdog wake-up, feedback_sequence 0, has no measurement) at
    # times seen once.
    t, index, count = np.unique(frames["t"], return_index=True, return_counts=True)
    keep = (count == 1) & (frames["feedback_sequence"][index] != 0)
    t, index = t[keep], index[keep]
    # Compared at times seen once in the plot too: at the plot's window edge a wake-up row can
    # share its time with a frame whose partner the later window no longer holds.
    x_once, x_count = np.unique(x, return_counts=True)
    common = np.isin(x, t) & np.isin(x, x_once[x_count == 1])
    assert common.sum() > 50
    rows = index[np.searchsorted(t, x[common])]
    expected = (frames["reference_lengths"][rows, 0] - frames["lengths"][rows, 0]) * 1e6
    np.testing.assert_allclose(np.asarray(y)[common], expected, rtol=1e-12, atol=1e-9)


FLANK_WALL = Path(__file__).resolve().parents[2] / "examples" / "paths" / "flank_wall.cl"


def test_feed_override_hold_and_resume_on_a_part_program(start) -> None:
    d = start("program", f'[reference]\nsource = "path"\nfile = "{FLANK_WALL}"\n', "--rate", "500")
    with d.connect() as conn:
        wait_state(conn, "running")
        time.sleep(1.0)
        seq = conn.set_parameters(feed_override=50.0)
        conn.wait_parameters(seq, timeout=10)
        time.sleep(0.8)
        conn.feed_hold()
        time.sleep(0.8)
        held = conn.latest(100)
        # Standing on the path: the reference neither moves nor has a velocity.
        assert np.ptp(held["reference_position"], axis=0).max() == 0.0
        assert np.abs(held["reference_velocity"]).max() == 0.0
        conn.feed_resume()
        time.sleep(0.3)
        moving = conn.latest(50)
        assert np.abs(moving["reference_velocity"]).max() > 0.0
        with pytest.raises(ValueError, match="feed_override"):
            conn.set_parameters(feed_override=float("nan"))
        bad = conn.set_parameters(feed_override=200.0)
        with pytest.raises(live.ParameterRejected) as e:
            conn.wait_parameters(bad, timeout=10)
        assert e.value.reason == "invalid-parameter" and e.value.index == 64
    assert d.wait_exit(60) == 0, d.output()
    assert "part program: contour deviation at the tip" in d.output()


def test_feed_requests_without_a_part_program_are_refused(start) -> None:
    d = start("nopath", "", "--rate", "200", "--duration", "3")
    with d.connect() as conn:
        wait_state(conn, "running")
        with pytest.raises(live.RequestRejected) as e:
            conn.feed_hold()
        assert e.value.reason == "no-path"
        seq = conn.set_parameters(feed_override=50.0)
        with pytest.raises(live.ParameterRejected) as e:
            conn.wait_parameters(seq, timeout=10)
        assert e.value.reason == "no-path"
