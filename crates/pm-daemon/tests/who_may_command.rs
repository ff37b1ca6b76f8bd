//! Who may command the drives (issue 12): exactly one commanding process
//! per service prefix, owner-only shared memory and service files, and no
//! network socket. Real processes; the attempts are made the way another
//! program would make them (a second daemon, raw iceoryx2 ports, another
//! user).

mod common;

use common::{Names, Proc, daemon, daemon_metadata, dir_with_config, unique};
use iceoryx2::prelude::*;
use pm_daemon::frames::DriveCommand;
use pm_daemon::services::{DaemonPorts, ServiceError, create_node, service_name};
use pm_sim::recording::Recording;
use std::collections::BTreeSet;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A 4 s run at 200 Hz with the emulator as a child.
fn running(name: &str) -> (tempfile::TempDir, Names, Proc, PathBuf) {
    let (dir, cfg) = dir_with_config("[run]\nrate_hz = 200\nduration_s = 4.0\n");
    let names = unique(name);
    let out = dir.path().join("run.mcap");
    let d = daemon(&cfg, &names, &out, &[]);
    d.wait_line("state: running");
    (dir, names, d, out)
}

/// The first daemon finishes its run untouched: exit 0, and the drives
/// rejected no command (nothing else reached them).
fn finishes_untouched(mut d: Proc, out: &Path) {
    assert_eq!(d.exit_code(), 0, "{}", d.output());
    let meta = daemon_metadata(&Recording::read(out).unwrap());
    assert_eq!(meta["reason"], "completed");
    assert_eq!(meta["drive_commands_rejected"], "0", "{meta:?}");
}

#[test]
fn raw_publishers_on_the_command_service_are_refused_while_a_daemon_runs() {
    let (_dir, names, d, out) = running("raw-pub");
    let (node, _) = create_node("intruder", Some(&names.domain)).unwrap();
    // 1. The daemon's own way in.
    let e = DaemonPorts::open(&node, &names.prefix).unwrap_err();
    assert!(matches!(e, ServiceError::AlreadyCommanded { .. }), "{e}");
    let name = ServiceName::new(&service_name(&names.prefix, "command")).unwrap();
    // 2. Open the service as it is and add a publisher.
    let service = node
        .service_builder(&name)
        .publish_subscribe::<DriveCommand>()
        .open()
        .expect("the command service exists");
    let e = service.publisher_builder().create().unwrap_err();
    assert_eq!(
        e,
        iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers
    );
    // 3. Ask for a service that admits more publishers: incompatible.
    let more = node
        .service_builder(&name)
        .publish_subscribe::<DriveCommand>()
        .max_publishers(4)
        .open_or_create();
    assert!(more.is_err(), "a 4-publisher view of the command service");
    // 4. The same name with another payload type: incompatible.
    let other = node
        .service_builder(&name)
        .publish_subscribe::<u64>()
        .open_or_create();
    assert!(other.is_err(), "a u64 view of the command service");
    drop(service);
    drop(node);
    finishes_untouched(d, &out);
}

#[test]
fn a_second_daemon_started_any_way_is_refused() {
    let (dir, names, d, out) = running("second-any");
    for extra in [&["--drives", "external"][..], &["--drives", "emulator"][..]] {
        let out2 = dir.path().join("second.mcap");
        let cfg = dir.path().join("daemon.toml");
        let mut second = daemon(&cfg, &names, &out2, extra);
        assert_eq!(second.exit_code(), 5, "{}", second.output());
        assert!(
            second.output().contains("already commands the drives"),
            "{}",
            second.output()
        );
    }
    finishes_untouched(d, &out);
}

/// Every file iceoryx2 keeps for `domain` (shared memory, service and
/// node files).
fn domain_files(domain: &str) -> Vec<PathBuf> {
    fn walk(dir: &Path, domain: &str, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, domain, out);
            } else if e.file_name().to_string_lossy().starts_with(domain) {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        walk(Path::new(dir), domain, &mut out);
    }
    out
}

#[test]
fn shared_memory_and_service_files_are_owner_only() {
    let (_dir, names, d, out) = running("perms");
    let files = domain_files(&names.domain);
    assert!(
        files.iter().any(|f| f.starts_with("/dev/shm")),
        "no shared memory found: {files:?}"
    );
    assert!(files.iter().any(|f| f.starts_with("/tmp/iceoryx2")));
    for f in &files {
        let mode = std::fs::metadata(f).unwrap().mode() & 0o777;
        assert_eq!(mode & 0o077, 0, "{} has mode {mode:o}", f.display());
    }
    // A second user (nobody) can open none of them, and cannot start a
    // daemon on the services. Needs root to switch users.
    #[expect(unsafe_code, reason = "geteuid has no preconditions")]
    // SAFETY: geteuid only reads the process's credentials.
    let root = unsafe { libc::geteuid() } == 0;
    if root {
        let as_nobody = |args: &[&str]| {
            Command::new("setpriv")
                .args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
                .args(args)
                .output()
                .expect("setpriv")
        };
        for f in &files {
            let f = f.to_str().unwrap();
            let r = as_nobody(&["sh", "-c", &format!("exec 3>>'{f}'")]);
            assert!(!r.status.success(), "nobody opened {f} for writing");
            let r = as_nobody(&["sh", "-c", &format!("exec 3<'{f}'")]);
            assert!(!r.status.success(), "nobody opened {f} for reading");
        }
        let r = as_nobody(&[
            common::exe(),
            "--prefix",
            &names.prefix,
            "--domain",
            &names.domain,
            "--drives",
            "external",
            "--no-record",
            "--duration",
            "0.5",
        ]);
        assert!(!r.status.success(), "a daemon as nobody ran");
        let text = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(5), "{text}");
    } else {
        println!("not root: the second-user part is skipped");
    }
    finishes_untouched(d, &out);
}

/// Socket inodes of the process `pid`.
fn socket_inodes(pid: u32) -> BTreeSet<u64> {
    std::fs::read_dir(format!("/proc/{pid}/fd"))
        .unwrap()
        .flatten()
        .filter_map(|e| std::fs::read_link(e.path()).ok())
        .filter_map(|l| {
            let l = l.to_string_lossy().into_owned();
            l.strip_prefix("socket:[")?.strip_suffix(']')?.parse().ok()
        })
        .collect()
}

/// Inodes listed in `/proc/<pid>/net/<table>` (column `column`).
fn table_inodes(pid: u32, table: &str, column: usize) -> BTreeSet<u64> {
    std::fs::read_to_string(format!("/proc/{pid}/net/{table}"))
        .unwrap_or_default()
        .lines()
        .skip(1)
        .filter_map(|l| l.split_whitespace().nth(column)?.parse().ok())
        .collect()
}

#[test]
fn neither_daemon_nor_emulator_opens_a_network_socket() {
    let (_dir, _names, d, out) = running("sockets");
    let line = d.wait_line("drive emulator started, pid");
    let emulator: u32 = line.rsplit(' ').next().unwrap().parse().unwrap();
    for pid in [d.pid(), emulator] {
        let sockets = socket_inodes(pid);
        assert!(!sockets.is_empty(), "the listener's socket is found");
        let unix = table_inodes(pid, "unix", 6);
        let mut network = BTreeSet::new();
        for table in ["tcp", "tcp6", "udp", "udp6", "raw", "raw6", "udplite"] {
            network.extend(table_inodes(pid, table, 9));
        }
        network.extend(table_inodes(pid, "packet", 8));
        for s in &sockets {
            assert!(!network.contains(s), "process {pid}: network socket {s}");
            assert!(unix.contains(s), "process {pid}: socket {s} is not AF_UNIX");
        }
    }
    finishes_untouched(d, &out);
}
