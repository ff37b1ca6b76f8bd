//! The pm-sim plant as a stepped object (pm_sim::plant::sampled): `Plant`,
//! one plant stepped one sample period per call, and `PlantBatch`, N plants
//! stepped in one call on rayon with the GIL released (Monte Carlo,
//! learning). Both are built from pm-sim's own constructors
//! (`plant_preset`, `with_payload`, `scale_plant_friction`,
//! `CuttingLoad::finishing`) and step through `SampledPlant`, the type the
//! scenario runner steps: a loop of `Plant.step` and `HybridController.step`
//! is a `simulate_paper` run, bit for bit, noise included.

use numpy::{PyArray1, PyArrayDyn, PyArrayMethods};
use pm_core::control::hybrid::Measurement;
use pm_core::trajectory::paper_trajectory;
use pm_core::{JointVector, Mat3, Real, TaskVector};
use pm_sim::plant::sampled::SampledPlant;
use pm_sim::plant::{CuttingLoad, PlantConfig, PlantError};
use pm_sim::scenario::{Preset, plant_preset, with_payload};
use pm_sim::setup::scale_plant_friction;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rayon::prelude::*;

use crate::array::{read, read_one, repr_fields, write, write_scalars};
use crate::errors::{guarded, to_py_err};
use crate::params::PyParams;
use crate::simulation::choose;

const PRESETS: [(&str, Preset); 2] = [("ideal", Preset::Ideal), ("realistic", Preset::Realistic)];

/// Everything a plant is rebuilt from at `reset` (the seed aside).
#[derive(Debug, Clone, Copy)]
struct Setup {
    preset: Preset,
    config: PlantConfig,
    sample_time: Real,
    delay: bool,
}

impl Setup {
    #[allow(
        clippy::too_many_arguments,
        reason = "the keyword arguments of Plant and PlantBatch"
    )]
    fn new(
        py: Python<'_>,
        preset: &str,
        params: Option<&PyParams>,
        payload: f64,
        friction_scale: f64,
        cutting: bool,
        seed: u64,
        sample_time: f64,
        delay: Option<bool>,
    ) -> PyResult<Self> {
        let preset = choose("preset", preset, &PRESETS)?;
        let base = params.map_or_else(pm_core::Params::paper, |p| p.0);
        let plant_params = with_payload(&base, payload).map_err(|e| to_py_err(py, &e, None))?;
        let mut config = plant_preset(preset, plant_params, seed);
        scale_plant_friction(&mut config, friction_scale)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        if cutting {
            config.cutting = Some(CuttingLoad::finishing());
        }
        if !(sample_time.is_finite() && sample_time > 0.0) {
            return Err(PyValueError::new_err(format!(
                "sample_time must be finite and positive, got {sample_time}"
            )));
        }
        Ok(Self {
            preset,
            config,
            sample_time,
            delay: delay.unwrap_or(preset.delay()),
        })
    }

    /// A plant with noise seed `seed` at `x0`, `xdot0` (None: the paper
    /// trajectory's start, at rest).
    fn plant(
        &self,
        seed: u64,
        x0: Option<TaskVector>,
        xdot0: Option<TaskVector>,
    ) -> Result<SampledPlant, PlantError> {
        let mut config = self.config;
        config.sensors.seed = seed;
        SampledPlant::new(
            config,
            self.sample_time,
            self.delay,
            &x0.unwrap_or_else(|| paper_trajectory(0.0).position),
            &xdot0.unwrap_or_else(TaskVector::zeros),
        )
    }
}

fn optional_task(name: &str, v: Option<&Bound<'_, PyAny>>) -> PyResult<Option<TaskVector>> {
    v.map(|v| read_one::<3, 1>(name, v)).transpose()
}

/// What the plant's sensors delivered at one sample
/// (pm_core::control::hybrid::Measurement), the arguments of
/// ``HybridController.step``. Returned by ``Plant.reset`` and
/// ``Plant.step``; not constructible from Python.
#[pyclass(module = "pmech", name = "Measurement", frozen)]
pub(crate) struct PyMeasurement {
    /// Time of the sample (s).
    #[pyo3(get)]
    t: f64,
    /// Encoder lengths d (m), quantised to the encoder resolution: (4,).
    #[pyo3(get)]
    lengths: Py<PyArrayDyn<f64>>,
    /// Rate estimates ḋ with noise (m/s): (4,).
    #[pyo3(get)]
    rates: Py<PyArrayDyn<f64>>,
    /// Limb 4's load cell: τ_4 plus offset and noise (N).
    #[pyo3(get)]
    force: f64,
    rotation: Py<PyArrayDyn<f64>>,
    height: f64,
}

#[pymethods]
impl PyMeasurement {
    /// The vision sensor's pose, ``(rotation (3, 3), height (m))``: the
    /// ``vision`` argument of ``HybridController.step``.
    #[getter]
    fn vision(&self, py: Python<'_>) -> (Py<PyArrayDyn<f64>>, f64) {
        (self.rotation.clone_ref(py), self.height)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_fields(
            "Measurement",
            &[
                ("t", &self.t.into_pyobject(py)?.into_any()),
                ("lengths", self.lengths.bind(py).as_any()),
                ("rates", self.rates.bind(py).as_any()),
                ("force", &self.force.into_pyobject(py)?.into_any()),
            ],
        )
    }
}

impl PyMeasurement {
    fn new(py: Python<'_>, t: f64, m: &Measurement) -> PyResult<Self> {
        let (rotation, height) = m.vision.map_or((Mat3::repeat(Real::NAN), Real::NAN), |v| {
            (v.rotation, v.height)
        });
        Ok(Self {
            t,
            lengths: write(py, false, core::slice::from_ref(&m.lengths))?.unbind(),
            rates: write(py, false, core::slice::from_ref(&m.rates))?.unbind(),
            force: m.force,
            rotation: write(py, false, &[rotation])?.unbind(),
            height,
        })
    }
}

/// The pm-sim plant (pm_sim::plant::sampled::SampledPlant) stepped one
/// sample period per call: the exact dynamics through the preset's drives,
/// friction and sensors, integrated by the preset's method (ideal: ode3 at
/// 1 ms; realistic: 2 ms drive lag, friction, sensor noise, a one-sample
/// computation delay, ode3 with four substeps).
///
/// A loop of ``m = plant.reset()`` then ``m = plant.step(command)`` with
/// ``command`` from ``HybridController.step(m.lengths, m.rates, m.force,
/// ..., vision=m.vision)`` is the run ``simulate_paper`` makes for the same
/// preset and seed, bit for bit (same measurement delay, drive lag and
/// noise draws).
///
/// Args:
///     preset: ``"ideal"`` or ``"realistic"`` (pm_sim::scenario::plant_preset).
///     params: the plant's true Params (None: the paper's).
///     payload: platform mass and inertia as a multiple of ``params``'
///         (1.2 = +20 % payload).
///     friction_scale: viscous and Coulomb friction as a multiple of the
///         preset's (≥ 0).
///     cutting: apply the finishing cut (pm_sim::plant::CuttingLoad::finishing,
///         as ``pm-sim paper --cutting``).
///     seed: seed of the sensor noise.
///     sample_time: the sample period T_s of ``step`` (s).
///     delay: the one-sample computation delay (None: the preset's, on for
///         realistic): the command given to ``step`` is applied one period
///         later.
///
/// The plant starts at rest at the paper trajectory's X_d(0), its drives
/// holding the static forces; ``reset`` gives the first measurement.
///
/// Raises:
///     ValueError: an unknown preset, a negative friction_scale, a sample
///         time that is not positive.
///     ParamsError: a payload that gives invalid parameters.
#[pyclass(module = "pmech", name = "Plant")]
pub(crate) struct PyPlant {
    setup: Setup,
    seed: u64,
    plant: SampledPlant,
}

fn plant_err(py: Python<'_>, e: &PlantError, row: Option<usize>) -> PyErr {
    to_py_err(py, e, row)
}

#[pymethods]
impl PyPlant {
    // Documented in the class docstring: Python shows that for the constructor.
    #[new]
    #[pyo3(signature = (
        preset="ideal", *, params=None, payload=1.0, friction_scale=1.0, cutting=false, seed=1,
        sample_time=1e-3, delay=None
    ))]
    #[allow(
        clippy::too_many_arguments,
        reason = "the plant options of pm-sim paper, by keyword"
    )]
    fn new(
        py: Python<'_>,
        preset: &str,
        params: Option<&PyParams>,
        payload: f64,
        friction_scale: f64,
        cutting: bool,
        seed: u64,
        sample_time: f64,
        delay: Option<bool>,
    ) -> PyResult<Self> {
        let setup = Setup::new(
            py,
            preset,
            params,
            payload,
            friction_scale,
            cutting,
            seed,
            sample_time,
            delay,
        )?;
        let plant = setup
            .plant(seed, None, None)
            .map_err(|e| plant_err(py, &e, None))?;
        Ok(Self { setup, seed, plant })
    }

    /// Starts again at time 0: at ``x0`` with task rates ``xdot0``, the
    /// drives holding the static forces of ``x0``, the noise generator
    /// restarted from ``seed``.
    ///
    /// Args:
    ///     x0: [z, α, β] (3,); None: the paper trajectory's X_d(0).
    ///     xdot0: task rates (3,); None: at rest.
    ///     seed: the new noise seed; None: the current one (the same noise
    ///         again).
    ///
    /// Returns:
    ///     Measurement at t = 0.
    ///
    /// Raises:
    ///     PlantError: x0 is not a valid pose or xdot0 is not finite; the
    ///         plant is then unchanged.
    #[pyo3(signature = (x0=None, xdot0=None, seed=None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        x0: Option<&Bound<'_, PyAny>>,
        xdot0: Option<&Bound<'_, PyAny>>,
        seed: Option<u64>,
    ) -> PyResult<PyMeasurement> {
        let (x0, xdot0) = (optional_task("x0", x0)?, optional_task("xdot0", xdot0)?);
        let seed = seed.unwrap_or(self.seed);
        let setup = self.setup;
        let (plant, m) = guarded(py, false, || {
            let mut plant = setup.plant(seed, x0, xdot0)?;
            let m = plant.measure()?;
            Ok::<_, PlantError>((plant, m))
        })?
        .map_err(|e| plant_err(py, &e, None))?;
        self.plant = plant;
        self.seed = seed;
        PyMeasurement::new(py, 0.0, &m)
    }

    /// One sample period with the drive commands ``forces``: held over it
    /// (zero-order hold), or with the delay from the next period on; then
    /// the sensors at the new time.
    ///
    /// Args:
    ///     forces: drive commands Γ (N), limbs 1-4: (4,) float64; the drives
    ///         limit them to ±force_limit.
    ///
    /// Returns:
    ///     Measurement at the new time.
    ///
    /// Raises:
    ///     TypeError, ValueError: forces is not a (4,) float64 array.
    ///     PlantError: forces not finite (the plant is unchanged), or the
    ///         plant left its valid state (the platform left the
    ///         representable workspace, a limb degenerated, the state became
    ///         non-finite): an episode's end.
    fn step(&mut self, py: Python<'_>, forces: &Bound<'_, PyAny>) -> PyResult<PyMeasurement> {
        let forces = read_one::<4, 1>("forces", forces)?;
        let plant = &mut self.plant;
        let m = guarded(py, false, || {
            plant.advance(&forces)?;
            plant.measure()
        })?
        .map_err(|e| plant_err(py, &e, None))?;
        PyMeasurement::new(py, self.plant.plant().time(), &m)
    }

    /// Simulation time (s).
    #[getter]
    fn t(&self) -> f64 {
        self.plant.plant().time()
    }

    /// True task coordinates X = [z, α, β] (m, rad, rad): (3,).
    #[getter]
    fn task<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, false, &[self.plant.plant().task()])
    }

    /// True task rates Ẋ: (3,).
    #[getter]
    fn task_rate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, false, &[self.plant.plant().task_rate()])
    }

    /// The drives' actual forces f_a (N): (4,).
    #[getter]
    fn drive_forces<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, false, &[self.plant.plant().drive_forces()])
    }

    /// True limb lengths d (m): (4,); NaN if the state is not a valid pose.
    #[getter]
    fn lengths<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, false, &[joint_state(&self.plant).0])
    }

    /// True limb rates ḋ (m/s): (4,); NaN if the state is not a valid pose.
    #[getter]
    fn rates<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, false, &[joint_state(&self.plant).1])
    }

    /// Forces transmitted to the mechanism, τ = f_a − f_fr (N): (4,); NaN
    /// if the state is not a valid pose.
    #[getter]
    fn transmitted<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, false, &[joint_state(&self.plant).2])
    }

    /// The current noise seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }

    /// ``"ideal"`` or ``"realistic"``.
    #[getter]
    fn preset(&self) -> &'static str {
        self.setup.preset.name()
    }

    /// The sample period T_s (s).
    #[getter]
    fn sample_time(&self) -> f64 {
        self.setup.sample_time
    }

    /// Whether the one-sample computation delay is on.
    #[getter]
    fn delay(&self) -> bool {
        self.setup.delay
    }

    /// The drives' force limit (N): commands are limited to ±force_limit.
    #[getter]
    fn force_limit(&self) -> f64 {
        self.setup.config.drive.force_limit
    }

    /// The plant's true parameters (payload included).
    #[getter]
    fn params(&self) -> PyParams {
        PyParams(self.setup.config.params)
    }

    fn __repr__(&self) -> String {
        format!(
            "Plant(preset={:?}, seed={}, t={})",
            self.setup.preset.name(),
            self.seed,
            self.plant.plant().time()
        )
    }
}

/// `(lengths, rates, τ)` of the true state; NaN if it is not a valid pose.
fn joint_state(plant: &SampledPlant) -> (JointVector, JointVector, JointVector) {
    let nan = JointVector::repeat(Real::NAN);
    plant.plant().joint_forces().unwrap_or((nan, nan, nan))
}

/// One sample of N plants (rows), as arrays. Returned by
/// ``PlantBatch.reset`` and ``PlantBatch.step``; not constructible from
/// Python. Rows whose plant was not stepped (masked out, failed) hold NaN
/// and ``ok`` False.
#[pyclass(module = "pmech", name = "MeasurementBatch", frozen)]
pub(crate) struct PyMeasurementBatch {
    /// Whether each row holds a fresh measurement: (N,) bool.
    #[pyo3(get)]
    ok: Py<PyAny>,
    /// Time of each plant (s): (N,).
    #[pyo3(get)]
    t: Py<PyAny>,
    /// Encoder lengths (m): (N, 4).
    #[pyo3(get)]
    lengths: Py<PyArrayDyn<f64>>,
    /// Rate estimates (m/s): (N, 4).
    #[pyo3(get)]
    rates: Py<PyArrayDyn<f64>>,
    /// Limb 4's load cell (N): (N,).
    #[pyo3(get)]
    force: Py<PyAny>,
    /// The vision sensor's rotations: (N, 3, 3).
    #[pyo3(get)]
    vision_rotation: Py<PyArrayDyn<f64>>,
    /// The vision sensor's heights (m): (N,).
    #[pyo3(get)]
    vision_height: Py<PyAny>,
}

#[pymethods]
impl PyMeasurementBatch {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        repr_fields(
            "MeasurementBatch",
            &[
                ("ok", self.ok.bind(py)),
                ("lengths", self.lengths.bind(py).as_any()),
            ],
        )
    }
}

impl PyMeasurementBatch {
    fn new(py: Python<'_>, rows: &[(Real, Option<Measurement>)]) -> PyResult<Self> {
        let nan = Measurement {
            lengths: JointVector::repeat(Real::NAN),
            rates: JointVector::repeat(Real::NAN),
            force: Real::NAN,
            vision: None,
        };
        let ms: Vec<&Measurement> = rows
            .iter()
            .map(|(_, m)| m.as_ref().unwrap_or(&nan))
            .collect();
        let vision: Vec<(Mat3, Real)> = ms
            .iter()
            .map(|m| {
                m.vision.map_or((Mat3::repeat(Real::NAN), Real::NAN), |v| {
                    (v.rotation, v.height)
                })
            })
            .collect();
        let ok: Vec<bool> = rows.iter().map(|(_, m)| m.is_some()).collect();
        let joints = |f: fn(&Measurement) -> JointVector| -> Vec<JointVector> {
            ms.iter().map(|m| f(m)).collect()
        };
        let rotations: Vec<Mat3> = vision.iter().map(|v| v.0).collect();
        Ok(Self {
            ok: PyArray1::from_vec(py, ok).into_any().unbind(),
            t: write_scalars(py, true, rows.iter().map(|r| r.0).collect())?.unbind(),
            lengths: write(py, true, &joints(|m| m.lengths))?.unbind(),
            rates: write(py, true, &joints(|m| m.rates))?.unbind(),
            force: write_scalars(py, true, ms.iter().map(|m| m.force).collect())?.unbind(),
            vision_rotation: write(py, true, &rotations)?.unbind(),
            vision_height: write_scalars(py, true, vision.iter().map(|v| v.1).collect())?.unbind(),
        })
    }
}

/// One plant of a batch: the plant, its seed and its last failure.
struct Member {
    seed: u64,
    plant: SampledPlant,
    error: Option<PlantError>,
}

/// N independent pm-sim plants (as ``Plant``) stepped together: one call
/// steps them all on rayon's threads with the GIL released, numpy arrays in
/// and out. Plant i has the noise seed ``seed + i`` (wrapping); the other
/// arguments are ``Plant``'s, shared by all.
///
/// A plant that fails (leaves its valid state) keeps its last state, its
/// rows come back NaN with ``ok`` False, and it is not stepped again until
/// it is reset; ``errors`` says why.
///
/// Args:
///     n: number of plants (≥ 1).
///     preset, params, payload, friction_scale, cutting, seed, sample_time,
///         delay: as ``Plant``.
///
/// Raises:
///     ValueError: n = 0, or an argument ``Plant`` refuses.
///     ParamsError: a payload that gives invalid parameters.
#[pyclass(module = "pmech", name = "PlantBatch")]
pub(crate) struct PyPlantBatch {
    setup: Setup,
    members: Vec<Member>,
}

/// A (N,) bool mask of which rows to touch; None: all.
fn read_mask(mask: Option<&Bound<'_, PyAny>>, n: usize) -> PyResult<Vec<bool>> {
    let Some(mask) = mask else {
        return Ok(vec![true; n]);
    };
    let array = mask
        .cast::<PyArray1<bool>>()
        .map_err(|_| pyo3::exceptions::PyTypeError::new_err("mask must be a bool array (N,)"))?;
    let values = array.to_vec()?;
    if values.len() != n {
        return Err(PyValueError::new_err(format!(
            "mask must have shape ({n},), got ({},)",
            values.len()
        )));
    }
    Ok(values)
}

/// `(3,)` for every row or `(N, 3)`, one per row.
fn read_rows(
    name: &str,
    v: Option<&Bound<'_, PyAny>>,
    n: usize,
) -> PyResult<Vec<Option<TaskVector>>> {
    let Some(v) = v else {
        return Ok(vec![None; n]);
    };
    let batch = read::<3, 1>(name, v)?;
    match (batch.batched, batch.items.as_slice()) {
        (false, [one]) => Ok(vec![Some(*one); n]),
        (true, items) if items.len() == n => Ok(items.iter().copied().map(Some).collect()),
        _ => Err(PyValueError::new_err(format!(
            "{name} must have shape (3,) or ({n}, 3)"
        ))),
    }
}

#[pymethods]
impl PyPlantBatch {
    // Documented in the class docstring: Python shows that for the constructor.
    #[new]
    #[pyo3(signature = (
        n, preset="ideal", *, params=None, payload=1.0, friction_scale=1.0, cutting=false,
        seed=1, sample_time=1e-3, delay=None
    ))]
    #[allow(
        clippy::too_many_arguments,
        reason = "the plant options of pm-sim paper, by keyword"
    )]
    fn new(
        py: Python<'_>,
        n: usize,
        preset: &str,
        params: Option<&PyParams>,
        payload: f64,
        friction_scale: f64,
        cutting: bool,
        seed: u64,
        sample_time: f64,
        delay: Option<bool>,
    ) -> PyResult<Self> {
        if n == 0 {
            return Err(PyValueError::new_err("n must be at least 1"));
        }
        let setup = Setup::new(
            py,
            preset,
            params,
            payload,
            friction_scale,
            cutting,
            seed,
            sample_time,
            delay,
        )?;
        let members = (0..n)
            .map(|i| {
                let seed = seed.wrapping_add(i as u64);
                setup.plant(seed, None, None).map(|plant| Member {
                    seed,
                    plant,
                    error: None,
                })
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| plant_err(py, &e, None))?;
        Ok(Self { setup, members })
    }

    /// Restarts the plants in ``mask`` at time 0 (as ``Plant.reset``),
    /// clearing their failures.
    ///
    /// Args:
    ///     x0: (3,) for all or (N, 3); None: the paper trajectory's X_d(0).
    ///     xdot0: (3,) or (N, 3); None: at rest.
    ///     seed: plant i's new seed is ``seed + i``; None: each keeps its
    ///         own (the same noise again).
    ///     mask: (N,) bool, the plants to reset; None: all.
    ///
    /// Returns:
    ///     MeasurementBatch: the reset plants' measurements at t = 0 (the
    ///     other rows NaN, ``ok`` False).
    ///
    /// Raises:
    ///     PlantError: a row's x0 is not a valid pose or its xdot0 not
    ///         finite (``row`` names it); no plant is then changed.
    #[pyo3(signature = (x0=None, xdot0=None, seed=None, mask=None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        x0: Option<&Bound<'_, PyAny>>,
        xdot0: Option<&Bound<'_, PyAny>>,
        seed: Option<u64>,
        mask: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyMeasurementBatch> {
        let n = self.members.len();
        let (x0, xdot0, mask) = (
            read_rows("x0", x0, n)?,
            read_rows("xdot0", xdot0, n)?,
            read_mask(mask, n)?,
        );
        let setup = self.setup;
        let members = &self.members;
        let fresh = guarded(py, true, || {
            (0..n)
                .into_par_iter()
                .map(|i| {
                    if !mask[i] {
                        return Ok(None);
                    }
                    let seed = seed.map_or(members[i].seed, |s| s.wrapping_add(i as u64));
                    let mut plant = setup.plant(seed, x0[i], xdot0[i]).map_err(|e| (i, e))?;
                    let m = plant.measure().map_err(|e| (i, e))?;
                    Ok(Some((seed, plant, m)))
                })
                .collect::<Result<Vec<_>, (usize, PlantError)>>()
        })?
        .map_err(|(row, e)| plant_err(py, &e, Some(row)))?;
        let mut rows = Vec::with_capacity(n);
        for (member, fresh) in self.members.iter_mut().zip(fresh) {
            match fresh {
                Some((seed, plant, m)) => {
                    *member = Member {
                        seed,
                        plant,
                        error: None,
                    };
                    rows.push((0.0, Some(m)));
                }
                None => rows.push((member.plant.plant().time(), None)),
            }
        }
        PyMeasurementBatch::new(py, &rows)
    }

    /// One sample period of every plant in ``mask`` that has not failed
    /// (as ``Plant.step``), in parallel with the GIL released.
    ///
    /// Args:
    ///     forces: drive commands (N): (N, 4) float64, row i for plant i.
    ///     mask: (N,) bool, the plants to step; None: all.
    ///
    /// Returns:
    ///     MeasurementBatch: row i is plant i's new measurement, or NaN with
    ///     ``ok`` False if it was masked out, had failed, or failed now
    ///     (``errors[i]`` says why).
    ///
    /// Raises:
    ///     TypeError, ValueError: forces is not an (N, 4) float64 array.
    ///     PlantError: a stepped row of forces is not finite (``row`` names
    ///         the first); no plant is then stepped.
    #[pyo3(signature = (forces, mask=None))]
    fn step(
        &mut self,
        py: Python<'_>,
        forces: &Bound<'_, PyAny>,
        mask: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PyMeasurementBatch> {
        let n = self.members.len();
        let batch = read::<4, 1>("forces", forces)?;
        if !batch.batched || batch.items.len() != n {
            return Err(PyValueError::new_err(format!(
                "forces must have shape ({n}, 4)"
            )));
        }
        let mask = read_mask(mask, n)?;
        let forces = batch.items;
        if let Some(row) = (0..n).find(|&i| mask[i] && !forces[i].iter().all(|v| v.is_finite())) {
            return Err(plant_err(py, &PlantError::NonFiniteCommand, Some(row)));
        }
        let members = &mut self.members;
        let rows = guarded(py, true, || {
            members
                .par_iter_mut()
                .zip(forces.par_iter().zip(mask.par_iter()))
                .map(|(member, (f, &on))| {
                    if !on || member.error.is_some() {
                        return (member.plant.plant().time(), None);
                    }
                    let stepped = member
                        .plant
                        .advance(f)
                        .and_then(|()| member.plant.measure());
                    let t = member.plant.plant().time();
                    match stepped {
                        Ok(m) => (t, Some(m)),
                        Err(e) => {
                            member.error = Some(e);
                            (t, None)
                        }
                    }
                })
                .collect::<Vec<_>>()
        })?;
        PyMeasurementBatch::new(py, &rows)
    }

    fn __len__(&self) -> usize {
        self.members.len()
    }

    /// Number of plants N.
    #[getter]
    fn n(&self) -> usize {
        self.members.len()
    }

    /// Each plant's failure (the message), or None: a list of N.
    #[getter]
    fn errors(&self) -> Vec<Option<String>> {
        self.members
            .iter()
            .map(|m| m.error.map(|e| e.to_string()))
            .collect()
    }

    /// Each plant's time (s): (N,).
    #[getter]
    fn t<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        write_scalars(py, true, self.each(|p| p.plant().time()))
    }

    /// True task coordinates X (m, rad, rad): (N, 3).
    #[getter]
    fn task<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, true, &self.each(|p| p.plant().task()))
    }

    /// True task rates Ẋ: (N, 3).
    #[getter]
    fn task_rate<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, true, &self.each(|p| p.plant().task_rate()))
    }

    /// The drives' actual forces f_a (N): (N, 4).
    #[getter]
    fn drive_forces<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, true, &self.each(|p| p.plant().drive_forces()))
    }

    /// True limb lengths d (m): (N, 4); NaN rows for invalid states.
    #[getter]
    fn lengths<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, true, &self.each(|p| joint_state(p).0))
    }

    /// True limb rates ḋ (m/s): (N, 4); NaN rows for invalid states.
    #[getter]
    fn rates<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, true, &self.each(|p| joint_state(p).1))
    }

    /// Transmitted forces τ = f_a − f_fr (N): (N, 4); NaN rows for invalid
    /// states.
    #[getter]
    fn transmitted<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        write(py, true, &self.each(|p| joint_state(p).2))
    }

    /// Each plant's noise seed: a list of N.
    #[getter]
    fn seeds(&self) -> Vec<u64> {
        self.members.iter().map(|m| m.seed).collect()
    }

    /// ``"ideal"`` or ``"realistic"``.
    #[getter]
    fn preset(&self) -> &'static str {
        self.setup.preset.name()
    }

    /// The sample period T_s (s).
    #[getter]
    fn sample_time(&self) -> f64 {
        self.setup.sample_time
    }

    /// Whether the one-sample computation delay is on.
    #[getter]
    fn delay(&self) -> bool {
        self.setup.delay
    }

    /// The drives' force limit (N).
    #[getter]
    fn force_limit(&self) -> f64 {
        self.setup.config.drive.force_limit
    }

    /// The plants' true parameters (payload included).
    #[getter]
    fn params(&self) -> PyParams {
        PyParams(self.setup.config.params)
    }

    fn __repr__(&self) -> String {
        format!(
            "PlantBatch(n={}, preset={:?})",
            self.members.len(),
            self.setup.preset.name()
        )
    }
}

impl PyPlantBatch {
    fn each<T>(&self, f: impl Fn(&SampledPlant) -> T) -> Vec<T> {
        self.members.iter().map(|m| f(&m.plant)).collect()
    }
}

/// Adds `Plant`, `PlantBatch` and their measurement classes.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMeasurement>()?;
    m.add_class::<PyPlant>()?;
    m.add_class::<PyMeasurementBatch>()?;
    m.add_class::<PyPlantBatch>()?;
    Ok(())
}
