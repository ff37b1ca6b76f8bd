//! Identification from real pm-sim MCAP recordings of an excitation run.

use pm_core::{Params, Real};
use pm_sim::excitation::{design, excitation_scenario};
use pm_sim::identification::{DataOptions, LimbFrictions, identify, structured_parameters};
use pm_sim::record::RunRecorder;
use pm_sim::recording::Recording;
use pm_sim::scenario::{Preset, run_with_reference};

/// Runs the designed excitation on `preset` with plant parameters `plant`,
/// records it to an MCAP file and reads it back.
fn recorded_run(preset: Preset, plant: Params, seed: u64, duration: Real) -> Recording {
    let (excitation, _) = design(&Params::paper(), 1, 8).expect("excitation");
    let scenario = excitation_scenario(preset, plant, seed, duration).expect("scenario");
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("excite.mcap");
    let mut recorder = RunRecorder::create(&path, &scenario).expect("recorder");
    let result = run_with_reference(
        &scenario,
        |t| excitation.reference(t),
        |s| recorder.record(s),
    )
    .expect("run");
    assert!(result.stopped.is_none(), "{:?}", result.stopped);
    recorder.finish(&result.metrics).expect("finish");
    Recording::read(&path).expect("read back")
}

#[test]
fn noise_free_excitation_recovers_the_base_parameters() {
    let truth_params = Params::paper();
    let recording = recorded_run(Preset::Ideal, truth_params, 1, 20.0);
    let options = DataOptions {
        cutoff: None,
        ..DataOptions::default()
    };
    let id = identify(&recording, &truth_params, &options, 1e-3).expect("identify");
    let truth = id.base.base_values(&structured_parameters(
        &truth_params,
        &LimbFrictions::default(),
    ));
    // Relative errors, against 0.01 (kg, kg·m, kg·m², N·s/m, N) for the
    // parameters that are zero on this plant (no friction, no offsets).
    let mut worst: Real = 0.0;
    let mut worst_mass: Real = 0.0;
    for (j, (e, t)) in id.estimate.values.iter().zip(&truth).enumerate() {
        let rel = (e - t).abs() / t.abs().max(1e-2);
        let name = id.base.describe(j);
        if name.starts_with("platform.m ") {
            worst_mass = worst_mass.max(rel);
        }
        worst = worst.max(rel);
    }
    eprintln!(
        "noise-free: worst relative error {worst:.2e}, masses {worst_mass:.2e}, cond {:.0}",
        id.estimate.condition
    );
    // Measured: masses 9e-8, worst 8.5e-4 (the spin-inertia difference and
    // the zero friction/offset entries); the floor is the zero-order hold's
    // O(h²) sawtooth at 1 kHz, which no stencil removes (README).
    assert!(worst_mass <= 1e-6, "mass combination {worst_mass:e}");
    assert!(worst <= 2e-3, "worst relative error {worst:e}");
}
