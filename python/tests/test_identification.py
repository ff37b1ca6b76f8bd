"""Dynamic identification from Python (pm_sim::identification): the base
regressor against pmech's own dynamics, a recorded excitation run of the
``pm-sim excite`` command identified from its MCAP file and from the
``Recording`` read back, the table and the params file, the error paths."""

from __future__ import annotations

import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pmech
import pytest

import needs

ROOT = Path(__file__).resolve().parents[2]
MASS_SUM = "platform.m + 4.000000 upper.m"


@pytest.fixture(scope="module")
def base() -> pmech.BaseParameters:
    return pmech.base_parameters()


def test_base_regressor_reproduces_pmech_task_force(base):
    """Y_1(X, Xd, Xdd) @ beta(theta_true) = the exact model's task force
    (pmech.task_force), at random motions: two formulations (regressor vs
    Newton-Euler/Lagrange dynamics) agree."""
    params = pmech.Params.paper()
    beta = base.values(pmech.structured_parameters(params))
    rng = np.random.default_rng(4)
    for _ in range(20):
        x = np.array([rng.uniform(0.6, 0.8), rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4)])
        xd = rng.uniform(-1.0, 1.0, 3)
        xdd = rng.uniform(-5.0, 5.0, 3)
        y1 = base.regressor(x, xd, xdd)
        assert y1.shape == (3, base.rank)
        want = pmech.task_force(params, x, xd, xdd, model="exact")
        np.testing.assert_allclose(y1 @ beta, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_base_parameters_structure(base):
    assert base.rank == 26 and len(base.names) == 26
    assert len(base.parameter_names) == 34
    assert sorted(base.independent + base.dependent) == list(range(34))
    assert base.combinations.shape == (26, 8)
    assert MASS_SUM in base.names
    # beta = theta[P1] + K theta[P2], checked by hand on a random theta.
    theta = np.random.default_rng(1).normal(size=34)
    beta = theta[base.independent] + base.combinations @ theta[base.dependent]
    np.testing.assert_allclose(base.values(theta), beta, rtol=1e-14, atol=1e-14)
    standard = pmech.base_parameters(parameterisation="standard")
    assert standard.rank == 51 and len(standard.parameter_names) == 102
    with pytest.raises(ValueError, match="theta must have shape"):
        base.values(np.zeros(3))
    with pytest.raises(ValueError, match="parameterisation"):
        pmech.base_parameters(parameterisation="minimal")


@pytest.fixture(scope="module")
def excitation(tmp_path_factory) -> Path:
    """A 20 s ideal excitation run with a +20 % payload, by ``pm-sim excite``
    (the plant integrated by Dormand-Prince 5, 4 steps per period: a
    reference recording for the 1e-6 bar)."""
    needs.cargo_and_pm_sim()
    path = tmp_path_factory.mktemp("ident") / "excite.mcap"
    subprocess.run(
        ["cargo", "run", "--release", "--quiet", "-p", "pm-sim", "--", "excite", "--duration", "20",
         "--payload", "1.2", "--integrator", "dp5", "--substeps", "4", "--out", str(path)],
        cwd=ROOT,
        check=True,
        capture_output=True,
    )
    return path


def true_mass_sum() -> float:
    p = pmech.Params.paper()
    return 1.2 * p.platform_mass + 4.0 * p.upper_mass


def test_recorded_excitation_recovers_the_mass_sum(excitation, tmp_path):
    res = pmech.identify(excitation, cutoff=None, measured_rates=True)
    j = res.names.index(MASS_SUM)
    assert res.estimate.shape == res.sigma.shape == res.sigma_white.shape == (26,)
    assert res.combinations.shape == (26, 8) and res.theta.shape == (34,)
    assert abs(res.estimate[j] - true_mass_sum()) <= 1e-6 * true_mass_sum()
    assert np.all(res.sigma > 0) and np.all(np.isfinite(res.sigma))
    # The Recording read back (no rates: differentiated lengths) agrees.
    rec = pmech.identify(pmech.read_mcap(excitation), cutoff=None)
    assert abs(rec.estimate[j] - true_mass_sum()) <= 1e-4 * true_mass_sum()
    table = res.table
    assert list(table.columns) == ["estimate", "sigma", "sigma_white", "relative_sigma"]
    assert table.loc[MASS_SUM, "estimate"] == res.estimate[j]
    # The params file holds a model with that mass sum.
    out = tmp_path / "params.toml"
    res.write_params(out)
    doc = tomllib.loads(out.read_text())
    m = doc["platform"]["mass"] + 4.0 * doc["upper"]["mass"]
    assert abs(m - res.estimate[j]) <= 1e-9 * m
    model, friction = res.model()
    assert abs(model.platform_mass + 4 * model.upper_mass - m) <= 1e-9 * m
    assert friction.shape == (4, 3)


def test_momentum_form_recovers_every_base_parameter(excitation):
    """Noise-free: the momentum form over the hold periods (momentum=True)
    recovers every base parameter of the +20 % payload plant to 1e-6
    relative (0.01 floor for the zero ones: no friction, no offsets); the
    differentiated form on the same file is limited by the zero-order hold."""
    p = pmech.Params.paper()
    values = p.values()
    values.update(platform_mass=1.2 * p.platform_mass, platform_inertia=1.2 * p.platform_inertia)
    plant = pmech.Params(**values)
    res = pmech.identify(excitation, cutoff=None, measured_rates=True, momentum=True)
    truth = res.native.base.values(pmech.structured_parameters(plant))
    rel = np.abs(res.estimate - truth) / np.maximum(np.abs(truth), 1e-2)
    assert rel.max() <= 1e-6, dict(zip(res.names, rel))
    diff = pmech.identify(excitation, cutoff=None, measured_rates=True)
    assert (np.abs(diff.estimate - truth) / np.maximum(np.abs(truth), 1e-2)).max() > 10 * rel.max()


def pseudo_inertias(model: pmech.Params) -> list[np.ndarray]:
    """Each body's 4x4 pseudo-inertia [[tr(I)/2 1 - I, h], [h^T, m]] about
    its reference point (platform at A, lower sublimb at B_i, upper at A_i,
    limb frame), from the model's centre-of-mass values by the parallel
    axis theorem, in numpy (independent of pm_sim)."""
    out = []
    for m, c, ic in [
        (model.platform_mass, np.zeros(3), model.platform_inertia),
        (model.lower_mass, np.array([0.0, 0.0, model.lower_com]), model.lower_inertia),
        (model.upper_mass, np.array([0.0, 0.0, -model.upper_com]), model.upper_inertia),
    ]:
        io = np.asarray(ic) + m * (c @ c * np.eye(3) - np.outer(c, c))
        j = np.zeros((4, 4))
        j[:3, :3] = 0.5 * np.trace(io) * np.eye(3) - io
        j[:3, 3] = j[3, :3] = m * c
        j[3, 3] = m
        out.append(j)
    return out


def test_consistent_estimate_is_physical_and_recovers_the_truth(excitation):
    """consistent=True (the semidefinite program): on noise-free data from a
    physical plant it is the least squares, so every base parameter within
    1e-6 of the truth as above, and every body's pseudo-inertia (numpy's
    eigenvalues) positive semidefinite."""
    p = pmech.Params.paper()
    values = p.values()
    values.update(platform_mass=1.2 * p.platform_mass, platform_inertia=1.2 * p.platform_inertia)
    plant = pmech.Params(**values)
    res = pmech.identify(excitation, cutoff=None, measured_rates=True, momentum=True, consistent=True)
    truth = res.native.base.values(pmech.structured_parameters(plant))
    rel = np.abs(res.estimate - truth) / np.maximum(np.abs(truth), 1e-2)
    assert rel.max() <= 1e-6, dict(zip(res.names, rel))
    info = res.consistency
    assert info is not None and info["unconstrained"].shape == (26,)
    assert set(info) == {"unconstrained", "lower_mass", "data_cost", "unconstrained_physical", "newton_steps"}
    assert info["data_cost"] >= 0.0 and info["lower_mass"] > 0.0
    model, friction = res.model()
    for j in pseudo_inertias(model):
        e = np.linalg.eigvalsh(j)
        assert e.min() >= -1e-9 * e.max(), e
    assert np.all(friction[:, :2] >= 0.0)
    assert pmech.identify(excitation, cutoff=None, measured_rates=True, momentum=True).consistency is None


def test_identify_errors(tmp_path):
    with pytest.raises(pmech.IdentificationError, match="missing.mcap"):
        pmech.identify(tmp_path / "missing.mcap")
    t = np.arange(5) * 1e-3
    with pytest.raises(pmech.IdentificationError, match="joint and"):
        pmech._native.identify_arrays(t, np.full((5, 4), 0.7), np.zeros((5, 4)))
    with pytest.raises(ValueError, match="forces must have shape"):
        pmech._native.identify_arrays(t, np.full((5, 4), 0.7), np.zeros((4, 4)))
    n = 3000
    t = np.arange(n) * 1e-3
    with pytest.raises(pmech.IdentificationError, match="decimation"):
        pmech._native.identify_arrays(t, np.full((n, 4), 0.7), np.zeros((n, 4)), decimation=0)
    skewed = t.copy()
    skewed[100] += 5e-4
    with pytest.raises(pmech.IdentificationError, match="uniform"):
        pmech._native.identify_arrays(skewed, np.full((n, 4), 0.7), np.zeros((n, 4)))
    empty = pmech.Recording(
        t=t, task=np.zeros((n, 3)), task_d=np.zeros((n, 3)), lengths=np.full((n, 4), 0.7),
        lengths_d=np.zeros((n, 4)), command=np.zeros((n, 4)), desired_forces=np.zeros((n, 4)),
        measured_force=np.zeros(n), friction_feed_forward=np.zeros((n, 4)), drive_lead=np.zeros((n, 4)),
        disturbance=np.zeros((n, 3)), metrics=None, stopped=None, tip=np.zeros((n, 3)),
        tip_d=np.zeros((n, 3)), tip_error=np.zeros(n), axis_error=np.zeros(n), phase_d=None,
        phase=None, contour=None, deviation=None, estimates=None,
    )
    with pytest.raises(ValueError, match="no limb rates"):
        pmech.identify(empty, measured_rates=True)
