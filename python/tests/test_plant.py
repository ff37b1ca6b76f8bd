"""pmech.Plant and pmech.PlantBatch: the pm-sim plant stepped from Python.

The cross-check: a Python loop of Plant and HybridController is simulate_paper's
run, bit for bit (samples and metrics), on both presets; the metrics are
recomputed here in plain Python from the loop's own samples."""

from __future__ import annotations

import math

import numpy as np
import pmech
import pytest

TS = 1e-3


def controller_config(preset: str) -> pmech.HybridConfig:
    """simulate_paper's default controller for the preset (bpnn, wrench-consistent,
    default gains; every compensation of the realistic drives on that preset)."""
    config = pmech.HybridConfig.proposed(pmech.Params.paper())
    return config.compensated(0.002, 1) if preset == "realistic" else config


def python_loop(preset: str, seed: int, duration: float) -> dict[str, np.ndarray]:
    """The scenario runner's loop, written against Plant: measure, control, advance."""
    params = pmech.Params.paper()
    plant = pmech.Plant(preset, seed=seed)
    controller = pmech.HybridController(controller_config(preset))
    rows: dict[str, list] = {k: [] for k in ("t", "task", "lengths", "lengths_d", "command", "desired", "force")}
    rows["preload"], rows["saturated"], rows["infeasible"], rows["task_d"] = [], [], [], []
    m = plant.reset()
    for k in range(round(duration / TS)):
        t = k * TS
        r = pmech.paper_trajectory(t)
        c = controller.step(m.lengths, m.rates, m.force, r.position, r.velocity, r.acceleration, vision=m.vision)
        rows["t"].append(t)
        rows["task"].append(plant.task)
        rows["task_d"].append(r.position)
        rows["lengths"].append(plant.lengths)
        rows["lengths_d"].append(pmech.ik(params, r.position))
        rows["command"].append(c.forces)
        rows["desired"].append(c.status.desired_forces)
        rows["force"].append(m.force)
        rows["preload"].append(c.status.preload)
        rows["saturated"].append(any(c.status.saturated))
        rows["infeasible"].append(c.status.distribution_infeasible)
        m = plant.step(c.forces)
    return {k: np.array(v) for k, v in rows.items()}


def rms(rows: np.ndarray) -> list[float]:
    """pm-sim's running RMS: squares summed in push order, sqrt(sum / n)."""
    sums = [0.0] * rows.shape[1]
    for row in rows:
        for i, x in enumerate(row.tolist()):
            sums[i] += x * x
    return [math.sqrt(s / len(rows)) for s in sums]


def max_abs(rows: np.ndarray) -> list[float]:
    out = [0.0] * rows.shape[1]
    for row in rows:
        out = [max(m, abs(x)) for m, x in zip(out, row.tolist())]
    return out


def metrics_of(run: dict[str, np.ndarray]) -> dict[str, object]:
    """The figures of pm_sim::metrics recomputed from the loop's samples."""
    late = run["t"] >= 1.0 - 1e-12
    e = run["lengths"] - run["lengths_d"]
    return {
        "samples": len(run["t"]),
        "duration": float(run["t"][-1]) + TS,
        "joint_rms_0_5": rms(e),
        "joint_rms_1_5": rms(e[late]),
        "joint_max_1_5": max_abs(e[late]),
        "force_err_rms_1_5": rms((run["command"] - run["desired"])[late]),
        "peak_force": max_abs(run["command"]),
        "force_rms_1_5": rms(run["command"][late]),
        "preload_rms_1_5": rms(run["preload"][late][:, None])[0],
        "task_rms_1_5": rms((run["task_d"] - run["task"])[late]),
        "saturated_samples": int(run["saturated"].sum()),
        "distribution_infeasible_samples": int(run["infeasible"].sum()),
    }


@pytest.mark.parametrize("preset", ["ideal", "realistic"])
def test_a_python_loop_is_simulate_paper_bit_for_bit(preset: str) -> None:
    duration, seed = 1.5, 11
    mine = python_loop(preset, seed, duration)
    run = pmech.simulate_paper(preset=preset, seed=seed, duration=duration, entry="paper")
    assert run.stopped is None
    for name, theirs in [
        ("t", run.t),
        ("task", run.task),
        ("lengths", run.lengths),
        ("lengths_d", run.lengths_d),
        ("command", run.command),
        ("desired", run.desired_forces),
        ("force", run.measured_force),
    ]:
        np.testing.assert_array_equal(mine[name], theirs, err_msg=name)
    mine_metrics = metrics_of(mine)
    theirs_metrics = {k: run.metrics[k] for k in mine_metrics}
    assert mine_metrics == theirs_metrics


def test_the_cross_check_can_fail() -> None:
    """Another seed (realistic: noise) or a controller without the compensations gives
    another run: the bit-for-bit comparison compares something."""
    duration = 0.2
    run = pmech.simulate_paper(preset="realistic", seed=11, duration=duration, entry="paper")
    other = python_loop("realistic", 12, duration)
    assert not np.array_equal(other["command"], run.command)
    assert not np.array_equal(other["force"], run.measured_force)


def test_reset_restarts_the_noise_and_takes_a_pose() -> None:
    plant = pmech.Plant("realistic", seed=3)
    first = [plant.reset().force] + [plant.step(plant.drive_forces).force for _ in range(3)]
    again = [plant.reset().force] + [plant.step(plant.drive_forces).force for _ in range(3)]
    assert first == again
    other = plant.reset(seed=4)
    assert other.force != first[0] and plant.seed == 4
    x0, xdot0 = np.array([0.72, 0.1, -0.05]), np.array([0.0, 0.2, 0.0])
    m = pmech.Plant("ideal").reset(x0=x0, xdot0=xdot0)
    np.testing.assert_allclose(m.lengths, pmech.ik(pmech.Params.paper(), x0), rtol=0, atol=1e-15)
    np.testing.assert_allclose(m.rates, pmech.inverse_jacobian(pmech.Params.paper(), x0) @ xdot0, atol=1e-15)
    assert m.t == 0.0


def test_the_delay_applies_a_command_one_sample_later() -> None:
    """Ideal drives (f_a = sat(u) at once): without the delay the drive holds the
    command at once, with it the previous one (first the static forces)."""
    command = np.array([100.0, 200.0, 300.0, -50.0])
    now = pmech.Plant("ideal")
    hold = now.drive_forces
    now.step(command)
    np.testing.assert_array_equal(now.drive_forces, command)
    late = pmech.Plant("ideal", delay=True)
    late.step(command)
    np.testing.assert_array_equal(late.drive_forces, hold)
    late.step(np.zeros(4))
    np.testing.assert_array_equal(late.drive_forces, command)
    assert late.t == 2 * TS and late.delay and not now.delay


def test_drive_limit_and_options() -> None:
    plant = pmech.Plant("ideal")
    plant.step(np.array([5000.0, -5000.0, 0.0, 0.0]))
    np.testing.assert_array_equal(plant.drive_forces[:2], [plant.force_limit, -plant.force_limit])
    heavy = pmech.Plant("ideal", payload=1.2)
    assert heavy.params.platform_mass == pytest.approx(1.2 * pmech.Params.paper().platform_mass)
    assert pmech.Plant("realistic").delay and not pmech.Plant("ideal").delay
    with pytest.raises(ValueError, match="preset"):
        pmech.Plant("nope")
    with pytest.raises(ValueError, match="friction"):
        pmech.Plant("realistic", friction_scale=-1.0)
    with pytest.raises(pmech.ParamsError):
        pmech.Plant(payload=-1.0)
    with pytest.raises(ValueError, match="sample_time"):
        pmech.Plant(sample_time=0.0)
    with pytest.raises(pmech.PlantError):
        pmech.Plant().reset(x0=np.array([0.7, 3.0, 0.0]))
    # The cutting load (as pm-sim paper --cutting) pushes the platform.
    a, b = pmech.Plant("ideal"), pmech.Plant("ideal", cutting=True)
    for _ in range(20):
        a.step(a.drive_forces)
        b.step(b.drive_forces)
    assert not np.array_equal(a.task, b.task)


def test_bad_commands_raise_the_package_errors() -> None:
    plant = pmech.Plant("realistic")
    plant.reset()
    before = (plant.t, plant.task)
    with pytest.raises(pmech.PlantError, match="not finite"):
        plant.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        plant.step(np.zeros(3))
    with pytest.raises(TypeError, match="float64"):
        plant.step(np.zeros(4, dtype=np.float32))
    assert (plant.t, plant.task.tolist()) == (before[0], before[1].tolist())
    assert issubclass(pmech.PlantError, pmech.PmechError)


def test_a_plant_that_leaves_its_workspace_raises_and_the_interpreter_lives() -> None:
    plant = pmech.Plant("ideal")
    push = np.array([2000.0, -2000.0, 2000.0, -2000.0])
    with pytest.raises(pmech.PlantError):
        for _ in range(20_000):
            plant.step(push)
    assert plant.t < 20.0
    assert plant.reset().t == 0.0  # and it starts again


def test_a_batch_is_n_plants_bit_for_bit() -> None:
    n, steps = 5, 30
    batch = pmech.PlantBatch(n, "realistic", seed=40)
    assert batch.seeds == [40 + i for i in range(n)] and len(batch) == n
    singles = [pmech.Plant("realistic", seed=40 + i) for i in range(n)]
    mb = batch.reset()
    ms = [p.reset() for p in singles]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        np.testing.assert_array_equal(mb.lengths, [m.lengths for m in ms])
        np.testing.assert_array_equal(mb.rates, [m.rates for m in ms])
        np.testing.assert_array_equal(mb.force, [m.force for m in ms])
        np.testing.assert_array_equal(mb.vision_rotation, [m.vision[0] for m in ms])
        np.testing.assert_array_equal(mb.vision_height, [m.vision[1] for m in ms])
        forces = batch.drive_forces + rng.normal(0.0, 20.0, (n, 4))
        mb = batch.step(forces)
        ms = [p.step(f) for p, f in zip(singles, forces)]
    assert mb.ok.all()
    np.testing.assert_array_equal(batch.task, [p.task for p in singles])
    np.testing.assert_array_equal(batch.t, [p.t for p in singles])


def test_a_batch_masks_fails_per_row_and_resets() -> None:
    batch = pmech.PlantBatch(3, "ideal")
    batch.reset()
    forces = np.tile(batch.drive_forces[0], (3, 1))
    forces[1] = [2000.0, -2000.0, 2000.0, -2000.0]
    for _ in range(20_000):
        m = batch.step(forces)
        if not m.ok[1]:
            break
    assert not m.ok[1] and m.ok[0] and m.ok[2]
    assert np.isnan(m.lengths[1]).all()
    assert batch.errors[1] is not None and batch.errors[0] is None
    t_failed = batch.t[1]
    again = batch.step(forces)
    assert not again.ok[1] and batch.t[1] == t_failed  # a failed plant is not stepped
    mask = np.array([False, True, False])
    fresh = batch.reset(mask=mask)
    assert fresh.ok.tolist() == [False, True, False] and batch.errors == [None, None, None]
    assert batch.t.tolist() == [batch.t[0], 0.0, batch.t[2]]
    held = batch.step(forces, mask=np.array([True, False, True]))
    assert held.ok.tolist() == [True, False, True] and batch.t[1] == 0.0


def test_a_batch_refuses_bad_commands() -> None:
    batch = pmech.PlantBatch(4)
    forces = np.zeros((4, 4))
    forces[2, 1] = np.inf
    with pytest.raises(pmech.PlantError) as info:
        batch.step(forces)
    assert info.value.row == 2
    assert batch.t.tolist() == [0.0] * 4  # nothing stepped
    batch.step(forces, mask=np.array([True, True, False, True]))  # the bad row masked out
    for bad in (np.zeros((3, 4)), np.zeros(4), np.zeros((4, 3))):
        with pytest.raises(ValueError, match="shape"):
            batch.step(bad)
    with pytest.raises(ValueError, match="mask"):
        batch.step(np.zeros((4, 4)), mask=np.ones(3, dtype=bool))
    with pytest.raises(ValueError):
        pmech.PlantBatch(0)
    with pytest.raises(pmech.PlantError) as info:
        batch.reset(x0=np.array([[0.7, 0.0, 0.0], [0.7, 0.0, 0.0], [0.7, 3.0, 0.0], [0.7, 0.0, 0.0]]))
    assert info.value.row == 2
