//! Velocity Jacobians (eq 3–4), the acceleration bias J̇_0 Ẋ (eq 5–6), the
//! forward Jacobian J_f = J_0⁺ (eq 7, left inverse per SPEC §3) and the
//! conditioning of J_0 (pm_core::jacobian).
//!
//! Where pm-core takes an earlier step's result (`&LimbGeometry`, `&Pose`),
//! the Python function takes what that step is computed from (`params, x`
//! or `x`) and runs it: `inverse_jacobian(params, x)` is
//! `inverse_jacobian(&inverse_kinematics(&params, &x)?)`.

use core::convert::Infallible;

use numpy::PyArrayDyn;
use pm_core::jacobian::{self as core_jacobian, Conditioning};
use pm_core::{Mat3, TaskVector};
use pyo3::prelude::*;

use crate::array::{Batch, read, read_like, repr_fields, write, write_scalars};
use crate::errors::map_items;
use crate::params::PyParams;

/// J_vp and J_wp (eq 4) for one pose or N of them
/// (pm_core::jacobian::PlatformJacobian): v_p = J_vp Ẋ, ω_p = J_wp Ẋ, at A
/// in the base frame. Also the type of their time derivatives
/// (``platform_jacobian_rate``). Not constructible from Python.
#[pyclass(module = "pmech", name = "PlatformJacobian", frozen)]
pub(crate) struct PyPlatformJacobian {
    /// J_vp = [[0,0,0], [-tan α, -z sec²α, 0], [1,0,0]]: (3, 3) or (N, 3, 3).
    #[pyo3(get)]
    linear: Py<PyArrayDyn<f64>>,
    /// J_wp = [[0,1,0], [0,0,cos α], [0,0,sin α]]: (3, 3) or (N, 3, 3).
    #[pyo3(get)]
    angular: Py<PyArrayDyn<f64>>,
    batched: bool,
    values: Vec<core_jacobian::PlatformJacobian>,
}

impl PyPlatformJacobian {
    fn new(
        py: Python<'_>,
        batched: bool,
        values: Vec<core_jacobian::PlatformJacobian>,
    ) -> PyResult<Self> {
        let linear: Vec<Mat3> = values.iter().map(|j| j.linear).collect();
        let angular: Vec<Mat3> = values.iter().map(|j| j.angular).collect();
        Ok(Self {
            linear: write(py, batched, &linear)?.unbind(),
            angular: write(py, batched, &angular)?.unbind(),
            batched,
            values,
        })
    }
}

#[pymethods]
impl PyPlatformJacobian {
    /// The stacked J_p = [J_vp; J_wp]: (6, 3) or (N, 6, 3).
    fn stacked<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let stacked: Vec<_> = self.values.iter().map(|j| j.stacked()).collect();
        write(py, self.batched, &stacked)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_fields(
            "PlatformJacobian",
            &[
                ("linear", self.linear.bind(py).as_any()),
                ("angular", self.angular.bind(py).as_any()),
            ],
        )
    }
}

/// Singular values of J_0 for one matrix or N of them
/// (pm_core::jacobian::Conditioning). Not constructible from Python.
#[pyclass(module = "pmech", name = "Conditioning", frozen)]
pub(crate) struct PyConditioning {
    /// Smallest singular value of J_0 (zero at a singularity): a float, or
    /// (N,) for N matrices.
    #[pyo3(get)]
    sigma_min: Py<PyAny>,
    /// Largest singular value of J_0: a float, or (N,) for N matrices.
    #[pyo3(get)]
    sigma_max: Py<PyAny>,
    batched: bool,
    values: Vec<Conditioning>,
}

#[pymethods]
impl PyConditioning {
    /// σ_max / σ_min (inf at a singularity): a float, or (N,).
    fn condition_number<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let values = self
            .values
            .iter()
            .map(Conditioning::condition_number)
            .collect();
        write_scalars(py, self.batched, values)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_fields(
            "Conditioning",
            &[
                ("sigma_min", self.sigma_min.bind(py)),
                ("sigma_max", self.sigma_max.bind(py)),
            ],
        )
    }
}

/// IK of every row of `x`, then `f` of the limb geometry.
fn per_limbs<T: Send>(
    py: Python<'_>,
    params: &Bound<'_, PyParams>,
    x: &Batch<TaskVector>,
    f: impl Fn(&pm_core::inverse_kinematics::LimbGeometry) -> T + Send + Sync,
) -> PyResult<Vec<T>> {
    let params = params.get().0;
    map_items(py, &x.items, x.batched, |x| {
        pm_core::inverse_kinematics::inverse_kinematics(&params, x).map(|l| f(&l))
    })
}

/// Reads `x` and a matching `xdot`, then IK of every row of `x` and `f` of
/// the limb geometry and that row of `xdot`; returns whether `x` was a batch.
fn per_limbs_along<T: Send>(
    params: &Bound<'_, PyParams>,
    x: &Bound<'_, PyAny>,
    xdot: &Bound<'_, PyAny>,
    f: impl Fn(&pm_core::inverse_kinematics::LimbGeometry, &TaskVector) -> T + Send + Sync,
) -> PyResult<(bool, Vec<T>)> {
    let py = x.py();
    let params = params.get().0;
    let x = read::<3, 1>("x", x)?;
    let xdot = read_like::<3, 1, _>("xdot", xdot, "x", &x)?;
    let items: Vec<(TaskVector, TaskVector)> = x
        .items
        .iter()
        .copied()
        .zip(xdot.items.iter().copied())
        .collect();
    let values = map_items(py, &items, x.batched, |(x, xdot)| {
        pm_core::inverse_kinematics::inverse_kinematics(&params, x).map(|l| f(&l, xdot))
    })?;
    Ok((x.batched, values))
}

/// J_0 = J_q J_p (4×3, eq 3–4), so that q̇ = J_0 Ẋ
/// (pm_core::jacobian::inverse_jacobian of the pose's limb geometry).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///
/// Returns:
///     J_0: (4, 3) or (N, 4, 3); columns in m/m (z) and m/rad (α, β).
///
/// Raises:
///     KinematicsError: as for ``inverse_kinematics``.
#[pyfunction]
fn inverse_jacobian<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = x.py();
    let x = read::<3, 1>("x", x)?;
    let j0 = per_limbs(py, params, &x, core_jacobian::inverse_jacobian)?;
    write(py, x.batched, &j0)
}

/// J_q (4×6, eq 3): row i = [s_iᵀ, (a_i × s_i)ᵀ], mapping the platform
/// twist [v_p; ω_p] to q̇ (pm_core::jacobian::joint_jacobian).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///
/// Returns:
///     J_q: (4, 6) or (N, 4, 6).
///
/// Raises:
///     KinematicsError: as for ``inverse_kinematics``.
#[pyfunction]
fn joint_jacobian<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = x.py();
    let x = read::<3, 1>("x", x)?;
    let jq = per_limbs(py, params, &x, core_jacobian::joint_jacobian)?;
    write(py, x.batched, &jq)
}

/// The acceleration bias J̇_0 Ẋ (eq 5–6), so that q̈ = J_0 Ẍ + J̇_0 Ẋ
/// (pm_core::jacobian::acceleration_bias).
///
/// A non-finite xdot gives a non-finite result (as in pm-core).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///     xdot: task velocity Ẋ, same shape as x (m/s, rad/s).
///
/// Returns:
///     J̇_0 Ẋ (m/s²): (4,) or (N, 4).
///
/// Raises:
///     KinematicsError: as for ``inverse_kinematics``.
#[pyfunction]
fn acceleration_bias<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
    xdot: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (batched, values) = per_limbs_along(params, x, xdot, core_jacobian::acceleration_bias)?;
    write(x.py(), batched, &values)
}

/// J̇_0 as a matrix along xdot (eq 6), so that J̇_0 · xdot equals
/// ``acceleration_bias(params, x, xdot)`` (pm_core::jacobian::inverse_jacobian_rate).
///
/// A non-finite xdot gives a non-finite result (as in pm-core).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///     xdot: task velocity Ẋ, same shape as x (m/s, rad/s).
///
/// Returns:
///     J̇_0: (4, 3) or (N, 4, 3), per second.
///
/// Raises:
///     KinematicsError: as for ``inverse_kinematics``.
#[pyfunction]
fn inverse_jacobian_rate<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
    xdot: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (batched, values) = per_limbs_along(params, x, xdot, core_jacobian::inverse_jacobian_rate)?;
    write(x.py(), batched, &values)
}

/// J_vp, J_wp of the pose x (eq 4) (pm_core::jacobian::platform_jacobian
/// of ``pose(x)``).
///
/// Args:
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///
/// Returns:
///     PlatformJacobian with linear and angular (3, 3) or (N, 3, 3).
///
/// Raises:
///     KinematicsError: as for ``pose``.
#[pyfunction]
fn platform_jacobian(x: &Bound<'_, PyAny>) -> PyResult<PyPlatformJacobian> {
    let py = x.py();
    let x = read::<3, 1>("x", x)?;
    let jp = map_items(py, &x.items, x.batched, |x| {
        pm_core::pose::pose(x).map(|p| core_jacobian::platform_jacobian(&p))
    })?;
    PyPlatformJacobian::new(py, x.batched, jp)
}

/// Time derivatives (J̇_vp, J̇_wp) of the platform Jacobians along xdot (the
/// lower block of eq 6's middle factor) (pm_core::jacobian::platform_jacobian_rate).
///
/// A non-finite xdot gives a non-finite result (as in pm-core).
///
/// Args:
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///     xdot: task velocity Ẋ, same shape as x (m/s, rad/s).
///
/// Returns:
///     PlatformJacobian holding J̇_vp (linear) and J̇_wp (angular).
///
/// Raises:
///     KinematicsError: as for ``pose``.
#[pyfunction]
fn platform_jacobian_rate(
    x: &Bound<'_, PyAny>,
    xdot: &Bound<'_, PyAny>,
) -> PyResult<PyPlatformJacobian> {
    let py = x.py();
    let x = read::<3, 1>("x", x)?;
    let xdot = read_like::<3, 1, _>("xdot", xdot, "x", &x)?;
    let items: Vec<(TaskVector, TaskVector)> = x
        .items
        .iter()
        .copied()
        .zip(xdot.items.iter().copied())
        .collect();
    let rates = map_items(py, &items, x.batched, |(x, xdot)| {
        pm_core::pose::pose(x).map(|p| core_jacobian::platform_jacobian_rate(&p, xdot))
    })?;
    PyPlatformJacobian::new(py, x.batched, rates)
}

/// J_f = J_0⁺ = (J_0ᵀ J_0)⁻¹ J_0ᵀ (eq 7 with SPEC §3's left inverse), so that
/// J_f J_0 = I₃ (pm_core::jacobian::forward_jacobian).
///
/// Args:
///     j0: float64 array (4, 3) or (N, 4, 3), e.g. from ``inverse_jacobian``.
///
/// Returns:
///     J_f: (3, 4) or (N, 3, 4).
///
/// Raises:
///     KinematicsError: σ_min(J_0) < SIGMA_MIN_SINGULAR (or not finite), or
///         J_0ᵀ J_0 is not numerically positive definite.
#[pyfunction]
fn forward_jacobian<'py>(j0: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = j0.py();
    let j0 = read::<4, 3>("j0", j0)?;
    let jf = map_items(py, &j0.items, j0.batched, core_jacobian::forward_jacobian)?;
    write(py, j0.batched, &jf)
}

/// Singular values of J_0 from the eigenvalues of J_0ᵀ J_0
/// (pm_core::jacobian::conditioning).
///
/// pm-core does not check J_0 here: one whose J_0ᵀ J_0 is not finite (NaN,
/// inf or overflowing entries) gives meaningless values (σ = 0 for an
/// all-NaN one), so check ``numpy.isfinite`` first where that can happen.
///
/// Args:
///     j0: float64 array (4, 3) or (N, 4, 3), e.g. from ``inverse_jacobian``.
///
/// Returns:
///     Conditioning with sigma_min and sigma_max (floats, or (N,) arrays).
#[pyfunction]
fn conditioning(j0: &Bound<'_, PyAny>) -> PyResult<PyConditioning> {
    let py = j0.py();
    let j0 = read::<4, 3>("j0", j0)?;
    let values = map_items(py, &j0.items, j0.batched, |j| {
        Ok::<_, Infallible>(core_jacobian::conditioning(j))
    })?;
    let sigma_min = values.iter().map(|c| c.sigma_min).collect();
    let sigma_max = values.iter().map(|c| c.sigma_max).collect();
    Ok(PyConditioning {
        sigma_min: write_scalars(py, j0.batched, sigma_min)?.unbind(),
        sigma_max: write_scalars(py, j0.batched, sigma_max)?.unbind(),
        batched: j0.batched,
        values,
    })
}

/// Adds the Jacobian functions, their result classes and `SIGMA_MIN_SINGULAR`.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPlatformJacobian>()?;
    m.add_class::<PyConditioning>()?;
    m.add_function(wrap_pyfunction!(inverse_jacobian, m)?)?;
    m.add_function(wrap_pyfunction!(joint_jacobian, m)?)?;
    m.add_function(wrap_pyfunction!(acceleration_bias, m)?)?;
    m.add_function(wrap_pyfunction!(inverse_jacobian_rate, m)?)?;
    m.add_function(wrap_pyfunction!(platform_jacobian, m)?)?;
    m.add_function(wrap_pyfunction!(platform_jacobian_rate, m)?)?;
    m.add_function(wrap_pyfunction!(forward_jacobian, m)?)?;
    m.add_function(wrap_pyfunction!(conditioning, m)?)?;
    m.add("SIGMA_MIN_SINGULAR", core_jacobian::SIGMA_MIN_SINGULAR)?;
    Ok(())
}
