//! Console output that can never take a process down: the `pm-sim` CLI's,
//! the daemon's and the emulator's.
//!
//! `println!` panics when stdout is gone (`pm-sim table | head`, a `tee`
//! that died, a closed terminal): in the CLI that aborted a command before it
//! wrote its files, on the daemon's recorder thread it would lose the
//! recording, in the emulator it would stop the drives. [`say!`](crate::say)
//! (and [`say_err!`](crate::say_err) on stderr) writes the line and drops a
//! write error and the process carries on: the console is a courtesy; the files,
//! the recording and the status service are the record.

use std::fmt;
use std::io::Write;
use std::sync::mpsc::{SyncSender, sync_channel};
use std::thread::JoinHandle;

/// Writes one line to stdout; a write error (a closed pipe) is ignored.
pub fn line(args: fmt::Arguments<'_>) {
    let mut out = std::io::stdout().lock();
    let _ = out.write_fmt(args).and_then(|()| out.write_all(b"\n"));
}

/// Writes one line to stderr; a write error is ignored.
pub fn error_line(args: fmt::Arguments<'_>) {
    let mut err = std::io::stderr().lock();
    let _ = err.write_fmt(args).and_then(|()| err.write_all(b"\n"));
}

/// Writes text to stdout as it is (no newline added); errors are ignored.
pub fn text(s: &str) {
    let _ = std::io::stdout().lock().write_all(s.as_bytes());
}

/// `eprintln!` that cannot panic: [`error_line()`] with `format!` arguments.
#[macro_export]
macro_rules! say_err {
    ($($arg:tt)*) => {
        $crate::console::error_line(format_args!($($arg)*))
    };
}

/// `println!` that cannot panic: [`line()`] with `format!` arguments.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::console::line(format_args!($($arg)*))
    };
}

/// Console lines written by a thread of their own, for a thread that must
/// not wait on the console: a stdout that nobody reads (a pipe whose reader
/// stalled, a terminal held by XOFF) blocks the console thread only; lines
/// that do not fit its queue are left out and counted. The daemon's
/// recorder prints through one, so that a stuck console cannot back up the
/// loop's record queue and lose records.
#[derive(Debug)]
pub struct Console {
    sender: Option<SyncSender<String>>,
    thread: Option<JoinHandle<()>>,
    dropped: u64,
}

impl Console {
    /// Starts the console thread with a queue of `capacity` lines (at
    /// least 1).
    ///
    /// # Errors
    /// The thread could not be started.
    pub fn spawn(capacity: usize) -> std::io::Result<Self> {
        let (sender, receiver) = sync_channel::<String>(capacity.max(1));
        let thread = std::thread::Builder::new()
            .name("console".into())
            .spawn(move || {
                for l in receiver {
                    line(format_args!("{l}"));
                }
            })?;
        Ok(Self {
            sender: Some(sender),
            thread: Some(thread),
            dropped: 0,
        })
    }

    /// Queues one line without waiting; counts it if the queue is full.
    pub fn line(&mut self, args: fmt::Arguments<'_>) {
        let queued = self
            .sender
            .as_ref()
            .is_some_and(|s| s.try_send(args.to_string()).is_ok());
        if !queued {
            self.dropped += 1;
        }
    }

    /// Lines left out so far.
    #[must_use]
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

impl Drop for Console {
    /// Writes what is queued, then ends the thread (this waits for the
    /// console: the lines keep their order with what the caller prints
    /// next).
    fn drop(&mut self) {
        drop(self.sender.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// [`Console::line`] with `format!` arguments: `say_to!(console, "…", …)`.
#[macro_export]
macro_rules! say_to {
    ($console:expr, $($arg:tt)*) => {
        $console.line(format_args!($($arg)*))
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_console_whose_thread_is_gone_counts_every_line() {
        let mut console = Console::spawn(2).unwrap();
        // What a full queue and a dead writer look like to the caller.
        drop(console.sender.take());
        console.line(format_args!("a"));
        console.line(format_args!("b"));
        assert_eq!(console.dropped(), 2);
    }
}
