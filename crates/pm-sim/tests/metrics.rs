//! The streaming metrics against a straightforward re-computation from the
//! run's samples, and the accumulator's bounded memory.

use nalgebra::Vector3;
use pm_core::control::hybrid::HybridMode;
use pm_core::{Params, TaskVector};
use pm_sim::metrics::{Metrics, MetricsAccumulator, SETTLING_BAND, STABLE_BAND, compute_metrics};
use pm_sim::scenario::{ControllerKind, GainSet, Preset, Sample, Scenario, paper_scenario, run};

fn scenario(kind: ControllerKind, preset: Preset, duration: f64) -> Scenario {
    let mut s = paper_scenario(
        kind,
        HybridMode::WrenchConsistent,
        preset,
        GainSet::Default,
        Params::paper(),
        7,
    )
    .unwrap();
    s.duration = duration;
    s
}

fn rms_direct<const N: usize>(rows: &[[f64; N]]) -> [f64; N] {
    core::array::from_fn(|i| {
        (rows.iter().map(|r| r[i].powi(2)).sum::<f64>() / rows.len() as f64).sqrt()
    })
}

fn max_direct<const N: usize>(rows: &[[f64; N]]) -> [f64; N] {
    core::array::from_fn(|i| rows.iter().map(|r| r[i].abs()).fold(0.0, f64::max))
}

fn close<const N: usize>(a: &[f64; N], b: &[f64; N], what: &str) {
    for (x, y) in a.iter().zip(b) {
        assert!(
            (x - y).abs() <= 1e-15 * y.abs().max(f64::MIN_POSITIVE),
            "{what}: {a:?} vs {b:?}"
        );
    }
}

/// The metrics written out directly from their definitions (module docs of
/// `pm_sim::metrics`), for comparison: the windows on the reference's
/// clock, the lead-in's samples (`t < 0`) only in the run's totals.
fn check_against_direct(all: &[Sample], ts: f64, m: &Metrics) {
    let err = |s: &Sample| -> [f64; 4] { (s.lengths - s.lengths_d).into() };
    let end = all.last().unwrap().t + ts;
    let lead = all.partition_point(|s| s.t < -1e-12);
    let samples = &all[lead..];
    let after_1: Vec<&Sample> = samples.iter().filter(|s| s.t >= 1.0 - 1e-12).collect();
    let joint_all: Vec<[f64; 4]> = samples.iter().map(err).collect();
    let joint_1: Vec<[f64; 4]> = after_1.iter().map(|s| err(s)).collect();
    close(&m.joint_rms_0_5, &rms_direct(&joint_all), "joint rms 0-5");
    close(&m.joint_rms_1_5, &rms_direct(&joint_1), "joint rms 1-5");
    close(&m.joint_max_1_5, &max_direct(&joint_1), "joint max 1-5");
    let f_err: Vec<[f64; 4]> = after_1
        .iter()
        .map(|s| (s.command - s.desired_forces).into())
        .collect();
    close(&m.force_err_rms_1_5, &rms_direct(&f_err), "force err rms");
    let cmd_all: Vec<[f64; 4]> = all.iter().map(|s| s.command.into()).collect();
    let cmd_1: Vec<[f64; 4]> = after_1.iter().map(|s| s.command.into()).collect();
    close(&m.peak_force, &max_direct(&cmd_all), "peak force");
    close(&m.force_rms_1_5, &rms_direct(&cmd_1), "force rms");
    let pre: Vec<[f64; 1]> = after_1.iter().map(|s| [s.status.preload]).collect();
    close(&[m.preload_rms_1_5], &rms_direct(&pre), "preload rms");
    let task: Vec<[f64; 3]> = after_1
        .iter()
        .map(|s| (s.reference.position - s.task).into())
        .collect();
    close(&m.task_rms_1_5, &rms_direct(&task), "task rms");
    // The tool tip written out from SPEC §1 and §7:
    // t = [0, −z tan α, z] + L [sβ, −sα cβ, cα cβ].
    let l = m.tool_length;
    assert_eq!(l, 0.2);
    let tip_and_axis = |x: &TaskVector| {
        let (z, a, b) = (x[0], x[1], x[2]);
        let axis = Vector3::new(b.sin(), -a.sin() * b.cos(), a.cos() * b.cos());
        (Vector3::new(0.0, -z * a.tan(), z) + axis * l, axis)
    };
    let tool: Vec<[f64; 2]> = after_1
        .iter()
        .map(|s| {
            let (tip, axis) = tip_and_axis(&s.task);
            let (tip_d, axis_d) = tip_and_axis(&s.reference.position);
            // The angle between unit vectors from their chord.
            [
                (tip - tip_d).norm(),
                2.0 * ((axis - axis_d).norm() / 2.0).asin(),
            ]
        })
        .collect();
    let near = |a: f64, b: f64, what: &str| {
        assert!((a - b).abs() <= 1e-9 * b + 1e-15, "{what}: {a} vs {b}");
    };
    let (tool_rms, tool_max) = (rms_direct(&tool), max_direct(&tool));
    near(m.tcp_rms_1_5, tool_rms[0], "tcp rms");
    near(m.tcp_max_1_5, tool_max[0], "tcp max");
    near(m.tool_axis_rms_1_5, tool_rms[1], "axis rms");
    near(m.tool_axis_max_1_5, tool_max[1], "axis max");
    assert!(m.contour.is_none());
    assert_eq!(m.samples, all.len());
    assert_eq!(m.duration, end);
    assert_eq!(
        m.saturated_samples,
        all.iter()
            .filter(|s| s.status.saturated.contains(&true))
            .count()
    );
    assert_eq!(
        m.distribution_infeasible_samples,
        all.iter()
            .filter(|s| s.status.distribution_infeasible)
            .count()
    );
    // Settling: the first time from which every later sample is inside the band.
    let inside = |s: &Sample| err(s).iter().all(|e| e.abs() <= SETTLING_BAND);
    let settling = (0..samples.len())
        .find(|&k| samples[k..].iter().all(inside))
        .map(|k| samples[k].t);
    assert_eq!(m.settling_time, settling);
    let last_second: Vec<[f64; 4]> = samples
        .iter()
        .filter(|s| s.t >= end - 1.0 - 1e-12)
        .map(err)
        .collect();
    // The last second of a run holds exactly 1 s / Ts samples.
    assert_eq!(last_second.len(), (1.0 / ts).round() as usize);
    let stable = max_direct(&last_second).iter().all(|e| *e <= STABLE_BAND);
    assert_eq!(m.stable, stable);
}

#[test]
fn streaming_metrics_match_a_direct_computation_from_the_samples() {
    let mut settled = 0;
    for preset in [Preset::Ideal, Preset::Realistic] {
        for kind in [ControllerKind::BpNetwork, ControllerKind::Pid] {
            let s = scenario(kind, preset, 2.0);
            let r = run(&s, |_| {}).unwrap();
            // eq 44 moves at 0: the default entry's lead-in runs before it.
            let lead = r.samples.iter().filter(|x| x.t < 0.0).count();
            assert!(r.stopped.is_none() && lead > 0 && r.samples.len() == lead + 2000);
            check_against_direct(&r.samples, s.controller.sample_time, &r.metrics);
            assert_eq!(compute_metrics(&r.samples, &s, true), r.metrics);
            settled += usize::from(r.metrics.settling_time.is_some());
        }
    }
    // The settling branch is exercised with a value, not only with `None`.
    assert!(settled > 0);
}

#[test]
fn the_accumulator_retains_one_second_however_long_the_run() {
    let s = scenario(ControllerKind::BpNetwork, Preset::Ideal, 1.0);
    let mut r = run(&s, |_| {}).unwrap();
    r.samples.retain(|x| x.t >= 0.0);
    let ts = s.controller.sample_time;
    let per_second = r.samples.len();
    assert_eq!(per_second, (1.0 / ts).round() as usize);
    let mut acc = MetricsAccumulator::new(&s);
    let mut pushed = 0usize;
    let mut retained_after_1s = 0;
    // 10 s of samples: the 1 s run repeated with its times shifted.
    for rep in 0..10 {
        for smp in &r.samples {
            let mut smp = *smp;
            smp.t = pushed as f64 * ts;
            acc.push(&smp);
            pushed += 1;
        }
        if rep == 0 {
            retained_after_1s = acc.retained();
        }
        assert_eq!(acc.retained(), retained_after_1s, "after {} s", rep + 1);
    }
    assert!(retained_after_1s >= per_second && retained_after_1s <= per_second + 2);
    assert_eq!(acc.finish(true).samples, pushed);
}
