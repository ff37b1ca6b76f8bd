//! Dynamic identification from Python (pm_sim::identification): the base
//! parameters of a parameterisation, and the estimate from a recording (an
//! MCAP file or arrays), with the GIL released. `pmech.identify` and
//! `pmech.base_parameters` build on these. The exception
//! `IdentificationError` (a `PmechError`) is defined and registered here.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pm_core::friction::LimbFriction;
use pm_core::regressor::FRICTION_PARAMS;
use pm_core::{JointVector, LIMBS, Params};
use pm_sim::identification::{
    BaseParameters, DataOptions, Formulation, Identification, LimbFrictions, MotionSample,
    identify, stack, standard_names, structured_map, structured_names,
};
use pm_sim::params_file::ParamsFile;
use pm_sim::recording::{ForceSample, JointSample, Recording};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::array::{read, read_one, read_scalars, repr_fields};
use crate::errors::{PmechError, guarded};
use crate::params::PyParams;

pyo3::create_exception!(
    pmech,
    IdentificationError,
    PmechError,
    "Dynamic identification failed (pm_sim::identification::IdentificationError): a\n\
     recording with too few or misaligned samples, a sample whose pose is invalid, too\n\
     few equations, an option out of range, or an estimate that is not a valid model."
);

fn id_err(e: &impl core::fmt::Display) -> PyErr {
    IdentificationError::new_err(e.to_string())
}

fn matrix<'py>(py: Python<'py>, m: &faer::Mat<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// `(4, 3)` rows `[viscous, coulomb, offset]` of limbs 1–4.
fn friction_array<'py>(py: Python<'py>, f: &LimbFrictions) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((LIMBS, FRICTION_PARAMS), |(i, j)| {
        [f[i].viscous, f[i].coulomb, f[i].offset][j]
    })
    .into_pyarray(py)
}

fn read_friction(friction: Option<&Bound<'_, PyAny>>) -> PyResult<LimbFrictions> {
    let mut out = LimbFrictions::default();
    if let Some(obj) = friction {
        let m = read_one::<LIMBS, FRICTION_PARAMS>("friction", obj)?;
        for (i, f) in out.iter_mut().enumerate() {
            *f = LimbFriction {
                viscous: m[(i, 0)],
                coulomb: m[(i, 1)],
                offset: m[(i, 2)],
            };
        }
    }
    Ok(out)
}

/// The base parameters of a parameterisation
/// (pm_sim::identification::BaseParameters): `β = θ[independent] + K
/// θ[dependent]` and `Y θ = Y_1 β`. Returned by ``base_parameters``.
#[pyclass(module = "pmech", name = "BaseParameters", frozen)]
pub(crate) struct PyBaseParameters {
    base: BaseParameters,
    params: Params,
    structured: bool,
    smoothing_velocity: f64,
}

#[pymethods]
impl PyBaseParameters {
    /// Numerical rank r (the number of base parameters).
    #[getter]
    fn rank(&self) -> usize {
        self.base.rank
    }

    /// Each base parameter as a readable combination, e.g.
    /// ``"platform.m + 4.000000 upper.m"``: r strings.
    #[getter]
    fn names(&self) -> Vec<String> {
        (0..self.base.rank).map(|j| self.base.describe(j)).collect()
    }

    /// Names of the original parameters θ (structured: 34, standard: 102).
    #[getter]
    fn parameter_names(&self) -> Vec<String> {
        self.base.names.clone()
    }

    /// Indices into θ of the independent parameters: (r,).
    #[getter]
    fn independent(&self) -> Vec<usize> {
        self.base.independent.clone()
    }

    /// Indices into θ of the others: (p − r,).
    #[getter]
    fn dependent(&self) -> Vec<usize> {
        self.base.dependent.clone()
    }

    /// K: (r, p − r), ``β = θ[independent] + K @ θ[dependent]``.
    #[getter]
    fn combinations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, &self.base.combination)
    }

    /// ``|R_jj| / |R_00|`` of the scaled pivoted QR: (p,).
    #[getter]
    fn pivots<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.base.pivots.clone())
    }

    /// The base values β of a parameter vector θ: (r,).
    ///
    /// Raises:
    ///     ValueError: theta is not a (p,) float64 array.
    fn values<'py>(
        &self,
        py: Python<'py>,
        theta: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = self.base.names.len();
        let theta: Vec<f64> = theta.extract()?;
        if theta.len() != p {
            return Err(PyValueError::new_err(format!(
                "theta must have shape ({p},), got ({},)",
                theta.len()
            )));
        }
        Ok(PyArray1::from_vec(py, self.base.base_values(&theta)))
    }

    /// The base regressor ``Y_1`` (3, r) at a motion (X, Ẋ, Ẍ): ``Y_1 @ β``
    /// is the task force ``J_0ᵀ f_a`` the drives deliver (eq 23, 25, plus
    /// limb friction).
    ///
    /// Raises:
    ///     IdentificationError: an invalid pose or a non-finite motion.
    fn regressor<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
        xdot: &Bound<'py, PyAny>,
        xddot: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let sample = MotionSample {
            t: 0.0,
            task: read_one::<3, 1>("x", x)?,
            rate: read_one::<3, 1>("xdot", xdot)?,
            acceleration: read_one::<3, 1>("xddot", xddot)?,
            forces: JointVector::zeros(),
        };
        let map = self.structured.then(structured_map);
        let (w, _) = stack(
            &self.params,
            &[sample],
            self.smoothing_velocity,
            map.as_ref(),
        )
        .map_err(|e| id_err(&e))?;
        Ok(matrix(py, &self.base.base_columns(&w)))
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_fields(
            "BaseParameters",
            &[
                ("rank", &self.base.rank.into_pyobject(py)?.into_any()),
                (
                    "parameters",
                    &self.base.names.len().into_pyobject(py)?.into_any(),
                ),
            ],
        )
    }
}

/// The base parameters of the structured (34 entries: what a ``Params``
/// and limb friction hold) or the standard (102: ten per body, three per
/// limb) parameterisation on ``params``' geometry, from the column-pivoted
/// QR of the regressor stacked at 400 random motions.
///
/// Args:
///     params: the geometry; default ``Params.paper()``.
///     parameterisation: ``"structured"`` or ``"standard"``.
///     smoothing_velocity: the Coulomb law's ``v_s`` (m/s).
///
/// Raises:
///     ValueError: an unknown parameterisation.
///     IdentificationError: a non-finite or negative smoothing velocity.
#[pyfunction]
#[pyo3(signature = (params=None, parameterisation="structured", smoothing_velocity=1e-3))]
fn base_parameters(
    py: Python<'_>,
    params: Option<&PyParams>,
    parameterisation: &str,
    smoothing_velocity: f64,
) -> PyResult<PyBaseParameters> {
    let params = params.map_or_else(Params::paper, |p| p.0);
    let structured = match parameterisation {
        "structured" => true,
        "standard" => false,
        other => {
            return Err(PyValueError::new_err(format!(
                "parameterisation must be \"structured\" or \"standard\", got {other:?}"
            )));
        }
    };
    let base = guarded(py, true, || {
        let map = structured.then(structured_map);
        let names = if structured {
            structured_names()
        } else {
            standard_names()
        };
        BaseParameters::analyse(&params, map.as_ref(), names, smoothing_velocity)
    })?
    .map_err(|e| id_err(&e))?;
    Ok(PyBaseParameters {
        base,
        params,
        structured,
        smoothing_velocity,
    })
}

/// The structured parameters θ (34,) of a model and its limb friction
/// (pm_sim::identification::structured_parameters).
///
/// Args:
///     params: the model.
///     friction: (4, 3) rows ``[viscous, coulomb, offset]`` of limbs 1–4;
///         default zero.
#[pyfunction]
#[pyo3(signature = (params, friction=None))]
fn structured_parameters<'py>(
    py: Python<'py>,
    params: &PyParams,
    friction: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let friction = read_friction(friction)?;
    Ok(PyArray1::from_vec(
        py,
        pm_sim::identification::structured_parameters(&params.0, &friction),
    ))
}

/// An identification (pm_sim::identification::Identification): the base
/// parameters' estimates with standard deviations. Returned by
/// ``identify_mcap`` and ``identify_arrays``.
#[pyclass(module = "pmech", name = "Identification", frozen)]
pub(crate) struct PyIdentification {
    id: Identification,
    nominal: Params,
    smoothing_velocity: f64,
}

#[pymethods]
impl PyIdentification {
    /// Each base parameter as a readable combination: r strings.
    #[getter]
    fn names(&self) -> Vec<String> {
        (0..self.id.base.rank)
            .map(|j| self.id.base.describe(j))
            .collect()
    }

    /// The estimates β̂: (r,).
    #[getter]
    fn estimate<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.id.estimate.values.clone())
    }

    /// Their standard deviations (batch-means sandwich): (r,).
    #[getter]
    fn sigma<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.id.estimate.std_dev.clone())
    }

    /// The white-residual ``σ̂²(WᵀW)⁻¹`` ones, for comparison: (r,).
    #[getter]
    fn sigma_white<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.id.estimate.std_dev_white.clone())
    }

    /// The base parameters (names, K, indices) of the estimate.
    #[getter]
    fn base(&self) -> PyBaseParameters {
        PyBaseParameters {
            base: self.id.base.clone(),
            params: self.nominal,
            structured: true,
            smoothing_velocity: self.smoothing_velocity,
        }
    }

    /// A structured θ (34,) with the estimated base values, the rest nominal.
    #[getter]
    fn theta<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.id.theta.clone())
    }

    /// ``None`` for the least-squares estimate; for a consistent one
    /// (``consistent=True``; pm_sim::identification::consistent::Consistency)
    /// a dict: ``unconstrained`` (r,) the least-squares base parameters,
    /// ``lower_mass`` (kg) the lower sublimb's mass of the physical model,
    /// ``data_cost`` the weighted residual's increase over the least
    /// squares in units of its variance (Δχ²), ``unconstrained_physical``
    /// whether the least squares was already physical (then unchanged),
    /// ``newton_steps``.
    #[getter]
    fn consistency<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(c) = &self.id.consistency else {
            return Ok(None);
        };
        let out = PyDict::new(py);
        out.set_item(
            "unconstrained",
            PyArray1::from_vec(py, c.unconstrained.clone()),
        )?;
        out.set_item("lower_mass", c.lower_mass)?;
        out.set_item("data_cost", c.data_cost)?;
        out.set_item("unconstrained_physical", c.unconstrained_physical)?;
        out.set_item("newton_steps", c.newton_steps)?;
        Ok(Some(out))
    }

    /// Motion samples used.
    #[getter]
    fn samples(&self) -> usize {
        self.id.samples
    }

    /// Stacked equations.
    #[getter]
    fn rows(&self) -> usize {
        self.id.estimate.rows
    }

    /// Condition number of the weighted, column-scaled base regressor.
    #[getter]
    fn condition(&self) -> f64 {
        self.id.estimate.condition
    }

    /// Residual RMS per task coordinate (N, N·m, N·m): (3,).
    #[getter]
    fn residual_rms<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.id.estimate.residual_rms.to_vec())
    }

    /// Integrated autocorrelation time of the residuals (samples).
    #[getter]
    fn correlation_samples(&self) -> f64 {
        self.id.estimate.correlation_samples
    }

    /// The identified model and limb friction: ``(Params, (4, 3) array)``.
    ///
    /// Raises:
    ///     IdentificationError: the estimate is not a valid model.
    fn model<'py>(&self, py: Python<'py>) -> PyResult<(PyParams, Bound<'py, PyArray2<f64>>)> {
        let (params, friction) = self.id.model(&self.nominal).map_err(|e| id_err(&e))?;
        Ok((PyParams(params), friction_array(py, &friction)))
    }

    /// Writes the params file (pm_sim::params_file) that ``pm-sim paper
    /// --params`` and the daemon's ``[controller] params`` load.
    ///
    /// Raises:
    ///     IdentificationError: the estimate is not a valid model, or the
    ///         file cannot be written.
    fn write_params(&self, path: std::path::PathBuf) -> PyResult<()> {
        ParamsFile::identified(&self.id, &self.nominal)
            .map_err(|e| id_err(&e))?
            .write(&path)
            .map_err(|e| id_err(&e))
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_fields(
            "Identification",
            &[
                ("rank", &self.id.base.rank.into_pyobject(py)?.into_any()),
                ("samples", &self.id.samples.into_pyobject(py)?.into_any()),
                (
                    "condition",
                    &self.id.estimate.condition.into_pyobject(py)?.into_any(),
                ),
            ],
        )
    }
}

#[allow(clippy::too_many_arguments)]
fn options(
    cutoff: Option<f64>,
    delay: usize,
    drive_time_constant: f64,
    measured_rates: bool,
    trim: f64,
    decimation: usize,
    parallel_cutoff: Option<f64>,
    momentum: bool,
    min_rate: Option<f64>,
) -> DataOptions {
    DataOptions {
        cutoff,
        delay,
        drive_time_constant,
        measured_rates,
        trim,
        decimation,
        parallel_cutoff,
        formulation: if momentum {
            Formulation::Momentum
        } else {
            Formulation::Differentiated
        },
        min_rate,
    }
}

fn run(
    py: Python<'_>,
    recording: &Recording,
    nominal: Option<&PyParams>,
    options: &DataOptions,
    smoothing_velocity: f64,
    consistent: bool,
) -> PyResult<PyIdentification> {
    let nominal = nominal.map_or_else(Params::paper, |p| p.0);
    let id = guarded(py, true, || {
        identify(recording, &nominal, options, smoothing_velocity).and_then(|id| {
            if consistent {
                pm_sim::identification::consistent::consistent(&id, &nominal)
            } else {
                Ok(id)
            }
        })
    })?
    .map_err(|e| id_err(&e))?;
    Ok(PyIdentification {
        id,
        nominal,
        smoothing_velocity,
    })
}

/// Identifies the structured base parameters from an MCAP recording
/// (``pm-sim excite``, or the daemon's): as ``pm-sim identify``.
///
/// Args:
///     path: the MCAP file.
///     nominal: geometry and the values that cannot be identified; default
///         ``Params.paper()``.
///     cutoff: zero-phase low-pass of the lengths (Hz), None for none.
///     delay: samples from a measurement to the start of its command's hold.
///     drive_time_constant: the drives' force-loop lag (s).
///     measured_rates: Ẋ from the recorded rates, not differentiated lengths.
///     trim: seconds dropped at each end.
///     decimation: keep every n-th sample.
///     parallel_cutoff: low-pass of the stacked equations (Hz), None for none.
///     momentum: stack the momentum form over each hold period (exact under
///         the zero-order hold with exact rates) instead of the
///         differentiated equations.
///     min_rate: leave out the equations near a sample where a limb moves
///         slower than this (m/s), None for none (differentiated form).
///     smoothing_velocity: the Coulomb law's ``v_s`` (m/s).
///     consistent: the physically consistent estimate
///         (pm_sim::identification::consistent: the weighted least squares
///         constrained to bodies whose pseudo-inertias are PSD and to
///         friction ≥ 0, a semidefinite program) instead of the inertias
///         projected to the nearest PSD ones; as ``pm-sim identify
///         --consistent``.
///
/// Raises:
///     IdentificationError: an unreadable recording or a failed estimate.
#[pyfunction]
#[pyo3(signature = (
    path, nominal=None, cutoff=Some(20.0), delay=0, drive_time_constant=0.0,
    measured_rates=false, trim=1.0, decimation=5, parallel_cutoff=None,
    smoothing_velocity=1e-3, momentum=false, min_rate=None, consistent=false,
), text_signature = "(path, nominal=None, cutoff=20.0, delay=0, drive_time_constant=0.0, \
    measured_rates=False, trim=1.0, decimation=5, parallel_cutoff=None, smoothing_velocity=0.001, \
    momentum=False, min_rate=None, consistent=False)")]
#[allow(clippy::too_many_arguments)]
fn identify_mcap(
    py: Python<'_>,
    path: std::path::PathBuf,
    nominal: Option<&PyParams>,
    cutoff: Option<f64>,
    delay: usize,
    drive_time_constant: f64,
    measured_rates: bool,
    trim: f64,
    decimation: usize,
    parallel_cutoff: Option<f64>,
    smoothing_velocity: f64,
    momentum: bool,
    min_rate: Option<f64>,
    consistent: bool,
) -> PyResult<PyIdentification> {
    let recording = guarded(py, true, || Recording::read(&path))?
        .map_err(|e| id_err(&format!("{}: {e}", path.display())))?;
    let o = options(
        cutoff,
        delay,
        drive_time_constant,
        measured_rates,
        trim,
        decimation,
        parallel_cutoff,
        momentum,
        min_rate,
    );
    run(py, &recording, nominal, &o, smoothing_velocity, consistent)
}

/// Identifies the structured base parameters from arrays: sample times
/// ``t`` (N,), limb lengths (N, 4) and commanded forces (N, 4) on one
/// uniform grid, optionally the limb rates (N, 4; zero if omitted, needed
/// only with ``measured_rates``). The other arguments as ``identify_mcap``.
///
/// Raises:
///     ValueError: arrays of the wrong shape.
///     IdentificationError: misaligned samples or a failed estimate.
#[pyfunction]
#[pyo3(signature = (
    t, lengths, forces, rates=None, nominal=None, cutoff=Some(20.0), delay=0,
    drive_time_constant=0.0, measured_rates=false, trim=1.0, decimation=5,
    parallel_cutoff=None, smoothing_velocity=1e-3, momentum=false, min_rate=None,
    consistent=false,
), text_signature = "(t, lengths, forces, rates=None, nominal=None, cutoff=20.0, delay=0, \
    drive_time_constant=0.0, measured_rates=False, trim=1.0, decimation=5, parallel_cutoff=None, \
    smoothing_velocity=0.001, momentum=False, min_rate=None, consistent=False)")]
#[allow(clippy::too_many_arguments)]
fn identify_arrays(
    py: Python<'_>,
    t: &Bound<'_, PyAny>,
    lengths: &Bound<'_, PyAny>,
    forces: &Bound<'_, PyAny>,
    rates: Option<&Bound<'_, PyAny>>,
    nominal: Option<&PyParams>,
    cutoff: Option<f64>,
    delay: usize,
    drive_time_constant: f64,
    measured_rates: bool,
    trim: f64,
    decimation: usize,
    parallel_cutoff: Option<f64>,
    smoothing_velocity: f64,
    momentum: bool,
    min_rate: Option<f64>,
    consistent: bool,
) -> PyResult<PyIdentification> {
    let d = read::<LIMBS, 1>("lengths", lengths)?;
    if !d.batched {
        return Err(PyValueError::new_err("lengths must have shape (N, 4)"));
    }
    let times = read_scalars("t", t, "lengths", &d)?;
    let f = crate::array::read_like::<LIMBS, 1, _>("forces", forces, "lengths", &d)?;
    let v = match rates {
        Some(r) => crate::array::read_like::<LIMBS, 1, _>("rates", r, "lengths", &d)?.items,
        None => vec![JointVector::zeros(); d.items.len()],
    };
    let zero = JointVector::zeros();
    let recording = Recording {
        joints: (0..d.items.len())
            .map(|k| JointSample::new(times[k], &d.items[k], &d.items[k], &v[k]))
            .collect(),
        forces: (0..d.items.len())
            .map(|k| ForceSample::new(times[k], &f.items[k], &zero, &zero))
            .collect(),
        ..Recording::default()
    };
    let o = options(
        cutoff,
        delay,
        drive_time_constant,
        measured_rates,
        trim,
        decimation,
        parallel_cutoff,
        momentum,
        min_rate,
    );
    run(py, &recording, nominal, &o, smoothing_velocity, consistent)
}

/// Adds the identification functions, classes and exception.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add(
        "IdentificationError",
        m.py().get_type::<IdentificationError>(),
    )?;
    m.add_class::<PyBaseParameters>()?;
    m.add_class::<PyIdentification>()?;
    m.add_function(wrap_pyfunction!(base_parameters, m)?)?;
    m.add_function(wrap_pyfunction!(structured_parameters, m)?)?;
    m.add_function(wrap_pyfunction!(identify_mcap, m)?)?;
    m.add_function(wrap_pyfunction!(identify_arrays, m)?)?;
    Ok(())
}
