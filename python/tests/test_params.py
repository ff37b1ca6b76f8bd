"""Params: the paper preset (SPEC §5), validation, immutability, pickling."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pmech
import pytest


def test_paper_preset_is_spec_section_5(params):
    assert params.base_radius == 0.2
    assert params.platform_radius == 0.339
    assert params.platform_mass == 12.75
    assert (params.lower_mass, params.upper_mass) == (0.95, 1.1)
    assert (params.lower_com, params.upper_com) == (0.23, 0.22)
    np.testing.assert_allclose(params.platform_inertia, np.diag([0.77, 1.07, 1.83]) * 1e-1, rtol=1e-15)
    np.testing.assert_allclose(params.lower_inertia, np.diag([2.88, 2.89, 0.05]) * 1e-2, rtol=1e-15)
    np.testing.assert_allclose(params.upper_inertia, np.diag([2.65, 2.67, 0.03]) * 1e-2, rtol=1e-15)
    np.testing.assert_array_equal(params.gravity, [0.0, 0.0, -9.807])
    assert (params.stroke_min, params.stroke_max) == (0.45, 1.05)
    r_b, r_a = 0.2, 0.339
    np.testing.assert_array_equal(params.base_points, [[0, r_b, 0], [r_b, 0, 0], [0, -r_b, 0], [-r_b, 0, 0]])
    np.testing.assert_array_equal(params.platform_points, [[0, r_a, 0], [r_a, 0, 0], [0, -r_a, 0], [-r_a, 0, 0]])


def test_values_round_trip(params):
    values = params.values()
    assert list(values) == [
        "base_radius", "platform_radius", "platform_mass", "lower_mass", "upper_mass", "lower_com",
        "upper_com", "platform_inertia", "lower_inertia", "upper_inertia", "stroke_min", "stroke_max", "gravity",
    ]  # fmt: skip
    assert pmech.Params(**values) == params
    changed = pmech.Params(**{**values, "platform_mass": 15.0})
    assert changed.platform_mass == 15.0 and changed != params
    # values() hands out copies: changing them does not change the model.
    values["gravity"][2] = 0.0
    assert params.gravity[2] == -9.807


def test_immutable(params):
    with pytest.raises(AttributeError):
        params.base_radius = 1.0  # type: ignore[misc]
    params.gravity[2] = 0.0  # a copy
    assert params.gravity[2] == -9.807


def test_pickle_and_copy(params):
    assert pickle.loads(pickle.dumps(params)) == params
    assert copy.deepcopy(params) == params
    variant = pmech.Params(**{**params.values(), "stroke_max": 1.2})
    assert pickle.loads(pickle.dumps(variant)).stroke_max == 1.2


BAD_VALUES = [
    ("base_radius", 0.0, "parameter `base_radius` must be > 0, got 0"),
    ("platform_radius", float("nan"), "parameter `platform_radius` is not finite"),
    ("platform_mass", -1.0, "parameter `platform_mass` must be > 0, got -1"),
    ("lower_mass", -1.0, "parameter `lower_mass` must be >= 0, got -1"),
    ("upper_com", 0.5, r"centre-of-mass offset `upper_com` = 0.5 m is outside \[0, stroke_min = 0.45\] m"),
    ("stroke_max", 0.4, "stroke range is empty: min 0.45 m >= max 0.4 m"),
    ("stroke_min", float("inf"), "parameter `stroke_min` is not finite"),
    ("platform_inertia", np.diag([0.1, 0.1, -0.1]), "inertia `platform_inertia` is not symmetric positive"),
    ("upper_inertia", np.array([[0.02, 0.01, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 0.01]]), "inertia `upper_inertia`"),
    ("gravity", np.array([0.0, 0.0, np.inf]), "parameter `gravity` is not finite"),
]


@pytest.mark.parametrize(("name", "value", "message"), BAD_VALUES)
def test_invalid_values_raise_params_error(params, name, value, message):
    with pytest.raises(pmech.ParamsError, match=message) as e:
        pmech.Params(**{**params.values(), name: value})
    assert isinstance(e.value, pmech.PmechError) and isinstance(e.value, ValueError)
    assert e.value.row is None


def test_semidefinite_limb_inertia_is_accepted(params):
    zero_axial = np.diag([0.0288, 0.0289, 0.0])
    assert pmech.Params(**{**params.values(), "lower_inertia": zero_axial}).lower_inertia[2, 2] == 0.0


def test_argument_errors(params):
    values = params.values()
    with pytest.raises(TypeError, match="missing 1 required keyword argument: .gravity."):
        pmech.Params(**{k: v for k, v in values.items() if k != "gravity"})
    with pytest.raises(TypeError, match="unexpected keyword argument"):
        pmech.Params(**values, colour="red")
    with pytest.raises(TypeError):
        pmech.Params(0.2)  # type: ignore[misc]
    with pytest.raises(TypeError):
        pmech.Params(**{**values, "base_radius": "0.2"})
    with pytest.raises(ValueError, match=r"platform_inertia must have shape \(3, 3\), got \(3,\)"):
        pmech.Params(**{**values, "platform_inertia": np.ones(3)})
    with pytest.raises(TypeError, match="gravity must be a numpy.ndarray"):
        pmech.Params(**{**values, "gravity": [0.0, 0.0, -9.81]})
    with pytest.raises(ValueError, match=r"gravity must have shape \(3,\), got \(2, 3\)"):
        pmech.Params(**{**values, "gravity": np.zeros((2, 3))})


def test_repr(params):
    assert repr(params).startswith("Params(base_radius=0.2, platform_radius=0.339, platform_mass=12.75,")
