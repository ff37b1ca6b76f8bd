//! Workspace-level: the adaptive law's first bar (issue 20), through the
//! scenario runner `pm-sim paper --controller adaptive` uses. On the ideal
//! plant with a +50 % payload (the controller keeps the nominal model):
//! * the adaptive law's worst-limb joint RMS over [3, 5] s is within 2× of
//!   the same law started from the true model (its start values and box
//!   moved to the true parameters);
//! * and at least 10× better than the fixed-gain controller (the
//!   conventional PID) with the nominal model;
//! * frozen from the start, the same law is far worse: the adaptation, not
//!   the feedback, makes the difference.

use pm_core::Real;
use pm_core::control::hybrid::PositionLaw;
use pm_core::friction::LimbFriction;
use pm_core::regressor::structured_parameters;
use pm_sim::scenario::{payload_params, run};
use pm_sim::sweep::{Controller, RunParams};

const PAYLOAD: Real = 1.5;

/// Worst-limb joint RMS over [3, 5] s of `controller` on the ideal plant
/// with the payload; `adjust` edits the adaptive law's configuration.
fn rms_3_5(
    controller: Controller,
    adjust: impl FnOnce(&mut pm_core::control::adaptive::AdaptiveConfig),
) -> Real {
    let mut scenario = RunParams {
        controller,
        payload: PAYLOAD,
        ..RunParams::default()
    }
    .scenario()
    .expect("scenario");
    if let PositionLaw::Adaptive(a) = &mut scenario.controller.position {
        adjust(a);
    }
    let result = run(&scenario, |_| {}).expect("run");
    assert!(result.stopped.is_none(), "{:?}", result.stopped);
    result
        .metrics
        .joint_rms_3_5
        .expect("a 5 s run reaches 3 s")
        .iter()
        .copied()
        .fold(0.0, Real::max)
}

#[test]
fn with_a_fifty_percent_payload_the_adaptive_law_nears_the_true_model() {
    let truth = structured_parameters(
        &payload_params(PAYLOAD).expect("model"),
        &[LimbFriction::default(); 4],
    );
    let mut moved = 0;
    let adaptive = rms_3_5(Controller::Adaptive, |_| {});
    let true_model = rms_3_5(Controller::Adaptive, |a| {
        a.lower += truth - a.initial;
        a.upper += truth - a.initial;
        a.initial = truth;
        moved += 1;
    });
    let frozen = rms_3_5(Controller::Adaptive, |a| {
        a.frozen = true;
        moved += 1;
    });
    assert_eq!(moved, 2, "the adaptive configuration was not reached");
    let pid = rms_3_5(Controller::Pid, |_| panic!("the PID has no adaptive law"));
    println!(
        "[3, 5] s worst-limb RMS: adaptive {adaptive:.3e} m, from the true model \
         {true_model:.3e} m, frozen {frozen:.3e} m, PID {pid:.3e} m"
    );
    assert!(
        adaptive <= 2.0 * true_model,
        "{adaptive:e} vs {true_model:e}"
    );
    assert!(10.0 * adaptive <= pid, "{adaptive:e} vs PID {pid:e}");
    assert!(
        10.0 * adaptive <= frozen,
        "{adaptive:e} vs frozen {frozen:e}"
    );
}
