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

/// `eprintln!` that cannot panic: [`error_line`] with `format!` arguments.
#[macro_export]
macro_rules! say_err {
    ($($arg:tt)*) => {
        $crate::console::error_line(format_args!($($arg)*))
    };
}

/// `println!` that cannot panic: [`line`] with `format!` arguments.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::console::line(format_args!($($arg)*))
    };
}
