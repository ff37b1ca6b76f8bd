//! One controller step (and a few more) from arbitrary measurements and
//! references, for every controller variant (proposed / conventional ×
//! both modes × both distributions × both pose sources, chosen by the
//! first byte). Invariant: a typed fault, or a finite command within the
//! saturation.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pm_core::control::hybrid::{
    DesiredForces, HybridConfig, HybridController, HybridMode, Measurement, PoseSource, VisionPose,
};
use pm_core::distribution::ForceBounds;
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::trajectory::{Reference, paper_trajectory};
use pm_core::{JointVector, Mat3, Params, TaskVector};
use pm_fuzz::Input;

fn config(p: Params, variant: u8) -> HybridConfig {
    let base = if variant & 1 == 0 {
        HybridConfig::proposed(p).unwrap()
    } else {
        HybridConfig::conventional(p).unwrap()
    };
    HybridConfig {
        mode: if variant & 2 == 0 {
            HybridMode::WrenchConsistent
        } else {
            HybridMode::PaperSelection
        },
        desired_forces: if variant & 4 == 0 {
            DesiredForces::MinimumNorm
        } else {
            DesiredForces::Bounded(ForceBounds::symmetric(1500.0))
        },
        pose_source: if variant & 8 == 0 {
            PoseSource::ForwardKinematics
        } else {
            PoseSource::Vision
        },
        initial_pose: paper_trajectory(0.0).position,
        ..base
    }
}

fuzz_target!(|data: &[u8]| {
    let mut i = Input::new(data);
    let p = Params::paper();
    let cfg = config(p, i.byte());
    let mut c = HybridController::new(cfg).unwrap();
    for _ in 0..8 {
        if i.is_empty() {
            break;
        }
        let x = TaskVector::new(i.real(0.4, 1.0), i.real(-1.0, 1.0), i.real(-1.0, 1.0));
        // Half the samples are the exact lengths of a pose, so the whole
        // controller runs, not only its input checks.
        let exact = i.byte() < 128;
        let m = match inverse_kinematics(&p, &x) {
            Ok(l) if exact => Measurement {
                lengths: l.lengths,
                rates: JointVector::from(i.reals::<4>(-0.5, 0.5)),
                force: i.real(-3000.0, 3000.0),
                vision: Some(VisionPose {
                    rotation: l.pose.rotation,
                    height: x[0],
                }),
            },
            _ => Measurement {
                lengths: JointVector::from(i.reals::<4>(0.4, 1.1)),
                rates: JointVector::from(i.reals::<4>(-2.0, 2.0)),
                force: i.real(-3000.0, 3000.0),
                vision: (i.byte() < 128).then(|| VisionPose {
                    rotation: Mat3::from_row_slice(&i.reals::<9>(-1.0, 1.0)),
                    height: i.real(0.3, 1.2),
                }),
            },
        };
        let r = Reference {
            position: TaskVector::new(i.real(0.4, 1.0), i.real(-1.0, 1.0), i.real(-1.0, 1.0)),
            velocity: TaskVector::from(i.reals::<3>(-3.0, 3.0)),
            acceleration: TaskVector::from(i.reals::<3>(-50.0, 50.0)),
        };
        if let Ok(out) = c.step(&m, &r) {
            for k in 0..4 {
                assert!(out.forces[k].is_finite(), "{m:?} {r:?}");
                assert!(out.forces[k].abs() <= cfg.force_limit[k]);
            }
        }
    }
});
