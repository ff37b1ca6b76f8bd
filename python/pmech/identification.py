"""Dynamic identification (issue 10) from Python, as numpy arrays and a table.

    res = pmech.identify("excite.mcap")                 # a recording of `pm-sim excite`
    res = pmech.identify(pmech.read_mcap("run.mcap"))   # or a Recording read back
    res.estimate, res.sigma, res.names, res.combinations
    res.table                                           # pandas.DataFrame, one row per base parameter
    res.write_params("params.toml")                     # for `pm-sim paper --params`, the daemon
    res = pmech.identify("excite.mcap", consistent=True)  # every body physical (an SDP)
    base = pmech.base_parameters()                      # rank, combinations, the base regressor

The options are those of ``pm-sim identify`` (``cutoff``, ``delay``,
``drive_time_constant``, ``measured_rates``, ``trim``, ``decimation``,
``parallel_cutoff``, ``smoothing_velocity``, ``momentum``: the momentum
form over each hold period, exact under the zero-order hold; ``min_rate``:
the equations near a limb slower than this left out; ``consistent``: the
physically consistent estimate, the weighted least squares constrained to
bodies whose pseudo-inertias are positive semidefinite and to friction
>= 0, as ``pm-sim identify --consistent``); the estimate, its batch-means
standard deviations and the base parameters are pm_sim::identification's.
The table needs ``pandas`` (the ``sweep`` extra).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pmech import _native
from pmech.recording import Recording

__all__ = ["IdentificationResult", "base_parameters", "identify"]

base_parameters = _native.base_parameters


@dataclass(frozen=True)
class IdentificationResult:
    """An identification's estimate as arrays.

    Attributes:
        names: each base parameter as a combination, e.g.
            ``"platform.m + 4.000000 upper.m"`` (r strings).
        estimate: the estimates (r,).
        sigma: their standard deviations (batch-means sandwich) (r,).
        sigma_white: the white-residual ones, for comparison (r,).
        parameter_names: the structured parameters theta (34 strings).
        independent: indices into theta of the base parameters' leading
            members (r,); ``dependent`` the others.
        combinations: K (r, 34 - r), base = theta[independent] + K @ theta[dependent].
        theta: a structured theta (34,) with the estimated base values.
        rank, condition, samples: of the fit.
        consistency: None for the least squares; for ``consistent=True`` a
            dict (``unconstrained`` the least-squares base parameters (r,),
            ``lower_mass``, ``data_cost`` the weighted residual's increase
            in units of its variance, ``unconstrained_physical``,
            ``newton_steps``); ``sigma`` is then the least squares'.
        native: the ``_native.Identification`` (``model()``, ``write_params``).
    """

    names: list[str]
    estimate: NDArray[np.float64]
    sigma: NDArray[np.float64]
    sigma_white: NDArray[np.float64]
    parameter_names: list[str]
    independent: list[int]
    dependent: list[int]
    combinations: NDArray[np.float64]
    theta: NDArray[np.float64]
    rank: int
    condition: float
    samples: int
    consistency: dict[str, Any] | None
    native: _native.Identification

    @property
    def table(self) -> Any:
        """A ``pandas.DataFrame`` indexed by base parameter: estimate, sigma,
        sigma_white and the relative sigma."""
        import pandas as pd  # type: ignore[import-untyped]

        rel = self.sigma / np.maximum(np.abs(self.estimate), np.finfo(float).tiny)
        return pd.DataFrame(
            {
                "estimate": self.estimate,
                "sigma": self.sigma,
                "sigma_white": self.sigma_white,
                "relative_sigma": rel,
            },
            index=pd.Index(self.names, name="base parameter"),
        )

    def model(self) -> tuple[_native.Params, NDArray[np.float64]]:
        """The identified model and the (4, 3) limb friction [viscous, coulomb, offset]."""
        return self.native.model()

    def write_params(self, path: str | os.PathLike[str]) -> None:
        """Writes the params file that ``pm-sim paper --params`` and the daemon load."""
        self.native.write_params(os.fspath(path))


def identify(
    path_or_recording: str | os.PathLike[str] | Recording,
    nominal: _native.Params | None = None,
    **options: Any,
) -> IdentificationResult:
    """Identifies the structured base parameters from an MCAP file or a
    ``Recording`` (``read_mcap``), as ``pm-sim identify``.

    A ``Recording`` carries no limb rates, so ``measured_rates=True`` needs
    the file. Raises ``IdentificationError`` (a ``PmechError``) for an
    unusable recording or a failed estimate, ``ValueError`` for
    ``measured_rates`` with a ``Recording``. ``consistent=True`` returns
    the physically consistent estimate (pm_sim::identification::consistent):
    every body's pseudo-inertia positive semidefinite and friction >= 0,
    instead of the inertias projected to the nearest PSD ones.
    """
    if isinstance(path_or_recording, Recording):
        if options.get("measured_rates"):
            raise ValueError("a Recording has no limb rates: pass the MCAP path for measured_rates=True")
        r = path_or_recording
        native = _native.identify_arrays(
            np.ascontiguousarray(r.t, dtype=np.float64),
            np.ascontiguousarray(r.lengths, dtype=np.float64),
            np.ascontiguousarray(r.command, dtype=np.float64),
            nominal=nominal,
            **options,
        )
    else:
        native = _native.identify_mcap(os.fspath(path_or_recording), nominal=nominal, **options)
    base = native.base
    return IdentificationResult(
        names=native.names,
        estimate=native.estimate,
        sigma=native.sigma,
        sigma_white=native.sigma_white,
        parameter_names=base.parameter_names,
        independent=base.independent,
        dependent=base.dependent,
        combinations=base.combinations,
        theta=native.theta,
        rank=base.rank,
        condition=native.condition,
        samples=native.samples,
        consistency=native.consistency,
        native=native,
    )
