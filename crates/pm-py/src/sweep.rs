//! pm-sim's sweeps from Python (pm_sim::sweep): expand a spec into runs,
//! run one (what a Dask task calls) or all of them on rayon, each with the
//! GIL released. `pmech.sweep` builds on these.

use pm_sim::sweep::{Cell, Run, SweepSpec, columns, execute, execute_all, expand};
use pyo3::prelude::*;
use pyo3::types::PyDict;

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

/// Adds the sweep functions.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(sweep_expand, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_columns, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_run, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_local, m)?)?;
    Ok(())
}
