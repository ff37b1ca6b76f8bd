//! Real processes for the integration tests: the `pm-daemon` binary (daemon
//! or `emulator` subcommand) with its output collected line by line, every
//! wait bounded, and the process killed on drop so that no test can hang or
//! leave a process behind. Each test uses its own service prefix, so the
//! tests run in parallel.
#![allow(dead_code, reason = "each test binary uses a different part")]

use core::sync::atomic::{AtomicU32, Ordering};
use core::time::Duration;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Longest any single wait of a test may take (the machine may be loaded).
pub const WAIT: Duration = Duration::from_secs(60);

/// A service prefix and an iceoryx2 domain unique to this test process
/// and call: tests in parallel never share a service, and one test's
/// dead-node cleanup never touches another's nodes.
pub struct Names {
    /// `--prefix`.
    pub prefix: String,
    /// `--domain`.
    pub domain: String,
}

/// Fresh [`Names`] for the test `name`.
pub fn unique(name: &str) -> Names {
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    Names {
        prefix: format!("t{}-{name}-{n}", std::process::id()),
        domain: format!("pmt{}x{n}_", std::process::id()),
    }
}

/// Removes what killed processes left in `domain`: a node's creation
/// cleans up the domain's dead nodes.
pub fn clean_domain(domain: &str) {
    if let Ok((node, _)) = pm_daemon::services::create_node("test-cleanup", Some(domain)) {
        drop(node);
    }
}

impl Drop for Names {
    /// The domain is this test's alone: once its processes are gone (they
    /// are declared after the names, so dropped first), remove the dead
    /// nodes' resources and then whatever files of the domain iceoryx2
    /// keeps (its per-domain registry), so no run leaves anything behind.
    fn drop(&mut self) {
        clean_domain(&self.domain);
        for dir in ["/dev/shm", "/tmp/iceoryx2"] {
            sweep(Path::new(dir), &self.domain);
        }
    }
}

fn sweep(dir: &Path, domain: &str) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        if path.is_dir() {
            sweep(&path, domain);
        } else if e.file_name().to_string_lossy().starts_with(domain) {
            let _ = std::fs::remove_file(&path);
        }
    }
}

/// The binary under test.
pub fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_pm-daemon")
}

/// A running `pm-daemon` process with its stdout and stderr collected.
pub struct Proc {
    child: Child,
    lines: Arc<Mutex<Vec<String>>>,
    status: Option<ExitStatus>,
}

fn collect(stream: impl Read + Send + 'static, lines: Arc<Mutex<Vec<String>>>, tag: &'static str) {
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines().map_while(Result::ok) {
            lines.lock().unwrap().push(format!("{tag}{line}"));
        }
    });
}

impl Proc {
    /// Starts `pm-daemon args…` in `dir`.
    pub fn spawn(args: &[&str], dir: &Path) -> Self {
        let mut child = Command::new(exe())
            .args(args)
            .current_dir(dir)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn pm-daemon");
        let lines = Arc::new(Mutex::new(Vec::new()));
        collect(child.stdout.take().unwrap(), Arc::clone(&lines), "");
        collect(child.stderr.take().unwrap(), Arc::clone(&lines), "stderr: ");
        Self {
            child,
            lines,
            status: None,
        }
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Everything printed so far.
    pub fn output(&self) -> String {
        self.lines.lock().unwrap().join("\n")
    }

    /// The first line containing `pattern`, waiting up to [`WAIT`].
    pub fn wait_line(&self, pattern: &str) -> String {
        let until = Instant::now() + WAIT;
        loop {
            if let Some(l) = self
                .lines
                .lock()
                .unwrap()
                .iter()
                .find(|l| l.contains(pattern))
            {
                return l.clone();
            }
            assert!(
                Instant::now() < until,
                "no line with {pattern:?} within {WAIT:?}; output:\n{}",
                self.output()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Waits up to [`WAIT`] for the exit (kills the process and fails if it
    /// does not exit), then gives the output readers a moment to finish.
    pub fn wait_exit(&mut self) -> ExitStatus {
        if let Some(s) = self.status {
            std::thread::sleep(Duration::from_millis(100));
            return s;
        }
        let until = Instant::now() + WAIT;
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                self.status = Some(s);
                std::thread::sleep(Duration::from_millis(100));
                return s;
            }
            if Instant::now() > until {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!(
                    "process did not exit within {WAIT:?}; output:\n{}",
                    self.output()
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The exit status if the process exits within `timeout`.
    pub fn wait_exit_timeout(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let until = Instant::now() + timeout;
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                self.status = Some(s);
                return Some(s);
            }
            if Instant::now() >= until {
                return None;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// The exit code (panics on death by signal).
    pub fn exit_code(&mut self) -> i32 {
        let s = self.wait_exit();
        s.code()
            .unwrap_or_else(|| panic!("killed by a signal ({s}); output:\n{}", self.output()))
    }

    /// SIGKILL, and reap.
    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        self.status = self.child.wait().ok();
    }

    /// SIGTERM (through kill(1)); returns whether it was delivered.
    pub fn term(&self) -> bool {
        Command::new("kill")
            .args(["-TERM", &self.pid().to_string()])
            .status()
            .is_ok_and(|s| s.success())
    }
}

impl Drop for Proc {
    /// SIGTERM (the process releases its iceoryx2 resources), then SIGKILL
    /// if it is still running after 3 s.
    fn drop(&mut self) {
        if self.status.is_some() || self.child.try_wait().ok().flatten().is_some() {
            return;
        }
        self.term();
        let until = Instant::now() + Duration::from_secs(3);
        while Instant::now() < until {
            if self.child.try_wait().ok().flatten().is_some() {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// SIGKILL to a process that is not our child (through kill(1)).
pub fn kill9_pid(pid: u32) {
    let ok = Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "kill -KILL {pid} failed");
}

/// Waits (bounded) until no process with `pid` exists.
pub fn wait_gone(pid: u32) {
    let until = Instant::now() + WAIT;
    while Path::new(&format!("/proc/{pid}")).exists() {
        // A zombie has exited; its parent reaps it.
        if std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .is_ok_and(|s| s.split_whitespace().nth(2) == Some("Z"))
        {
            return;
        }
        assert!(Instant::now() < until, "process {pid} still alive");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The trajectory time of the daemon's `state: running at cycle N (t = T
/// s, …)` line: the first step's, `−t_L` with a lead-in into the paper
/// trajectory (`pm_sim::lead_in`), 0 without.
#[must_use]
pub fn running_time(line: &str) -> f64 {
    line.split("(t = ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no time in {line:?}"))
}

/// A temporary directory with a config file holding `toml`.
pub fn dir_with_config(toml: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("daemon.toml");
    std::fs::write(&path, toml).unwrap();
    (dir, path)
}

/// The `daemon` metadata record of a recording, as a map.
pub fn daemon_metadata(
    recording: &pm_sim::recording::Recording,
) -> std::collections::BTreeMap<String, String> {
    recording
        .metadata
        .iter()
        .find(|m| m.name == "daemon")
        .expect("daemon metadata")
        .entries
        .clone()
}

/// A standalone drive emulator on `names` at `rate` Hz (SCHED_FIFO
/// `fifo`, up to 120 s), starting at the first pose of the daemon
/// configuration `dir/daemon.toml` if there is one, plus `extra`
/// arguments, once it is ready.
pub fn emulator(names: &Names, dir: &Path, rate: u32, fifo: &str, extra: &[&str]) -> Proc {
    let rate = rate.to_string();
    let mut args = vec![
        "emulator",
        "--prefix",
        &names.prefix,
        "--domain",
        &names.domain,
        "--rate",
        &rate,
        "--max-duration",
        "120",
        "--fifo-priority",
        fifo,
    ];
    // Start where the daemon's configuration in `dir` starts (the lead-in's
    // first pose, or an external reference's start).
    let config = dir.join("daemon.toml");
    let config = config.to_str().unwrap().to_owned();
    if dir.join("daemon.toml").exists() && !extra.contains(&"--start") {
        args.extend_from_slice(&["--config", &config]);
    }
    args.extend_from_slice(extra);
    let p = Proc::spawn(&args, dir);
    p.wait_line("emulator: ready");
    p
}

/// [`emulator`] with the fault plan `plan` (TOML), written to
/// `dir/plan.toml`, and a command timeout of 10 s: the drives go on
/// without commands long enough for the daemon's own watchdogs (the
/// feedback timeout of a bus that stops publishing, say) to be what a
/// fault meets; the default 0.05 s has its own test (`fault_plan.rs`, the
/// stalled daemon).
pub fn emulator_with_faults(names: &Names, dir: &Path, rate: u32, fifo: &str, plan: &str) -> Proc {
    let path = dir.join("plan.toml");
    std::fs::write(&path, plan).unwrap();
    emulator(
        names,
        dir,
        rate,
        fifo,
        &[
            "--fault-plan",
            path.to_str().unwrap(),
            "--command-timeout-s",
            "10",
        ],
    )
}

/// The arguments that run the daemon with `config` on `names`, recording to
/// `out`, then `extra`.
pub fn daemon_args<'a>(
    config: &'a Path,
    names: &'a Names,
    out: &'a Path,
    extra: &[&'a str],
) -> Vec<&'a str> {
    let mut args = vec![
        "--config",
        config.to_str().unwrap(),
        "--prefix",
        &names.prefix,
        "--domain",
        &names.domain,
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    args
}

/// The daemon as [`daemon`] starts it, but with its stdout and stderr
/// pipes left to the test (not collected): for tests of what a console
/// that is closed or never read does to it.
pub fn daemon_with_pipes(config: &Path, names: &Names, out: &Path, extra: &[&str]) -> Child {
    Command::new(exe())
        .args(daemon_args(config, names, out, extra))
        .current_dir(config.parent().unwrap())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn pm-daemon")
}

pub fn daemon(config: &Path, names: &Names, out: &Path, extra: &[&str]) -> Proc {
    Proc::spawn(
        &daemon_args(config, names, out, extra),
        config.parent().unwrap(),
    )
}

/// A smooth lift of the start pose's z by `lift` (m) over `duration` (s),
/// `z = z_0 + lift (1 − cos(π t / T)) / 2`, then held: a reference that
/// starts at the daemon's held start pose and stays well inside the
/// default `[reference]` limits for lifts of millimetres over 0.5 s.
pub fn lift(lift: f64, duration: f64, t: f64) -> pm_core::trajectory::Reference {
    use core::f64::consts::PI;
    let start = pm_core::trajectory::paper_trajectory(0.0).position;
    let s = (t / duration).clamp(0.0, 1.0);
    let w = PI / duration;
    let moving = if s < 1.0 { 1.0 } else { 0.0 };
    let mut r = pm_core::trajectory::Reference::hold(start);
    r.position[0] += lift * 0.5 * (1.0 - (PI * s).cos());
    r.velocity[0] = moving * lift * 0.5 * w * (PI * s).sin();
    r.acceleration[0] = moving * lift * 0.5 * w * w * (PI * s).cos();
    r
}

/// The project's Python interpreter: pm-sim's tests' one helper.
#[path = "../../../pm-sim/tests/common/venv.rs"]
mod venv;
#[allow(unused_imports, reason = "each test binary uses part of this module")]
pub use venv::python;

/// Every sample `sub` holds now, appended to `into`.
pub fn drain_all<T: Copy + core::fmt::Debug + iceoryx2::prelude::ZeroCopySend>(
    sub: &pm_daemon::services::Sub<T>,
    into: &mut Vec<T>,
) {
    while let Some(s) = sub.receive().unwrap() {
        into.push(*s);
    }
}
