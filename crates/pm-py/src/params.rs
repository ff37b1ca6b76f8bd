//! `pmech.Params`: the validated, immutable model (pm_core::Params,
//! SPEC §2, §5).

use numpy::PyArrayDyn;
use pm_core::{Mat3, ParamValues, Vec3};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::array::{read_one, write};
use crate::errors::to_py_err;

/// The validated, immutable model of the mechanism (pm_core::Params).
///
/// Build it with ``Params.paper()`` (the paper's machine, SPEC §5) or
/// ``Params(**values)`` with every field given by keyword; invalid values
/// raise ``ParamsError`` naming the field. Fields are read-only properties;
/// ``values()`` returns them all as a dict, so a variant is
/// ``Params(**{**Params.paper().values(), "platform_mass": 15.0})``.
///
/// Units: SI (m, kg, kg·m², m/s²). Inertias are 3×3 float64 arrays about each
/// body's centre of mass in its own body frame (SPEC §4); gravity is a (3,)
/// float64 array in the base frame.
///
/// ``Params(**values)`` validates the values and builds the model
/// (pm_core::Params::new). Every argument is keyword-only and required.
///
/// Raises:
///     ParamsError: a value is not finite, a radius, the platform mass or a
///         stroke limit is not positive, a limb mass or offset is negative,
///         an inertia is not symmetric positive definite (platform) or
///         semidefinite (sublimbs), the stroke is empty, or an offset lies
///         outside [0, stroke_min].
///     TypeError, ValueError: an inertia is not a (3, 3) or gravity not a
///         (3,) C-contiguous float64 array.
#[pyclass(module = "pmech", name = "Params", frozen, eq)]
#[derive(PartialEq)]
pub(crate) struct PyParams(pub pm_core::Params);

fn mat3<'py>(py: Python<'py>, m: &Mat3) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    write(py, false, core::slice::from_ref(m))
}

fn vec3<'py>(py: Python<'py>, v: &Vec3) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    write(py, false, core::slice::from_ref(v))
}

#[pymethods]
impl PyParams {
    // Documented in the class docstring: Python shows that for the constructor.
    #[new]
    #[pyo3(signature = (
        *, base_radius, platform_radius, platform_mass, lower_mass, upper_mass, lower_com,
        upper_com, platform_inertia, lower_inertia, upper_inertia, stroke_min, stroke_max, gravity
    ))]
    #[allow(
        clippy::too_many_arguments,
        reason = "one keyword argument per field of pm_core::ParamValues"
    )]
    fn new(
        base_radius: f64,
        platform_radius: f64,
        platform_mass: f64,
        lower_mass: f64,
        upper_mass: f64,
        lower_com: f64,
        upper_com: f64,
        platform_inertia: &Bound<'_, PyAny>,
        lower_inertia: &Bound<'_, PyAny>,
        upper_inertia: &Bound<'_, PyAny>,
        stroke_min: f64,
        stroke_max: f64,
        gravity: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let values = ParamValues {
            base_radius,
            platform_radius,
            platform_mass,
            lower_mass,
            upper_mass,
            lower_com,
            upper_com,
            platform_inertia: read_one::<3, 3>("platform_inertia", platform_inertia)?,
            lower_inertia: read_one::<3, 3>("lower_inertia", lower_inertia)?,
            upper_inertia: read_one::<3, 3>("upper_inertia", upper_inertia)?,
            stroke_min,
            stroke_max,
            gravity: read_one::<3, 1>("gravity", gravity)?,
        };
        pm_core::Params::new(values)
            .map(Self)
            .map_err(|e| to_py_err(platform_inertia.py(), &e, None))
    }

    /// The paper's machine (SPEC §5, eq 43) with the stroke [0.45, 1.05] m
    /// chosen by pm-core (pm_core::Params::paper).
    #[staticmethod]
    fn paper() -> Self {
        Self(pm_core::Params::paper())
    }

    /// Every field as a dict (keyword arguments of ``Params(...)``); arrays
    /// are fresh copies (pm_core::Params::values).
    fn values<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let v = self.0.values();
        let d = PyDict::new(py);
        d.set_item("base_radius", v.base_radius)?;
        d.set_item("platform_radius", v.platform_radius)?;
        d.set_item("platform_mass", v.platform_mass)?;
        d.set_item("lower_mass", v.lower_mass)?;
        d.set_item("upper_mass", v.upper_mass)?;
        d.set_item("lower_com", v.lower_com)?;
        d.set_item("upper_com", v.upper_com)?;
        d.set_item("platform_inertia", mat3(py, &v.platform_inertia)?)?;
        d.set_item("lower_inertia", mat3(py, &v.lower_inertia)?)?;
        d.set_item("upper_inertia", mat3(py, &v.upper_inertia)?)?;
        d.set_item("stroke_min", v.stroke_min)?;
        d.set_item("stroke_max", v.stroke_max)?;
        d.set_item("gravity", vec3(py, &v.gravity)?)?;
        Ok(d)
    }

    /// Fixed-platform radius r_B, centre B to each base joint (m).
    #[getter]
    fn base_radius(&self) -> f64 {
        self.0.values().base_radius
    }

    /// Moving-platform radius r_A, centre A to each platform joint (m).
    #[getter]
    fn platform_radius(&self) -> f64 {
        self.0.values().platform_radius
    }

    /// Moving-platform mass m_a (kg).
    #[getter]
    fn platform_mass(&self) -> f64 {
        self.0.values().platform_mass
    }

    /// Lower-sublimb mass m_1 (kg), the same for every limb.
    #[getter]
    fn lower_mass(&self) -> f64 {
        self.0.values().lower_mass
    }

    /// Upper-sublimb mass m_2 (kg), the same for every limb.
    #[getter]
    fn upper_mass(&self) -> f64 {
        self.0.values().upper_mass
    }

    /// Distance e_1 from B_i to the lower sublimb's centre of mass (m, eq 10).
    #[getter]
    fn lower_com(&self) -> f64 {
        self.0.values().lower_com
    }

    /// Distance e_2 from A_i to the upper sublimb's centre of mass (m, eq 11).
    #[getter]
    fn upper_com(&self) -> f64 {
        self.0.values().upper_com
    }

    /// Platform inertia I_p about A in A-uvw (kg·m²), (3, 3).
    #[getter]
    fn platform_inertia<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        mat3(py, &self.0.values().platform_inertia)
    }

    /// Lower-sublimb inertia I_1 about its centre of mass, limb frame (kg·m²), (3, 3).
    #[getter]
    fn lower_inertia<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        mat3(py, &self.0.values().lower_inertia)
    }

    /// Upper-sublimb inertia I_2 about its centre of mass, limb frame (kg·m²), (3, 3).
    #[getter]
    fn upper_inertia<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        mat3(py, &self.0.values().upper_inertia)
    }

    /// Shortest admissible limb length (m).
    #[getter]
    fn stroke_min(&self) -> f64 {
        self.0.values().stroke_min
    }

    /// Longest admissible limb length (m).
    #[getter]
    fn stroke_max(&self) -> f64 {
        self.0.values().stroke_max
    }

    /// Gravity in the base frame (m/s²), (3,); SPEC §1: [0, 0, -9.807].
    #[getter]
    fn gravity<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        vec3(py, &self.0.values().gravity)
    }

    /// Base joint centres b_i in B-xyz (m), (4, 3), limbs 1–4 (SPEC §2 table).
    #[getter]
    fn base_points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, true, self.0.base_points())
    }

    /// Platform joint centres ᴬa_i in A-uvw (m), (4, 3), limbs 1–4 (SPEC §2 table).
    #[getter]
    fn platform_points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, true, self.0.platform_points())
    }

    /// Pickle / copy support: ``Params(**self.values())`` rebuilds it.
    fn __getnewargs_ex__<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyTuple>, Bound<'py, PyDict>)> {
        Ok((PyTuple::empty(py), self.values(py)?))
    }

    fn __repr__(&self) -> String {
        let v = self.0.values();
        format!(
            "Params(base_radius={}, platform_radius={}, platform_mass={}, lower_mass={}, \
             upper_mass={}, lower_com={}, upper_com={}, stroke_min={}, stroke_max={}, ...)",
            v.base_radius,
            v.platform_radius,
            v.platform_mass,
            v.lower_mass,
            v.upper_mass,
            v.lower_com,
            v.upper_com,
            v.stroke_min,
            v.stroke_max
        )
    }
}

/// Adds `Params` to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyParams>()
}
