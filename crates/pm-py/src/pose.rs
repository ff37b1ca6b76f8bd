//! Platform pose from task coordinates (eq 1) and task coordinates from a
//! measured rotation and height (eq 2), SPEC §1 (pm_core::pose).

use numpy::PyArrayDyn;
use pm_core::{Mat3, TaskVector, Vec3};
use pyo3::prelude::*;

use crate::array::{read, read_scalars, repr_fields, write};
use crate::errors::map_items;

/// The platform frame A-uvw seen from the base frame B-xyz
/// (pm_core::pose::Pose), for one pose or N of them.
///
/// Returned by ``pose(x)`` and part of ``LimbGeometry``; not constructible
/// from Python.
#[pyclass(module = "pmech", name = "Pose", frozen)]
pub(crate) struct PyPose {
    /// Task coordinates [z, α, β] (m, rad, rad): (3,) or (N, 3).
    #[pyo3(get)]
    pub(crate) task: Py<PyArrayDyn<f64>>,
    /// Rotation R taking platform-frame vectors to the base frame (eq 1):
    /// (3, 3) or (N, 3, 3).
    #[pyo3(get)]
    rotation: Py<PyArrayDyn<f64>>,
    /// Position p of A in the base frame (m, eq 1): (3,) or (N, 3).
    #[pyo3(get)]
    position: Py<PyArrayDyn<f64>>,
}

impl PyPose {
    /// Copies `poses` out into arrays (with a leading N axis if `batched`).
    pub(crate) fn new(
        py: Python<'_>,
        batched: bool,
        poses: &[pm_core::pose::Pose],
    ) -> PyResult<Self> {
        let tasks: Vec<TaskVector> = poses.iter().map(|p| p.task).collect();
        let rotations: Vec<Mat3> = poses.iter().map(|p| p.rotation).collect();
        let positions: Vec<Vec3> = poses.iter().map(|p| p.position).collect();
        Ok(Self {
            task: write(py, batched, &tasks)?.unbind(),
            rotation: write(py, batched, &rotations)?.unbind(),
            position: write(py, batched, &positions)?.unbind(),
        })
    }
}

#[pymethods]
impl PyPose {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_fields(
            "Pose",
            &[
                ("task", self.task.bind(py).as_any()),
                ("rotation", self.rotation.bind(py).as_any()),
                ("position", self.position.bind(py).as_any()),
            ],
        )
    }
}

/// Pose of the platform for task coordinates x = [z, α, β] (eq 1):
/// R = Rot(x, α)·Rot(y, β), p = [0, -z tan α, z] (pm_core::pose::pose).
///
/// Args:
///     x: float64 array (3,) or (N, 3): [z (m), α (rad), β (rad)].
///
/// Returns:
///     Pose with task (3,)/(N, 3), rotation (3, 3)/(N, 3, 3) and
///     position (3,)/(N, 3).
///
/// Raises:
///     KinematicsError: x is not finite, or cos α < COS_ALPHA_MIN.
#[pyfunction]
fn pose(x: &Bound<'_, PyAny>) -> PyResult<PyPose> {
    let py = x.py();
    let x = read::<3, 1>("x", x)?;
    let poses = map_items(py, &x.items, x.batched, pm_core::pose::pose)?;
    PyPose::new(py, x.batched, &poses)
}

/// Task coordinates from a measured platform rotation and height (eq 2):
/// α = atan2(R32, R22), β = atan2(R13, R11), z = height
/// (pm_core::pose::task_from_rotation_height).
///
/// Args:
///     rotation: float64 array (3, 3) or (N, 3, 3), platform to base frame.
///     height: z (m): a float for one rotation, a float64 (N,) array for N.
///     tolerance: largest admissible max(|RᵀR − I|, |R12|) (entry-wise);
///         about three times the sensor's noise.
///
/// Returns:
///     x = [z, α, β]: (3,) or (N, 3).
///
/// Raises:
///     KinematicsError: a non-finite input, a rotation beyond the tolerance
///         from the mechanism's form Rot(x, α)·Rot(y, β), or cos α <
///         COS_ALPHA_MIN.
#[pyfunction]
fn task_from_rotation_height<'py>(
    rotation: &Bound<'py, PyAny>,
    height: &Bound<'py, PyAny>,
    tolerance: f64,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let py = rotation.py();
    let rotation = read::<3, 3>("rotation", rotation)?;
    let height = read_scalars("height", height, "rotation", &rotation)?;
    let items: Vec<(Mat3, f64)> = rotation.items.iter().copied().zip(height).collect();
    let tasks = map_items(py, &items, rotation.batched, |(r, h)| {
        pm_core::pose::task_from_rotation_height(r, *h, tolerance)
    })?;
    write(py, rotation.batched, &tasks)
}

/// Adds `Pose`, `pose`, `task_from_rotation_height` and `COS_ALPHA_MIN`.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPose>()?;
    m.add_function(wrap_pyfunction!(pose, m)?)?;
    m.add_function(wrap_pyfunction!(task_from_rotation_height, m)?)?;
    m.add("COS_ALPHA_MIN", pm_core::pose::COS_ALPHA_MIN)?;
    Ok(())
}
