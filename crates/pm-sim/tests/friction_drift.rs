//! A plant whose friction is not its table's (issue 37, item 1, the
//! static part): the Stribeck curve and the drift of the coefficients,
//! checked against the shared law they reduce to, against each other's
//! formulation, and for refusals.

use pm_core::Real;
use pm_sim::plant::{FrictionConfig, FrictionDrift, Plant, Stribeck};
use pm_sim::scenario::{Preset, plant_preset, run};
use pm_sim::sweep::RunParams;

fn realistic() -> FrictionConfig {
    plant_preset(Preset::Realistic, pm_core::Params::paper(), 1).friction
}

#[test]
fn without_a_curve_or_a_drift_the_plant_has_the_shared_law_bit_for_bit() {
    let f = realistic();
    let law = f.limb();
    let mut checked = 0;
    for k in -200..=200 {
        let v = k as Real * 1e-4;
        assert_eq!(f.force(v, 3.0), law.force(v, f.smoothing_velocity), "{v}");
        checked += 1;
    }
    assert_eq!(checked, 401);
}

#[test]
fn the_stribeck_curve_breaks_away_above_coulomb_dips_and_joins_the_law_at_speed() {
    let base = realistic();
    let st = Stribeck {
        static_ratio: 1.5,
        velocity: 2e-3,
    };
    let f = FrictionConfig {
        stribeck: Some(st),
        ..base
    };
    let law = base.limb();
    // Odd in the rate.
    for k in 1..100 {
        let v = k as Real * 1e-4;
        assert_eq!(f.force(-v, 0.0), -f.force(v, 0.0));
    }
    // The Coulomb part `f − c_v ḋ` peaks above F_c and at most F_s (the
    // smoothing over v_s = 1 mm/s rounds the breakaway off: 17.5 N of
    // 22.5 N at v_st = 2 mm/s), then falls (the Stribeck dip) and joins the
    // shared law well above v_st.
    let coulomb = |v: Real| f.force(v, 0.0) - base.viscous * v;
    let grid: Vec<Real> = (1..=400).map(|k| k as Real * 5e-5).collect();
    let (peak_at, peak) = grid
        .iter()
        .map(|&v| (v, coulomb(v)))
        .fold((0.0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    println!(
        "peak {peak:.3} N at {:.2} mm/s (F_c {} N, F_s {} N)",
        peak_at * 1e3,
        base.coulomb,
        1.5 * base.coulomb
    );
    assert!(
        peak > 1.1 * base.coulomb && peak <= 1.5 * base.coulomb,
        "{peak}"
    );
    let dip: Vec<&[Real]> = grid
        .windows(2)
        .filter(|w| w[0] > peak_at && w[1] < 2.0 * st.velocity)
        .collect();
    assert!(dip.len() >= 10, "{} steps past the peak", dip.len());
    assert!(
        dip.iter().all(|w| coulomb(w[1]) < coulomb(w[0])),
        "no Stribeck dip"
    );
    for v in [0.02, 0.05, 0.1] {
        let (a, b) = (f.force(v, 0.0), law.force(v, base.smoothing_velocity));
        assert!(((a - b) / b).abs() < 1e-12, "{v}: {a} vs {b}");
    }
}

#[test]
fn a_drift_scales_the_law_in_time_and_a_flat_drift_is_the_scaled_table() {
    let base = realistic();
    let f = FrictionConfig {
        drift: Some(FrictionDrift {
            from: 0.7,
            to: 1.3,
            duration: 60.0,
        }),
        ..base
    };
    let law = base.limb();
    for (t, scale) in [
        (-1.0, 0.7),
        (0.0, 0.7),
        (30.0, 1.0),
        (45.0, 1.15),
        (60.0, 1.3),
        (90.0, 1.3),
    ] {
        for v in [-0.01, 2e-4, 0.05] {
            let want = scale * law.force(v, base.smoothing_velocity);
            let got = f.force(v, t);
            assert!(
                (got - want).abs() <= 1e-12 * want.abs(),
                "t {t}, v {v}: {got} vs {want}"
            );
        }
    }
    // A whole run: a drift that stays at 1.3 against the table scaled by
    // 1.3 (two formulations of one plant), sample for sample.
    let flat = RunParams {
        preset: pm_sim::sweep::PresetName::Realistic,
        duration: 1.0,
        friction_scale: Some(1.3),
        friction_drift: Some(1.3),
        ..RunParams::default()
    };
    let scaled = RunParams {
        friction_drift: None,
        ..flat.clone()
    };
    let a = run(&flat.scenario().unwrap(), |_| {}).unwrap();
    let b = run(&scaled.scenario().unwrap(), |_| {}).unwrap();
    assert_eq!(a.samples.len(), b.samples.len());
    let worst = a
        .samples
        .iter()
        .zip(&b.samples)
        .map(|(x, y)| (x.lengths - y.lengths).amax())
        .fold(0.0, Real::max);
    println!("flat drift against the scaled table: lengths within {worst:.1e} m");
    assert!(worst < 1e-9, "{worst}");
    // And a real drift is another plant.
    let drifting = RunParams {
        friction_scale: Some(0.7),
        friction_drift: Some(1.3),
        friction_drift_s: 1.0,
        ..flat
    };
    let c = run(&drifting.scenario().unwrap(), |_| {}).unwrap();
    let apart = c
        .samples
        .iter()
        .zip(&b.samples)
        .map(|(x, y)| (x.transmitted - y.transmitted).amax())
        .fold(0.0, Real::max);
    assert!(apart > 1.0, "{apart}");
}

#[test]
fn bad_curves_and_drifts_are_refused() {
    let x = pm_core::trajectory::paper_trajectory(0.0).position;
    let f_a = pm_core::JointVector::zeros();
    let mut config = plant_preset(Preset::Realistic, pm_core::Params::paper(), 1);
    for (stribeck, drift) in [
        (Some((0.9, 2e-3)), None),
        (Some((1.5, 0.0)), None),
        (Some((Real::NAN, 2e-3)), None),
        (None, Some((0.7, 1.3, 0.0))),
        (None, Some((-0.1, 1.3, 60.0))),
        (None, Some((0.7, Real::INFINITY, 60.0))),
    ] {
        config.friction.stribeck = stribeck.map(|(static_ratio, velocity)| Stribeck {
            static_ratio,
            velocity,
        });
        config.friction.drift =
            drift.map(|(from, to, duration)| FrictionDrift { from, to, duration });
        let e = Plant::new(config, &x, &f_a).unwrap_err().to_string();
        assert!(e.contains("friction"), "{e}");
    }
}

#[test]
fn a_sweep_run_chooses_its_entry() {
    let lead_in = RunParams::default().scenario().unwrap();
    assert_eq!(lead_in.entry, pm_sim::lead_in::Entry::default());
    let paper = RunParams {
        entry: "paper".into(),
        ..RunParams::default()
    };
    let s = paper.scenario().unwrap();
    assert_eq!(s.entry, pm_sim::lead_in::Entry::Paper);
    let (a, b) = (run(&lead_in, |_| {}).unwrap(), run(&s, |_| {}).unwrap());
    assert!(a.samples[0].t < -0.5 && b.samples[0].t == 0.0);
    assert_eq!(b.metrics.saturated_samples, 2);
    assert_eq!(a.metrics.saturated_samples, 0);
    let bad = RunParams {
        entry: "sideways".into(),
        ..RunParams::default()
    };
    assert_eq!(
        bad.scenario().unwrap_err().to_string(),
        "entry: unknown entry `sideways` (one of lead-in, paper)"
    );
}
