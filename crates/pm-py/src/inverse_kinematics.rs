//! Inverse kinematics: limb lengths, directions and joint points for a pose
//! (SPEC §2, pm_core::inverse_kinematics).

use nalgebra::Matrix4x3;
use numpy::PyArrayDyn;
use pm_core::inverse_kinematics::LimbGeometry;
use pm_core::{JointVector, LIMBS, Real, Vec3};
use pyo3::prelude::*;

use crate::array::{read, repr_fields, write};
use crate::errors::map_items;
use crate::params::PyParams;
use crate::pose::PyPose;

/// Four base-frame vectors, one per limb, as the rows of a 4×3 matrix.
pub(crate) fn limb_rows(v: &[Vec3; LIMBS]) -> Matrix4x3<Real> {
    Matrix4x3::from_fn(|limb, axis| v[limb][axis])
}

/// Everything inverse kinematics knows about one pose or N of them
/// (pm_core::inverse_kinematics::LimbGeometry). Limbs are in SPEC §2 order
/// 1–4; vectors are in the base frame B-xyz.
///
/// Returned by ``inverse_kinematics`` (and in ``ForwardKinematics.limbs``);
/// not constructible from Python.
#[pyclass(module = "pmech", name = "LimbGeometry", frozen)]
pub(crate) struct PyLimbGeometry {
    /// The platform pose (eq 1), including its task coordinates.
    #[pyo3(get)]
    pub(crate) pose: Py<PyPose>,
    /// Limb lengths d_i (m): (4,) or (N, 4).
    #[pyo3(get)]
    lengths: Py<PyArrayDyn<f64>>,
    /// Unit limb directions s_i, from B_i towards A_i: (4, 3) or (N, 4, 3).
    #[pyo3(get)]
    directions: Py<PyArrayDyn<f64>>,
    /// Base joint centres b_i (m): (4, 3) or (N, 4, 3).
    #[pyo3(get)]
    base_points: Py<PyArrayDyn<f64>>,
    /// Platform joints relative to A, a_i = R·ᴬa_i (m): (4, 3) or (N, 4, 3).
    #[pyo3(get)]
    platform_offsets: Py<PyArrayDyn<f64>>,
}

impl PyLimbGeometry {
    /// Copies `limbs` out into arrays (with a leading N axis if `batched`).
    pub(crate) fn new(py: Python<'_>, batched: bool, limbs: &[LimbGeometry]) -> PyResult<Self> {
        let poses: Vec<_> = limbs.iter().map(|l| l.pose).collect();
        let lengths: Vec<JointVector> = limbs.iter().map(|l| l.lengths).collect();
        let rows = |f: fn(&LimbGeometry) -> &[Vec3; LIMBS]| -> Vec<Matrix4x3<Real>> {
            limbs.iter().map(|l| limb_rows(f(l))).collect()
        };
        Ok(Self {
            pose: Py::new(py, PyPose::new(py, batched, &poses)?)?,
            lengths: write(py, batched, &lengths)?.unbind(),
            directions: write(py, batched, &rows(|l| &l.directions))?.unbind(),
            base_points: write(py, batched, &rows(|l| &l.base_points))?.unbind(),
            platform_offsets: write(py, batched, &rows(|l| &l.platform_offsets))?.unbind(),
        })
    }
}

#[pymethods]
impl PyLimbGeometry {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_fields(
            "LimbGeometry",
            &[
                ("pose", self.pose.bind(py).as_any()),
                ("lengths", self.lengths.bind(py).as_any()),
                ("directions", self.directions.bind(py).as_any()),
                ("base_points", self.base_points.bind(py).as_any()),
                ("platform_offsets", self.platform_offsets.bind(py).as_any()),
            ],
        )
    }
}

/// Limb geometry of the pose x = [z, α, β]: d_i = |p + R·ᴬa_i − b_i|,
/// s_i = (p + R·ᴬa_i − b_i)/d_i (pm_core::inverse_kinematics::inverse_kinematics).
///
/// Does not check the stroke (use ``check_stroke`` on the lengths).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///
/// Returns:
///     LimbGeometry; its arrays have a leading N axis for an (N, 3) x.
///
/// Raises:
///     KinematicsError: x is not finite, cos α < COS_ALPHA_MIN, or a limb
///         has zero length.
#[pyfunction]
fn inverse_kinematics(
    params: &Bound<'_, PyParams>,
    x: &Bound<'_, PyAny>,
) -> PyResult<PyLimbGeometry> {
    let py = x.py();
    let params = params.get().0;
    let x = read::<3, 1>("x", x)?;
    let limbs = map_items(py, &x.items, x.batched, |x| {
        pm_core::inverse_kinematics::inverse_kinematics(&params, x)
    })?;
    PyLimbGeometry::new(py, x.batched, &limbs)
}

/// Limb lengths d_i of the pose x (m): ``inverse_kinematics(params, x).lengths``
/// without building the rest of the geometry (the fast path for many poses).
///
/// Args:
///     params: the model.
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///
/// Returns:
///     Lengths (4,) or (N, 4).
///
/// Raises:
///     KinematicsError: as for ``inverse_kinematics``.
#[pyfunction]
fn ik<'py>(
    params: &Bound<'py, PyParams>,
    x: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = x.py();
    let params = params.get().0;
    let x = read::<3, 1>("x", x)?;
    let lengths = map_items(py, &x.items, x.batched, |x| {
        pm_core::inverse_kinematics::inverse_kinematics(&params, x).map(|l| l.lengths)
    })?;
    write(py, x.batched, &lengths)
}

/// Checks that every length is finite and inside [stroke_min, stroke_max]
/// (pm_core::inverse_kinematics::check_stroke).
///
/// Args:
///     params: the model.
///     lengths: float64 array (4,) or (N, 4) (m).
///
/// Raises:
///     KinematicsError: a length is not finite, or outside the stroke (the
///         message names the first such limb; ``row`` the first such row).
#[pyfunction]
fn check_stroke(params: &Bound<'_, PyParams>, lengths: &Bound<'_, PyAny>) -> PyResult<()> {
    let py = lengths.py();
    let params = params.get().0;
    let lengths = read::<4, 1>("lengths", lengths)?;
    map_items(py, &lengths.items, lengths.batched, |d| {
        pm_core::inverse_kinematics::check_stroke(&params, d)
    })?;
    Ok(())
}

/// Adds `LimbGeometry`, `inverse_kinematics`, `ik`, `check_stroke` and `LIMBS`.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLimbGeometry>()?;
    m.add_function(wrap_pyfunction!(inverse_kinematics, m)?)?;
    m.add_function(wrap_pyfunction!(ik, m)?)?;
    m.add_function(wrap_pyfunction!(check_stroke, m)?)?;
    m.add("LIMBS", LIMBS)?;
    Ok(())
}
