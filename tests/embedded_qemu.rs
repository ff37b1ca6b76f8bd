//! Workspace-level: pm-core on a microcontroller (issue 25,
//! docs/embedded.md). The firmware `crates/pm-core/embedded` is built for
//! `thumbv7em-none-eabihf` twice — as a Cortex-M4F (single-precision FPU,
//! so `f64` in software) and as a Cortex-M7 (`target-cpu=cortex-m7`,
//! double-precision FPU) — and run under QEMU (`mps2-an386`, `mps2-an500`)
//! with `-icount shift=0`. For each of the two controllers and each of the
//! [`STEPS`] recorded samples ([`pm_stack::embedded`]), the firmware's
//! command must equal the host's for the same inputs **bit for bit**: pm-core
//! does all its transcendental arithmetic through the `libm` crate, the same
//! code on both sides, and the rest is IEEE-754 arithmetic that both the
//! soft-float routines and the FPU round correctly. A mismatch fails with
//! the largest difference found.
//!
//! The firmware also times each `step` with SysTick; the instructions per
//! step (SysTick ticks times the instructions per tick of its calibration
//! loop) and the implied step time on a named part are printed
//! (`-- --nocapture`, or `bash crates/pm-core/embedded/run.sh`).
//!
//! Without `qemu-system-arm` or the target (`scripts/check-no-std.sh`
//! installs both where it can) it skips, saying why; under `CI=true` it
//! fails instead, so CI cannot pass with the firmware never run.

use pm_core::control::hybrid::Fault;
use pm_core::{JointVector, Real};
use pm_stack::embedded::{Controller, STEPS, decode, replay};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The firmware's target.
const TARGET: &str = "thumbv7em-none-eabihf";
/// Longest a QEMU run may take (the Cortex-M4F run takes 6 to 13 s, the
/// Cortex-M7 one about 1 s).
const QEMU_TIMEOUT: Duration = Duration::from_secs(300);

/// One build of the firmware, the QEMU board it runs on, and the part whose
/// step time its instruction count implies.
struct Core {
    /// What is built.
    label: &'static str,
    /// The firmware's cargo subcommand (`.cargo/config.toml`'s alias for
    /// the M7) and the target directory it builds into.
    cargo: &'static [&'static str],
    /// Target directory, relative to the firmware's package.
    target_dir: &'static str,
    /// QEMU's board and CPU.
    machine: &'static str,
    cpu: &'static str,
    /// A part with this core and its top clock (MHz).
    part: &'static str,
    clock_mhz: Real,
}

const CORES: [Core; 2] = [
    Core {
        label: "Cortex-M4F, f64 in software",
        cargo: &["build", "--release"],
        target_dir: "target",
        machine: "mps2-an386",
        cpu: "cortex-m4",
        part: "STM32F407 at 168 MHz",
        clock_mhz: 168.0,
    },
    Core {
        label: "Cortex-M7, f64 in the FPU",
        cargo: &["build-m7"],
        target_dir: "target/cortex-m7",
        machine: "mps2-an500",
        cpu: "cortex-m7",
        part: "STM32H743 at 480 MHz",
        clock_mhz: 480.0,
    },
];

/// What one sample gave on the firmware: the command's bits and the SysTick
/// ticks of the step, or the fault's text.
type FirmwareSample = Result<([u64; 4], u32), String>;

/// The firmware's output, parsed.
struct FirmwareRun {
    /// Instructions per SysTick tick, from the calibration loop.
    instructions_per_tick: Real,
    /// Per controller (in [`Controller::ALL`]'s order), the samples in order.
    samples: [Vec<(usize, FirmwareSample)>; 2],
}

fn firmware_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/pm-core/embedded")
}

/// Why the test cannot run here, if it cannot.
fn missing_tool() -> Option<String> {
    let qemu = Command::new("qemu-system-arm")
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
    if !qemu.is_ok_and(|s| s.success()) {
        return Some("qemu-system-arm is not installed".into());
    }
    let libdir = Command::new("rustc")
        .args(["--print", "target-libdir", "--target", TARGET])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()));
    let installed = libdir
        .and_then(|d| std::fs::read_dir(d).ok())
        .is_some_and(|mut entries| {
            entries
                .any(|e| e.is_ok_and(|e| e.file_name().to_string_lossy().starts_with("libcore-")))
        });
    (!installed)
        .then(|| format!("the {TARGET} target is not installed (rustup target add {TARGET})"))
}

/// Builds `core`'s firmware and returns its path.
fn build(core: &Core) -> PathBuf {
    let dir = firmware_dir();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    // The firmware's own .cargo/config.toml decides target and flags: none
    // of the host build's settings may leak in.
    let status = Command::new(cargo)
        .current_dir(&dir)
        .args(core.cargo)
        .arg("--locked")
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_RUSTFLAGS")
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("CARGO_BUILD_TARGET_DIR")
        .env_remove("CARGO_BUILD_TARGET")
        .status()
        .expect("cargo runs");
    assert!(
        status.success(),
        "building the {} firmware failed",
        core.label
    );
    dir.join(core.target_dir)
        .join(TARGET)
        .join("release/pm-core-embedded")
}

/// Runs `firmware` on `core`'s board; its semihosting output.
fn run_qemu(core: &Core, firmware: &Path) -> String {
    let mut child = Command::new("qemu-system-arm")
        .args(["-machine", core.machine, "-cpu", core.cpu])
        .args(["-nographic", "-monitor", "none", "-serial", "none"])
        .args(["-semihosting-config", "enable=on,target=native"])
        .args(["-icount", "shift=0"])
        .arg("-kernel")
        .arg(firmware)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .expect("qemu-system-arm starts");
    let mut stdout = child.stdout.take().expect("piped stdout");
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        stdout.read_to_string(&mut text).map(|_| text)
    });
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("qemu-system-arm waits") {
            break status;
        }
        if start.elapsed() > QEMU_TIMEOUT {
            child.kill().expect("qemu-system-arm killed");
            panic!("{} firmware ran longer than {QEMU_TIMEOUT:?}", core.label);
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let text = reader
        .join()
        .expect("reader thread")
        .expect("QEMU's output is text");
    assert!(
        status.success(),
        "{} firmware exited with {status}; output ends:\n{}",
        core.label,
        &text[text.len().saturating_sub(2000)..]
    );
    text
}

/// Parses the firmware's output (the firmware's module docs).
fn parse(text: &str) -> FirmwareRun {
    let mut instructions_per_tick = None;
    let mut samples: [Vec<(usize, FirmwareSample)>; 2] = [Vec::new(), Vec::new()];
    let mut done = false;
    let index = |name: &str| {
        Controller::ALL
            .iter()
            .position(|c| c.name() == name)
            .unwrap_or_else(|| panic!("unknown controller {name}"))
    };
    for line in text.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["calibrate", instructions, ticks] => {
                let i: Real = instructions.parse().expect("instructions");
                let t: Real = ticks.parse().expect("ticks");
                assert!(t > 0.0, "SysTick does not run: {line}");
                instructions_per_tick = Some(i / t);
            }
            ["step", name, k, f0, f1, f2, f3, ticks] => {
                let bits = [f0, f1, f2, f3].map(|h| u64::from_str_radix(h, 16).expect("hex bits"));
                let sample = (bits, ticks.parse().expect("ticks"));
                samples[index(name)].push((k.parse().expect("k"), Ok(sample)));
            }
            ["fault", name, k, fault @ ..] => {
                samples[index(name)].push((k.parse().expect("k"), Err(fault.join(" "))));
            }
            ["done"] => done = true,
            _ => panic!("unexpected firmware output: {line}"),
        }
    }
    assert!(done, "the firmware did not finish");
    FirmwareRun {
        instructions_per_tick: instructions_per_tick.expect("a calibration line"),
        samples,
    }
}

/// Instructions per step: mean, min, max.
#[derive(Debug)]
struct Cost {
    mean: Real,
    min: Real,
    max: Real,
}

/// The host's commands for `controller`'s recorded inputs (the firmware's
/// `data/<controller>.bin`).
fn host_commands(controller: Controller) -> Vec<Result<JointVector, Fault>> {
    let bytes = std::fs::read(firmware_dir().join(format!("data/{}.bin", controller.name())))
        .expect("input file");
    let inputs = decode(&bytes).expect("input file layout");
    assert_eq!(inputs.len(), STEPS);
    let config = controller.config().expect("default configuration");
    replay(&config, &inputs).expect("valid configuration")
}

/// Checks one controller's firmware samples against the host's commands
/// for the same inputs, bit for bit, and returns the firmware's cost per
/// step.
///
/// # Errors
/// A message naming how many samples differ, the first, and the largest
/// difference (N), or what else is wrong with the firmware's samples.
fn compare(
    host: &[Result<JointVector, Fault>],
    firmware: &[(usize, FirmwareSample)],
    instructions_per_tick: Real,
) -> Result<Cost, String> {
    if firmware.len() != host.len() {
        return Err(format!(
            "{} samples printed, {} expected",
            firmware.len(),
            host.len()
        ));
    }
    let mut mismatches = Vec::new();
    let mut largest: Real = 0.0;
    let mut ticks = Vec::with_capacity(host.len());
    for (k, (h, (fk, f))) in host.iter().zip(firmware).enumerate() {
        if *fk != k {
            return Err(format!("sample {fk} printed where {k} was due"));
        }
        match (h, f) {
            (Ok(h), Ok((bits, t))) => {
                ticks.push(Real::from(*t));
                let host_bits: [u64; 4] = h.map(Real::to_bits).into();
                if host_bits != *bits {
                    let f = JointVector::from(bits.map(Real::from_bits));
                    // NaN in either (a difference, but not a number) counts as infinite.
                    let d = (h - f).amax();
                    largest = largest.max(if d.is_nan() { Real::INFINITY } else { d });
                    mismatches.push(k);
                }
            }
            (Err(h), Err(f)) if h.to_string() == *f => {}
            _ => {
                largest = Real::INFINITY;
                mismatches.push(k);
            }
        }
    }
    if let Some(first) = mismatches.first() {
        return Err(format!(
            "{} of {} commands differ from the host's (first at sample {first}), \
             the largest by {largest:e} N",
            mismatches.len(),
            host.len()
        ));
    }
    if ticks.is_empty() || ticks.iter().any(|t| *t <= 0.0) {
        return Err("no step timed, or SysTick stood still in a step".into());
    }
    let n = ticks.len() as Real;
    Ok(Cost {
        mean: ticks.iter().sum::<Real>() / n * instructions_per_tick,
        min: ticks.iter().copied().fold(Real::INFINITY, Real::min) * instructions_per_tick,
        max: ticks.iter().copied().fold(0.0, Real::max) * instructions_per_tick,
    })
}

/// The comparison can fail: the host's own commands pass it, and the same
/// with one bit of one command flipped (the last bit of the mantissa, the
/// smallest difference there is) does not. Runs without QEMU.
#[test]
fn a_single_flipped_bit_fails_the_comparison() {
    for controller in Controller::ALL {
        let host = host_commands(controller);
        let mut firmware: Vec<(usize, FirmwareSample)> = host
            .iter()
            .enumerate()
            .map(|(k, h)| match h {
                Ok(f) => (k, Ok((f.map(Real::to_bits).into(), 1000))),
                Err(e) => (k, Err(e.to_string())),
            })
            .collect();
        let cost = compare(&host, &firmware, 2.0).expect("the host's own commands");
        assert_eq!((cost.mean, cost.min, cost.max), (2000.0, 2000.0, 2000.0));
        let k = STEPS / 2;
        let Ok((bits, _)) = &mut firmware[k].1 else {
            panic!("{}: sample {k} has a command", controller.name());
        };
        bits[2] ^= 1;
        let err = compare(&host, &firmware, 2.0).expect_err("one bit flipped");
        assert!(
            err.starts_with(&format!("1 of {STEPS} commands differ"))
                && err.contains(&format!("sample {k}")),
            "{err}"
        );
        firmware.pop();
        assert!(compare(&host, &firmware, 2.0).is_err(), "a missing sample");
    }
}

#[test]
fn firmware_commands_equal_the_hosts_bit_for_bit() {
    if let Some(reason) = missing_tool() {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "embedded_qemu: {reason}, and CI=true requires the firmware to run"
        );
        // Straight to stderr, past libtest's capture: a skip is always seen.
        let _ = writeln!(
            std::io::stderr(),
            "embedded_qemu: firmware not run, skipped: {reason}"
        );
        return;
    }
    let mut means = Vec::new();
    for core in &CORES {
        let run = parse(&run_qemu(core, &build(core)));
        println!(
            "{} (QEMU {}, {:.0} instructions per SysTick tick):",
            core.label, core.machine, run.instructions_per_tick
        );
        for (i, controller) in Controller::ALL.into_iter().enumerate() {
            let cost = compare(
                &host_commands(controller),
                &run.samples[i],
                run.instructions_per_tick,
            )
            .unwrap_or_else(|e| panic!("{} on the {}: {e}", controller.name(), core.label));
            println!(
                "  {:<12} {STEPS} commands equal bit for bit; instructions per step \
                 mean {:.0} (min {:.0}, max {:.0}); {}: {:.1} µs at one instruction per cycle",
                controller.name(),
                cost.mean,
                cost.min,
                cost.max,
                core.part,
                cost.mean / core.clock_mhz
            );
            means.push(cost.mean);
        }
    }
    // The M7 build must really use its double-precision FPU: software f64
    // costs tens of instructions per operation.
    for (m4, m7) in means[..2].iter().zip(&means[2..]) {
        assert!(
            m7 * 5.0 < *m4,
            "Cortex-M7 {m7:.0} vs Cortex-M4F {m4:.0} instructions: is f64 in hardware?"
        );
    }
}
