//! Helpers shared by pm-sim's integration tests.
#![allow(dead_code)]

mod venv;
#[allow(unused_imports, reason = "each test binary uses part of this module")]
pub use venv::python;
