"""Every error path: argument checks (TypeError / ValueError naming the
argument) and pm-core failures (PmechError subclasses with pm-core's message)."""

from __future__ import annotations

import re

import numpy as np
import pmech
import pytest
from reference import HOME

P = pmech.Params.paper()
J0 = pmech.inverse_jacobian(P, HOME)
D = pmech.ik(P, HOME)
R = pmech.pose(HOME).rotation

# (call taking the argument under test, argument name, a valid value, item shape)
ARRAY_ARGUMENTS = [
    (lambda a: pmech.ik(P, a), "x", HOME, (3,)),
    (lambda a: pmech.inverse_kinematics(P, a), "x", HOME, (3,)),
    (lambda a: pmech.pose(a), "x", HOME, (3,)),
    (lambda a: pmech.inverse_jacobian(P, a), "x", HOME, (3,)),
    (lambda a: pmech.joint_jacobian(P, a), "x", HOME, (3,)),
    (lambda a: pmech.platform_jacobian(a), "x", HOME, (3,)),
    (lambda a: pmech.acceleration_bias(P, a, np.zeros(3)), "x", HOME, (3,)),
    (lambda a: pmech.acceleration_bias(P, HOME, a), "xdot", np.zeros(3), (3,)),
    (lambda a: pmech.inverse_jacobian_rate(P, a, np.zeros(3)), "x", HOME, (3,)),
    (lambda a: pmech.inverse_jacobian_rate(P, HOME, a), "xdot", np.zeros(3), (3,)),
    (lambda a: pmech.platform_jacobian_rate(a, np.zeros(3)), "x", HOME, (3,)),
    (lambda a: pmech.platform_jacobian_rate(HOME, a), "xdot", np.zeros(3), (3,)),
    (lambda a: pmech.task_from_rotation_height(a, 0.7, 1e-9), "rotation", R, (3, 3)),
    (lambda a: pmech.forward_jacobian(a), "j0", J0, (4, 3)),
    (lambda a: pmech.conditioning(a), "j0", J0, (4, 3)),
    (lambda a: pmech.check_stroke(P, a), "lengths", D, (4,)),
    (lambda a: pmech.forward_kinematics(P, a, HOME), "lengths", D, (4,)),
    (lambda a: pmech.forward_kinematics(P, D, a), "initial", HOME, (3,)),
    (lambda a: pmech.mass_matrix(P, a), "x", HOME, (3,)),
    (lambda a: pmech.coriolis_matrix(P, HOME, a), "xdot", np.zeros(3), (3,)),
    (lambda a: pmech.coriolis_vector(P, a, np.zeros(3)), "x", HOME, (3,)),
    (lambda a: pmech.task_force(P, HOME, np.zeros(3), a), "xddot", np.zeros(3), (3,)),
    (lambda a: pmech.forward_dynamics(P, HOME, np.zeros(3), a), "tau", np.zeros(4), (4,)),
    (lambda a: pmech.kinetic_energy(P, HOME, a), "xdot", np.zeros(3), (3,)),
    (lambda a: pmech.potential_energy(P, a), "x", HOME, (3,)),
    (lambda a: pmech.minimum_norm(P, HOME, a), "task_force", np.zeros(3), (3,)),
    (lambda a: pmech.null_space(P, a), "x", HOME, (3,)),
    (lambda a: pmech.bounded(P, HOME, np.zeros(3), a, np.full(4, 10.0)), "min", np.full(4, -10.0), (4,)),
    (lambda a: pmech.bounded(P, HOME, np.zeros(3), np.full(4, -10.0), a), "max", np.full(4, 10.0), (4,)),
]
IDS = [f"{i}-{name}" for i, (_, name, _, _) in enumerate(ARRAY_ARGUMENTS)]


def misaligned(value: np.ndarray) -> np.ndarray:
    buffer = bytearray(value.nbytes + 1)
    out = np.ndarray(value.shape, dtype=np.float64, buffer=buffer, offset=1)
    out[...] = value
    return out


@pytest.mark.parametrize(("call", "name", "good", "item"), ARRAY_ARGUMENTS, ids=IDS)
def test_valid_forms_are_accepted(call, name, good, item):
    call(good)
    call(np.ascontiguousarray(good))
    frozen = good.copy()
    frozen.flags.writeable = False  # readonly arrays are fine: inputs are only read
    call(frozen)


@pytest.mark.parametrize(("call", "name", "good", "item"), ARRAY_ARGUMENTS, ids=IDS)
def test_not_an_array(call, name, good, item):
    with pytest.raises(TypeError, match=rf"^{name} must be a numpy.ndarray of float64 with shape .*got list"):
        call(good.tolist())
    with pytest.raises(TypeError, match=rf"^{name} must be a numpy.ndarray .*got NoneType"):
        call(None)


@pytest.mark.parametrize("dtype", [np.float32, np.int64, np.complex128, np.dtype(">f8"), object])
@pytest.mark.parametrize(("call", "name", "good", "item"), ARRAY_ARGUMENTS, ids=IDS)
def test_wrong_dtype(call, name, good, item, dtype):
    with pytest.raises(TypeError, match=rf"^{name} must have dtype float64 \(native byte order\), got "):
        call(good.astype(dtype))


@pytest.mark.parametrize(("call", "name", "good", "item"), ARRAY_ARGUMENTS, ids=IDS)
def test_wrong_shape(call, name, good, item):
    expected = re.escape(f"{name} must have shape ")
    for shape in [(), (2,), (item[0] + 1,), (*item, 1), (1, 1, *item), (5, 2)]:
        if shape == item:
            continue
        with pytest.raises(ValueError, match=expected):
            call(np.zeros(shape))


@pytest.mark.parametrize(("call", "name", "good", "item"), ARRAY_ARGUMENTS, ids=IDS)
def test_not_c_contiguous(call, name, good, item):
    wide = np.zeros((*good.shape[:-1], 2 * good.shape[-1]))
    strided = wide[..., ::2]
    strided[...] = good
    assert not strided.flags.c_contiguous
    with pytest.raises(ValueError, match=rf"^{name} must be C-contiguous"):
        call(strided)
    if good.ndim == 2:
        with pytest.raises(ValueError, match=rf"^{name} must be C-contiguous"):
            call(np.asfortranarray(good))


@pytest.mark.parametrize(("call", "name", "good", "item"), ARRAY_ARGUMENTS, ids=IDS)
def test_misaligned(call, name, good, item):
    bad = misaligned(good)
    assert not bad.flags.aligned and bad.flags.c_contiguous
    with pytest.raises(ValueError, match=rf"^{name} must be aligned"):
        call(bad)


def test_params_argument_type():
    with pytest.raises(TypeError, match="Params"):
        pmech.ik({"base_radius": 0.2}, HOME)  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        pmech.ik(HOME, P)  # type: ignore[arg-type]


def test_second_argument_must_match_first():
    with pytest.raises(ValueError, match=r"^xdot must have shape \(2, 3\) to match x"):
        pmech.acceleration_bias(P, np.tile(HOME, (2, 1)), np.zeros(3))
    with pytest.raises(ValueError, match=r"^xdot must have shape \(3,\) to match x"):
        pmech.platform_jacobian_rate(HOME, np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"^height must have shape \(2,\)"):
        pmech.task_from_rotation_height(np.stack([R, R]), np.array([0.7]), 1e-9)
    with pytest.raises(TypeError, match="^height must be a numpy.ndarray"):
        pmech.task_from_rotation_height(np.stack([R, R]), 0.7, 1e-9)
    with pytest.raises(TypeError, match="^height must be a float for a single rotation, got str"):
        pmech.task_from_rotation_height(R, "0.7", 1e-9)  # type: ignore[arg-type]
    np.testing.assert_array_equal(pmech.task_from_rotation_height(R, np.array(0.7), 1e-9), HOME)


def test_exception_hierarchy():
    assert issubclass(pmech.PmechError, ValueError)
    assert issubclass(pmech.ParamsError, pmech.PmechError)
    assert issubclass(pmech.KinematicsError, pmech.PmechError)
    assert not issubclass(pmech.KinematicsError, pmech.ParamsError)
    assert pmech.PmechError.row is None
    assert pmech.KinematicsError.__module__ == "pmech"
    for cls in (pmech.DynamicsError, pmech.DistributionError, pmech.SimulationError):
        assert issubclass(cls, pmech.PmechError) and not issubclass(cls, pmech.KinematicsError)
        assert cls.__module__ == "pmech"


KINEMATICS_FAILURES = [
    (lambda: pmech.ik(P, np.array([np.nan, 0.0, 0.0])), "input is not finite"),
    (lambda: pmech.ik(P, np.array([0.7, np.inf, 0.0])), "input is not finite"),
    (lambda: pmech.pose(np.array([0.7, 0.0, -np.inf])), "input is not finite"),
    (lambda: pmech.inverse_kinematics(P, np.array([0.7, np.pi / 2, 0.0])), "tilt alpha = 1.57079632679"),
    (lambda: pmech.platform_jacobian(np.array([0.7, -1.5705, 0.0])), r"outside \(-pi/2, pi/2\)"),
    (lambda: pmech.acceleration_bias(P, np.array([0.7, 3.0, 0.0]), np.zeros(3)), "tilt alpha"),
    (lambda: pmech.task_from_rotation_height(np.eye(3) * 1.1, 0.7, 1e-6), "rotation is not of the form"),
    (lambda: pmech.task_from_rotation_height(np.eye(3), np.nan, 1e-6), "input is not finite"),
    (lambda: pmech.task_from_rotation_height(np.eye(3), 0.7, np.nan), "rotation is not of the form"),
    (lambda: pmech.forward_jacobian(np.zeros((4, 3))), "J_0 is singular"),
    (lambda: pmech.check_stroke(P, np.array([0.7, np.nan, 0.7, 0.7])), "input is not finite"),
    (lambda: pmech.forward_kinematics(P, np.full(4, 2.0), HOME), "limb 1 length 2 m is outside the stroke"),
]


@pytest.mark.parametrize(("call", "message"), KINEMATICS_FAILURES)
def test_kinematics_failures(call, message):
    with pytest.raises(pmech.KinematicsError, match=message) as e:
        call()
    assert e.value.row is None


def test_degenerate_limb():
    # With r_A == r_B, the platform at z = 0 lies on the base: every limb has zero length.
    same = pmech.Params(**{**P.values(), "platform_radius": 0.2})
    with pytest.raises(pmech.KinematicsError, match="limb 1 has zero length"):
        pmech.ik(same, np.array([0.0, 0.0, 0.0]))


def test_vectorised_failure_names_the_first_bad_row():
    x = np.tile(HOME, (10, 1))
    x[7, 0] = np.nan
    x[8, 1] = 2.0
    with pytest.raises(pmech.KinematicsError, match=r"^row 7: input is not finite$") as e:
        pmech.ik(P, x)
    assert e.value.row == 7
    with pytest.raises(pmech.KinematicsError) as e:
        pmech.inverse_jacobian(P, x[8:])
    assert e.value.row == 0 and str(e.value).startswith("row 0: tilt alpha = 2 rad")
