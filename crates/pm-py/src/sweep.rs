//! pm-sim's sweeps from Python (pm_sim::sweep): expand a spec into runs,
//! run one (what a Dask task calls) or all of them on rayon, each with the
//! GIL released. `pmech.sweep` builds on these.

use std::path::PathBuf;
use std::sync::Mutex;

use pm_sim::sweep::{
    Cell, CsvOutput, Run, Summary, SweepError, SweepSpec, columns, execute, execute_all, expand,
};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyString};

use crate::errors::{PmechError, guarded};

fn spec_err(e: &impl core::fmt::Display) -> PyErr {
    PmechError::new_err(e.to_string())
}

fn parse_run(run: &str) -> PyResult<Run> {
    serde_json::from_str(run).map_err(|e| spec_err(&format!("not a run of sweep_expand: {e}")))
}

/// The row of an outcome as a dict over ``sweep_columns()``.
fn row_dict<'py>(py: Python<'py>, cols: &[String], row: &[Cell]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, c) in cols.iter().zip(row) {
        match c {
            Cell::Empty => d.set_item(k, py.None())?,
            Cell::Bool(b) => d.set_item(k, *b)?,
            Cell::UInt(x) => d.set_item(k, *x)?,
            Cell::Int(x) => d.set_item(k, *x)?,
            Cell::Float(x) => d.set_item(k, *x)?,
            Cell::Text(s) => d.set_item(k, s)?,
        }
    }
    Ok(d)
}

/// Every run of a sweep spec (pm_sim::sweep::expand), each as a JSON string
/// for ``sweep_run``.
///
/// Args:
///     spec: the spec's text (see ``pm-sim sweep``: ``[base]``, ``[grid]``,
///         ``[random]``).
///     format: ``"toml"`` or ``"json"`` (the same structure).
///
/// Raises:
///     PmechError: a malformed spec (unknown parameter, wrong type, empty
///         axis), with the parser's message.
#[pyfunction]
#[pyo3(signature = (spec, format="toml"))]
fn sweep_expand(spec: &str, format: &str) -> PyResult<Vec<String>> {
    let spec = match format {
        "toml" => SweepSpec::from_toml(spec),
        "json" => SweepSpec::from_json(spec),
        other => {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "format must be \"toml\" or \"json\", got {other:?}"
            )));
        }
    }
    .map_err(|e| spec_err(&e))?;
    let runs = expand(&spec).map_err(|e| spec_err(&e))?;
    runs.iter()
        .map(|r| serde_json::to_string(r).map_err(|e| spec_err(&e)))
        .collect()
}

/// The columns of a sweep's rows, in order (pm_sim::sweep::columns).
#[pyfunction]
fn sweep_columns() -> Vec<String> {
    columns()
}

/// Runs one run of ``sweep_expand`` with the GIL released and returns its
/// row (a dict over ``sweep_columns()``). A failed or unstable run is a row
/// with its ``status`` and ``reason``, not an exception.
///
/// Raises:
///     PmechError: ``run`` is not a run of ``sweep_expand``.
#[pyfunction]
fn sweep_run<'py>(py: Python<'py>, run: &str) -> PyResult<Bound<'py, PyDict>> {
    let run = parse_run(run)?;
    let outcome = guarded(py, true, || execute(&run))?;
    row_dict(py, &columns(), &outcome.row())
}

/// Runs the runs of ``sweep_expand`` on a rayon pool of ``threads`` threads
/// (None: all cores) with the GIL released; the rows in the order of
/// ``runs``.
///
/// Raises:
///     PmechError: an entry is not a run of ``sweep_expand``, or the pool
///         cannot be built.
#[pyfunction]
#[pyo3(signature = (runs, threads=None))]
fn sweep_local<'py>(
    py: Python<'py>,
    runs: Vec<String>,
    threads: Option<usize>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let runs: Vec<Run> = runs.iter().map(|r| parse_run(r)).collect::<PyResult<_>>()?;
    let outcomes =
        guarded(py, true, || execute_all(&runs, threads, |_| {}))?.map_err(|e| spec_err(&e))?;
    let cols = columns();
    outcomes
        .iter()
        .map(|o| row_dict(py, &cols, &o.row()))
        .collect()
}

fn summary_dict<'py>(py: Python<'py>, s: &Summary) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("ran", s.ran())?;
    d.set_item("ok", s.ok)?;
    d.set_item("unstable", s.unstable)?;
    d.set_item("error", s.error)?;
    Ok(d)
}

/// Runs the runs of ``sweep_expand`` that the sweep CSV at ``out`` does not
/// hold yet, on rayon with the GIL released, appending each row to ``out``
/// as it finishes (pm_sim::sweep::CsvOutput: the format of ``pm-sim sweep
/// --out``, resumable). Returns ``{"ran", "ok", "unstable", "error"}``.
///
/// Raises:
///     PmechError: a malformed run, or an ``out`` that is not a sweep CSV
///         of this version (before any run); rows that could not be
///         written (after every run, each named by its run id: the sweep
///         goes on past them).
#[pyfunction]
#[pyo3(signature = (runs, out, threads=None))]
fn sweep_to_csv<'py>(
    py: Python<'py>,
    runs: Vec<String>,
    out: PathBuf,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    let runs: Vec<Run> = runs.iter().map(|r| parse_run(r)).collect::<PyResult<_>>()?;
    let summary = guarded(py, true, || -> Result<Summary, SweepError> {
        let output = CsvOutput::open(&out)?;
        let todo: Vec<Run> = runs.into_iter().filter(|r| !output.holds(&r.id)).collect();
        let state = Mutex::new((output, Summary::default()));
        execute_all(&todo, threads, |o| {
            let mut guard = state
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            let (output, summary) = &mut *guard;
            output.record(o, summary);
        })?;
        let (_, summary) = state
            .into_inner()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        Ok(summary)
    })?
    .map_err(|e| spec_err(&e))?;
    if !summary.unwritten.is_empty() {
        let lines: Vec<String> = summary
            .unwritten
            .iter()
            .map(|u| format!("run {}: {}", u.id, u.message))
            .collect();
        return Err(spec_err(&format!(
            "{}: {} rows not written (the other runs were): {}",
            out.display(),
            lines.len(),
            lines.join("; ")
        )));
    }
    summary_dict(py, &summary)
}

/// A sweep CSV open for appending rows that come back one by one (from a
/// Dask cluster): ``SweepOutput(path)`` creates it with its header or
/// resumes it (cutting a partial last line), ``holds(id)`` tells whether a
/// run is in it, ``append(row)`` writes a row of ``sweep_run`` and flushes.
#[pyclass(module = "pmech._native", name = "SweepOutput")]
pub struct PySweepOutput {
    output: CsvOutput,
}

fn cell(value: &Bound<'_, PyAny>, column: &str) -> PyResult<Cell> {
    Ok(if value.is_none() {
        Cell::Empty
    } else if value.is_instance_of::<PyBool>() {
        Cell::Bool(value.extract()?)
    } else if value.is_instance_of::<PyInt>() {
        match value.extract::<u64>() {
            Ok(x) => Cell::UInt(x),
            Err(_) => Cell::Int(value.extract()?),
        }
    } else if value.is_instance_of::<PyFloat>() {
        Cell::Float(value.extract()?)
    } else if value.is_instance_of::<PyString>() {
        Cell::Text(value.extract()?)
    } else {
        return Err(pyo3::exceptions::PyTypeError::new_err(format!(
            "column {column:?}: a {} is not a sweep cell (None, bool, int, float or str)",
            value.get_type().name()?
        )));
    })
}

#[pymethods]
impl PySweepOutput {
    #[new]
    fn new(path: PathBuf) -> PyResult<Self> {
        CsvOutput::open(&path)
            .map(|output| Self { output })
            .map_err(|e| spec_err(&e))
    }

    /// Whether the file holds the run with this id.
    fn holds(&self, id: &str) -> bool {
        self.output.holds(id)
    }

    /// Appends a row of ``sweep_run`` (a dict over ``sweep_columns()``).
    ///
    /// Raises:
    ///     KeyError: a column is missing; TypeError: a value is not a cell;
    ///     PmechError: an I/O failure.
    fn append(&mut self, row: &Bound<'_, PyDict>) -> PyResult<()> {
        let cols = columns();
        let mut cells = Vec::with_capacity(cols.len());
        for c in &cols {
            let v = row
                .get_item(c)?
                .ok_or_else(|| pyo3::exceptions::PyKeyError::new_err(c.clone()))?;
            cells.push(cell(&v, c)?);
        }
        let Cell::Text(id) = &cells[0] else {
            return Err(pyo3::exceptions::PyTypeError::new_err(
                "column \"id\" must be a str",
            ));
        };
        let id = id.clone();
        self.output
            .append_row(&id, &cells)
            .map_err(|e| spec_err(&e))
    }
}

/// Adds the sweep functions.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(sweep_to_csv, m)?)?;
    m.add_class::<PySweepOutput>()?;
    m.add_function(wrap_pyfunction!(sweep_expand, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_columns, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_local, m)?)?;
    Ok(())
}
