"""A vectorised call equals the stack of single calls, bit for bit, and
releases the GIL."""

from __future__ import annotations

import threading
import time

import numpy as np
import pmech
import pytest
from reference import random_poses

N = 64


@pytest.fixture(scope="module")
def poses() -> np.ndarray:
    return random_poses(np.random.default_rng(30), N)


@pytest.fixture(scope="module")
def rates() -> np.ndarray:
    return np.random.default_rng(31).normal(size=(N, 3))


def stack(results) -> np.ndarray:
    return np.stack([np.asarray(r) for r in results])


def assert_bitwise(batch, singles) -> None:
    batch = np.asarray(batch)
    assert batch.shape[0] == len(singles)
    np.testing.assert_array_equal(batch, stack(singles), strict=True)


def test_array_functions(params, poses, rates):
    for name in ("ik", "inverse_jacobian", "joint_jacobian"):
        f = getattr(pmech, name)
        assert_bitwise(f(params, poses), [f(params, x) for x in poses])
    for name in ("acceleration_bias", "inverse_jacobian_rate"):
        f = getattr(pmech, name)
        assert_bitwise(f(params, poses, rates), [f(params, x, v) for x, v in zip(poses, rates)])
    j0 = pmech.inverse_jacobian(params, poses)
    assert_bitwise(pmech.forward_jacobian(j0), [pmech.forward_jacobian(j) for j in j0])
    rotations = pmech.pose(poses).rotation
    assert_bitwise(
        pmech.task_from_rotation_height(rotations, poses[:, 0].copy(), 1e-12),
        [pmech.task_from_rotation_height(r, float(z), 1e-12) for r, z in zip(rotations, poses[:, 0])],
    )


def test_result_objects(params, poses, rates):
    geometry = pmech.inverse_kinematics(params, poses)
    singles = [pmech.inverse_kinematics(params, x) for x in poses]
    for field in ("lengths", "directions", "base_points", "platform_offsets"):
        assert_bitwise(getattr(geometry, field), [getattr(s, field) for s in singles])
    for field in ("task", "rotation", "position"):
        assert_bitwise(getattr(geometry.pose, field), [getattr(s.pose, field) for s in singles])
        assert_bitwise(getattr(pmech.pose(poses), field), [getattr(pmech.pose(x), field) for x in poses])
    for jp, ones in [
        (pmech.platform_jacobian(poses), [pmech.platform_jacobian(x) for x in poses]),
        (
            pmech.platform_jacobian_rate(poses, rates),
            [pmech.platform_jacobian_rate(x, v) for x, v in zip(poses, rates)],
        ),
    ]:
        assert_bitwise(jp.linear, [o.linear for o in ones])
        assert_bitwise(jp.angular, [o.angular for o in ones])
        assert_bitwise(jp.stacked(), [o.stacked() for o in ones])
    j0 = pmech.inverse_jacobian(params, poses)
    c, ones = pmech.conditioning(j0), [pmech.conditioning(j) for j in j0]
    assert_bitwise(c.sigma_min, [o.sigma_min for o in ones])
    assert_bitwise(c.sigma_max, [o.sigma_max for o in ones])
    assert_bitwise(c.condition_number(), [o.condition_number() for o in ones])
    lengths = pmech.ik(params, poses)
    initial = poses + 0.01
    fk, fks = (
        pmech.forward_kinematics(params, lengths, initial),
        [pmech.forward_kinematics(params, d, x0) for d, x0 in zip(lengths, initial)],
    )
    assert_bitwise(fk.task, [f.task for f in fks])
    assert_bitwise(fk.residual, [f.residual for f in fks])
    assert_bitwise(fk.residual_norm(), [f.residual_norm() for f in fks])
    np.testing.assert_array_equal(fk.iterations, [f.iterations for f in fks])
    assert_bitwise(fk.limbs.directions, [f.limbs.directions for f in fks])


def test_single_results_have_item_shapes(params, poses):
    x = poses[0]
    assert pmech.ik(params, x).shape == (4,)
    assert pmech.inverse_jacobian(params, x).shape == (4, 3)
    assert pmech.joint_jacobian(params, x).shape == (4, 6)
    assert pmech.platform_jacobian(x).stacked().shape == (6, 3)
    assert pmech.forward_jacobian(pmech.inverse_jacobian(params, x)).shape == (3, 4)
    assert pmech.pose(x).rotation.shape == (3, 3)


def test_batch_of_one_keeps_its_axis(params, poses):
    one = poses[:1]
    assert pmech.ik(params, one).shape == (1, 4)
    assert pmech.inverse_jacobian(params, one).shape == (1, 4, 3)
    assert pmech.conditioning(pmech.inverse_jacobian(params, one)).sigma_min.shape == (1,)
    assert pmech.forward_kinematics(params, pmech.ik(params, one), one[0]).iterations.shape == (1,)


def test_empty_batches(params):
    empty = np.zeros((0, 3))
    assert pmech.ik(params, empty).shape == (0, 4)
    assert pmech.inverse_jacobian(params, empty).shape == (0, 4, 3)
    assert pmech.inverse_kinematics(params, empty).directions.shape == (0, 4, 3)
    assert pmech.conditioning(np.zeros((0, 4, 3))).sigma_min.shape == (0,)
    pmech.check_stroke(params, np.zeros((0, 4)))


def test_outputs_are_fresh_arrays(params, poses):
    x = poses.copy()
    d1 = pmech.ik(params, x)
    d1[:] = 0.0
    np.testing.assert_array_equal(pmech.ik(params, x)[0], pmech.ik(params, x[0]))
    np.testing.assert_array_equal(x, poses)  # the input is not written to
    assert d1.flags.c_contiguous and d1.flags.writeable
    # The buffer is a Rust Vec handed over to numpy, not a view of another array.
    assert not isinstance(d1.base, np.ndarray)


def test_vectorised_calls_release_the_gil(params):
    """While a long vectorised call runs in another thread, this thread keeps
    running: the longest pause it sees is a small part of the call. With the
    GIL held for the call, the pause would be the whole call."""
    x = np.tile(np.array([0.7, 0.2, -0.1]), (400_000, 1))
    worker = threading.Thread(target=pmech.ik, args=(params, x))
    stamps = [time.perf_counter()]
    worker.start()
    while worker.is_alive():
        stamps.append(time.perf_counter())
    worker.join()
    call = stamps[-1] - stamps[0]
    longest_pause = float(np.max(np.diff(stamps)))
    assert call > 0.02, "the call is too short to tell"
    assert longest_pause < 0.5 * call, (longest_pause, call)
