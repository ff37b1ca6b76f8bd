//! Limb lengths, `J_0` conditioning and the inverse dynamics along the
//! paper's trajectory (eq 44): `α = π/6 sin 2t`, `β = π/6 cos 2t`,
//! `z = 0.7 + 0.02 sin 2t`, 5 s at 1 ms.
//!
//! Prints a table every 0.25 s, then the length ranges, the worst
//! conditioning, the forward-kinematics round-trip error, the peak
//! minimum-norm actuator force per limb (exact model), and the largest
//! difference between the paper's and the exact model (task force and
//! actuator forces).
//!
//! `cargo run --release -p pm-core --example paper_trajectory`

use pm_core::distribution::minimum_norm;
use pm_core::dynamics::{Model, Wrench, body_jacobians, task_force};
use pm_core::forward_kinematics::{FkOptions, forward_kinematics};
use pm_core::inverse_kinematics::{check_stroke, inverse_kinematics};
use pm_core::jacobian::{conditioning, inverse_jacobian};
use pm_core::trajectory::paper_trajectory;
use pm_core::{JointVector, Params};

fn main() -> Result<(), Box<dyn core::error::Error>> {
    let params = Params::paper();
    let (mut d_min, mut d_max) = ([f64::INFINITY; 4], [f64::NEG_INFINITY; 4]);
    let (mut worst_sigma, mut worst_cond, mut worst_fk) = (f64::INFINITY, 0.0_f64, 0.0_f64);
    let mut peak = JointVector::zeros();
    let (mut df_abs, mut df_rel, mut dtau_abs, mut dtau_rel) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    println!(
        "    t/s      z/m   alpha/rad  beta/rad |   d1/m     d2/m     d3/m     d4/m  | sigma_min  cond(J0) |  tau1/N   tau2/N   tau3/N   tau4/N"
    );
    let mut previous = paper_trajectory(0.0).position;
    for k in 0..=5000 {
        let t = f64::from(k) * 1e-3;
        let r = paper_trajectory(t);
        let x = r.position;
        let limbs = inverse_kinematics(&params, &x)?;
        check_stroke(&params, &limbs.lengths)?;
        let c = conditioning(&inverse_jacobian(&limbs));
        // Forward kinematics from the lengths, warm-started as a control loop would.
        let fk = forward_kinematics(&params, &limbs.lengths, &previous, &FkOptions::default())?;
        previous = fk.task();
        worst_fk = worst_fk.max((fk.task() - x).amax());
        let force = |model| -> Result<_, Box<dyn core::error::Error>> {
            let bj = body_jacobians(&params, &limbs, model);
            let f = task_force(&bj, &r.velocity, &r.acceleration, &Wrench::zero())?;
            Ok((f, minimum_norm(&bj.inverse_jacobian, &f)?))
        };
        let ((f_paper, tau_paper), (f_exact, tau_exact)) =
            (force(Model::Paper)?, force(Model::Exact)?);
        df_abs = df_abs.max((f_paper - f_exact).amax());
        df_rel = df_rel.max((f_paper - f_exact).amax() / f_exact.amax());
        dtau_abs = dtau_abs.max((tau_paper - tau_exact).amax());
        dtau_rel = dtau_rel.max((tau_paper - tau_exact).amax() / tau_exact.amax());
        for i in 0..4 {
            d_min[i] = d_min[i].min(limbs.lengths[i]);
            d_max[i] = d_max[i].max(limbs.lengths[i]);
            peak[i] = peak[i].max(tau_exact[i].abs());
        }
        worst_sigma = worst_sigma.min(c.sigma_min);
        worst_cond = worst_cond.max(c.condition_number());
        if k % 250 == 0 {
            let (d, tau) = (limbs.lengths, tau_exact);
            println!(
                "{t:7.3} {:8.4} {:9.4} {:9.4} | {:.5}  {:.5}  {:.5}  {:.5} | {:9.4} {:9.3} | {:7.2}  {:7.2}  {:7.2}  {:7.2}",
                x[0],
                x[1],
                x[2],
                d[0],
                d[1],
                d[2],
                d[3],
                c.sigma_min,
                c.condition_number(),
                tau[0],
                tau[1],
                tau[2],
                tau[3]
            );
        }
    }
    println!();
    for i in 0..4 {
        println!(
            "limb {}: length range [{:.6}, {:.6}] m, peak minimum-norm force {:.3} N",
            i + 1,
            d_min[i],
            d_max[i],
            peak[i]
        );
    }
    println!("smallest sigma_min(J0) = {worst_sigma:.4}, largest cond(J0) = {worst_cond:.3}");
    println!("largest |FK(IK(X)) - X| along the trajectory = {worst_fk:.2e}");
    println!("paper vs exact model: task force max |dF| = {df_abs:.3e} ({df_rel:.3e} relative)");
    println!(
        "paper vs exact model: actuator force max |dtau| = {dtau_abs:.3e} N ({dtau_rel:.3e} relative)"
    );
    Ok(())
}
