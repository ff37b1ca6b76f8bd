//! Seeded random poses and motions shared by the integration tests.
#![allow(dead_code)]

use pm_core::inverse_kinematics::{check_stroke, inverse_kinematics};
use pm_core::{Params, Real, TaskVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A machine's drives: a 2 ms force loop and a one-sample delay (the
/// realistic preset's).
pub const MACHINE_DRIVE: pm_core::control::drive::DriveModel =
    pm_core::control::drive::DriveModel {
        time_constant: 2e-3,
        delay: 1,
    };

/// A machine's friction table: 40 N·s/m, 15 N, a 1 N offset per limb.
pub const MACHINE_FRICTION: [pm_core::friction::LimbFriction; 4] =
    [pm_core::friction::LimbFriction {
        viscous: 40.0,
        coulomb: 15.0,
        offset: 1.0,
    }; 4];

/// A seeded generator (same sequence on every machine).
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A random pose whose four lengths are inside the stroke: z in [0.5, 0.9] m,
/// α, β in [−0.8, 0.8] rad (beyond the paper's ±π/6), rejection-sampled.
pub fn pose_in_workspace(params: &Params, rng: &mut ChaCha8Rng) -> TaskVector {
    loop {
        let x = TaskVector::new(
            rng.random_range(0.5..0.9),
            rng.random_range(-0.8..0.8),
            rng.random_range(-0.8..0.8),
        );
        if let Ok(l) = inverse_kinematics(params, &x)
            && check_stroke(params, &l.lengths).is_ok()
        {
            return x;
        }
    }
}

/// A random task velocity with |ż| ≤ 0.2 m/s and |α̇|, |β̇| ≤ 2 rad/s.
pub fn velocity(rng: &mut ChaCha8Rng) -> TaskVector {
    TaskVector::new(
        rng.random_range(-0.2..0.2),
        rng.random_range(-2.0..2.0),
        rng.random_range(-2.0..2.0),
    )
}

/// Distance of the pose's lengths to the nearer stroke limit (m).
pub fn stroke_margin(params: &Params, x: &TaskVector) -> Real {
    let v = params.values();
    let l = inverse_kinematics(params, x).unwrap().lengths;
    l.iter()
        .map(|d| (d - v.stroke_min).min(v.stroke_max - d))
        .fold(Real::INFINITY, Real::min)
}

/// A minimal closed-loop plant for controller tests: the exact model,
/// ideal actuators (the command is the force), zero-order hold over the
/// sample period, RK4 with `substeps` per period. Independent of pm-sim.
pub struct TestPlant {
    pub params: Params,
    pub x: TaskVector,
    pub xdot: TaskVector,
    /// Force applied during the last period (what a force sensor reads).
    pub applied: pm_core::JointVector,
}

impl TestPlant {
    pub fn at_rest(params: Params, x: TaskVector) -> Self {
        Self {
            params,
            x,
            xdot: TaskVector::zeros(),
            applied: pm_core::JointVector::zeros(),
        }
    }

    pub fn measurement(&self) -> pm_core::control::hybrid::Measurement {
        let l = inverse_kinematics(&self.params, &self.x).unwrap();
        pm_core::control::hybrid::Measurement {
            lengths: l.lengths,
            rates: pm_core::jacobian::inverse_jacobian(&l) * self.xdot,
            force: self.applied[3],
            vision: Some(pm_core::control::hybrid::VisionPose {
                rotation: l.pose.rotation,
                height: self.x[0],
            }),
        }
    }

    fn acceleration(
        &self,
        x: &TaskVector,
        v: &TaskVector,
        tau: &pm_core::JointVector,
    ) -> Option<TaskVector> {
        use pm_core::dynamics::{Model, Wrench, body_jacobians, forward_dynamics};
        let l = inverse_kinematics(&self.params, x).ok()?;
        forward_dynamics(
            &body_jacobians(&self.params, &l, Model::Exact),
            v,
            tau,
            &Wrench::zero(),
        )
        .ok()
    }

    /// Integrates one sample period under the held command `tau`. Returns
    /// `false` if the platform left the workspace or the stroke.
    pub fn advance(&mut self, tau: &pm_core::JointVector, ts: Real, substeps: usize) -> bool {
        let h = ts / substeps as Real;
        for _ in 0..substeps {
            let (x, v) = (self.x, self.xdot);
            let step = || -> Option<(TaskVector, TaskVector)> {
                let k1 = (v, self.acceleration(&x, &v, tau)?);
                let k2 = (
                    v + k1.1 * (h / 2.0),
                    self.acceleration(&(x + k1.0 * (h / 2.0)), &(v + k1.1 * (h / 2.0)), tau)?,
                );
                let k3 = (
                    v + k2.1 * (h / 2.0),
                    self.acceleration(&(x + k2.0 * (h / 2.0)), &(v + k2.1 * (h / 2.0)), tau)?,
                );
                let k4 = (
                    v + k3.1 * h,
                    self.acceleration(&(x + k3.0 * h), &(v + k3.1 * h), tau)?,
                );
                Some((
                    (k1.0 + k2.0 * 2.0 + k3.0 * 2.0 + k4.0) * (h / 6.0),
                    (k1.1 + k2.1 * 2.0 + k3.1 * 2.0 + k4.1) * (h / 6.0),
                ))
            };
            let Some((dx, dv)) = step() else { return false };
            self.x += dx;
            self.xdot += dv;
        }
        self.applied = *tau;
        inverse_kinematics(&self.params, &self.x)
            .is_ok_and(|l| check_stroke(&self.params, &l.lengths).is_ok())
    }
}

/// Outcome of [`track_paper_trajectory`].
#[derive(Debug)]
pub struct Tracking {
    /// RMS joint-length error per limb over [1 s, end] (m).
    pub joint_rms: [Real; 4],
    /// Largest |Γ| seen (N).
    pub peak_force: Real,
    /// Every step produced a command and the platform stayed in the workspace.
    pub completed: bool,
}

/// Runs `controller` on [`TestPlant`] along the paper trajectory for
/// `seconds`, starting at rest at X_d(0).
pub fn track_paper_trajectory(
    controller: &mut pm_core::control::hybrid::HybridController,
    params: Params,
    seconds: Real,
) -> Tracking {
    use pm_core::trajectory::paper_trajectory;
    let ts = controller.config().sample_time;
    let start = paper_trajectory(0.0).position;
    let mut plant = TestPlant::at_rest(params, start);
    let steps = (seconds / ts).round() as usize;
    let (mut sq, mut n, mut peak) = ([0.0; 4], 0usize, 0.0_f64);
    for k in 0..steps {
        let t = k as Real * ts;
        let reference = paper_trajectory(t);
        let Ok(command) = controller.step(&plant.measurement(), &reference) else {
            return Tracking {
                joint_rms: [Real::INFINITY; 4],
                peak_force: peak,
                completed: false,
            };
        };
        peak = peak.max(command.forces.amax());
        if t >= 1.0 {
            let d = inverse_kinematics(&plant.params, &plant.x).unwrap().lengths;
            let d_d = inverse_kinematics(&plant.params, &reference.position)
                .unwrap()
                .lengths;
            for i in 0..4 {
                sq[i] += (d[i] - d_d[i]).powi(2);
            }
            n += 1;
        }
        if !plant.advance(&command.forces, ts, 2) {
            return Tracking {
                joint_rms: [Real::INFINITY; 4],
                peak_force: peak,
                completed: false,
            };
        }
    }
    Tracking {
        joint_rms: sq.map(|s| (s / n.max(1) as Real).sqrt()),
        peak_force: peak,
        completed: true,
    }
}
