"""The simulator (pm_sim::scenario) from Python: shapes, agreement with the
``pm-sim paper`` command (its --metrics-json and its MCAP recording, read
back by ``read_mcap``), the error paths."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pmech
import pytest

import needs
from params_file import paper_params

ROOT = Path(__file__).resolve().parents[2]
ARRAYS = ["t", "task", "task_d", "lengths", "lengths_d", "command", "desired_forces", "measured_force"]


def pm_sim(*args: str) -> None:
    """Runs the release build of the pm-sim command (cargo builds it if needed)."""
    needs.cargo_and_pm_sim()
    subprocess.run(
        ["cargo", "run", "--release", "--quiet", "-p", "pm-sim", "--", *args],
        cwd=ROOT,
        check=True,
        capture_output=True,
    )


@pytest.fixture(scope="module")
def short_run() -> pmech.SimulationResult:
    return pmech.simulate_paper(duration=0.2, entry="paper")


def test_shapes_and_reference(short_run):
    r = short_run
    n = 200
    assert r.t.shape == (n,) and r.measured_force.shape == (n,)
    assert r.task.shape == r.task_d.shape == (n, 3)
    for name in ["lengths", "lengths_d", "command", "desired_forces"]:
        assert getattr(r, name).shape == (n, 4)
    np.testing.assert_allclose(r.t, np.arange(n) * 1e-3, atol=1e-15)
    t = r.t  # eq 44
    expected = np.column_stack([0.7 + 0.02 * np.sin(2 * t), np.pi / 6 * np.sin(2 * t), np.pi / 6 * np.cos(2 * t)])
    np.testing.assert_allclose(r.task_d, expected, atol=1e-12)
    np.testing.assert_allclose(r.lengths_d, pmech.ik(pmech.Params.paper(), r.task_d), atol=1e-12)
    assert r.stopped is None
    m = r.metrics
    assert (m["controller"], m["mode"], m["preset"], m["samples"]) == ("bpnn", "wrench-consistent", "ideal", n)
    assert repr(r).startswith("SimulationResult(samples=200, metrics={")


def test_same_options_same_run():
    a = pmech.simulate_paper("pid", "paper-selection", "realistic", duration=0.1, seed=3)
    b = pmech.simulate_paper(controller="pid", mode="paper-selection", preset="realistic", duration=0.1, seed=3)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    c = pmech.simulate_paper("pid", "paper-selection", "realistic", duration=0.1, seed=4)
    assert not np.array_equal(a.lengths, c.lengths)  # the noise seed matters


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"controller": "pid", "preset": "realistic", "gains": "paper", "seed": 7},
        {"mode": "paper-selection", "payload": 1.2},
    ],
)
def test_metrics_equal_the_cli(tmp_path, options):
    duration = 1.0
    args = ["paper", "--duration", str(duration), "--metrics-json", str(tmp_path / "m.json")]
    for key, value in options.items():
        args += [f"--{key}", str(value)]
    pm_sim(*args)
    cli = json.loads((tmp_path / "m.json").read_text(encoding="utf-8"))
    assert pmech.simulate_paper(duration=duration, **options).metrics == cli


# The paper's model (SPEC §5) with the realistic preset's nominal friction, as a params file.
PARAMS_TOML = paper_params(40.0, 15.0, [0.0] * 4)

COMPENSATED = {"compensate": "all", "friction_scale": 1.2, "bandwidth": 70.0, "observer_bandwidth": 120.0}


def test_compensated_run_equals_the_cli(tmp_path):
    """The realistic preset with every compensation and a params file (friction table), a
    plant with 20 % more friction, other bandwidths: the metrics of ``pm-sim paper`` with
    the same options, and its recording's compensation terms, read back by read_mcap."""
    params = tmp_path / "params.toml"
    params.write_text(PARAMS_TOML, encoding="utf-8")
    args = ["paper", "--preset", "realistic", "--duration", "1", "--params", str(params)]
    for key, value in COMPENSATED.items():
        args += [f"--{key.replace('_', '-')}", str(value)]
    pm_sim(*args, "--metrics-json", str(tmp_path / "m.json"), "--out", str(tmp_path / "run.mcap"))
    cli = json.loads((tmp_path / "m.json").read_text(encoding="utf-8"))
    run = pmech.simulate_paper(preset="realistic", duration=1.0, params=params, **COMPENSATED)  # type: ignore[arg-type]
    assert run.metrics == cli
    recording = pmech.read_mcap(tmp_path / "run.mcap")
    for name in [*ARRAYS, "friction_feed_forward", "drive_lead", "disturbance"]:
        np.testing.assert_allclose(getattr(recording, name), getattr(run, name), rtol=1e-12, atol=1e-12, err_msg=name)
    # The terms are the controller's: friction about F_c + c_v |v| once moving, a lead, an estimate.
    assert 14.0 < np.abs(run.friction_feed_forward[500:]).max() < 60.0
    assert np.abs(run.drive_lead).max() > 0.1 and np.abs(run.disturbance).max() > 0.1
    plain = pmech.simulate_paper(preset="realistic", duration=1.0, compensate="none", friction_scale=1.2)
    assert np.array_equal(plain.friction_feed_forward, np.zeros_like(plain.friction_feed_forward))
    assert plain.metrics["joint_rms_0_5"] != run.metrics["joint_rms_0_5"]


def test_mcap_round_trip(tmp_path):
    path = tmp_path / "run.mcap"
    pm_sim("paper", "--duration", "1", "--out", str(path))
    recording = pmech.read_mcap(path)
    run = pmech.simulate_paper(duration=1.0)
    for name in ARRAYS:
        np.testing.assert_allclose(getattr(recording, name), getattr(run, name), rtol=1e-12, atol=1e-12, err_msg=name)
    assert recording.metrics == run.metrics
    assert recording.stopped is None

    # a killed run: the file cut short still reads, up to its last complete sample
    truncated = tmp_path / "cut.mcap"
    data = path.read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    partial = pmech.read_mcap(truncated)
    assert 0 < len(partial.t) < len(run.t)
    assert partial.metrics is None
    k = len(partial.t)
    np.testing.assert_allclose(partial.lengths, run.lengths[:k], rtol=1e-12, atol=1e-12)


def test_read_mcap_errors(tmp_path):
    with pytest.raises(OSError):
        pmech.read_mcap(tmp_path / "missing.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file")
    with pytest.raises(ValueError, match="no /task, /joints or /forces messages"):
        pmech.read_mcap(junk)


def test_errors():
    with pytest.raises(ValueError, match=r'^controller must be one of "bpnn", "pid", "adaptive", got "lqr"$'):
        pmech.simulate_paper("lqr")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="^mode must be one of"):
        pmech.simulate_paper(mode="hybrid")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="^preset must be one of"):
        pmech.simulate_paper(preset="noisy")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="^gains must be one of"):
        pmech.simulate_paper(gains="tuned")  # type: ignore[arg-type]
    with pytest.raises(pmech.SimulationError, match="^duration -1 s is not finite and positive$"):
        pmech.simulate_paper(duration=-1.0)
    with pytest.raises(pmech.SimulationError, match="not finite and positive"):
        pmech.simulate_paper(duration=float("nan"))
    with pytest.raises(pmech.ParamsError):
        pmech.simulate_paper(payload=-1.0)
    with pytest.raises(OverflowError):
        pmech.simulate_paper(seed=-1)
    with pytest.raises(ValueError, match="^compensate: unknown compensation `fast`"):
        pmech.simulate_paper(compensate="friction,fast")
    with pytest.raises(ValueError, match="paper's gains run without compensation"):
        pmech.simulate_paper(gains="paper", compensate="all")
    with pytest.raises(ValueError, match="bandwidth"):
        pmech.simulate_paper(gains="paper", bandwidth=50.0)
    with pytest.raises(ValueError, match="friction scale -1"):
        pmech.simulate_paper(friction_scale=-1.0)
    with pytest.raises(ValueError, match="controller_config replaces"):
        pmech.simulate_paper(controller_config=pmech.HybridConfig.proposed(pmech.Params.paper()), compensate="all")
    with pytest.raises(OSError, match="missing.toml"):
        pmech.simulate_paper(params="missing.toml")
    with pytest.raises(pmech.ControlError, match="bandwidth"):
        pmech.simulate_paper(bandwidth=-1.0)
    with pytest.raises(pmech.SimulationError, match="observer"):
        pmech.simulate_paper(preset="realistic", observer_bandwidth=0.0)


def test_the_gil_is_released_during_a_run():
    import threading

    done = threading.Event()
    ticks = 0
    worker = threading.Thread(target=lambda: (pmech.simulate_paper(duration=5.0), done.set()))
    worker.start()
    while not done.is_set():
        ticks += 1  # runs only if the simulation does not hold the GIL
        done.wait(1e-4)
    worker.join()
    assert ticks > 50  # a 5 s run takes ~0.1 s; one tick is ~0.1 ms


def test_adaptive_estimates_are_recorded(tmp_path: Path) -> None:
    """``/estimates`` of ``pm-sim paper --controller adaptive``, read back by read_mcap,
    are the estimates of the same run stepped from Python (Plant + HybridController),
    sample by sample; a run of another law records none."""
    path = tmp_path / "adaptive.mcap"
    # The paper's entry: the Python loop below starts at rest at X_d(0).
    pm_sim("paper", "--controller", "adaptive", "--payload", "1.5", "--duration", "0.3", "--entry", "paper", "--out", str(path))
    recording = pmech.read_mcap(path)
    assert recording.estimates is not None and recording.estimates.shape == (300, 34)
    params = pmech.Params.paper()
    plant = pmech.Plant("ideal", payload=1.5)
    controller = pmech.HybridController(pmech.HybridConfig.adaptive(params))
    m = plant.reset()
    expected = []
    for k in range(300):
        r = pmech.paper_trajectory(k * 1e-3)
        c = controller.step(m.lengths, m.rates, m.force, r.position, r.velocity, r.acceleration, vision=m.vision)
        expected.append(c.status.estimates)
        m = plant.step(c.forces)
    np.testing.assert_array_equal(recording.estimates, np.array(expected))
    # The payload moves them (the comparison is not of constants).
    assert abs(recording.estimates[-1, 0] - recording.estimates[0, 0]) > 0.1
    plain = tmp_path / "bpnn.mcap"
    pm_sim("paper", "--duration", "0.1", "--out", str(plain))
    assert pmech.read_mcap(plain).estimates is None
