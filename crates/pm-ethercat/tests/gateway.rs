//! The gateway against the ring over a veth pair: `pm-ethercat scan`, its
//! checks of the configured ring, the configuration's refusals, and the
//! pcapng capture decoded by Wireshark's EtherCAT dissector (`tshark`,
//! which `scripts/tools.sh` installs; missing, the capture test fails when
//! `CI=true`, else it skips with the reason).

mod common;

use common::{RingProcess, Veth, field, privileged};
use std::process::Command;

fn pm_ethercat(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_pm-ethercat"))
        .args(args)
        .output()
        .expect("run pm-ethercat");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr),
    )
}

/// A full scale table (a file must give it all), then `extra`.
fn config_file(dir: &std::path::Path, extra: &str) -> std::path::PathBuf {
    let path = dir.join("gateway.toml");
    std::fs::write(
        &path,
        format!(
            "[drive]\nrated_torque_nm = 1.27\nscrew_lead_m = 0.005\ngear_ratio = 1.0\n\
             efficiency = 0.9\nencoder_increments_per_rev = 1048576\nzero_offset_m = 0.5\n\
             polarity = 1\n{extra}"
        ),
    )
    .unwrap();
    path
}

#[test]
fn scan_prints_four_drives_with_identities_names_states_and_mappings() {
    if !privileged("scan_prints_four_drives") {
        return;
    }
    let veth = Veth::new();
    let _ring = RingProcess::start(&veth, &[]);
    let (code, out) = pm_ethercat(&["scan", "--interface", &veth.master_end]);
    assert_eq!(code, Some(0), "{out}");
    assert!(out.starts_with("scan: 4 SubDevices"), "{out}");
    for k in 0..4 {
        let line = out
            .lines()
            .find(|l| l.starts_with(&format!("position {k}:")))
            .unwrap_or_else(|| panic!("no position {k}: {out}"));
        for part in [
            format!("alias {}", k + 1),
            "name \"PM limb drive\"".into(),
            "vendor 0x7e570402".into(),
            "product 0x00000402".into(),
            format!("serial {}", k + 1),
        ] {
            assert!(line.contains(&part), "{part:?} in {line}");
        }
    }
    for part in [
        "AL state 0x02 (PRE-OP)",
        "CiA 402 drive",
        "SwitchOnDisabled",
        "(cyclic synchronous torque)",
        "RxPDO 0x1600: 0x6040:00 (16 bit), 0x6071:00 (16 bit), 0x6060:00 (8 bit) = 5 bytes",
        "TxPDO 0x1a00:",
    ] {
        assert_eq!(
            out.matches(part).count(),
            4,
            "{part:?} once per drive: {out}"
        );
    }
    for part in ["scale: 1.4363 N per ‰", "check: four drives as configured"] {
        assert_eq!(out.matches(part).count(), 1, "{part:?}: {out}");
    }
}

#[test]
fn scan_and_gateway_name_the_drive_that_is_not_the_configured_one() {
    if !privileged("scan_and_gateway_name_the_drive") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let wrong = config_file(dir.path(), "[identity]\nproduct_code = 0x403\n");
    let veth = Veth::new();
    let _ring = RingProcess::start(&veth, &[]);
    let wrong = wrong.to_str().unwrap();
    let (code, out) = pm_ethercat(&["scan", "--interface", &veth.master_end, "--config", wrong]);
    assert_eq!(code, Some(5), "{out}");
    assert!(
        out.contains(
            "check: identity: limb 1 (ring position 0): vendor 0x7e570402 product 0x00000402"
        ),
        "{out}"
    );
    let (code, out) = pm_ethercat(&[
        "gateway",
        "--interface",
        &veth.master_end,
        "--config",
        wrong,
        "--prefix",
        "wrongid",
        "--max-duration",
        "5",
    ]);
    assert_eq!(code, Some(5), "{out}");
    assert!(out.contains("identity: limb 1"), "{out}");
}

#[test]
fn a_bad_or_incomplete_gateway_configuration_exits_2_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "[drive]\nrated_torque_nm = 1.27\n",
            "drive.screw_lead_m: missing",
        ),
        ("[bus]\ncycle_hz = 20\n", "bus.cycle_hz"),
        ("[encoder]\nkind = \"incremental\"\n", "need homing"),
        ("[bus]\nspeed = 1\n", "speed"),
    ];
    for (k, (text, key)) in cases.iter().enumerate() {
        let path = if k == 0 {
            let p = dir.path().join("partial.toml");
            std::fs::write(&p, text).unwrap();
            p
        } else {
            config_file(dir.path(), text)
        };
        let (code, out) = pm_ethercat(&[
            "gateway",
            "--interface",
            "lo",
            "--config",
            path.to_str().unwrap(),
        ]);
        assert_eq!(code, Some(2), "{text}: {out}");
        assert!(out.contains(key), "{key:?}: {out}");
    }
}

/// `tshark` present; missing: fails when `CI=true`, else `false` (skip).
fn tshark(test: &str) -> bool {
    if Command::new("tshark")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
    {
        return true;
    }
    assert!(
        std::env::var("CI").as_deref() != Ok("true"),
        "{test}: no tshark (bash scripts/tools.sh installs it), and CI=true requires this test"
    );
    eprintln!("{test}: skipped: no tshark (bash scripts/tools.sh installs it)");
    false
}

#[test]
fn the_capture_of_a_start_up_and_1000_cycles_decodes_in_wireshark_without_a_malformed_packet() {
    let test = "the_capture_decodes_in_wireshark";
    if !privileged(test) || !tshark(test) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bus.pcapng");
    let veth = Veth::new();
    let _ring = RingProcess::start(&veth, &[]);
    let (code, out) = pm_ethercat(&[
        "gateway",
        "--interface",
        &veth.master_end,
        "--prefix",
        &format!("capture{}", std::process::id()),
        "--capture",
        file.to_str().unwrap(),
        "--max-duration",
        "1.5",
    ]);
    assert_eq!(code, Some(0), "{out}");
    let exit = out
        .lines()
        .find(|l| l.starts_with("gateway: exit"))
        .unwrap_or_default();
    assert!(field(exit, "cycles").is_some_and(|c| c >= 1000.0), "{exit}");
    assert_eq!(field(exit, "capture_dropped"), Some(0.0), "{exit}");
    let captured = field(exit, "captured").unwrap_or(0.0);
    let tshark = |args: &[&str]| {
        let out = Command::new("tshark")
            .arg("-r")
            .arg(&file)
            .args(args)
            .output()
            .expect("tshark");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let protocols = tshark(&["-T", "fields", "-e", "frame.protocols"]);
    let frames = protocols.lines().count();
    assert_eq!(
        frames as f64, captured,
        "every captured frame is in the file"
    );
    let ecat = protocols.lines().filter(|l| l.contains(":ecat")).count();
    assert_eq!(ecat, frames, "every frame is EtherCAT");
    let mailbox = protocols
        .lines()
        .filter(|l| l.contains("ecat_mailbox"))
        .count();
    assert!(
        mailbox > 50,
        "the start-up's CoE traffic: {mailbox} mailbox frames"
    );
    // Sent and received: the frames of at least 1000 cycles, twice.
    assert!(frames > 2 * 1000, "{frames} frames");
    let malformed = tshark(&["-Y", "_ws.malformed || _ws.expert.severity >= error"]);
    assert!(malformed.trim().is_empty(), "malformed: {malformed}");
    eprintln!("capture: {frames} frames, {mailbox} with a mailbox, 0 malformed");
}
