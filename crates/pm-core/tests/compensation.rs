//! The machine-tool compensations of the hybrid controller (issue 19):
//! friction feed-forward, drive-lag lead, delay prediction, disturbance
//! observer. Checked against a plant written here (independent of pm-sim
//! and of the controller's own drive model): exact dynamics, drives with a
//! first-order lag integrated on substeps, a one-sample computation delay,
//! viscous plus smoothed Coulomb friction written out by hand.

mod common;

use pm_core::control::drive::DriveModel;
use pm_core::control::friction::FrictionCompensation;
use pm_core::control::hybrid::{HybridConfig, HybridController, Measurement};
use pm_core::control::observer::ObserverConfig;
use pm_core::control::tuning::{Tuning, TuningGroup};
use pm_core::dynamics::{Model, Wrench, body_jacobians, forward_dynamics};
use pm_core::friction::LimbFriction;
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::inverse_jacobian;
use pm_core::trajectory::{Reference, paper_trajectory};
use pm_core::{JointVector, Params, Real, TaskVector};

const TS: Real = 1e-3;
const LAG: Real = 2e-3;
const VISCOUS: Real = 40.0;
const COULOMB: Real = 15.0;
const SMOOTHING: Real = 1e-3;

/// The plant's friction, written out (not `pm_core::friction`).
fn plant_friction(rate: Real, scale: Real) -> Real {
    scale * (VISCOUS * rate + COULOMB * (rate / SMOOTHING).tanh())
}

/// Exact dynamics, lagged drives (`T_a ḟ = u − f`, exact exponential on
/// each of 16 substeps), friction, a one-sample delay, RK4 per substep.
struct MachinePlant {
    params: Params,
    x: TaskVector,
    xdot: TaskVector,
    drive: JointVector,
    pending: JointVector,
    friction_scale: Real,
    /// Extra task wrench on the platform's equations (a payload or a cut).
    load: TaskVector,
}

impl MachinePlant {
    fn new(params: Params, x: TaskVector, hold: JointVector, friction_scale: Real) -> Self {
        Self {
            params,
            x,
            xdot: TaskVector::zeros(),
            drive: hold,
            pending: hold,
            friction_scale,
            load: TaskVector::zeros(),
        }
    }

    fn measurement(&self) -> Measurement {
        let l = inverse_kinematics(&self.params, &self.x).unwrap();
        let rates = inverse_jacobian(&l) * self.xdot;
        Measurement {
            lengths: l.lengths,
            rates,
            force: self.drive[3] - plant_friction(rates[3], self.friction_scale),
            vision: None,
        }
    }

    fn acceleration(&self, x: &TaskVector, v: &TaskVector) -> Option<TaskVector> {
        let l = inverse_kinematics(&self.params, x).ok()?;
        let bj = body_jacobians(&self.params, &l, Model::Exact);
        let rates = bj.inverse_jacobian * v;
        let tau = JointVector::from_fn(|i, _| {
            self.drive[i] - plant_friction(rates[i], self.friction_scale)
        });
        // The load enters as a task force against the motion: J_0ᵀτ − load.
        let minimum = pm_core::distribution::minimum_norm(&bj.inverse_jacobian, &self.load).ok()?;
        forward_dynamics(&bj, v, &(tau - minimum), &Wrench::zero()).ok()
    }

    /// One period: the command computed now acts from the next period on.
    fn advance(&mut self, command: &JointVector) -> bool {
        let applied = self.pending;
        self.pending = *command;
        let n = 16;
        let h = TS / Real::from(n);
        let decay = (-h / LAG).exp();
        for _ in 0..n {
            let (x, v) = (self.x, self.xdot);
            let Some(k1) = self.acceleration(&x, &v) else {
                return false;
            };
            let Some(k2) = self.acceleration(&(x + v * (h / 2.0)), &(v + k1 * (h / 2.0))) else {
                return false;
            };
            let v2 = v + k1 * (h / 2.0);
            let v3 = v + k2 * (h / 2.0);
            let Some(k3) = self.acceleration(&(x + v2 * (h / 2.0)), &v3) else {
                return false;
            };
            let v4 = v + k3 * h;
            let Some(k4) = self.acceleration(&(x + v3 * h), &v4) else {
                return false;
            };
            self.x += (v + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
            self.xdot += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            self.drive = applied + (self.drive - applied) * decay;
        }
        inverse_kinematics(&self.params, &self.x).is_ok()
    }
}

fn static_forces(params: &Params, x: &TaskVector) -> JointVector {
    let l = inverse_kinematics(params, x).unwrap();
    let bj = body_jacobians(params, &l, Model::Exact);
    pm_core::distribution::minimum_norm(
        &bj.inverse_jacobian,
        &pm_core::dynamics::generalized_gravity(&bj, &Wrench::zero()),
    )
    .unwrap()
}

/// Worst-limb RMS joint error over [1, 2] s on the paper trajectory.
fn track(config: HybridConfig, friction_scale: Real, load: TaskVector) -> Real {
    let p = Params::paper();
    let start = paper_trajectory(0.0).position;
    let mut plant = MachinePlant::new(p, start, static_forces(&p, &start), friction_scale);
    plant.load = load;
    let mut controller = HybridController::new(config).unwrap();
    let mut sq = [0.0; 4];
    let mut n = 0;
    for k in 0..2000 {
        let t = Real::from(k) * TS;
        let r = paper_trajectory(t);
        let command = controller.step(&plant.measurement(), &r).unwrap();
        if t >= 1.0 {
            let d = inverse_kinematics(&p, &plant.x).unwrap().lengths;
            let d_d = inverse_kinematics(&p, &r.position).unwrap().lengths;
            for i in 0..4 {
                sq[i] += (d[i] - d_d[i]).powi(2);
            }
            n += 1;
        }
        assert!(plant.advance(&command.forces), "left the workspace at {t}");
    }
    sq.iter()
        .map(|s| (s / Real::from(n)).sqrt())
        .fold(0.0, Real::max)
}

fn true_friction() -> [LimbFriction; 4] {
    [LimbFriction {
        viscous: VISCOUS,
        coulomb: COULOMB,
        offset: 0.0,
    }; 4]
}

/// The plant's drives as the controller knows them (`LAG`, one delay).
const DRIVE: DriveModel = common::MACHINE_DRIVE;

fn proposed() -> HybridConfig {
    HybridConfig::proposed(Params::paper()).unwrap()
}

/// The configuration with exactly the named compensations.
fn with(friction: bool, lag: bool, delay: bool, observer: bool) -> HybridConfig {
    let c = proposed().compensated(DRIVE, friction.then(true_friction));
    HybridConfig {
        lag_compensation: lag,
        delay_compensation: delay,
        observer: observer.then_some(c.observer).flatten(),
        ..c
    }
}

#[test]
fn each_compensation_removes_its_part_of_the_error() {
    let zero = TaskVector::zeros();
    let none = track(proposed(), 1.0, zero);
    let friction = track(with(true, false, false, false), 1.0, zero);
    let lag = track(with(true, true, false, false), 1.0, zero);
    let delay = track(with(true, true, true, false), 1.0, zero);
    eprintln!("none {none:e}, +friction {friction:e}, +lag {lag:e}, +delay {delay:e}");
    // Friction is most of the error; the lead and the prediction each take
    // a further share; all three leave the micrometre level.
    assert!(none > 1e-4, "{none:e}");
    assert!(friction < none / 10.0);
    assert!(lag < friction / 2.0);
    assert!(delay < lag);
    assert!(delay < 2e-6, "{delay:e}");
}

#[test]
fn the_observer_rejects_what_the_model_does_not_know() {
    // The plant's friction 30 % above the controller's table and a 40 N
    // unmodelled load on z: the observer must take most of the error away.
    let load = TaskVector::new(40.0, 0.0, 0.0);
    let without = track(with(true, true, true, false), 1.3, load);
    let observed = track(with(true, true, true, true), 1.3, load);
    eprintln!("without observer {without:e}, with {observed:e}");
    assert!(observed < without / 3.0, "{observed:e} vs {without:e}");
    // Without any friction table the observer alone still beats nothing.
    let blind = track(with(false, true, true, true), 1.0, TaskVector::zeros());
    let nothing = track(proposed(), 1.0, TaskVector::zeros());
    assert!(blind < nothing / 3.0, "{blind:e} vs {nothing:e}");
}

fn on_reference(p: &Params, r: &Reference) -> Measurement {
    let l = inverse_kinematics(p, &r.position).unwrap();
    Measurement {
        lengths: l.lengths,
        rates: inverse_jacobian(&l) * r.velocity,
        force: 40.0,
        vision: None,
    }
}

#[test]
fn the_friction_feed_forward_is_the_law_at_the_desired_rates() {
    let p = Params::paper();
    let friction = [
        LimbFriction {
            viscous: 40.0,
            coulomb: 15.0,
            offset: 1.0,
        },
        LimbFriction {
            viscous: 30.0,
            coulomb: 12.0,
            offset: -0.5,
        },
        LimbFriction {
            viscous: 45.0,
            coulomb: 18.0,
            offset: 0.0,
        },
        LimbFriction {
            viscous: 20.0,
            coulomb: 10.0,
            offset: 2.0,
        },
    ];
    let mut checked = 0;
    for k in 0..200 {
        let r = paper_trajectory(Real::from(k) * 0.025);
        // A measurement off the reference, with its own rates: the law is
        // evaluated on the desired ones.
        let mut m = on_reference(&p, &r);
        m.lengths += JointVector::repeat(1e-4);
        m.rates *= 0.7;
        let plain = HybridController::new(proposed())
            .unwrap()
            .step(&m, &r)
            .unwrap();
        let mut config = proposed();
        config.friction = Some(FrictionCompensation::new(friction));
        let compensated = HybridController::new(config).unwrap().step(&m, &r).unwrap();
        let l = inverse_kinematics(&p, &r.position).unwrap();
        let v = inverse_jacobian(&l) * r.velocity;
        let expected = JointVector::from_fn(|i, _| {
            let f = &friction[i];
            f.viscous * v[i] + f.coulomb * (v[i] / 1e-3).tanh() + f.offset
        });
        let difference = compensated.forces - plain.forces;
        assert!(
            (difference - expected).amax() < 1e-9,
            "{difference} vs {expected}"
        );
        assert!((compensated.status.friction_feed_forward - expected).amax() < 1e-9);
        checked += 1;
    }
    assert_eq!(checked, 200);
}

#[test]
fn the_lag_lead_is_t_a_times_the_rate_of_the_feed_forward() {
    // On the reference, with lag compensation only: the lead of step k is
    // T_a (τ_m(k) − τ_m(k−1)) / T_s, which for the smooth eq 44 is T_a τ̇
    // of the inverse dynamics along the reference, here by a central
    // difference of the plain controller's first command (the inverse
    // dynamics force when on the reference, tests/hybrid.rs).
    let p = Params::paper();
    let mut config = proposed();
    config.drive = DRIVE;
    config.lag_compensation = true;
    let mut lead = HybridController::new(config).unwrap();
    let first = |t: Real| {
        let r = paper_trajectory(t);
        HybridController::new(proposed())
            .unwrap()
            .step(&on_reference(&p, &r), &r)
            .unwrap()
            .status
            .desired_forces
    };
    let mut worst: Real = 0.0;
    for k in 0..400 {
        let t = Real::from(k) * TS;
        let r = paper_trajectory(t);
        let c = lead.step(&on_reference(&p, &r), &r).unwrap();
        if k == 0 {
            assert_eq!(c.status.drive_lead, JointVector::zeros());
            continue;
        }
        // The backward difference is the derivative at t − T_s/2.
        let h = 1e-5;
        let mid = t - TS / 2.0;
        let rate = (first(mid + h) - first(mid - h)) / (2.0 * h);
        worst = worst.max((c.status.drive_lead - rate * LAG).amax());
    }
    // τ̈ T_a T_s² / 24 and the controller's feedback, both small.
    assert!(worst < 1e-3, "lead off by {worst:e} N");
}

#[test]
fn switching_the_friction_group_is_a_clean_step_at_the_next_cycle() {
    let p = Params::paper();
    let mut a = HybridController::new(proposed()).unwrap();
    let mut twin = a.clone();
    let friction = FrictionCompensation::new(true_friction());
    let mut switched = false;
    for k in 0..300 {
        let r = paper_trajectory(Real::from(k) * TS);
        let m = on_reference(&p, &r);
        if k == 100 {
            a.retune(&Tuning {
                friction: Some(Some(friction)),
                ..Tuning::default()
            })
            .unwrap();
        }
        let (ca, ct) = (a.step(&m, &r).unwrap(), twin.step(&m, &r).unwrap());
        if k <= 100 {
            assert_eq!(ca.forces, ct.forces, "sample {k}");
        } else {
            // From the next cycle on the commands differ by the feed-forward.
            let diff = ca.forces - ct.forces;
            assert!((diff - ca.status.friction_feed_forward).amax() < 1e-9);
            assert!(ca.status.friction_feed_forward.amax() > 1.0);
            switched = true;
        }
    }
    assert!(switched);
    // A negative Coulomb force is refused whole, naming the group.
    let bad = FrictionCompensation::new(
        [LimbFriction {
            coulomb: -1.0,
            ..true_friction()[0]
        }; 4],
    );
    let e = a
        .retune(&Tuning {
            friction: Some(Some(bad)),
            ..Tuning::default()
        })
        .unwrap_err();
    assert_eq!(e.group, TuningGroup::Friction);
    assert_eq!(a.next_config().friction, Some(friction));
}

#[test]
fn invalid_compensation_configs_are_refused_by_name() {
    let base = proposed().compensated(DRIVE, Some(true_friction()));
    for (config, name) in [
        (
            HybridConfig {
                drive: DriveModel {
                    time_constant: -1.0,
                    delay: 1,
                },
                ..base
            },
            "drive",
        ),
        (
            HybridConfig {
                observer: Some(ObserverConfig::new(-5.0)),
                ..base
            },
            "observer",
        ),
        (
            HybridConfig {
                friction: Some(FrictionCompensation {
                    measured_weight: 2.0,
                    ..FrictionCompensation::new(true_friction())
                }),
                ..base
            },
            "friction",
        ),
    ] {
        assert_eq!(
            HybridController::new(config).unwrap_err(),
            pm_core::control::ControlError::InvalidConfig { name }
        );
    }
}
