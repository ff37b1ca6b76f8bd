//! Tool paths from CAM from Python (pm_sim::path): `plan_path` reads a
//! program (CSV CL points or APT CLDATA) and plans it as `pm-sim path`
//! does (stage (a), the time-optimal maximal curve; stage (b), the
//! jerk-limited motion) with the GIL released, and returns the samples and
//! the limiting constraint along s. The exception `PathError` (a
//! `PmechError`) is defined and registered here.

use std::path::PathBuf;

use numpy::PyArray1;
use pm_core::Real;
use pm_core::distribution::ForceBounds;
use pm_sim::params_file::ParamsFile;
use pm_sim::path::geometry::GeometrySettings;
use pm_sim::path::motion::JerkSettings;
use pm_sim::path::run::machine_limits;
use pm_sim::path::topp::Limits;
use pm_sim::path::{Plan, PlanSettings, ReadError, limited_stretches, plan_program, read_program};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::{PmechError, guarded};
use crate::simulation::params_file_err;

pyo3::create_exception!(
    pmech,
    PathError,
    PmechError,
    "A program refused before any motion (pm_sim::path::ReadError): a malformed line, a\n\
     zero tool vector, a NaN, a feed <= 0, a path out of the head's workspace, a planner\n\
     setting out of range (line 0), or no admissible motion. The message is pm-sim's,\n\
     FILE:LINE: reason, as `pm-sim path` prints it. Attributes: file, line (1-based; 0:\n\
     the file as a whole or a setting) and reason (the text after FILE:LINE: )."
);

/// The `PathError` of a refusal, with its `file`, `line` and `reason`.
fn path_err(py: Python<'_>, e: &ReadError) -> PyErr {
    let err = PathError::new_err(e.to_string());
    let set = || -> PyResult<()> {
        let v = err.value(py);
        v.setattr("file", &e.file)?;
        v.setattr("line", e.line)?;
        v.setattr("reason", e.reason.to_string())?;
        Ok(())
    };
    match set() {
        Ok(()) => err,
        Err(setattr_failed) => setattr_failed,
    }
}

/// What `plan_path` returns, computed with the GIL released.
struct Planned {
    plan: Plan,
    /// The tip speed `|t'(s)| ṡ` at each sample (m/s).
    feed: Vec<Real>,
}

fn plan(
    file: &std::path::Path,
    params: Option<&ParamsFile>,
    settings: PlanSettings,
) -> Result<Planned, ReadError> {
    let program = read_program(file)?;
    let (model, limits) = machine_limits(params, settings.limits);
    let plan = plan_program(&program, &model, &PlanSettings { limits, ..settings })?;
    let length = plan.path.length();
    let feed = plan
        .motion
        .samples
        .iter()
        .map(|st| plan.path.sample(st.s.clamp(0.0, length)).tip[1].norm() * st.speed)
        .collect();
    Ok(Planned { plan, feed })
}

/// Plans the CAM program ``file`` as ``pm-sim path FILE --plan-only`` does
/// (pm_sim::path::plan_program) and returns the motion, stage (a)'s maximal
/// curve and what limited it, as a dict.
///
/// Args:
///     file: the program: CL points as ``.csv`` (x,y,z,i,j,k,feed; mm,
///         mm/min), else APT CLDATA, in the part frame of SPEC §8.
///     params: the controller's params file (its model and ``[[friction]]``
///         table: the planner's model and friction), or None for the
///         paper's model without friction (``--params``).
///     tolerance: the smoothing tolerance ε (m; ``--tolerance-um`` in µm).
///     tip_jerk: the tip jerk limit (m/s³).
///     tip_acceleration: the tip acceleration limit along the path (m/s²).
///     joint_speed: the per-limb speed limit (m/s).
///     force_bound: the planner's force bound per limb (N): the drives'
///         2000 N less the 200 N feedback margin.
///     rapid_feed: the machine's rapid feed for RAPID moves (m/s;
///         ``--rapid-m-min`` in m/min).
///     grid: grid points of the parametrisation (3 to 200 000), or None:
///         one every half of the smoothing's half-width, 200 to 200 000.
///     sample_time: the motion's sample period (s): the controller's.
///
///     The defaults are ``pm-sim path``'s (a test compares them with its
///     ``--help``).
///
/// Returns:
///     dict with the jerk-limited motion, one entry per sample ``k``:
///     ``t`` (s), ``s`` (m), ``speed`` (ṡ, m/s), ``acceleration`` (s̈,
///     m/s²), ``jerk`` (s⃛, m/s³), ``feed`` (the tip speed ``|t'(s)| ṡ``,
///     m/s), each (K,); stage (a) on its grid: ``grid_s`` (m),
///     ``speed_max`` (the maximal path-speed curve ṡ_max, m/s),
///     ``feed_max`` (its tip speed, m/s), ``feed_programmed`` (m/s), each
///     (N,), ``limit`` (N,) str: the active constraint's class
///     (``none``, ``feed``, ``joint_speed``, ``tip_acceleration``,
///     ``force``), ``limit_name`` (N,) str (``joint_speed_2``,
///     ``force_1_4``, ...); ``limited``: the stretches where each class
///     limited the feed, a list of dicts ``limit``, ``s_start``, ``s_end``
///     (m), ``line`` (of the move), as ``--metrics-json``'s
///     ``path.limited``; ``duration_optimal`` (stage (a), s),
///     ``cycle_time`` (the motion, rest to rest, s), ``length`` (m),
///     ``grid`` (N), ``deviation_tip`` (m), ``deviation_axis`` (rad),
///     ``half_width`` (m) of the smoothing, ``jerk_limit`` (m/s³),
///     ``rounds`` (stage (b)'s re-planning rounds), ``window`` (its
///     filter window, s).
///
/// Raises:
///     PathError: the program is refused (its message names the file, the
///         line and the reason, exactly as ``pm-sim path`` prints it), or
///         a setting is out of range (not finite, ≤ 0, a grid outside
///         3–200 000: line 0).
///     OSError: the params file cannot be read.
///     ParamsError: the params file is not a valid model.
#[pyfunction]
#[pyo3(signature = (
    file, *, params=None, tolerance=5e-6, tip_jerk=50.0, tip_acceleration=3.0, joint_speed=0.5,
    force_bound=1800.0, rapid_feed=0.2, grid=None, sample_time=1e-3
))]
#[expect(
    clippy::too_many_arguments,
    reason = "the keyword options of `pm-sim path`"
)]
fn plan_path<'py>(
    py: Python<'py>,
    file: PathBuf,
    params: Option<PathBuf>,
    tolerance: f64,
    tip_jerk: f64,
    tip_acceleration: f64,
    joint_speed: f64,
    force_bound: f64,
    rapid_feed: f64,
    grid: Option<usize>,
    sample_time: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let params_file = params
        .map(|p| ParamsFile::read(&p).map_err(|e| params_file_err(&e)))
        .transpose()?;
    let settings = PlanSettings {
        geometry: GeometrySettings {
            tolerance,
            rapid_feed,
            ..GeometrySettings::default()
        },
        limits: Limits {
            force: ForceBounds::symmetric(force_bound),
            joint_speed,
            tip_acceleration: Some(tip_acceleration),
            ..Limits::default()
        },
        jerk: JerkSettings {
            tip_jerk,
            sample_time,
        },
        grid,
    };
    let Planned { plan, feed } = guarded(py, true, || plan(&file, params_file.as_ref(), settings))?
        .map_err(|e| path_err(py, &e))?;
    let out = PyDict::new(py);
    let samples = &plan.motion.samples;
    let column = |f: fn(&pm_sim::path::motion::PathState) -> f64| {
        PyArray1::from_vec(py, samples.iter().map(f).collect())
    };
    out.set_item("t", column(|st| st.t))?;
    out.set_item("s", column(|st| st.s))?;
    out.set_item("speed", column(|st| st.speed))?;
    out.set_item("acceleration", column(|st| st.acceleration))?;
    out.set_item("jerk", column(|st| st.jerk))?;
    out.set_item("feed", PyArray1::from_vec(py, feed))?;
    let points = &plan.problem.points;
    let maximal = &plan.motion.maximal;
    let on_grid = |values: Vec<f64>| PyArray1::from_vec(py, values);
    out.set_item("grid_s", on_grid(points.iter().map(|p| p.path.s).collect()))?;
    out.set_item(
        "speed_max",
        on_grid(maximal.x.iter().map(|x| x.sqrt()).collect()),
    )?;
    out.set_item(
        "feed_max",
        on_grid(
            points
                .iter()
                .zip(&maximal.x)
                .map(|(p, x)| x.sqrt() * p.path.tip[1].norm())
                .collect(),
        ),
    )?;
    out.set_item(
        "feed_programmed",
        on_grid(points.iter().map(|p| plan.path.feed_at(p.path.s)).collect()),
    )?;
    let numpy = py.import("numpy")?;
    let strings = |names: Vec<String>| numpy.call_method1("array", (names,));
    out.set_item(
        "limit",
        strings(
            maximal
                .active
                .iter()
                .map(|a| a.class().to_owned())
                .collect(),
        )?,
    )?;
    out.set_item(
        "limit_name",
        strings(maximal.active.iter().map(|a| a.name()).collect())?,
    )?;
    let limited = PyList::empty(py);
    for (class, s_start, s_end) in limited_stretches(maximal) {
        let d = PyDict::new(py);
        d.set_item("limit", class)?;
        d.set_item("s_start", s_start)?;
        d.set_item("s_end", s_end)?;
        d.set_item("line", plan.path.line_at(s_start))?;
        limited.append(d)?;
    }
    out.set_item("limited", limited)?;
    out.set_item("duration_optimal", maximal.duration())?;
    out.set_item("cycle_time", plan.motion.duration())?;
    out.set_item("length", plan.path.length())?;
    out.set_item("grid", points.len())?;
    let d = plan.path.deviation();
    out.set_item("deviation_tip", d.tip)?;
    out.set_item("deviation_axis", d.axis)?;
    out.set_item("half_width", d.half_width)?;
    out.set_item("jerk_limit", plan.motion.jerk_limit)?;
    out.set_item("rounds", plan.motion.rounds)?;
    out.set_item("window", plan.motion.window)?;
    Ok(out)
}

/// Adds `plan_path` and `PathError`.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("PathError", m.py().get_type::<PathError>())?;
    m.add_function(wrap_pyfunction!(plan_path, m)?)?;
    Ok(())
}
