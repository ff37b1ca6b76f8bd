//! The emulator as a child process of the daemon: started with the
//! daemon's settings, stopped with SIGTERM (it then prints its summary and
//! releases its iceoryx2 node), killed if it does not exit in time, and
//! killed on drop so that no emulator outlives a daemon that panicked.
#![allow(
    unsafe_code,
    reason = "kill(2) is a libc call on a pid this module spawned"
)]

use core::time::Duration;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, ExitStatus, Stdio};

/// A child process, killed on drop if still running.
#[derive(Debug)]
pub struct ChildProcess {
    child: std::process::Child,
}

impl ChildProcess {
    /// Starts `exe` with `args`, stdin closed, stdout and stderr inherited,
    /// in a process group of its own: a Ctrl-C at the terminal reaches the
    /// daemon only, which sends the safe command first and then stops the
    /// child.
    ///
    /// # Errors
    /// The spawn's I/O error.
    pub fn spawn(exe: &Path, args: &[String]) -> std::io::Result<Self> {
        let child = Command::new(exe)
            .args(args)
            .process_group(0)
            .stdin(Stdio::null())
            .stdout(Stdio::inherit())
            .stderr(Stdio::inherit())
            .spawn()?;
        Ok(Self { child })
    }

    /// The child's process id.
    #[must_use]
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The exit status if the child has exited.
    pub fn exited(&mut self) -> Option<ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// SIGTERM, then wait up to `grace`; SIGKILL if it is still running.
    /// Returns the exit status.
    pub fn stop(mut self, grace: Duration) -> Option<ExitStatus> {
        if let Some(s) = self.exited() {
            return Some(s);
        }
        if let Ok(pid) = libc::pid_t::try_from(self.child.id()) {
            // SAFETY: `pid` is our own child, not yet reaped (try_wait above
            // returned None), so it cannot have been reused.
            unsafe { libc::kill(pid, libc::SIGTERM) };
        }
        let until = std::time::Instant::now() + grace;
        while std::time::Instant::now() < until {
            if let Some(s) = self.exited() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        self.child.wait().ok()
    }
}

impl Drop for ChildProcess {
    fn drop(&mut self) {
        if self.exited().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}
