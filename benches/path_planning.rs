//! Tool-path planning (issue 35, the "Fast" bar: a 1000-point grid in
//! ≤ 5 ms). Stage (a) on the problem that `crates/pm-sim/tests/path.rs`
//! hands to `toppra` (`examples/paths/fast_tilt.cl` at 12 m/min, limbs at
//! 0.6 m/s, tight asymmetric force bounds, 1000 grid points): the
//! constraints of every grid point (`Problem::new`: inverse kinematics,
//! dynamics, the four forces' facets), the reachability sweep (`plan`),
//! and both. That test prints toppra's `compute_parameterization` time on
//! the same problem beside ours (`-- --nocapture`).

use criterion::{Criterion, criterion_group, criterion_main};
use pm_core::Params;
use pm_core::distribution::ForceBounds;
use pm_sim::path::geometry::GeometrySettings;
use pm_sim::path::topp::{Limits, Problem, Workspace, plan};
use pm_sim::path::{SmoothPath, read_program};
use std::hint::black_box;

const GRID: usize = 1000;

fn path_planning(c: &mut Criterion) {
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/paths/fast_tilt.cl");
    let program = read_program(&file).expect("examples/paths/fast_tilt.cl reads");
    let geometry = GeometrySettings {
        tolerance: 200e-6,
        ..GeometrySettings::default()
    };
    let path = SmoothPath::new(&program, &geometry, GRID).expect("path");
    let params = Params::paper();
    let limits = Limits {
        force: ForceBounds {
            min: pm_core::JointVector::new(-300.0, -250.0, -300.0, 10.0),
            max: pm_core::JointVector::new(300.0, 350.0, 300.0, 320.0),
        },
        joint_speed: 0.6,
        tip_acceleration: None,
        friction: None,
        stroke_margin: 0.005,
        feed_scale: 1.0,
    };
    let problem = Problem::new(&path, &params, &limits, GRID).expect("problem");
    let mut ws = Workspace::default();
    let mut g = c.benchmark_group("path_planning");
    g.bench_function("stage (a) constraints, 1000 points", |b| {
        b.iter(|| Problem::new(black_box(&path), &params, &limits, GRID))
    });
    g.bench_function("stage (a) reachability, 1000 points", |b| {
        b.iter(|| plan(black_box(&problem), &path, &mut ws))
    });
    g.bench_function("stage (a), 1000 points (constraints + reachability)", |b| {
        b.iter(|| {
            let problem = Problem::new(black_box(&path), &params, &limits, GRID)?;
            plan(&problem, &path, &mut ws)
        })
    });
    g.finish();
}

criterion_group!(benches, path_planning);
criterion_main!(benches);
