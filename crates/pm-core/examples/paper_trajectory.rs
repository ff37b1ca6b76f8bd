//! Limb lengths and `J_0` conditioning along the paper's trajectory (eq 44):
//! `α = π/6 sin 2t`, `β = π/6 cos 2t`, `z = 0.7 + 0.02 sin 2t`, 5 s.
//!
//! `cargo run --release -p pm-core --example paper_trajectory`

use core::f64::consts::PI;
use pm_core::forward_kinematics::{FkOptions, forward_kinematics};
use pm_core::inverse_kinematics::{check_stroke, inverse_kinematics};
use pm_core::jacobian::{conditioning, inverse_jacobian};
use pm_core::{Params, TaskVector};

fn main() -> Result<(), Box<dyn core::error::Error>> {
    let params = Params::paper();
    let (mut d_min, mut d_max) = ([f64::INFINITY; 4], [f64::NEG_INFINITY; 4]);
    let (mut worst_sigma, mut worst_cond, mut worst_fk): (f64, f64, f64) =
        (f64::INFINITY, 0.0, 0.0);
    println!(
        "    t/s      z/m   alpha/rad  beta/rad |   d1/m     d2/m     d3/m     d4/m  | sigma_min  cond(J0)"
    );
    let mut previous = TaskVector::new(0.7, 0.0, PI / 6.0);
    for k in 0..=5000 {
        let t = f64::from(k) * 1e-3;
        let s = (2.0 * t).sin();
        let x = TaskVector::new(0.7 + 0.02 * s, PI / 6.0 * s, PI / 6.0 * (2.0 * t).cos());
        let limbs = inverse_kinematics(&params, &x)?;
        check_stroke(&params, &limbs.lengths)?;
        let c = conditioning(&inverse_jacobian(&limbs));
        // Forward kinematics from the lengths, warm-started as a control loop would.
        let fk = forward_kinematics(&params, &limbs.lengths, &previous, &FkOptions::default())?;
        previous = fk.task();
        worst_fk = worst_fk.max((fk.task() - x).amax());
        for i in 0..4 {
            d_min[i] = d_min[i].min(limbs.lengths[i]);
            d_max[i] = d_max[i].max(limbs.lengths[i]);
        }
        worst_sigma = worst_sigma.min(c.sigma_min);
        worst_cond = worst_cond.max(c.condition_number());
        if k % 250 == 0 {
            let d = limbs.lengths;
            println!(
                "{t:7.3} {:8.4} {:9.4} {:9.4} | {:.5}  {:.5}  {:.5}  {:.5} | {:9.4} {:9.3}",
                x[0],
                x[1],
                x[2],
                d[0],
                d[1],
                d[2],
                d[3],
                c.sigma_min,
                c.condition_number()
            );
        }
    }
    println!();
    for i in 0..4 {
        println!(
            "limb {}: length range [{:.6}, {:.6}] m",
            i + 1,
            d_min[i],
            d_max[i]
        );
    }
    println!("smallest sigma_min(J0) = {worst_sigma:.4}, largest cond(J0) = {worst_cond:.3}");
    println!("largest |FK(IK(X)) - X| along the trajectory = {worst_fk:.2e}");
    Ok(())
}
