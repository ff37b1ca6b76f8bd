//! Workspace-level: the machine-tool accuracy bars of issue 19, through the
//! whole pipeline a lab runs. A realistic excitation run (pm-sim, MCAP
//! written and read back), identified as `pm-sim identify` does with the
//! realistic options, written as a params file; then the realistic preset's
//! default controllers with that file ([`pm_sim::accuracy`], what
//! `pm-sim accuracy` prints) on eq 44:
//! * the nominal machine: worst-limb joint RMS over [1, 5] s ≤ 1·10⁻⁵ m for
//!   both controllers (6.5·10⁻⁴ / 1.5·10⁻³ m without compensation);
//! * +20 % payload and the plant's friction 30 % above the file's:
//!   ≤ 3·10⁻⁵ m for the proposed controller, and every compensation
//!   contributes (each one left out is worse);
//! * the controller's friction feed-forward comes from its file only: it is
//!   the same, bit for bit, whatever the plant's friction, and it is the
//!   friction law of the file's table at the desired rates.

use pm_core::Params;
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::{acceleration_bias, inverse_jacobian};
use pm_core::trajectory::paper_trajectory;
use pm_sim::accuracy::{MACHINES, cases, run_cases, worst};
use pm_sim::excitation::{design, excitation_scenario, record_excitation};
use pm_sim::identification::{DataOptions, identify};
use pm_sim::params_file::ParamsFile;
use pm_sim::recording::{RecorderOptions, Recording};
use pm_sim::scenario::{ControllerKind, Preset, run};
use pm_sim::sweep::{Controller, PresetName, RunParams};

/// `pm-sim excite --preset realistic --duration 20` then `pm-sim identify
/// --delay 1 --drive-lag 0.002 --cutoff 100 --decimation 1
/// --parallel-cutoff 10 --min-rate 0.01` into `dir/params.toml`.
fn identified_params(dir: &std::path::Path) -> String {
    let mcap = dir.join("excite.mcap");
    let (excitation, _) = design(&Params::paper(), 1, 8).expect("excitation");
    let scenario = excitation_scenario(
        ControllerKind::BpNetwork,
        Preset::Realistic,
        Params::paper(),
        1,
        20.0,
    )
    .expect("scenario");
    let (result, _) =
        record_excitation(&excitation, &scenario, &mcap, &RecorderOptions::default()).expect("run");
    assert!(result.stopped.is_none(), "{:?}", result.stopped);
    let recording = Recording::read(&mcap).expect("read back");
    let options = DataOptions {
        cutoff: Some(100.0),
        delay: 1,
        drive_time_constant: 0.002,
        decimation: 1,
        parallel_cutoff: Some(10.0),
        min_rate: Some(0.01),
        ..DataOptions::default()
    };
    let id = identify(&recording, &Params::paper(), &options, 1e-3).expect("identify");
    let path = dir.join("params.toml");
    ParamsFile::identified(&id, &Params::paper())
        .expect("valid model")
        .write(&path)
        .expect("write");
    path.to_string_lossy().into_owned()
}

#[test]
fn identified_friction_and_the_compensations_meet_the_machine_tool_bars() {
    let dir = tempfile::tempdir().expect("tempdir");
    let params = identified_params(dir.path());
    let file = ParamsFile::read(&params).expect("read");
    let friction = *file.known_friction().expect("identified friction");
    for f in &friction {
        assert!(
            (f.viscous - 40.0).abs() < 0.2 && (f.coulomb - 15.0).abs() < 0.1,
            "{f:?}"
        );
    }

    let cases = cases(&params, 1);
    let outcomes = run_cases(&cases).expect("runs");
    let rms = |controller: Controller, machine: usize, label: &str| {
        let (_, o) = cases
            .iter()
            .zip(&outcomes)
            .find(|(c, _)| {
                c.run.params.controller == controller
                    && c.machine == MACHINES[machine]
                    && c.label == label
            })
            .expect("case");
        worst(&o.metrics.as_ref().expect("metrics").joint_rms_1_5)
    };
    for controller in [Controller::Bpnn, Controller::Pid] {
        let (all, none) = (rms(controller, 0, "all"), rms(controller, 0, "none"));
        eprintln!("{controller:?} nominal: all {all:.3e} m, none {none:.3e} m");
        assert!(all <= 1e-5, "{controller:?}: {all:e}");
        assert!(none > 10.0 * all);
    }
    let mismatch = rms(Controller::Bpnn, 1, "all");
    eprintln!("Bpnn +20 % payload, friction x1.3: all {mismatch:.3e} m");
    assert!(mismatch <= 3e-5, "{mismatch:e}");
    for name in ["friction", "lag", "delay", "observer"] {
        let without = rms(Controller::Bpnn, 1, &format!("all but {name}"));
        eprintln!("  all but {name}: {without:.3e} m");
        assert!(without > mismatch, "{name}: {without:e} vs {mismatch:e}");
    }

    // The feed-forward knows the file, not the plant.
    let feed_forward = |friction_scale: f64| {
        let s = RunParams {
            preset: PresetName::Realistic,
            duration: 1.0,
            friction_scale: Some(friction_scale),
            payload: 1.2,
            params: Some(params.clone()),
            ..RunParams::default()
        }
        .scenario()
        .expect("scenario");
        // From t = 0: the samples before are the lead-in's (pm_sim::lead_in).
        run(&s, |_| {})
            .expect("run")
            .samples
            .iter()
            .filter(|s| s.t >= -1e-12)
            .map(|s| s.status.friction_feed_forward)
            .collect::<Vec<_>>()
    };
    let (a, b) = (feed_forward(1.0), feed_forward(1.3));
    assert_eq!(a.len(), 1000);
    assert_eq!(a, b, "the plant's friction reached the feed-forward");
    // The law of the file at the desired rates one delay (1 ms) ahead,
    // written out here.
    let h = 1e-3;
    for (k, ff) in a.iter().enumerate().step_by(37) {
        let r = paper_trajectory(k as f64 * 1e-3);
        let l = inverse_kinematics(&file.params, &r.position).expect("ik");
        let j0 = inverse_jacobian(&l);
        let v = j0 * r.velocity + (j0 * r.acceleration + acceleration_bias(&l, &r.velocity)) * h;
        for i in 0..4 {
            let f = &friction[i];
            let want = f.viscous * v[i] + f.coulomb * (v[i] / 1e-3).tanh() + f.offset;
            assert!(
                (ff[i] - want).abs() < 1e-9,
                "sample {k} limb {i}: {} vs {want}",
                ff[i]
            );
        }
    }
}
