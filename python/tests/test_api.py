"""The package surface: stubs match the module, everything public is
documented, the package docstring's example runs."""

from __future__ import annotations

import doctest
import inspect
import subprocess
import sys
from pathlib import Path

import pmech
import pmech._native as native

CONSTANTS = {"LIMBS", "COS_ALPHA_MIN", "SIGMA_MIN_SINGULAR", "__version__"}
PURE_PYTHON = {"Recording", "read_mcap", "plot_sweep_map", "sweep", "sweep_read_csv", "live"}
PURE_PYTHON |= {"IdentificationResult", "identify", "Calibration", "calibrate"}


def test_stubtest(tmp_path: Path):
    """mypy's stubtest: _native.pyi has every name, signature and property of the module."""
    result = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "pmech"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_package_reexports_the_module():
    assert sorted(set(pmech.__all__) - PURE_PYTHON) == sorted(native.__all__)
    assert PURE_PYTHON <= set(pmech.__all__)
    for name in native.__all__:
        assert getattr(pmech, name) is getattr(native, name)
    assert pmech.__version__ == "0.1.0"
    assert (pmech.LIMBS, pmech.COS_ALPHA_MIN, pmech.SIGMA_MIN_SINGULAR) == (4, 1e-3, 1e-9)


def test_everything_public_has_a_docstring():
    missing = []
    for name in pmech.__all__:
        if name in CONSTANTS:
            continue
        obj = getattr(pmech, name)
        if not (obj.__doc__ or "").strip():
            missing.append(name)
        if inspect.isclass(obj) and not issubclass(obj, BaseException):
            for attr, value in vars(obj).items():
                if not attr.startswith("_") and not (getattr(value, "__doc__", None) or "").strip():
                    missing.append(f"{name}.{attr}")
    assert not missing


def test_signatures_are_introspectable():
    assert str(inspect.signature(pmech.forward_kinematics)) == "(params, lengths, initial, options=None)"
    assert str(inspect.signature(pmech.ik)) == "(params, x)"
    assert "step_tolerance=" in str(inspect.signature(pmech.FkOptions))
    assert str(inspect.signature(pmech.Params)).startswith("(*, base_radius, platform_radius,")


def test_results_are_not_constructible():
    for cls in (
        pmech.Pose,
        pmech.LimbGeometry,
        pmech.PlatformJacobian,
        pmech.Conditioning,
        pmech.ForwardKinematics,
        pmech.Distribution,
        pmech.SimulationResult,
        pmech.Measurement,
        pmech.MeasurementBatch,
    ):
        try:
            cls()
        except TypeError:
            continue
        raise AssertionError(f"{cls.__name__}() should raise TypeError")


def test_package_docstring_example():
    failures, tests = doctest.testmod(pmech, verbose=False)
    assert tests > 0 and failures == 0


def test_reprs(params):
    import numpy as np

    x = np.array([0.7, 0.1, 0.0])
    assert repr(pmech.pose(x)).startswith("Pose(task=array([0.7, 0.1, 0. ]), rotation=array(")
    assert repr(pmech.inverse_kinematics(params, x)).startswith("LimbGeometry(pose=Pose(")
    assert repr(pmech.platform_jacobian(x)).startswith("PlatformJacobian(linear=")
    assert repr(pmech.conditioning(pmech.inverse_jacobian(params, x))).startswith("Conditioning(sigma_min=0.")
    fk = pmech.forward_kinematics(params, pmech.ik(params, x), x)
    assert repr(fk).startswith("ForwardKinematics(task=array([0.7, 0.1, 0. ]), residual=array([")


def test_readme_example_runs(capsys):
    """The Python blocks of python/README.md run as written."""
    readme = (Path(__file__).parents[1] / "README.md").read_text(encoding="utf-8")
    blocks = [b.split("```", 1)[0] for b in readme.split("```python\n")[1:]]
    assert blocks
    for block in blocks:
        exec(compile(block, "python/README.md", "exec"), {})  # noqa: S102
    assert capsys.readouterr().out
