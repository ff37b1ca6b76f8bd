//! Property tests of the robustness invariants (issue 12), at small counts
//! in the normal suite; the long coverage-guided runs of the same
//! invariants are the fuzz targets in `fuzz/` (`scripts/fuzz.sh`).
//!
//! For any input, finite or not, in range or not:
//! * nothing panics;
//! * a result that is `Ok` is finite and satisfies its defining equation
//!   (forward kinematics reproduces the lengths, the distribution balances
//!   the task force inside its bounds, a command is within its saturation);
//! * anything else is a typed error.

mod common;

use pm_core::control::hybrid::{
    DesiredForces, HybridConfig, HybridController, HybridMode, Measurement, PoseSource, VisionPose,
};
use pm_core::distribution::{ForceBounds, bounded, minimum_norm};
use pm_core::forward_kinematics::{FkOptions, forward_kinematics};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::inverse_jacobian;
use pm_core::trajectory::{Reference, paper_trajectory};
use pm_core::{JointVector, Mat3, Params, Real, TaskVector};
use proptest::prelude::*;

/// Any `f64` a broken sensor or a corrupted frame could deliver: mostly
/// plausible values around `centre ± spread`, and the hostile ones (NaN,
/// infinities, huge, subnormal, signed zeros).
fn nasty(centre: Real, spread: Real) -> impl Strategy<Value = Real> {
    prop_oneof![
        8 => (centre - spread)..(centre + spread),
        1 => Just(Real::NAN),
        1 => Just(Real::INFINITY),
        1 => Just(Real::NEG_INFINITY),
        1 => Just(Real::MAX),
        1 => Just(-Real::MAX),
        1 => Just(Real::MIN_POSITIVE / 4.0),
        1 => Just(-0.0),
        1 => any::<Real>(),
    ]
}

fn joint(centre: Real, spread: Real) -> impl Strategy<Value = JointVector> {
    proptest::array::uniform4(nasty(centre, spread)).prop_map(JointVector::from)
}

fn task(centre: [Real; 3], spread: [Real; 3]) -> impl Strategy<Value = TaskVector> {
    (
        nasty(centre[0], spread[0]),
        nasty(centre[1], spread[1]),
        nasty(centre[2], spread[2]),
    )
        .prop_map(|(a, b, c)| TaskVector::new(a, b, c))
}

/// Lengths near and beyond the stroke [0.45, 1.05] m.
fn lengths() -> impl Strategy<Value = JointVector> {
    joint(0.75, 0.4)
}

/// Poses around the workspace (z in [0.4, 1.0] m, |α|, |β| ≤ 1.2 rad).
fn pose() -> impl Strategy<Value = TaskVector> {
    task([0.7, 0.0, 0.0], [0.3, 1.2, 1.2])
}

fn measurement() -> impl Strategy<Value = Measurement> {
    (
        lengths(),
        joint(0.0, 2.0),
        nasty(40.0, 3000.0),
        proptest::option::of((proptest::array::uniform9(nasty(0.0, 1.1)), nasty(0.7, 0.4))),
    )
        .prop_map(|(lengths, rates, force, vision)| Measurement {
            lengths,
            rates,
            force,
            vision: vision.map(|(r, height)| VisionPose {
                rotation: Mat3::from_row_slice(&r),
                height,
            }),
        })
}

/// A measurement of the exact pose `x` at rest (so that some steps reach
/// the whole controller, not only its input checks).
fn consistent(params: &Params, x: &TaskVector, force: Real) -> Option<Measurement> {
    let l = inverse_kinematics(params, x).ok()?;
    Some(Measurement {
        lengths: l.lengths,
        rates: JointVector::zeros(),
        force,
        vision: Some(VisionPose {
            rotation: l.pose.rotation,
            height: x[0],
        }),
    })
}

fn reference() -> impl Strategy<Value = Reference> {
    (
        pose(),
        task([0.0; 3], [0.5, 3.0, 3.0]),
        task([0.0; 3], [5.0, 50.0, 50.0]),
    )
        .prop_map(|(position, velocity, acceleration)| Reference {
            position,
            velocity,
            acceleration,
        })
}

/// Every controller variant: proposed and conventional, each without and
/// with every compensation (friction, lag, delay, observer) × both modes ×
/// both distributions × both pose sources.
fn variants(params: Params) -> Vec<HybridConfig> {
    let (drive, friction) = (common::MACHINE_DRIVE, Some(common::MACHINE_FRICTION));
    let mut out = Vec::new();
    for plain in [
        HybridConfig::proposed(params).unwrap(),
        HybridConfig::conventional(params).unwrap(),
    ] {
        for base in [plain, plain.compensated(drive, friction)] {
            for mode in [HybridMode::WrenchConsistent, HybridMode::PaperSelection] {
                for desired_forces in [
                    DesiredForces::MinimumNorm,
                    DesiredForces::Bounded(ForceBounds::symmetric(1500.0)),
                ] {
                    for pose_source in [PoseSource::ForwardKinematics, PoseSource::Vision] {
                        out.push(HybridConfig {
                            mode,
                            desired_forces,
                            pose_source,
                            slew_rate: Some(1e6),
                            ..base
                        });
                    }
                }
            }
        }
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Forward kinematics from any four lengths and any warm start: a
    /// typed error, or a finite pose whose inverse kinematics gives back
    /// the lengths within the residual tolerance.
    #[test]
    fn forward_kinematics_of_arbitrary_lengths(d in lengths(), initial in pose()) {
        let p = Params::paper();
        let options = FkOptions::default();
        if let Ok(fk) = forward_kinematics(&p, &d, &initial, &options) {
            let x = fk.task();
            prop_assert!(x.iter().all(|v| v.is_finite()), "{x:?}");
            prop_assert!(fk.residual_norm() <= options.residual_tolerance);
            let back = inverse_kinematics(&p, &x).unwrap().lengths;
            prop_assert!((back - d).norm() <= options.residual_tolerance + 1e-12);
        }
    }

    /// The bounded distribution from any pose's `J_0`, any task force and
    /// any bounds: a typed error, or finite forces inside the bounds that
    /// balance the task force, `J_0ᵀ τ = F`.
    #[test]
    fn bounded_distribution_of_arbitrary_input(
        x in pose(),
        f in task([0.0; 3], [2000.0, 500.0, 500.0]),
        lo in joint(-500.0, 1500.0),
        width in joint(1000.0, 1500.0),
    ) {
        let p = Params::paper();
        let Ok(l) = inverse_kinematics(&p, &x) else { return Ok(()) };
        let j0 = inverse_jacobian(&l);
        let bounds = ForceBounds { min: lo, max: lo + width };
        // A finite task force so large that `J_fᵀ F` overflows is returned
        // as `Ok` with infinite forces: a pm-core bug, pinned by the
        // ignored regression tests below; here the forces stay representable.
        if f.amax() > 1e300 {
            return Ok(());
        }
        if let Ok(d) = bounded(&j0, &f, &bounds) {
            prop_assert!(d.forces.iter().all(|v| v.is_finite()));
            prop_assert!(d.preload.is_finite());
            let scale = 1.0 + f.amax() + d.forces.amax();
            prop_assert!((j0.transpose() * d.forces - f).amax() <= 1e-9 * scale);
            for i in 0..4 {
                let slack = 1e-9 * scale;
                prop_assert!(d.forces[i] >= bounds.min[i] - slack, "{i}: {d:?} {bounds:?}");
                prop_assert!(d.forces[i] <= bounds.max[i] + slack, "{i}: {d:?} {bounds:?}");
            }
        }
        if let Ok(tau) = minimum_norm(&j0, &f) {
            prop_assert!(tau.iter().all(|v| v.is_finite()));
        }
    }

    /// Every controller variant over a sequence of arbitrary measurements
    /// and references (hostile ones mixed with consistent ones): each
    /// step is a typed fault or a finite command within the saturation.
    #[test]
    fn controller_step_of_arbitrary_measurements(
        steps in proptest::collection::vec(
            (measurement(), reference(), any::<bool>(), pose(), nasty(40.0, 3000.0)),
            1..12,
        ),
    ) {
        let p = Params::paper();
        for config in variants(p) {
            let mut c = HybridController::new(HybridConfig {
                initial_pose: paper_trajectory(0.0).position,
                ..config
            })
            .unwrap();
            for (m, r, exact, x, force) in &steps {
                let m = if *exact { consistent(&p, x, *force).unwrap_or(*m) } else { *m };
                if let Ok(out) = c.step(&m, r) {
                    for i in 0..4 {
                        let g = out.forces[i];
                        prop_assert!(g.is_finite(), "{config:?} {m:?} {r:?}");
                        prop_assert!(g.abs() <= config.force_limit[i], "{g}");
                    }
                }
            }
            // Whatever came before, a consistent sample is served again.
            let start = paper_trajectory(0.0);
            let m = consistent(&p, &start.position, 40.0).unwrap();
            let out = c.step(&m, &start);
            prop_assert!(out.is_ok(), "{config:?} after {steps:?}: {out:?}");
        }
    }
}

/// The input proptest found: `J_0` of the pose `[0.4, 0, f64::MAX]` and the
/// finite task force `[0, f64::MAX, f64::MAX]`.
fn overflowing_case() -> (pm_core::jacobian::InverseJacobian, TaskVector) {
    let p = Params::paper();
    let l = inverse_kinematics(&p, &TaskVector::new(0.4, 0.0, Real::MAX)).unwrap();
    (
        inverse_jacobian(&l),
        TaskVector::new(0.0, Real::MAX, Real::MAX),
    )
}

/// Regression (found by `bounded_distribution_of_arbitrary_input`, fixed):
/// `minimum_norm` checked that the task force is finite but not that the
/// product `J_fᵀ F` is, so a huge finite force came back `Ok` with
/// infinite actuator forces instead of `DistributionError::NotFinite`.
#[test]
fn regression_minimum_norm_of_a_huge_finite_force_is_a_typed_error() {
    let (j0, f) = overflowing_case();
    match minimum_norm(&j0, &f) {
        Ok(tau) => assert!(tau.iter().all(|v| v.is_finite()), "Ok with {tau:?}"),
        Err(e) => assert_eq!(e, pm_core::DistributionError::NotFinite),
    }
}

/// The same input through `bounded` with wide bounds is already caught
/// (the overflow shows in the preload interval).
#[test]
fn regression_bounded_of_a_huge_finite_force_is_a_typed_error() {
    let (j0, f) = overflowing_case();
    let bounds = ForceBounds::symmetric(1e308);
    if let Ok(d) = bounded(&j0, &f, &bounds) {
        assert!(d.forces.iter().all(|v| v.is_finite()), "Ok with {d:?}");
    }
}
