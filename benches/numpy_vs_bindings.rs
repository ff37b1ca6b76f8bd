//! The numpy comparison of the timing budget: inverse kinematics and `J_0`
//! over 10⁶ poses in plain vectorised numpy against pmech's vectorised
//! calls (`benches/numpy_vs_bindings.py`), run with the repository's
//! `.venv/bin/python` as part of `cargo bench`.
//!
//! Skipped, with a line that says how to enable it, when `.venv` is missing
//! or `pmech` does not import; skipped silently when `cargo bench -- FILTER`
//! names something else.

use std::path::Path;
use std::process::{Command, ExitCode};

fn main() -> ExitCode {
    let filters: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    if !filters.is_empty()
        && !filters
            .iter()
            .any(|f| "numpy_vs_bindings".contains(f.as_str()))
    {
        return ExitCode::SUCCESS;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python = root.join(".venv/bin/python");
    let imports = python.exists()
        && Command::new(&python)
            .args(["-c", "import pmech"])
            .status()
            .is_ok_and(|s| s.success());
    if !imports {
        println!(
            "numpy_vs_bindings: skipped: run scripts/venv.sh and .venv/bin/pip install . (pmech not importable from {})",
            python.display()
        );
        return ExitCode::SUCCESS;
    }
    match Command::new(&python)
        .arg(root.join("benches/numpy_vs_bindings.py"))
        .status()
    {
        Ok(s) if s.success() => ExitCode::SUCCESS,
        Ok(s) => {
            eprintln!("numpy_vs_bindings: the script failed ({s})");
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("numpy_vs_bindings: cannot run {}: {e}", python.display());
            ExitCode::FAILURE
        }
    }
}
