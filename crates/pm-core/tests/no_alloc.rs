//! Zero allocations in the control loop: a counting global allocator
//! watches 10,000 steps of each controller in each hybrid mode (and each
//! pose source and distribution; plain and with every compensation),
//! against a test-local plant. Only the
//! measuring thread's allocations are counted.

#![allow(
    unsafe_code,
    reason = "a counting global allocator must implement GlobalAlloc"
)]

mod common;

use core::alloc::{GlobalAlloc, Layout};
use core::sync::atomic::{AtomicUsize, Ordering};
use pm_core::Params;
use pm_core::control::hybrid::{
    DesiredForces, HybridConfig, HybridController, HybridMode, PoseSource,
};
use pm_core::distribution::ForceBounds;
use pm_core::trajectory::paper_trajectory;
use std::alloc::System;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

std::thread_local! {
    /// Counting is on for the measuring thread only: the test harness's own
    /// threads may allocate meanwhile. Const-initialised, so reading it from
    /// inside the allocator allocates nothing.
    static COUNTING: core::cell::Cell<bool> = const { core::cell::Cell::new(false) };
}

fn count() {
    if COUNTING.with(core::cell::Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
    }
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn ten_thousand_steps_of_every_controller_and_mode_allocate_nothing() {
    let p = Params::paper();
    let mut floor = ForceBounds::symmetric(2000.0);
    floor.min[3] = 20.0;
    // The compensated controllers run every compensation's path: friction
    // feed-forward, drive-lag lead, delay prediction, disturbance observer.
    let (drive, friction) = (common::MACHINE_DRIVE, Some(common::MACHINE_FRICTION));
    let bases = [
        HybridConfig::proposed(p).unwrap(),
        HybridConfig::conventional(p).unwrap(),
        HybridConfig::paper_proposed(p),
        HybridConfig::paper_conventional(p),
        HybridConfig::proposed(p)
            .unwrap()
            .compensated(drive, friction),
        HybridConfig::conventional(p)
            .unwrap()
            .compensated(drive, friction),
        // The adaptive law: its update, projection and friction estimates.
        HybridConfig::adaptive(p, &common::MACHINE_FRICTION).unwrap(),
        HybridConfig::adaptive(p, &common::MACHINE_FRICTION)
            .unwrap()
            .compensated(drive, None),
    ];
    let mut runs = 0;
    for base in bases {
        for mode in [HybridMode::WrenchConsistent, HybridMode::PaperSelection] {
            for (source, desired) in [
                (PoseSource::ForwardKinematics, DesiredForces::MinimumNorm),
                (PoseSource::Vision, DesiredForces::Bounded(floor)),
            ] {
                let config = HybridConfig {
                    mode,
                    pose_source: source,
                    desired_forces: desired,
                    ..base
                };
                let mut controller = HybridController::new(config).unwrap();
                let mut plant = common::TestPlant::at_rest(p, paper_trajectory(0.0).position);
                let before = ALLOCATIONS.load(Ordering::SeqCst);
                COUNTING.with(|c| c.set(true));
                let mut stepped = 0;
                for k in 0..10_000 {
                    let reference = paper_trajectory(k as f64 * 1e-3);
                    // The paper's gains diverge: once a step faults (or the
                    // platform leaves the workspace) restart from rest, so
                    // every step exercises the controller.
                    let command = controller.step(&plant.measurement(), &reference);
                    stepped += 1;
                    match command {
                        Ok(c) if plant.advance(&c.forces, 1e-3, 1) => {}
                        _ => {
                            controller.reset();
                            plant = common::TestPlant::at_rest(p, reference.position);
                        }
                    }
                }
                COUNTING.with(|c| c.set(false));
                let allocated = ALLOCATIONS.load(Ordering::SeqCst) - before;
                assert_eq!(
                    allocated, 0,
                    "{mode:?} {source:?}: {allocated} allocations in {stepped} steps"
                );
                runs += 1;
            }
        }
    }
    assert_eq!(runs, 32);
}
