//! # pm-core on a Cortex-M: the two controllers over a recorded paper run
//!
//! Replays the measurements of the paper's simulation (eq 44, the `ideal`
//! preset, the first [`STEPS`] samples at 1 ms) through
//! [`HybridController::step`] of the proposed controller (BP-network PID,
//! [`HybridConfig::proposed`]) and of the conventional one (joint PID,
//! [`HybridConfig::conventional`]), each from its initial state, the
//! reference `paper_trajectory(k T_s)` computed here, and prints every
//! command over semihosting so that the host can compare it bit for bit
//! (`tests/embedded_qemu.rs` of the root package; docs/embedded.md).
//!
//! ## Inputs
//! `data/proposed.bin` and `data/conventional.bin`, written on the host by
//! the root package's `examples/embedded_inputs.rs` (`pm_stack::embedded`
//! owns the layout): per sample nine little-endian `f64`, the measured
//! lengths `d_1 … d_4` (m), rates `ḋ_1 … ḋ_4` (m/s) and limb 4's force (N).
//! They are compiled in with `include_bytes!`.
//!
//! ## Output (one line each, over semihosting)
//! * `calibrate <instructions> <ticks>`: SysTick ticks over a loop of a
//!   known number of instructions;
//! * `step <controller> <k> <Γ_1> <Γ_2> <Γ_3> <Γ_4> <ticks>`: the command of
//!   sample `k` as the hexadecimal bits of each `f64`, and the SysTick ticks
//!   of that one `step` call;
//! * `fault <controller> <k> <fault>` when a sample gives no command;
//! * `done`, then a semihosting exit with success.
//!
//! Under QEMU's `-icount shift=0` every instruction advances the virtual
//! clock by 1 ns, so ticks times `instructions / ticks` of the calibration
//! is the number of instructions a step executes.
#![no_std]
#![no_main]

use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use panic_semihosting as _;
use pm_core::control::hybrid::{HybridConfig, HybridController, Measurement};
use pm_core::trajectory::paper_trajectory;
use pm_core::{JointVector, Params, Real};

/// Samples per controller in the input files.
const STEPS: usize = 1000;
/// `f64` values per sample (module docs).
const VALUES: usize = 9;
/// Bytes per sample.
const SAMPLE_BYTES: usize = VALUES * 8;
/// The proposed controller's inputs (module docs).
static PROPOSED: &[u8] = include_bytes!("../data/proposed.bin");
/// The conventional controller's inputs (module docs).
static CONVENTIONAL: &[u8] = include_bytes!("../data/conventional.bin");
/// SysTick's reload value: its full 24 bits.
const RELOAD: u32 = 0x00FF_FFFF;
/// Iterations of the calibration loop (two instructions each).
const CALIBRATION_LOOPS: u32 = 1_000_000;

/// The `f64` at value `index` of `bytes` (little endian), 0 past the end
/// (the input files are checked for their length before use).
fn value(bytes: &[u8], index: usize) -> Real {
    let mut raw = [0u8; 8];
    if let Some(b) = bytes.get(index * 8..index * 8 + 8) {
        raw.copy_from_slice(b);
    }
    Real::from_le_bytes(raw)
}

/// Sample `k` of an input file as the controller's measurement (no vision:
/// the controllers take `X` from forward kinematics).
fn measurement(bytes: &[u8], k: usize) -> Measurement {
    let at = |i: usize| value(bytes, k * VALUES + i);
    Measurement {
        lengths: JointVector::new(at(0), at(1), at(2), at(3)),
        rates: JointVector::new(at(4), at(5), at(6), at(7)),
        force: at(8),
        vision: None,
    }
}

/// SysTick ticks from `start` to `end` (it counts down and wraps at
/// [`RELOAD`]; a span is far shorter than one period).
fn ticks(start: u32, end: u32) -> u32 {
    start.wrapping_sub(end) & RELOAD
}

/// SysTick ticks over `2 · CALIBRATION_LOOPS` instructions (`subs`, `bne`).
fn calibrate() -> u32 {
    let start = SYST::get_current();
    // SAFETY: a register-only countdown loop; it touches no memory, no
    // stack and no other register than the one it is given.
    unsafe {
        core::arch::asm!(
            "2:",
            "subs {n}, #1",
            "bne 2b",
            n = inout(reg) CALIBRATION_LOOPS => _,
            options(nomem, nostack),
        );
    }
    ticks(start, SYST::get_current())
}

/// Steps `config`'s controller through the samples of `inputs`, printing
/// one line per sample (module docs). `false` if the controller could not
/// be built or the input has the wrong length.
fn replay(
    name: &str,
    config: Result<HybridConfig, pm_core::control::ControlError>,
    inputs: &[u8],
) -> bool {
    if inputs.len() != STEPS * SAMPLE_BYTES {
        hprintln!("error {} input has {} bytes", name, inputs.len());
        return false;
    }
    let Ok(mut controller) = config.and_then(HybridController::new) else {
        hprintln!("error {} configuration", name);
        return false;
    };
    let ts = controller.config().sample_time;
    for k in 0..STEPS {
        let m = measurement(inputs, k);
        let reference = paper_trajectory(k as Real * ts);
        let start = SYST::get_current();
        let result = controller.step(&m, &reference);
        let spent = ticks(start, SYST::get_current());
        match result {
            Ok(c) => {
                let f = c.forces.map(Real::to_bits);
                hprintln!(
                    "step {} {} {:016x} {:016x} {:016x} {:016x} {}",
                    name,
                    k,
                    f[0],
                    f[1],
                    f[2],
                    f[3],
                    spent
                );
            }
            Err(fault) => hprintln!("fault {} {} {}", name, k, fault),
        }
    }
    true
}

#[entry]
fn main() -> ! {
    let ok = match cortex_m::Peripherals::take() {
        Some(p) => {
            let mut syst = p.SYST;
            syst.set_clock_source(SystClkSource::Core);
            syst.set_reload(RELOAD);
            syst.clear_current();
            syst.enable_counter();
            hprintln!("calibrate {} {}", 2 * CALIBRATION_LOOPS, calibrate());
            let params = Params::paper();
            let proposed = replay("proposed", HybridConfig::proposed(params), PROPOSED);
            let conventional = replay(
                "conventional",
                HybridConfig::conventional(params),
                CONVENTIONAL,
            );
            proposed && conventional
        }
        None => false,
    };
    hprintln!("done");
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}
