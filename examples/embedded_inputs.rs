//! Writes the Cortex-M firmware's inputs, `crates/pm-core/embedded/data/
//! {proposed,conventional}.bin` ([`pm_stack::embedded`], docs/embedded.md):
//! the first 1000 measurements of the paper run with each controller.
//!
//! `cargo run --release --example embedded_inputs`

use pm_stack::embedded::{Controller, encode, record};
use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/pm-core/embedded/data");
    std::fs::create_dir_all(&dir)?;
    for controller in Controller::ALL {
        let path = dir.join(format!("{}.bin", controller.name()));
        let measurements = record(controller)?;
        std::fs::write(&path, encode(&measurements))?;
        println!("{}: {} samples", path.display(), measurements.len());
    }
    Ok(())
}
