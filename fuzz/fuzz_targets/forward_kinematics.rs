//! Forward kinematics from arbitrary lengths and warm starts. Invariant:
//! a typed error, or a finite pose whose inverse kinematics gives back the
//! lengths within the residual tolerance.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pm_core::forward_kinematics::{FkOptions, forward_kinematics};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::{JointVector, Params, TaskVector};
use pm_fuzz::Input;

fuzz_target!(|data: &[u8]| {
    let mut i = Input::new(data);
    let p = Params::paper();
    let d = JointVector::from(i.reals::<4>(0.4, 1.1));
    let x0 = TaskVector::new(i.real(0.4, 1.0), i.real(-1.2, 1.2), i.real(-1.2, 1.2));
    let options = FkOptions::default();
    if let Ok(fk) = forward_kinematics(&p, &d, &x0, &options) {
        let x = fk.task();
        assert!(x.iter().all(|v| v.is_finite()), "{x:?}");
        assert!(fk.residual_norm() <= options.residual_tolerance);
        let back = inverse_kinematics(&p, &x).unwrap().lengths;
        assert!((back - d).norm() <= options.residual_tolerance + 1e-12);
    }
});
