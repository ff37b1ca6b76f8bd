//! SOEM (through pysoem, in the project's venv: `scripts/venv.sh`) as a
//! second, independent master: `config_init` finds the four drives with
//! their identities and names, SDO reads return the dictionary's values,
//! `config_map` and `config_dc` give the expected sizes, the ring reaches
//! OP and exchanges 1000 cycles with the expected working counter.
//! SOEM initialises differently from ethercrab (it reads 0x1C00 and the
//! PDO assignment itself, programs FMMUs and SyncManagers its own way),
//! so passing both is not passing one master's habits.

mod common;

use common::{RingProcess, Veth, field, privileged};
use pm_ethercat::config::RingConfig;
use std::path::Path;
use std::process::Command;

fn venv_python() -> Option<std::path::PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    p.exists().then_some(p)
}

#[test]
fn pysoem_finds_four_drives_reaches_op_and_exchanges_1000_cycles() {
    let name = "pysoem_finds_four_drives_reaches_op_and_exchanges_1000_cycles";
    if !privileged(name) {
        return;
    }
    let python = match venv_python() {
        Some(p)
            if Command::new(&p)
                .args(["-c", "import pysoem"])
                .status()
                .is_ok_and(|s| s.success()) =>
        {
            p
        }
        _ => {
            assert!(
                std::env::var("CI").as_deref() != Ok("true"),
                "{name}: no .venv with pysoem (run scripts/venv.sh)"
            );
            eprintln!("{name}: skipped: no .venv with pysoem (run scripts/venv.sh)");
            return;
        }
    };
    let veth = Veth::new();
    let ring = RingProcess::start(&veth, &[]);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/pysoem_master.py");
    let out = Command::new(python)
        .arg(script)
        .args([&veth.master_end, "1000"])
        .output()
        .expect("run pysoem");
    let exit = ring.stop();
    println!("{exit}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "pysoem failed: {stderr}\n{stdout}");
    println!("{stdout}");
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).expect("JSON");
    let defaults = RingConfig::default();
    let id = &defaults.identity;
    assert_eq!(report["found"], 4, "{report}");
    for (i, s) in report["slaves"]
        .as_array()
        .expect("slaves")
        .iter()
        .enumerate()
    {
        let want_name = id.name.as_str();
        assert_eq!(s["name"], want_name, "{s}");
        assert_eq!(s["alias"], i + 1, "SII word 4: the limb number");
        assert_eq!(s["vendor_id"], id.vendor_id, "{s}");
        assert_eq!(s["product_code"], id.product_code, "{s}");
        assert_eq!(s["revision"], id.revision, "{s}");
        let sdo = &s["sdo"];
        assert_eq!(sdo["vendor_id"], id.vendor_id);
        assert_eq!(sdo["product_code"], id.product_code);
        assert_eq!(sdo["serial"], id.serial_base + i as u32);
        assert_eq!(sdo["device_type"], 0x0002_0192);
        assert_eq!(sdo["device_name"], want_name);
        assert_eq!(sdo["rated_torque_mnm"], defaults.drive.rated_torque_mnm());
        // 0x1600: controlword, target torque, modes of operation.
        assert_eq!(
            sdo["rx_mapping"],
            serde_json::json!([0x6040_0010, 0x6071_0010, 0x6060_0008])
        );
        assert_eq!(sdo["sm_types"], serde_json::json!([1, 2, 3, 4]));
        assert_eq!(s["abort"], 0x0602_0000, "unknown object: abort 0x06020000");
    }
    // 4 × (5 output + 17 input bytes).
    assert_eq!(report["io_map_bytes"], 88, "{report}");
    assert_eq!(
        report["sizes"],
        serde_json::json!([[5, 17], [5, 17], [5, 17], [5, 17]])
    );
    assert_eq!(report["dc"], true);
    assert_eq!(report["expected_wkc"], 12);
    assert_eq!(report["op"], true, "{report}");
    assert_eq!(report["cycles"], 1000);
    assert_eq!(report["wkc_errors"], 0, "{report}");
    assert_eq!(field(&exit, "frame_allocations"), Some(0.0), "{exit}");
}
