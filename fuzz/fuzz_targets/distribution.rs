//! The bounded force distribution from any pose's J_0, any task force and
//! any bounds. Invariant: a typed error, or finite forces inside the
//! bounds with J_0ᵀ τ = F. Task forces beyond 1e300 are left out: that
//! overflow is the known pm-core bug of
//! `crates/pm-core/tests/proptest_invariants.rs`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pm_core::distribution::{ForceBounds, bounded};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::inverse_jacobian;
use pm_core::{JointVector, Params, TaskVector};
use pm_fuzz::Input;

fuzz_target!(|data: &[u8]| {
    let mut i = Input::new(data);
    let p = Params::paper();
    let x = TaskVector::new(i.real(0.4, 1.0), i.real(-1.2, 1.2), i.real(-1.2, 1.2));
    let Ok(l) = inverse_kinematics(&p, &x) else {
        return;
    };
    let j0 = inverse_jacobian(&l);
    let f = TaskVector::from(i.reals::<3>(-3000.0, 3000.0));
    if f.amax() > 1e300 {
        return;
    }
    let min = JointVector::from(i.reals::<4>(-2000.0, 500.0));
    let max = min + JointVector::from(i.reals::<4>(0.0, 3000.0));
    let bounds = ForceBounds { min, max };
    if let Ok(d) = bounded(&j0, &f, &bounds) {
        assert!(d.forces.iter().all(|v| v.is_finite()));
        let scale = 1.0 + f.amax() + d.forces.amax();
        assert!((j0.transpose() * d.forces - f).amax() <= 1e-9 * scale);
        for k in 0..4 {
            assert!(d.forces[k] >= min[k] - 1e-9 * scale);
            assert!(d.forces[k] <= max[k] + 1e-9 * scale);
        }
    }
});
