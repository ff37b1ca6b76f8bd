//! The gateway's configuration (TOML, `pm-ethercat gateway --config
//! FILE`): the bus cycle, the drives' scale table and the identity the
//! ring must show. Unknown keys are refused and every value is checked
//! with an error naming its key; `pm-ethercat` exits 2 on either.
//!
//! The scale table is the machine's: in a file, every key of `[drive]`
//! that converts units (torque, lead, gear, efficiency, encoder
//! resolution, zero offset, polarity) must be given, so that a missing
//! line is an error rather than the software ring's value on a real
//! machine. Without `--config` the gateway uses the ring's defaults
//! (`pm_ethercat::datasheet`), which fits `pm-ethercat ring` only.
//!
//! ```toml
//! [bus]
//! cycle_hz = 1000                # the bus cycle and DC SYNC0 rate = the daemon's [run] rate_hz
//! # sync0_shift_us = 500         # SYNC0 after the frame's pass; unset: half the cycle
//! command_timeout_periods = 50   # a command is held this many cycles at most, then quick stop
//! working_counter_limit = 3      # short working counters in a row → stop the drives
//!
//! [drive]                        # the scale table (crate::datasheet); required in a file
//! rated_torque_nm = 1.27         # 0x6076
//! max_torque_permille = 3000     # 0x6072
//! screw_lead_m = 0.005
//! gear_ratio = 1.0
//! efficiency = 0.9
//! encoder_increments_per_rev = 1048576
//! zero_offset_m = 0.5            # limb length at increment 0, from a reference position
//! polarity = 1
//! brake_release_delay_ms = 20    # operation enabled → brake open (the gateway reports braked until then)
//! brake_engage_delay_ms = 10     # leaving operation enabled → brake closed
//!
//! [identity]                     # what 0x1018 / the SII must say (crate::config::Identity)
//! vendor_id = 0x7E570402
//! product_code = 0x00000402
//! revision = 1
//!
//! [encoder]
//! kind = "absolute"              # "incremental" (needs homing) is refused
//! ```

use crate::config::{ConfigError, Identity, parse, read};
use crate::datasheet::DriveDatasheet;
use std::path::Path;

/// `[bus]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Bus {
    /// Bus cycle and SYNC0 rate (Hz): the daemon's `[run] rate_hz`.
    pub cycle_hz: u32,
    /// SYNC0's shift after the cycle's start (µs; unset: half the cycle).
    pub sync0_shift_us: Option<u32>,
    /// Cycles a command is held at most before the drives quick-stop.
    pub command_timeout_periods: u32,
    /// Short working counters in a row that stop the drives.
    pub working_counter_limit: u32,
}

impl Default for Bus {
    fn default() -> Self {
        Self {
            cycle_hz: 1000,
            sync0_shift_us: None,
            command_timeout_periods: 50,
            working_counter_limit: 3,
        }
    }
}

impl Bus {
    /// The cycle (ns).
    #[must_use]
    pub fn period_ns(&self) -> u64 {
        1_000_000_000 / u64::from(self.cycle_hz.max(1))
    }

    /// SYNC0's shift (ns).
    #[must_use]
    pub fn sync0_shift_ns(&self) -> u64 {
        self.sync0_shift_us
            .map_or(self.period_ns() / 2, |us| u64::from(us) * 1000)
    }
}

/// The encoder kind (`[encoder] kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EncoderKind {
    /// Absolute: the position is valid at power-on.
    #[default]
    Absolute,
    /// Incremental: needs homing, which the gateway does not do.
    Incremental,
}

/// `[encoder]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Encoder {
    /// The kind.
    pub kind: EncoderKind,
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GatewayConfig {
    /// The bus.
    pub bus: Bus,
    /// The drives' scale table (the same for the four).
    pub drive: DriveDatasheet,
    /// The identity each drive must report (vendor, product, revision;
    /// limb k must have station alias k).
    pub identity: Identity,
    /// The encoders.
    pub encoder: Encoder,
}

/// The `[drive]` keys a file must give (module docs).
pub const SCALE_KEYS: [&str; 7] = [
    "rated_torque_nm",
    "screw_lead_m",
    "gear_ratio",
    "efficiency",
    "encoder_increments_per_rev",
    "zero_offset_m",
    "polarity",
];

impl GatewayConfig {
    /// Parses and validates a configuration; `path` only names it in errors.
    ///
    /// # Errors
    /// [`ConfigError::Parse`] or [`ConfigError::Invalid`] naming the key
    /// (a missing scale key included).
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let table: toml::Table = parse(text, path)?;
        let drive = table.get("drive").and_then(toml::Value::as_table);
        if let Some(missing) = SCALE_KEYS
            .iter()
            .find(|k| !drive.is_some_and(|d| d.contains_key(**k)))
        {
            return Err(ConfigError::Invalid(format!(
                "drive.{missing}: missing (the scale table must be given in full)"
            )));
        }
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
        let b = &self.bus;
        if !(100..=10_000).contains(&b.cycle_hz) {
            return bad("bus.cycle_hz", "must be 100–10000 Hz");
        }
        if b.sync0_shift_us
            .is_some_and(|us| u64::from(us) * 1000 >= b.period_ns())
        {
            return bad("bus.sync0_shift_us", "must be shorter than the cycle");
        }
        if !(1..=10_000).contains(&b.command_timeout_periods) {
            return bad("bus.command_timeout_periods", "must be 1–10000 cycles");
        }
        if !(1..=1000).contains(&b.working_counter_limit) {
            return bad("bus.working_counter_limit", "must be 1–1000 cycles");
        }
        if self.encoder.kind == EncoderKind::Incremental {
            return bad(
                "encoder.kind",
                "\"incremental\" encoders need homing, which the gateway does not do: \
                 absolute encoders only",
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FULL: &str = "[drive]\nrated_torque_nm = 1.27\nscrew_lead_m = 0.005\ngear_ratio = 1.0\n\
                        efficiency = 0.9\nencoder_increments_per_rev = 1048576\n\
                        zero_offset_m = 0.5\npolarity = 1\n";

    fn parse(text: &str) -> Result<GatewayConfig, String> {
        GatewayConfig::from_toml(text, Path::new("gateway.toml")).map_err(|e| e.to_string())
    }

    #[test]
    fn the_full_scale_table_is_the_ring_default() {
        assert_eq!(parse(FULL), Ok(GatewayConfig::default()));
    }

    #[test]
    fn a_missing_or_bad_key_is_named() {
        for key in SCALE_KEYS {
            let text: String = FULL
                .lines()
                .filter(|l| !l.starts_with(key))
                .map(|l| format!("{l}\n"))
                .collect();
            let e = parse(&text).unwrap_err();
            assert!(e.contains(&format!("drive.{key}: missing")), "{e}");
        }
        for (extra, key) in [
            ("[bus]\ncycle_hz = 50\n", "bus.cycle_hz"),
            ("[bus]\nsync0_shift_us = 1000\n", "bus.sync0_shift_us"),
            (
                "[bus]\ncommand_timeout_periods = 0\n",
                "bus.command_timeout_periods",
            ),
            (
                "[bus]\nworking_counter_limit = 0\n",
                "bus.working_counter_limit",
            ),
            ("[bus]\ncycle = 1\n", "cycle"),
            ("[encoder]\nkind = \"incremental\"\n", "encoder.kind"),
        ] {
            let e = parse(&format!("{FULL}{extra}")).unwrap_err();
            assert!(e.contains(key), "{extra}: {e}");
        }
        let e = parse(&FULL.replace("efficiency = 0.9", "efficiency = 2.0")).unwrap_err();
        assert!(e.contains("drive.efficiency"), "{e}");
        let e = parse(&FULL.replace("polarity = 1", "polarity = 0")).unwrap_err();
        assert!(e.contains("drive.polarity"), "{e}");
    }

    #[test]
    fn the_shift_defaults_to_half_the_cycle() {
        let c = GatewayConfig::default();
        assert_eq!(c.bus.period_ns(), 1_000_000);
        assert_eq!(c.bus.sync0_shift_ns(), 500_000);
    }
}
