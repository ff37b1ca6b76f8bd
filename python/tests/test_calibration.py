"""Kinematic calibration from Python (pmech.calibrate): seeded geometric
errors of a machine generated with pmech's own IK are recovered; wrong
shapes and non-finite values raise ValueError subclasses."""

from __future__ import annotations

import numpy as np
import pmech
import pytest

BLIND = {"b1.x", "b3.x", "a2.y", "a4.y"}


def poses(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.column_stack(
        [rng.uniform(0.6, 0.8, n), rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n)]
    )


def machine(params: pmech.Params, d_base: float, d_platform: float) -> pmech.Params:
    values = params.values()
    values["base_radius"] += d_base
    values["platform_radius"] += d_platform
    return pmech.Params(**values)


def geometry(r_b: float, r_a: float, offsets: np.ndarray) -> np.ndarray:
    """The 28 parameters (pmech names order) of a symmetric machine (SPEC §2 table)."""
    square = lambda r: [0, r, 0, r, 0, 0, 0, -r, 0, -r, 0, 0]  # noqa: E731
    return np.array(square(r_b) + square(r_a) + list(offsets), dtype=np.float64)


def seeded_set(params: pmech.Params, n: int, seed: int):
    rng = np.random.default_rng(seed)
    d_base, d_platform = 0.8e-3, -0.6e-3
    offsets = rng.uniform(-1e-3, 1e-3, 4)
    x = poses(rng, n)
    lengths = pmech.ik(machine(params, d_base, d_platform), x) + offsets
    truth = geometry(params.base_radius + d_base, params.platform_radius + d_platform, offsets)
    return np.ascontiguousarray(lengths), x, truth


def test_seeded_errors_are_recovered_to_1e_8_m(params):
    lengths, x, truth = seeded_set(params, 60, 1)
    cal = pmech.calibrate(lengths, x)
    assert cal.rank == 24
    assert set(cal.unidentifiable) == BLIND
    assert cal.names[0] == "b1.x" and cal.names[-1] == "o4" and len(cal.names) == 28
    assert np.array_equal(cal.nominal, geometry(params.base_radius, params.platform_radius, np.zeros(4)))
    assert cal.residual_rms[0] > 1e-4 and cal.residual_rms[1] < 1e-10
    assert np.max(np.abs(cal.estimate - truth)) < 1e-8
    blind = np.array([n in BLIND for n in cal.names])
    assert np.array_equal(cal.identifiable, ~blind)
    assert np.all(np.isnan(cal.sigma[blind])) and np.all(np.isfinite(cal.sigma[~blind]))
    assert cal.singular_values.shape == (28,)
    assert np.all(np.diff(cal.singular_values) <= 0)
    table = cal.table
    rows = table.to_dict("records") if hasattr(table, "to_dict") else table
    assert [r["parameter"] for r in rows] == cal.names
    assert rows[4]["estimate"] == pytest.approx(truth[4], abs=1e-8)


def test_noisy_set_estimates_within_their_sigma(params):
    lengths, x, truth = seeded_set(params, 200, 2)
    rng = np.random.default_rng(3)
    sd, sz, sa = 1e-6, 2e-5, 1e-4
    noisy_lengths = lengths + rng.normal(0, sd, lengths.shape)
    noisy_x = x + rng.normal(0, 1, x.shape) * np.array([sz, sa, sa])
    cal = pmech.calibrate(noisy_lengths, noisy_x, sigma_length=sd, sigma_height=sz, sigma_angle=sa)
    ok = cal.identifiable
    z = np.abs(cal.estimate[ok] - truth[ok]) / cal.sigma[ok]
    assert np.max(z) < 4.5, np.max(z)
    assert 0.7 < cal.chi2_dof < 1.4
    # A second fit started at the first estimate lands in the same place.
    again = pmech.calibrate(noisy_lengths, noisy_x, start=cal.estimate, sigma_length=sd, sigma_height=sz, sigma_angle=sa)
    assert np.max(np.abs(again.estimate - cal.estimate)) < 1e-9


def test_wrong_shapes_and_non_finite_values_raise_value_errors(params):
    lengths, x, _ = seeded_set(params, 20, 4)
    with pytest.raises(ValueError, match="lengths"):
        pmech.calibrate(np.ascontiguousarray(lengths[:, :3]), x)
    with pytest.raises(ValueError, match="poses"):
        pmech.calibrate(lengths, np.ascontiguousarray(x[:-1]))
    with pytest.raises(ValueError, match=r"\(N, 4\)"):
        pmech.calibrate(np.ascontiguousarray(lengths[0]), np.ascontiguousarray(x[0]))
    with pytest.raises(ValueError, match="start"):
        pmech.calibrate(lengths, x, start=np.zeros(27))
    bad = lengths.copy()
    bad[7, 2] = np.nan
    with pytest.raises(pmech.CalibrationError) as info:
        pmech.calibrate(bad, x)
    assert info.value.row == 7 and isinstance(info.value, ValueError)
    with pytest.raises(pmech.CalibrationError, match="too few"):
        pmech.calibrate(np.ascontiguousarray(lengths[:3]), np.ascontiguousarray(x[:3]))
    with pytest.raises(pmech.CalibrationError, match="noise"):
        pmech.calibrate(lengths, x, sigma_angle=-1.0)
