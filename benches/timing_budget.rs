//! The timing budget of one control cycle, stage by stage and together,
//! against the paper's 1 ms period and a 10 kHz (100 µs) one.
//!
//! `cargo bench --bench timing_budget` (criterion; medians in the report
//! `target/criterion/report/index.html` and on the console).

use core::hint::black_box;
use criterion::{Criterion, criterion_group, criterion_main};
use pm_core::control::bp_network::{Amplification, BpPid, BpPidConfig};
use pm_core::control::hybrid::HybridMode;
use pm_core::control::hybrid::{HybridConfig, HybridController, Measurement};
use pm_core::distribution::{ForceBounds, bounded, minimum_norm};
use pm_core::dynamics::{
    BodyJacobians, Model, Wrench, body_jacobians, coriolis_matrix, coriolis_product,
    coriolis_vector, forward_dynamics, generalized_gravity, mass_matrix, reference_task_force,
};
use pm_core::forward_kinematics::{FkOptions, forward_kinematics};
use pm_core::inverse_kinematics::inverse_kinematics;
use pm_core::jacobian::{acceleration_bias, inverse_jacobian};
use pm_core::trajectory::paper_trajectory;
use pm_core::{JointVector, Params, TaskVector};
use pm_sim::plant::Plant;
use pm_sim::scenario::{ControllerKind, GainSet, Preset, paper_scenario, plant_preset, run};

/// A state on the paper trajectory (t = 1.3 s).
fn state() -> (Params, TaskVector, TaskVector, TaskVector) {
    let r = paper_trajectory(1.3);
    (Params::paper(), r.position, r.velocity, r.acceleration)
}

fn kinematics(c: &mut Criterion) {
    let (p, x, xd, _) = state();
    let limbs = inverse_kinematics(&p, &x).unwrap();
    // Warm start one control period earlier, as in the loop.
    let previous = paper_trajectory(1.299).position;
    let mut g = c.benchmark_group("kinematics");
    g.bench_function("pose+inverse_kinematics", |b| {
        b.iter(|| inverse_kinematics(black_box(&p), black_box(&x)))
    });
    g.bench_function("inverse_jacobian J0", |b| {
        b.iter(|| inverse_jacobian(black_box(&limbs)))
    });
    g.bench_function("acceleration_bias", |b| {
        b.iter(|| acceleration_bias(black_box(&limbs), black_box(&xd)))
    });
    g.bench_function("forward_kinematics (warm, 1 ms)", |b| {
        b.iter(|| {
            forward_kinematics(
                black_box(&p),
                black_box(&limbs.lengths),
                black_box(&previous),
                &FkOptions::default(),
            )
        })
    });
    g.finish();
}

fn dynamics(c: &mut Criterion) {
    let (p, x, xd, xdd) = state();
    let limbs = inverse_kinematics(&p, &x).unwrap();
    let mut g = c.benchmark_group("dynamics");
    for model in [Model::Paper, Model::Exact] {
        let bj = body_jacobians(&p, &limbs, model);
        g.bench_function(format!("{model:?} body_jacobians"), |b| {
            b.iter(|| body_jacobians(black_box(&p), black_box(&limbs), model))
        });
        g.bench_function(format!("{model:?} M"), |b| {
            b.iter(|| mass_matrix(black_box(&bj)))
        });
        g.bench_function(format!("{model:?} C matrix (Christoffel)"), |b| {
            b.iter(|| coriolis_matrix(black_box(&bj), black_box(&xd)))
        });
        g.bench_function(format!("{model:?} C xdot (velocity level)"), |b| {
            b.iter(|| coriolis_vector(black_box(&bj), black_box(&xd)))
        });
        let xd_d = xd * 1.01;
        g.bench_function(format!("{model:?} C(X, xdot) xdot_d (polarised)"), |b| {
            b.iter(|| coriolis_product(black_box(&bj), black_box(&xd), black_box(&xd_d)))
        });
        g.bench_function(format!("{model:?} N"), |b| {
            b.iter(|| generalized_gravity(black_box(&bj), &Wrench::zero()))
        });
        g.bench_function(
            format!("{model:?} M,C,N feed-forward (with body_jacobians)"),
            |b| {
                b.iter(|| {
                    let bj = body_jacobians(&p, black_box(&limbs), model);
                    mass_matrix(&bj) * xdd
                        + coriolis_product(&bj, &xd, &xd_d)
                        + generalized_gravity(&bj, &Wrench::zero())
                })
            },
        );
        g.bench_function(
            format!("{model:?} feed-forward in one pass (with body_jacobians)"),
            |b| {
                b.iter(|| {
                    let bj = body_jacobians(&p, black_box(&limbs), model);
                    reference_task_force(&bj, &xd, &xd_d, &xdd, &Wrench::zero())
                })
            },
        );
    }
    let tau = JointVector::new(100.0, 40.0, 120.0, 45.0);
    // As the plant evaluates it: the body Jacobians rebuilt in place in a
    // workspace (`BodyJacobians::update`), then the solve.
    let mut ws = BodyJacobians::ZERO;
    g.bench_function("Exact forward dynamics (one derivative)", |b| {
        b.iter(|| {
            ws.update(&p, black_box(&limbs), Model::Exact);
            forward_dynamics(&ws, black_box(&xd), black_box(&tau), &Wrench::zero())
        })
    });
    g.bench_function("Exact forward dynamics (body_jacobians by value)", |b| {
        b.iter(|| {
            let bj = body_jacobians(&p, black_box(&limbs), Model::Exact);
            forward_dynamics(&bj, black_box(&xd), black_box(&tau), &Wrench::zero())
        })
    });
    g.finish();
}

fn distribution(c: &mut Criterion) {
    let (p, x, _, _) = state();
    let j0 = inverse_jacobian(&inverse_kinematics(&p, &x).unwrap());
    let f = TaskVector::new(170.0, 12.0, -3.0);
    let mut bounds = ForceBounds::symmetric(2000.0);
    bounds.min[3] = 60.0;
    let mut g = c.benchmark_group("distribution");
    g.bench_function("minimum_norm", |b| {
        b.iter(|| minimum_norm(black_box(&j0), black_box(&f)))
    });
    g.bench_function("bounded (closed form)", |b| {
        b.iter(|| bounded(black_box(&j0), black_box(&f), black_box(&bounds)))
    });
    let weights = pm_sim::optimal::QpWeights::minimum_norm();
    g.bench_function("bounded (clarabel QP)", |b| {
        b.iter(|| {
            pm_sim::optimal::optimal_distribution(
                black_box(&j0),
                black_box(&f),
                black_box(&bounds),
                &weights,
            )
        })
    });
    g.finish();
}

fn controllers(c: &mut Criterion) {
    let (p, x, xd, _) = state();
    let limbs = inverse_kinematics(&p, &x).unwrap();
    let m = Measurement {
        lengths: limbs.lengths,
        rates: inverse_jacobian(&limbs) * xd,
        force: 45.0,
        vision: None,
    };
    let r = paper_trajectory(1.3);
    let mut g = c.benchmark_group("controller");
    let mut network = BpPid::new(BpPidConfig::new(Amplification::PerTerm {
        k_p: 1e5,
        k_i: 1e6,
        k_d: 4e3,
    }))
    .unwrap();
    let mut k = 0u32;
    g.bench_function("BP network update (one coordinate)", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            network.step(
                black_box(0.7),
                black_box(0.7 + 1e-6 * f64::from(k % 7)),
                1e-3,
            )
        })
    });
    // The machine configuration: every compensation (friction
    // feed-forward, drive-lag lead, delay prediction, observer).
    let drive = pm_sim::scenario::Preset::Realistic.drive_model();
    let friction = Some(
        [pm_core::friction::LimbFriction {
            viscous: 40.0,
            coulomb: 15.0,
            offset: 0.0,
        }; 4],
    );
    let proposed = HybridConfig::proposed(p).unwrap();
    let conventional = HybridConfig::conventional(p).unwrap();
    let adaptive = HybridConfig::adaptive(p, friction.as_ref().unwrap()).unwrap();
    for (name, config) in [
        ("proposed (BP-PID)", proposed),
        ("conventional (PID)", conventional),
        (
            "proposed, every compensation",
            proposed.compensated(drive, friction),
        ),
        (
            "conventional, every compensation",
            conventional.compensated(drive, friction),
        ),
        ("adaptive", adaptive),
        (
            "adaptive, every compensation",
            adaptive.compensated(drive, None),
        ),
    ] {
        let mut controller = HybridController::new(HybridConfig {
            initial_pose: x,
            ..config
        })
        .unwrap();
        g.bench_function(format!("full step {name}"), |b| {
            b.iter(|| controller.step(black_box(&m), black_box(&r)))
        });
    }
    g.finish();
}

fn plant(c: &mut Criterion) {
    let (p, x, _, _) = state();
    let mut g = c.benchmark_group("plant");
    for preset in [Preset::Ideal, Preset::Realistic] {
        let config = plant_preset(preset, p, 1);
        let mut plant = Plant::new(config, &x, &JointVector::new(40.0, 40.0, 40.0, 40.0)).unwrap();
        let hold = JointVector::new(42.0, 43.0, 42.0, 43.0);
        g.bench_function(format!("{} plant derivative", preset.name()), |b| {
            b.iter(|| plant.derivative(black_box(&hold)))
        });
        g.bench_function(
            format!("{} plant period (1 ms, measure + advance)", preset.name()),
            |b| {
                b.iter(|| {
                    let m = plant.measure();
                    let _ = plant.advance(black_box(&hold), 1e-3);
                    m
                })
            },
        );
    }
    g.finish();
    let mut g = c.benchmark_group("scenario");
    g.sample_size(20);
    for (kind, preset) in [
        (ControllerKind::BpNetwork, Preset::Ideal),
        (ControllerKind::Pid, Preset::Ideal),
        (ControllerKind::BpNetwork, Preset::Realistic),
    ] {
        let s = paper_scenario(
            kind,
            HybridMode::WrenchConsistent,
            preset,
            GainSet::Default,
            p,
            1,
        )
        .unwrap();
        // The ideal plant's names as before (criterion keeps their history).
        let plant = match preset {
            Preset::Ideal => String::new(),
            Preset::Realistic => format!(", {} plant", preset.name()),
        };
        g.bench_function(
            format!("paper scenario 5 s closed loop, {}{plant}", kind.name()),
            |b| b.iter(|| run(black_box(&s), |_| {})),
        );
    }
    g.finish();
}

criterion_group!(
    benches,
    kinematics,
    dynamics,
    distribution,
    controllers,
    plant
);
criterion_main!(benches);
