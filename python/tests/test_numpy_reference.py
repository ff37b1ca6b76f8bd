"""The plain-numpy inverse kinematics and J_0 of benches/numpy_vs_bindings.py
(the timing comparison in `cargo bench`) against pmech, so the reference
cannot drift: lengths and J_0 on 1000 random poses, and J_0 against central
differences of the reference's own lengths (an independent check that the
numpy J_0 is the Jacobian of the numpy lengths)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pmech
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benches" / "numpy_vs_bindings.py"


@pytest.fixture(scope="module")
def reference():
    spec = importlib.util.spec_from_file_location("numpy_vs_bindings", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_numpy_reference_matches_pmech_on_1000_poses(reference, params):
    x = reference.random_poses(1000, seed=7)
    lengths, j0 = reference.numpy_ik_and_j0(x, params.base_radius, params.platform_radius)
    assert lengths.shape == (1000, 4) and j0.shape == (1000, 4, 3)
    np.testing.assert_allclose(lengths, pmech.ik(params, x), rtol=0, atol=1e-12)
    np.testing.assert_allclose(j0, pmech.inverse_jacobian(params, x), rtol=0, atol=1e-12)


def test_numpy_j0_is_the_derivative_of_the_numpy_lengths(reference, params):
    x = reference.random_poses(50, seed=8)
    rb, ra = params.base_radius, params.platform_radius
    _, j0 = reference.numpy_ik_and_j0(x, rb, ra)
    h = 1e-6
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        plus, _ = reference.numpy_ik_and_j0(x + e, rb, ra)
        minus, _ = reference.numpy_ik_and_j0(x - e, rb, ra)
        np.testing.assert_allclose(j0[:, :, j], (plus - minus) / (2 * h), rtol=0, atol=1e-8)
