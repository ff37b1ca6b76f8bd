//! The project's Python interpreter, for the integration tests of pm-sim
//! and pm-daemon (the daemon's `tests/common` includes this file).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The project's Python interpreter: `scripts/venv.sh` creates or updates
/// the venv (quick when `python/requirements-dev.txt` is unchanged, so a
/// requirement added later also reaches an existing venv) and prints the
/// interpreter's path last.
pub fn python() -> &'static Path {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON.get_or_init(|| {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let out = Command::new("bash")
            .arg("scripts/venv.sh")
            .current_dir(&root)
            .output()
            .expect("run scripts/venv.sh");
        assert!(
            out.status.success(),
            "scripts/venv.sh failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        PathBuf::from(stdout.lines().last().expect("interpreter path").trim())
    })
}
