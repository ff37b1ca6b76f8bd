//! Sweep throughput (issue 11): runs per second of the 5 s paper scenario
//! (BP-network PID, ideal preset, 1 ms) on one thread and on rayon over all
//! cores; a run per second figure is `RUNS / median`.

use criterion::{Criterion, criterion_group, criterion_main};
use pm_sim::sweep::{SweepSpec, execute_all, expand};
use std::hint::black_box;

/// Runs per measured sweep: a multiple of the core count.
const RUNS: usize = 8;

fn sweep(c: &mut Criterion) {
    let spec = SweepSpec::from_toml(&format!(
        "[random]\ndraws = {RUNS}\n[random.axes]\nseed = {{ integers = [0, 1000000] }}\n"
    ))
    .unwrap_or_default();
    let runs = expand(&spec).unwrap_or_default();
    assert_eq!(runs.len(), RUNS);
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let mut g = c.benchmark_group("sweep");
    g.sample_size(10);
    for threads in [1, cores] {
        g.bench_function(
            format!("{RUNS} runs of the 5 s paper scenario, {threads} thread(s)"),
            |b| b.iter(|| execute_all(black_box(&runs), Some(threads), |_| {})),
        );
    }
    g.finish();
}

criterion_group!(benches, sweep);
criterion_main!(benches);
