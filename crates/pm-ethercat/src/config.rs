//! The ring's configuration (TOML, `pm-ethercat ring --config FILE`):
//! the drive datasheet, the SubDevices' identity, the timing and the
//! scripted bus faults. Every
//! key is optional, an unknown key is refused, and every value is checked
//! with an error naming its key (as the daemon's configuration,
//! `pm_daemon::config`); `pm-ethercat` exits 2 on either.
//!
//! ```toml
//! [drive]                          # the datasheet, crate::datasheet
//! rated_torque_nm = 1.27
//! max_torque_permille = 3000
//! screw_lead_m = 0.005
//! gear_ratio = 1.0
//! efficiency = 0.9
//! encoder_increments_per_rev = 1048576
//! zero_offset_m = 0.5
//! polarity = 1                     # or -1: torque, position and velocity against the limb's sign
//! brake_release_delay_ms = 20
//! brake_engage_delay_ms = 10
//!
//! [identity]                       # SII and object 0x1018
//! vendor_id = 0x7E570402           # not a registered vendor (docs/ethercat.md)
//! product_code = 0x00000402
//! revision = 1
//! serial_base = 1                  # limb k's serial number is serial_base + k - 1
//! name = "PM limb drive"           # the device name (SII string 1, 0x1008) of all four;
//!                                  # limb k has station alias k and serial serial_base + k - 1
//!
//! [timing]
//! cycle_us = 1000                  # the ring's cycle while no SYNC0 is active
//! sm_watchdog_ms = 100             # the SyncManager watchdog's start value
//!
//! [[fault]]                        # none by default; any number up to 64 (crate::bus_fault)
//! kind = "lose-frame"              # lose-frame, unanswered, corrupt, duplicate,
//!                                  # drive-fault, silent-drive, link-down, slow
//! start_ms = 1500                  # after the first SYNC0 with all four drives enabled; default 0
//! count = 3                        # frames, replies or ms; 0: for good; default 1
//!                                  # (not for drive-fault, silent-drive)
//! # limb = 2                       # 1–4: unanswered, drive-fault, silent-drive (required there)
//! # code = 0x2310                  # drive-fault: 0x603F; default 0x5000
//! # delay_us = 600                 # slow (required there): 1–100000 µs
//! ```

use crate::bus_fault::FaultSpec;
use crate::datasheet::{DatasheetError, DriveDatasheet};
use std::path::Path;

/// `[identity]`: what the SII EEPROM and object 0x1018 say.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Identity {
    /// Vendor ID (SII word 0x0008, 0x1018:01).
    pub vendor_id: u32,
    /// Product code (SII word 0x000A, 0x1018:02).
    pub product_code: u32,
    /// Revision number (SII word 0x000C, 0x1018:03).
    pub revision: u32,
    /// Serial number of limb 1; limb k has `serial_base + k − 1`.
    pub serial_base: u32,
    /// Device name of the four (SII string 1, 0x1008): a type name, as
    /// masters such as SOEM copy it between SubDevices of one identity.
    /// Limb k is told by its station alias k and its serial number.
    pub name: String,
}

/// The default vendor ID, `0x7E57_0402` ("TEST 402"): no vendor's ID in
/// the EtherCAT Technology Group's published list (docs/ethercat.md).
pub const DEFAULT_VENDOR_ID: u32 = 0x7E57_0402;

impl Default for Identity {
    fn default() -> Self {
        Self {
            vendor_id: DEFAULT_VENDOR_ID,
            product_code: 0x0000_0402,
            revision: 1,
            serial_base: 1,
            name: "PM limb drive".into(),
        }
    }
}

/// `[timing]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Timing {
    /// The ring's cycle while no SubDevice has SYNC0 active (µs).
    pub cycle_us: u32,
    /// The SyncManager watchdog's start value (ms; a master may change it
    /// through 0x0400/0x0420). 0: off.
    pub sm_watchdog_ms: u32,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            cycle_us: 1000,
            sm_watchdog_ms: 100,
        }
    }
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RingConfig {
    /// The drive datasheet (the same for the four drives).
    pub drive: DriveDatasheet,
    /// The SubDevices' identity.
    pub identity: Identity,
    /// Timing.
    pub timing: Timing,
    /// The scripted bus faults (`[[fault]]`; [`crate::bus_fault`]), in
    /// file order.
    pub fault: Vec<FaultSpec>,
}

/// Why a configuration is unusable.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Not TOML of the schema; the message names the key (an unknown key
    /// included) and its line.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// toml's message.
        message: String,
    },
    /// A value out of range.
    #[error("{0}")]
    Invalid(String),
}

impl From<DatasheetError> for ConfigError {
    fn from(e: DatasheetError) -> Self {
        Self::Invalid(e.to_string())
    }
}

/// Parses `text` as `T` (the ring's or the gateway's configuration);
/// `path` only names the file in the error.
///
/// # Errors
/// [`ConfigError::Parse`], toml's message naming the key and its line.
pub fn parse<T: serde::de::DeserializeOwned>(text: &str, path: &Path) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

/// Reads a configuration file's text.
///
/// # Errors
/// [`ConfigError::Read`].
pub fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.display().to_string(),
        source,
    })
}

impl RingConfig {
    /// Parses and validates a configuration; `path` only names it in errors.
    ///
    /// # Errors
    /// [`ConfigError::Parse`] or [`ConfigError::Invalid`].
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let config: Self = parse(text, path)?;
        config.validate()?;
        Ok(config)
    }

    /// Reads, parses and validates `path`.
    ///
    /// # Errors
    /// [`ConfigError`].
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::from_toml(&read(path)?, path)
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the first bad key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.drive.validate()?;
        let bad = |key: &str, why: &str| Err(ConfigError::Invalid(format!("{key}: {why}")));
        let name = &self.identity.name;
        // The SII string must fit a length byte, and 0x1008 one mailbox.
        if name.is_empty() || name.len() > 60 || !name.is_ascii() {
            return bad("identity.name", "must be 1–60 ASCII characters");
        }
        if self.identity.serial_base > u32::MAX - 3 {
            return bad("identity.serial_base", "must leave room for four serials");
        }
        if !(100..=100_000).contains(&self.timing.cycle_us) {
            return bad("timing.cycle_us", "must be 100–100000 µs");
        }
        if self.timing.sm_watchdog_ms > 6000 {
            return bad(
                "timing.sm_watchdog_ms",
                "must be ≤ 6000 ms (16-bit register)",
            );
        }
        crate::bus_fault::plan(&self.fault).map_err(|e| ConfigError::Invalid(e.to_string()))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<RingConfig, ConfigError> {
        RingConfig::from_toml(text, Path::new("ring.toml"))
    }

    #[test]
    fn empty_is_the_defaults() {
        assert_eq!(parse("").ok(), Some(RingConfig::default()));
    }

    #[test]
    fn unknown_and_bad_keys_are_named() {
        let e = parse("[drive]\nscrew_pitch = 1.0\n")
            .err()
            .map(|e| e.to_string());
        assert!(
            e.as_deref().is_some_and(|m| m.contains("screw_pitch")),
            "{e:?}"
        );
        let e = parse("[timing]\ncycle_us = 5\n")
            .err()
            .map(|e| e.to_string());
        assert!(
            e.as_deref().is_some_and(|m| m.contains("timing.cycle_us")),
            "{e:?}"
        );
        let e = parse("[drive]\nefficiency = 0.0\n")
            .err()
            .map(|e| e.to_string());
        assert!(
            e.as_deref().is_some_and(|m| m.contains("drive.efficiency")),
            "{e:?}"
        );
        let e = parse("[identity]\nvendor_id = \"x\"\n")
            .err()
            .map(|e| e.to_string());
        assert!(
            e.as_deref().is_some_and(|m| m.contains("vendor_id")),
            "{e:?}"
        );
    }

    #[test]
    fn faults_parse_and_their_keys_are_named() {
        let text = r#"
[[fault]]
kind = "lose-frame"
start_ms = 1500
count = 3

[[fault]]
kind = "drive-fault"
start_ms = 2000
limb = 2
code = 0x2310

[[fault]]
kind = "slow"
count = 100
delay_us = 600
"#;
        let config = parse(text).expect("valid");
        assert_eq!(config.fault.len(), 3);
        let plan = crate::bus_fault::plan(&config.fault).expect("plan");
        assert_eq!(
            (plan[0].start_ms, plan[0].count, plan[1].code, plan[1].limb),
            (1500, 3, 0x2310, Some(2))
        );
        assert_eq!((plan[2].start_ms, plan[2].delay_us), (0, 600));
        let bad = |text: &str| parse(text).err().map(|e| e.to_string()).unwrap_or_default();
        let e = bad(&format!(
            "{text}\n[[fault]]\nkind = \"unanswered\"\nlimb = 7\n"
        ));
        assert_eq!(e, "fault[3].limb: must be 1–4");
        let e = bad("[[fault]]\nkind = \"pull-plug\"\n");
        assert!(e.contains("pull-plug") && e.contains("kind"), "{e}");
        let e = bad("[[fault]]\nkind = \"corrupt\"\nbyte = 3\n");
        assert!(e.contains("byte"), "{e}");
        let e = bad("[[fault]]\nstart_ms = 3\n");
        assert!(e.contains("kind"), "{e}");
        let e = bad("[[fault]]\nkind = \"slow\"\ndelay_us = 600\ncount = -1\n");
        assert_eq!(e, "fault[0].count: must be 0–86400000");
    }
}
