//! Kinematic calibration from Python (pm_sim::calibration): the joint
//! geometry from measured lengths and external pose measurements, by
//! weighted Levenberg–Marquardt; ``pmech.calibrate`` wraps it in a ``Calibration`` with a table.

use numpy::{IntoPyArray, PyArray1};
use pm_sim::calibration::{CalibrationError, Geometry, Noise, PoseMeasurement, geometric_names};
use pm_sim::scenario::Preset;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::array::{read, read_like};
use crate::errors::{guarded, to_py_err};
use crate::params::PyParams;

fn array<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    v.into_pyarray(py)
}

/// Calibrates the joint geometry (pm_sim::calibration::calibrate) from
/// ``lengths`` (N, 4) measured limb lengths (m) and ``poses`` (N, 3)
/// externally measured task coordinates ``[z, alpha, beta]`` (m, rad) of
/// the same instants, with the GIL released.
///
/// The 28 parameters (``names``): base joints ``b1.x`` … ``b4.z`` (m,
/// B-xyz), platform joints ``a1.x`` … ``a4.z`` (m, A-uvw), length offsets
/// ``o1`` … ``o4`` (m). Identifiability is assessed at ``params``' geometry,
/// the fit starts at ``start`` (28 values; default that geometry). Noise
/// (standard deviations) defaults to the realistic preset's sensors: a
/// 1 µm encoder (1e-6/√12 m), vision 2e-5 m and 1e-4 rad.
///
/// Returns a dict: ``names`` (list), ``nominal``, ``estimate``, ``sigma``
/// (NaN where not identifiable) and ``identifiable`` (bool), each (28,);
/// ``singular_values`` (28,), ``rank``, ``unidentifiable`` (list),
/// ``residual_rms`` (before, after; m), ``chi2_dof``, ``iterations``,
/// ``measurements``.
///
/// Raises:
///     TypeError, ValueError: an argument is not a float64 array of shape
///         (N, 4) / (N, 3) with the same N, or ``start`` not (28,).
///     CalibrationError: too few measurements (fewer than 7), a value that
///         is not finite, a negative noise level, or an invalid pose
///         (``row`` names the measurement).
#[pyfunction]
#[pyo3(signature = (lengths, poses, *, params=None, start=None, sigma_length=None, sigma_height=None, sigma_angle=None))]
#[allow(
    clippy::too_many_arguments,
    reason = "one keyword argument per noise level"
)]
fn calibrate_geometry<'py>(
    py: Python<'py>,
    lengths: &Bound<'py, PyAny>,
    poses: &Bound<'py, PyAny>,
    params: Option<PyRef<'py, PyParams>>,
    start: Option<Vec<f64>>,
    sigma_length: Option<f64>,
    sigma_height: Option<f64>,
    sigma_angle: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = read::<4, 1>("lengths", lengths)?;
    if !d.batched {
        return Err(PyValueError::new_err(
            "lengths must have shape (N, 4): one row per measurement",
        ));
    }
    let x = read_like::<3, 1, _>("poses", poses, "lengths", &d)?;
    let design = params.map_or_else(pm_core::Params::paper, |p| p.0);
    let nominal = Geometry::nominal(&design);
    let start = match start {
        None => nominal,
        Some(v) => Geometry::from_slice(&v).ok_or_else(|| {
            PyValueError::new_err(format!("start must have 28 values, got {}", v.len()))
        })?,
    };
    let realistic = Noise::of_preset(Preset::Realistic);
    let noise = Noise {
        length: sigma_length.unwrap_or(realistic.length),
        height: sigma_height.unwrap_or(realistic.height),
        angle: sigma_angle.unwrap_or(realistic.angle),
    };
    let data: Vec<PoseMeasurement> = d
        .items
        .iter()
        .zip(&x.items)
        .map(|(l, t)| PoseMeasurement {
            task: *t,
            lengths: *l,
        })
        .collect();
    let cal = guarded(py, true, || {
        pm_sim::calibration::calibrate(&design, &start, &data, &noise)
    })?
    .map_err(|e| {
        let row = match e {
            CalibrationError::Pose(k)
            | CalibrationError::NotFinite(k)
            | CalibrationError::ForwardKinematics(k) => Some(k),
            CalibrationError::TooFew(_) | CalibrationError::Noise => None,
        };
        to_py_err(py, &e, row)
    })?;
    let out = PyDict::new(py);
    out.set_item("names", geometric_names())?;
    out.set_item("nominal", array(py, nominal.to_array().to_vec()))?;
    out.set_item("estimate", array(py, cal.geometry.to_array().to_vec()))?;
    let sigma = cal.std_dev.iter().map(|s| s.unwrap_or(f64::NAN)).collect();
    out.set_item("sigma", array(py, sigma))?;
    let identifiable: Vec<bool> = cal.std_dev.iter().map(Option::is_some).collect();
    out.set_item("identifiable", identifiable.into_pyarray(py))?;
    out.set_item("singular_values", array(py, cal.singular_values.clone()))?;
    out.set_item("rank", cal.rank)?;
    out.set_item("unidentifiable", cal.unidentifiable.clone())?;
    out.set_item("residual_rms", cal.residual_rms)?;
    out.set_item("chi2_dof", cal.chi2_dof)?;
    out.set_item("iterations", cal.iterations)?;
    out.set_item("measurements", cal.measurements)?;
    Ok(out)
}

/// Adds the calibration function.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(calibrate_geometry, m)?)?;
    Ok(())
}
