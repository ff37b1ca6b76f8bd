//! The machine-tool accuracy study (issue 19): the realistic preset's
//! default controllers with every compensation, then with each one switched
//! off in turn and with none, on the nominal machine and on a mismatched
//! one (+20 % payload and the plant's friction 30 % above the controller's
//! table), as `pm-sim accuracy --params <file>` prints it.
//!
//! The controller's friction comes from its params file only (typically
//! what `pm-sim identify` wrote from a realistic excitation run); the
//! mismatch case scales the *plant's* friction, which the controller never
//! sees.

use crate::scenario::Compensations;
use crate::sweep::{
    Controller, Outcome, PresetName, Run, RunParams, SweepError, execute_all, run_id,
};

/// A machine the study runs on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Machine {
    /// Name in the table.
    pub name: &'static str,
    /// Plant platform mass and inertia over the controller's.
    pub payload: f64,
    /// Plant friction over the preset's (which the identification found).
    pub friction_scale: f64,
}

/// The nominal machine and the mismatched one (module docs).
pub const MACHINES: [Machine; 2] = [
    Machine {
        name: "nominal",
        payload: 1.0,
        friction_scale: 1.0,
    },
    Machine {
        name: "+20 % payload, friction ×1.3",
        payload: 1.2,
        friction_scale: 1.3,
    },
];

/// The compensation sets of the study: all, each one left out, none.
#[must_use]
pub fn compensation_sets() -> Vec<(String, Compensations)> {
    let all = Compensations::ALL;
    let mut out = vec![("all".to_owned(), all)];
    for name in Compensations::NAMES {
        let mut c = all;
        match name {
            "friction" => c.friction = false,
            "lag" => c.lag = false,
            "delay" => c.delay = false,
            _ => c.observer = false,
        }
        out.push((format!("all but {name}"), c));
    }
    out.push(("none".to_owned(), Compensations::NONE));
    out
}

/// One row of the study: its labels and the run.
#[derive(Debug, Clone)]
pub struct Case {
    /// The machine.
    pub machine: Machine,
    /// The compensation set's label.
    pub label: String,
    /// The run.
    pub run: Run,
}

/// The study's runs for the controller params file `params` and noise seed
/// `seed`: both controllers × [`MACHINES`] × [`compensation_sets`].
#[must_use]
pub fn cases(params: &str, seed: u64) -> Vec<Case> {
    let mut out = Vec::new();
    for controller in [Controller::Bpnn, Controller::Pid] {
        for machine in MACHINES {
            for (label, set) in compensation_sets() {
                let params = RunParams {
                    controller,
                    preset: PresetName::Realistic,
                    seed,
                    payload: machine.payload,
                    friction_scale: Some(machine.friction_scale),
                    compensate: Some(set.name()),
                    params: Some(params.to_owned()),
                    ..RunParams::default()
                };
                out.push(Case {
                    machine,
                    label,
                    run: Run {
                        index: out.len(),
                        id: run_id(&params),
                        params,
                    },
                });
            }
        }
    }
    out
}

/// Runs `cases` in parallel (rayon, every core).
///
/// # Errors
/// [`SweepError::Pool`] if the thread pool cannot be built.
pub fn run_cases(cases: &[Case]) -> Result<Vec<Outcome>, SweepError> {
    let runs: Vec<Run> = cases.iter().map(|c| c.run.clone()).collect();
    execute_all(&runs, None, |_| {})
}

/// The worst entry of per-limb values.
#[must_use]
pub fn worst(values: &[f64]) -> f64 {
    values.iter().copied().fold(0.0, f64::max)
}

/// The study as a markdown table: worst-limb joint RMS and max and the
/// tool tip's RMS and max error over [1 s, T], per controller, machine and
/// compensation set.
#[must_use]
pub fn table(cases: &[Case], outcomes: &[Outcome]) -> String {
    let mut out = String::from(
        "| controller | machine | compensation | worst joint RMS [1,5] (m) | worst joint max [1,5] (m) | tip RMS / max [1,5] (µm) | status |\n|---|---|---|---|---|---|---|\n",
    );
    for (c, o) in cases.iter().zip(outcomes) {
        let nan = f64::NAN;
        let (rms, max, tip_rms, tip_max) = o.metrics.as_ref().map_or((nan, nan, nan, nan), |m| {
            (
                worst(&m.joint_rms_1_5),
                worst(&m.joint_max_1_5),
                m.tcp_rms_1_5 * 1e6,
                m.tcp_max_1_5 * 1e6,
            )
        });
        let status = if o.reason.is_empty() {
            o.status.name().to_owned()
        } else {
            format!("{}: {}", o.status.name(), o.reason)
        };
        out.push_str(&format!(
            "| {} | {} | {} | {rms:.3e} | {max:.3e} | {tip_rms:.2} / {tip_max:.2} | {status} |\n",
            match c.run.params.controller {
                Controller::Bpnn => "bpnn",
                Controller::Pid => "pid",
                Controller::Adaptive => "adaptive",
            },
            c.machine.name,
            c.label
        ));
    }
    out
}
