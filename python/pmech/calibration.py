"""Kinematic calibration: the joint geometry of the machine from measured
limb lengths and external pose measurements (pm_sim::calibration).

    cal = pmech.calibrate(lengths, poses)      # (N, 4) m and (N, 3) [z, alpha, beta]
    cal.estimate, cal.sigma, cal.singular_values   # numpy arrays
    cal.table                                   # pandas DataFrame (list of dicts without pandas)

The 28 parameters are the base joint centres ``b1.x`` … ``b4.z`` (m,
B-xyz), the platform joint centres ``a1.x`` … ``a4.z`` (m, A-uvw) and a
length offset per limb ``o1`` … ``o4`` (m). Four cannot be found from
lengths and poses (``b1.x``, ``b3.x``, ``a2.y``, ``a4.y``: limbs 1 and 3
stay in x = 0, limbs 2 and 4 perpendicular to v); they keep their nominal
values and are reported in ``unidentifiable``. The command line does the
same: ``pm-sim calibrate set.csv --out params.toml``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pmech import _native


@dataclass(frozen=True)
class Calibration:
    """The result of ``calibrate``; every array has one entry per name."""

    names: list[str]
    nominal: NDArray[np.float64]
    estimate: NDArray[np.float64]
    sigma: NDArray[np.float64]
    """Standard deviation of each estimate (m); NaN where not identifiable."""
    identifiable: NDArray[np.bool_]
    singular_values: NDArray[np.float64]
    """Of the column-scaled identification Jacobian, largest first."""
    rank: int
    unidentifiable: list[str]
    residual_rms: tuple[float, float]
    """RMS length residual before and after (m)."""
    chi2_dof: float
    """Chi-squared per degree of freedom of the weighted fit (about 1 when the noise levels are right)."""
    iterations: int
    measurements: int

    @property
    def table(self) -> Any:
        """Parameter, nominal, estimate, sigma, identifiable: a pandas
        DataFrame if pandas is installed, else a list of dicts."""
        rows = [
            {
                "parameter": n,
                "nominal": float(self.nominal[j]),
                "estimate": float(self.estimate[j]),
                "sigma": float(self.sigma[j]),
                "identifiable": bool(self.identifiable[j]),
            }
            for j, n in enumerate(self.names)
        ]
        try:
            import pandas as pd  # type: ignore[import-untyped]
        except ImportError:
            return rows
        return pd.DataFrame(rows)


def calibrate(
    lengths: NDArray[np.float64],
    poses: NDArray[np.float64],
    *,
    params: _native.Params | None = None,
    start: NDArray[np.float64] | None = None,
    sigma_length: float | None = None,
    sigma_height: float | None = None,
    sigma_angle: float | None = None,
) -> Calibration:
    """Calibrates the joint geometry from ``lengths`` (N, 4) measured limb
    lengths (m) and ``poses`` (N, 3) externally measured ``[z, alpha,
    beta]`` (m, rad) at the same instants: weighted Levenberg-Marquardt,
    identifiability from the singular values of the identification
    Jacobian at ``params``' geometry (default the paper's), starting at
    ``start`` (28 values; default that geometry).

    The noise levels (standard deviations: a length in m, the height in m,
    an angle in rad) weight the fit and give ``sigma``; they default to the
    realistic preset's sensors (a 1 um encoder, vision 20 um and 0.1 mrad).

    Raises:
        TypeError, ValueError: ``lengths`` or ``poses`` is not a float64
            array of shape (N, 4) / (N, 3) with the same N.
        CalibrationError (a ValueError): too few measurements, a value that
            is not finite (``row`` names it), a negative noise level, an
            invalid pose.
    """
    out = _native.calibrate_geometry(
        lengths,
        poses,
        params=params,
        start=None if start is None else [float(v) for v in np.asarray(start, dtype=np.float64)],
        sigma_length=sigma_length,
        sigma_height=sigma_height,
        sigma_angle=sigma_angle,
    )
    return Calibration(
        names=list(out["names"]),
        nominal=out["nominal"],
        estimate=out["estimate"],
        sigma=out["sigma"],
        identifiable=out["identifiable"],
        singular_values=out["singular_values"],
        rank=int(out["rank"]),
        unidentifiable=list(out["unidentifiable"]),
        residual_rms=(float(out["residual_rms"][0]), float(out["residual_rms"][1])),
        chi2_dof=float(out["chi2_dof"]),
        iterations=int(out["iterations"]),
        measurements=int(out["measurements"]),
    )
