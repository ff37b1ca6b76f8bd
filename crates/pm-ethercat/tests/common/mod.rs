//! What every ring test needs: a network namespace with a veth pair of
//! its own (removed on drop, also when the test fails), the ring running
//! inside it on one end, the master on the other end in the test's
//! namespace, and the root check (skip with the reason, or fail in CI).
#![allow(dead_code, reason = "each test binary uses part of this module")]

use core::sync::atomic::{AtomicU32, Ordering};
use core::time::Duration;
use std::io::{BufRead, BufReader};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::Instant;

/// Whether the test can run: root (network namespaces, raw sockets). Not
/// root: fails when `CI=true`, else prints why and returns `false`.
pub fn privileged(test: &str) -> bool {
    let uid = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .and_then(|l| l.split_whitespace().nth(1).map(str::to_owned))
        })
        .unwrap_or_default();
    let has_ip = Command::new("ip")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success());
    if uid == "0" && has_ip {
        return true;
    }
    let why = if has_ip {
        "not root: network namespaces and raw sockets need root"
    } else {
        "no `ip` command (iproute2)"
    };
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "{test}: {why}, and CI=true requires this test to run"
    );
    eprintln!("{test}: skipped: {why}");
    false
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip {args:?}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {args:?}: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

static NEXT: AtomicU32 = AtomicU32::new(0);

/// A network namespace with one veth end inside (`ring_end`) and one in
/// the test's namespace (`master_end`); both removed on drop.
pub struct Veth {
    /// The namespace's name.
    pub namespace: String,
    /// The interface the master uses.
    pub master_end: String,
    /// The interface inside the namespace, for the ring.
    pub ring_end: String,
}

impl Veth {
    /// Creates them, with names unique to this process and call.
    pub fn new() -> Self {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let tag = format!("{:x}{n}", std::process::id() & 0xF_FFFF);
        let v = Self {
            namespace: format!("pmring-{tag}"),
            master_end: format!("pem{tag}"),
            ring_end: format!("per{tag}"),
        };
        // From here on, drop removes whatever was made.
        let made = (|| {
            ip(&["netns", "add", &v.namespace])?;
            ip(&[
                "link",
                "add",
                &v.master_end,
                "type",
                "veth",
                "peer",
                "name",
                &v.ring_end,
            ])?;
            ip(&["link", "set", &v.ring_end, "netns", &v.namespace])?;
            ip(&["-n", &v.namespace, "link", "set", &v.ring_end, "up"])?;
            ip(&["link", "set", &v.master_end, "up"])
        })();
        if let Err(e) = made {
            drop(v);
            panic!("cannot set up the veth pair: {e}");
        }
        // IPv6 autoconfiguration would put other frames on the pair.
        let _ = Command::new("sysctl")
            .args([
                "-qw",
                &format!("net.ipv6.conf.{}.disable_ipv6=1", v.master_end),
            ])
            .status();
        v
    }
}

impl Drop for Veth {
    fn drop(&mut self) {
        // Deleting one end deletes the pair; the namespace goes last.
        let _ = ip(&["link", "del", &self.master_end]);
        let _ = ip(&["netns", "del", &self.namespace]);
    }
}

/// The ring (`pm-ethercat ring`) running in a namespace; SIGTERM and
/// wait on drop.
pub struct RingProcess {
    process: Process,
    /// The ready line.
    pub ready: String,
}

impl RingProcess {
    /// Starts the ring on `veth.ring_end` with `extra` arguments and waits
    /// for its ready line.
    pub fn start(veth: &Veth, extra: &[&str]) -> Self {
        let mut command = Command::new("ip");
        command
            .args([
                "netns",
                "exec",
                &veth.namespace,
                env!("CARGO_BIN_EXE_pm-ethercat"),
            ])
            .args([
                "ring",
                "--interface",
                &veth.ring_end,
                "--max-duration",
                "300",
            ])
            // SCHED_FIFO (a refusal is only a warning): the machine running
            // the suite is busy with builds.
            .args(["--fifo-priority", "30"])
            .args(extra);
        let process = Process::start(command, "ring: ready");
        let ready = process.lines.last().cloned().unwrap_or_default();
        Self { process, ready }
    }

    /// Stops the ring (SIGTERM) and returns its exit line.
    pub fn stop(self) -> String {
        let (_, lines) = self.process.finish(Duration::ZERO);
        lines
            .into_iter()
            .rfind(|l| l.starts_with("ring: exit"))
            .unwrap_or_default()
    }
}

/// The value of `key=` in a `ring: exit` line.
pub fn field(line: &str, key: &str) -> Option<f64> {
    line.split_whitespace()
        .find_map(|kv| kv.strip_prefix(key)?.strip_prefix('='))
        .and_then(|v| v.parse().ok())
}

/// A `pm-ethercat` process (the gateway) in the test's namespace, read
/// line by line; SIGTERM and wait on drop.
pub struct Process {
    child: Child,
    stdout: BufReader<ChildStdout>,
    /// What it printed so far.
    pub lines: Vec<String>,
}

impl Process {
    /// Starts `command` and waits up to 60 s for a line starting with
    /// `ready` (panics with what it printed if none comes).
    pub fn start(mut command: Command, ready: &str) -> Self {
        let mut child = command
            .stdout(Stdio::piped())
            .spawn()
            .expect("start the process");
        let stdout = child.stdout.take().expect("stdout");
        let mut p = Self {
            child,
            stdout: BufReader::new(stdout),
            lines: Vec::new(),
        };
        let deadline = Instant::now() + Duration::from_secs(60);
        let mut line = String::new();
        while Instant::now() < deadline {
            line.clear();
            match p.stdout.read_line(&mut line) {
                Ok(0) | Err(_) => break,
                Ok(_) => {
                    p.lines.push(line.trim().to_owned());
                    if line.starts_with(ready) {
                        return p;
                    }
                }
            }
        }
        let _ = p.child.kill();
        panic!("no {ready:?} line: {:?}", p.lines);
    }

    /// Waits for the process to end by itself (up to `timeout`, then
    /// SIGTERM); returns its exit code and every line it printed.
    pub fn finish(mut self, timeout: Duration) -> (Option<i32>, Vec<String>) {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline && matches!(self.child.try_wait(), Ok(None)) {
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let mut line = String::new();
        loop {
            line.clear();
            match self.stdout.read_line(&mut line) {
                Ok(0) | Err(_) => break,
                Ok(_) => self.lines.push(line.trim().to_owned()),
            }
        }
        let code = self.child.wait().ok().and_then(|s| s.code());
        (code, core::mem::take(&mut self.lines))
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// `pm-ethercat gateway` on `veth`'s master end for the daemon's
/// `prefix` (SCHED_FIFO 40, above the ring's: up to 120 s), once it is in
/// OP.
pub fn gateway(veth: &Veth, prefix: &str) -> Process {
    let mut command = Command::new(env!("CARGO_BIN_EXE_pm-ethercat"));
    command.args([
        "gateway",
        "--interface",
        &veth.master_end,
        "--prefix",
        prefix,
    ]);
    command.args(["--fifo-priority", "40", "--max-duration", "120"]);
    Process::start(command, "gateway: ready")
}

/// The `pm-daemon` binary of this build profile, built on first use
/// (`cargo build -p pm-daemon --bin pm-daemon`, in the directory of
/// `pm-ethercat`'s own binary).
pub fn daemon_binary() -> std::path::PathBuf {
    static BUILT: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    BUILT
        .get_or_init(|| {
            let own = std::path::PathBuf::from(env!("CARGO_BIN_EXE_pm-ethercat"));
            let dir = own.parent().expect("the profile directory").to_path_buf();
            let profile = dir
                .file_name()
                .and_then(|n| n.to_str())
                .expect("profile name")
                .to_owned();
            let target = dir.parent().expect("the target directory").to_path_buf();
            let profile = if profile == "debug" {
                "dev".to_owned()
            } else {
                profile
            };
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let out = Command::new(cargo)
                .args([
                    "build",
                    "-p",
                    "pm-daemon",
                    "--bin",
                    "pm-daemon",
                    "--profile",
                ])
                .arg(&profile)
                .arg("--target-dir")
                .arg(&target)
                .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
                .output()
                .expect("cargo build pm-daemon");
            assert!(
                out.status.success(),
                "cargo build -p pm-daemon: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            dir.join("pm-daemon")
        })
        .clone()
}
