//! Tool-path planning (issue 35, the "Fast" bar: a 1000-point grid in
//! ≤ 5 ms). Stage (a) on the problem that `crates/pm-sim/tests/path.rs`
//! hands to `toppra` (`examples/paths/fast_tilt.cl` at 12 m/min, limbs at
//! 0.6 m/s, tight asymmetric force bounds, 1000 grid points): the
//! constraints of every grid point (`Problem::new`: inverse kinematics,
//! dynamics, the four forces' facets), the reachability sweep (`plan`),
//! and both. That test prints toppra's `compute_parameterization` time on
//! the same problem beside ours (`-- --nocapture`).
//!
//! `feed_cycle` (issue 36): what a part program costs the daemon's loop
//! per cycle on `examples/paths/flank_wall.cl`, the feed advanced one
//! sample (`Feed::advance`), its sample (`Feed::sample`), the head's
//! reference (`path_reference`) and the X/Y axes' path sample, at an
//! override of 150 % on the move; and what a plan's feed limits cost once
//! (`FeedPlan::new`).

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

fn feed_cycle(c: &mut Criterion) {
    use pm_sim::path::feed::{Feed, FeedPlan, FeedSettings};
    use pm_sim::path::motion::path_reference;
    let file =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/paths/flank_wall.cl");
    let program = read_program(&file).expect("examples/paths/flank_wall.cl reads");
    let params = Params::paper();
    let plan = pm_sim::path::plan_program(&program, &params, &Default::default()).expect("plan");
    let settings = FeedSettings::default();
    let fp = FeedPlan::new(&plan, &params, &settings).expect("feed plan");
    let mut feed = Feed::new(&fp, 1.5).expect("feed");
    // Onto the move: 1 s of plan time.
    for _ in 0..1000 {
        feed.advance(&fp);
    }
    let mut g = c.benchmark_group("feed_cycle");
    g.bench_function("one cycle: advance, sample, reference, axes", |b| {
        b.iter(|| {
            feed.advance(&fp);
            if feed.finished(&plan.motion) {
                feed.restart(1.5);
            }
            let f = feed.sample(&plan.motion, 0.0);
            let r = path_reference(&plan.path, &f.state);
            let axes = plan.path.sample(f.state.s).axes_derivatives;
            black_box((r, axes))
        })
    });
    g.sample_size(10);
    g.bench_function("FeedPlan::new, flank_wall.cl (5.2 s at 1 kHz)", |b| {
        b.iter(|| FeedPlan::new(black_box(&plan), &params, &settings))
    });
    g.finish();
}

criterion_group!(benches, path_planning, feed_cycle);
criterion_main!(benches);
