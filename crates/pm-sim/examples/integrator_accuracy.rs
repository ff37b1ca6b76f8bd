//! How accurate the realistic plant's integrator is, and what a cheaper one
//! would cost in accuracy (docs/timing.md, *Round 3*): the paper scenario
//! with the BP-PID on the realistic plant, once with a tight adaptive
//! Dormand–Prince 5 (rtol 1e-11, atol 1e-13) as the reference, then with
//! each candidate; per candidate the largest difference of the true limb
//! lengths from the reference's over the 5 s, and the run's wall time.
//!
//! ```sh
//! cargo run --release -p pm-sim --example integrator_accuracy            # exact sensors
//! cargo run --release -p pm-sim --example integrator_accuracy -- noisy   # the preset's sensors
//! ```
//!
//! With exact sensors the difference is the integration error; with the
//! preset's 1 µm encoder and noisy rates it is dominated by the closed loop
//! reacting to quantisation steps that a nanometre moves across.

use core::num::NonZeroUsize;
use pm_core::Params;
use pm_core::control::hybrid::HybridMode;
use pm_sim::integrators::FixedStep;
use pm_sim::plant::Integration;
use pm_sim::scenario::{ControllerKind, GainSet, Preset, RunResult, paper_scenario, run};
use std::time::Instant;

fn main() -> Result<(), Box<dyn core::error::Error>> {
    let noisy = std::env::args().any(|a| a == "noisy");
    let mut base = paper_scenario(
        ControllerKind::BpNetwork,
        HybridMode::WrenchConsistent,
        Preset::Realistic,
        GainSet::Default,
        Params::paper(),
        1,
    )?;
    if !noisy {
        let s = &mut base.plant.sensors;
        s.encoder_resolution = 0.0;
        s.rate_noise = 0.0;
        s.force_noise = 0.0;
        s.force_offset = 0.0;
        s.vision_angle_noise = 0.0;
        s.vision_height_noise = 0.0;
    }
    let with = |integration| {
        let mut s = base;
        s.plant.integration = integration;
        s
    };
    let reference = run(
        &with(Integration::Adaptive {
            rtol: 1e-11,
            atol: 1e-13,
        }),
        |_| {},
    )?;
    let fixed = |method, substeps| Integration::Fixed {
        method,
        substeps: NonZeroUsize::new(substeps).unwrap_or(NonZeroUsize::MIN),
    };
    let candidates = [
        (
            "BS3 x 4 (the preset, 12 evaluations)",
            base.plant.integration,
        ),
        ("BS3 x 3 (9)", fixed(FixedStep::BogackiShampine3, 3)),
        ("BS3 x 2 (6)", fixed(FixedStep::BogackiShampine3, 2)),
        ("RK4 x 2 (8)", fixed(FixedStep::Rk4, 2)),
        ("RK4 x 3 (12)", fixed(FixedStep::Rk4, 3)),
        ("DP5 x 1 (6)", fixed(FixedStep::DormandPrince5, 1)),
        ("DP5 x 2 (12)", fixed(FixedStep::DormandPrince5, 2)),
        (
            "DP5 adaptive, rtol 1e-5, atol 1e-8",
            Integration::Adaptive {
                rtol: 1e-5,
                atol: 1e-8,
            },
        ),
        (
            "DP5 adaptive, rtol 1e-6, atol 1e-9",
            Integration::Adaptive {
                rtol: 1e-6,
                atol: 1e-9,
            },
        ),
        (
            "DP5 adaptive, rtol 1e-7, atol 1e-10",
            Integration::Adaptive {
                rtol: 1e-7,
                atol: 1e-10,
            },
        ),
    ];
    println!("sensors: {}", if noisy { "the preset's" } else { "exact" });
    println!("| integrator | max abs(d - d_ref) (m) | run (ms) |\n|---|---|---|");
    for (name, integration) in candidates {
        let started = Instant::now();
        let result = run(&with(integration), |_| {})?;
        let ms = started.elapsed().as_secs_f64() * 1e3;
        println!(
            "| {name} | {:.3e} | {ms:.1} |",
            deviation(&result, &reference)
        );
    }
    Ok(())
}

/// Largest difference of the true limb lengths between two runs (m).
fn deviation(a: &RunResult, b: &RunResult) -> f64 {
    a.samples
        .iter()
        .zip(&b.samples)
        .map(|(x, y)| (x.lengths - y.lengths).amax())
        .fold(0.0, f64::max)
}
