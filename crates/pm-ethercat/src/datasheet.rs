//! The drive datasheet and its scaling: the one place that converts
//! between the drive's units on the bus (CiA 402: torque in per-mille of
//! the rated torque, position and velocity in encoder increments) and the
//! limb's units of the plant and the controller (SPEC §2: force along the
//! limb in N, limb length in m, limb rate in m/s).
//!
//! The ring's drives use it to turn a target torque into a limb force and
//! the plant's limb lengths into encoder increments; the gateway (a
//! MainDevice, issue 34) uses the same functions the other way round, so
//! the two can only agree.
//!
//! ## The transmission (a ball screw behind an optional gear)
//! A motor torque `T` (N·m) turns the screw through a gear of ratio `i`
//! (motor revolutions per screw revolution) with efficiency `η`; a screw of
//! lead `p` (m per screw revolution) then pushes the limb with
//! `F = 2π η i T / p` (N). The encoder sits on the motor with `n`
//! increments per motor revolution, so the limb length is
//! `d = d_0 + inc · p / (i n)` with `d_0` the length at increment 0 (the
//! zero offset). With [`DriveDatasheet::polarity`] `+1`, positive torque
//! pushes the limb out (SPEC §2: positive force pushes the platform away
//! from the base) and the length grows with the increments; `−1` is a
//! motor mounted the other way round (a belt or a folded drive): both
//! signs flip, torque, position and velocity alike. The efficiency is applied in both directions (a
//! back-driven screw is not modelled differently).
//!
//! ## Quantisation
//! CiA 402's target torque (0x6071) is an `INTEGER16` in per-mille of the
//! rated torque (0x6076), so a drive commands force in steps of
//! [`DriveDatasheet::force_per_permille`]; [`DriveDatasheet::permille_from_force`]
//! rounds to the nearest step and saturates at the 16-bit range.

use pm_core::Real;

/// The datasheet of one limb drive (motor, holding brake, gear, screw and
/// encoder). Validated by [`DriveDatasheet::validate`]; the ring's
/// configuration ([`crate::config`]) reads it from `[drive]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveDatasheet {
    /// Rated motor torque (N·m), object 0x6076 (there in mN·m).
    pub rated_torque_nm: Real,
    /// Maximal torque (per-mille of rated), object 0x6072.
    pub max_torque_permille: u16,
    /// Screw lead `p` (m per screw revolution).
    pub screw_lead_m: Real,
    /// Gear ratio `i` (motor revolutions per screw revolution; 1: direct).
    pub gear_ratio: Real,
    /// Efficiency `η` of gear and screw together (0 < η ≤ 1).
    pub efficiency: Real,
    /// Encoder increments per motor revolution `n`.
    pub encoder_increments_per_rev: u32,
    /// Limb length `d_0` at encoder increment 0 (m): the zero offset of
    /// the absolute encoder, from a reference position.
    pub zero_offset_m: Real,
    /// `+1` or `−1`: the sign between the drive's torque, position and
    /// velocity and the limb's force, length and rate (module docs).
    pub polarity: i8,
    /// Time from "operation enabled" until the holding brake is open and
    /// torque acts (ms).
    pub brake_release_delay_ms: u32,
    /// Time from leaving "operation enabled" until the holding brake has
    /// closed (ms); the torque last applied acts until then.
    pub brake_engage_delay_ms: u32,
}

impl Default for DriveDatasheet {
    /// A 400 W class servo motor (1.27 N·m rated, 300 % peak) with a
    /// 20-bit encoder on a 5 mm ball screw, direct drive, η = 0.9; the
    /// encoder reads 0 at a limb length of 0.5 m.
    fn default() -> Self {
        Self {
            rated_torque_nm: 1.27,
            max_torque_permille: 3000,
            screw_lead_m: 0.005,
            gear_ratio: 1.0,
            efficiency: 0.9,
            encoder_increments_per_rev: 1 << 20,
            zero_offset_m: 0.5,
            polarity: 1,
            brake_release_delay_ms: 20,
            brake_engage_delay_ms: 10,
        }
    }
}

/// A datasheet value out of range: the key (as in `[drive]`) and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("drive.{key}: {why}")]
pub struct DatasheetError {
    /// The key.
    pub key: &'static str,
    /// What is wrong.
    pub why: &'static str,
}

impl DriveDatasheet {
    /// Checks every value.
    ///
    /// # Errors
    /// [`DatasheetError`] naming the first bad key.
    pub fn validate(&self) -> Result<(), DatasheetError> {
        let positive = |v: Real| v.is_finite() && v > 0.0;
        let bad = |key, why| Err(DatasheetError { key, why });
        if !positive(self.rated_torque_nm) || self.rated_torque_nm > 1000.0 {
            return bad("rated_torque_nm", "must be in (0, 1000] N·m");
        }
        if self.max_torque_permille == 0 || self.max_torque_permille > 32767 {
            return bad("max_torque_permille", "must be in 1–32767");
        }
        if !positive(self.screw_lead_m) || self.screw_lead_m > 0.1 {
            return bad("screw_lead_m", "must be in (0, 0.1] m");
        }
        if !positive(self.gear_ratio) || self.gear_ratio > 1000.0 {
            return bad("gear_ratio", "must be in (0, 1000]");
        }
        if !positive(self.efficiency) || self.efficiency > 1.0 {
            return bad("efficiency", "must be in (0, 1]");
        }
        if self.encoder_increments_per_rev == 0 || self.encoder_increments_per_rev > 1 << 28 {
            return bad("encoder_increments_per_rev", "must be in 1–2^28");
        }
        if !(self.zero_offset_m.is_finite() && self.zero_offset_m.abs() <= 10.0) {
            return bad("zero_offset_m", "must be finite, |d_0| ≤ 10 m");
        }
        if !matches!(self.polarity, -1 | 1) {
            return bad("polarity", "must be 1 or -1");
        }
        if self.brake_release_delay_ms > 10_000 {
            return bad("brake_release_delay_ms", "must be ≤ 10000 ms");
        }
        if self.brake_engage_delay_ms > 10_000 {
            return bad("brake_engage_delay_ms", "must be ≤ 10000 ms");
        }
        Ok(())
    }

    /// Limb force per N·m of motor torque, `2π η i / p` (N/(N·m)).
    #[must_use]
    pub fn force_per_torque(&self) -> Real {
        core::f64::consts::TAU * self.efficiency * self.gear_ratio / self.screw_lead_m
    }

    /// Limb force of one per-mille step of the rated torque (N): the
    /// drive's force resolution.
    #[must_use]
    pub fn force_per_permille(&self) -> Real {
        self.force_per_torque() * self.rated_torque_nm / 1000.0
    }

    /// The limb force (N) of a torque of `permille` per-mille of the rated
    /// torque (0x6071, 0x6077).
    #[must_use]
    pub fn force_from_permille(&self, permille: i16) -> Real {
        self.sign() * Real::from(permille) * self.force_per_permille()
    }

    /// The polarity as a factor.
    fn sign(&self) -> Real {
        Real::from(self.polarity.signum())
    }

    /// The torque (per-mille of rated, rounded to the nearest step and
    /// saturated to `i16`) that pushes the limb with `force` (N); 0 for a
    /// non-finite force.
    #[must_use]
    pub fn permille_from_force(&self, force: Real) -> i16 {
        let p = (self.sign() * force / self.force_per_permille()).round();
        if p.is_finite() {
            // Saturating: `as` clamps to the i16 range.
            p.clamp(Real::from(i16::MIN), Real::from(i16::MAX)) as i16
        } else {
            0
        }
    }

    /// The limb travel per encoder increment, `p / (i n)` (m).
    #[must_use]
    pub fn length_per_increment(&self) -> Real {
        self.screw_lead_m / (self.gear_ratio * Real::from(self.encoder_increments_per_rev))
    }

    /// The limb length (m) at encoder position `increments` (0x6064).
    #[must_use]
    pub fn length_from_increments(&self, increments: i32) -> Real {
        self.zero_offset_m + self.sign() * Real::from(increments) * self.length_per_increment()
    }

    /// The encoder position (increments, rounded, saturated to `i32`; 0
    /// for a non-finite length) of the limb length `length` (m).
    #[must_use]
    pub fn increments_from_length(&self, length: Real) -> i32 {
        saturate_i32(self.sign() * (length - self.zero_offset_m) / self.length_per_increment())
    }

    /// The limb rate (m/s) of a velocity of `increments_per_s` (0x606C).
    #[must_use]
    pub fn rate_from_velocity(&self, increments_per_s: i32) -> Real {
        self.sign() * Real::from(increments_per_s) * self.length_per_increment()
    }

    /// The velocity (increments/s, rounded, saturated; 0 for a non-finite
    /// rate) of the limb rate `rate` (m/s).
    #[must_use]
    pub fn velocity_from_rate(&self, rate: Real) -> i32 {
        saturate_i32(self.sign() * rate / self.length_per_increment())
    }

    /// The rated torque as object 0x6076 reports it (mN·m).
    #[must_use]
    pub fn rated_torque_mnm(&self) -> u32 {
        (self.rated_torque_nm * 1000.0).round() as u32
    }
}

fn saturate_i32(v: Real) -> i32 {
    let r = v.round();
    if r.is_finite() {
        r.clamp(Real::from(i32::MIN), Real::from(i32::MAX)) as i32
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn torque_round_trips_to_one_step() {
        let d = DriveDatasheet::default();
        for pm in [-3000_i16, -1, 0, 1, 30, 2999] {
            assert_eq!(d.permille_from_force(d.force_from_permille(pm)), pm);
        }
        // Half a step less than a step rounds to the step.
        let f = d.force_per_permille();
        assert_eq!(d.permille_from_force(0.6 * f), 1);
        assert_eq!(d.permille_from_force(0.4 * f), 0);
        assert_eq!(d.permille_from_force(Real::NAN), 0);
        assert_eq!(d.permille_from_force(1e12), i16::MAX);
    }

    #[test]
    fn force_follows_the_screw_formula_from_its_parts() {
        // F = 2π η i T / p, checked against work: one motor revolution
        // does 2π T of work, moves the limb p / i, η of it arrives.
        let d = DriveDatasheet {
            gear_ratio: 3.0,
            ..DriveDatasheet::default()
        };
        let torque = d.rated_torque_nm;
        let travel = d.screw_lead_m / d.gear_ratio;
        let from_work = d.efficiency * core::f64::consts::TAU * torque / travel;
        assert!((d.force_from_permille(1000) - from_work).abs() < 1e-9 * from_work);
    }

    #[test]
    fn encoder_round_trips() {
        let d = DriveDatasheet::default();
        for length in [0.5, 0.713_667_289_428, 0.9] {
            let inc = d.increments_from_length(length);
            assert!((d.length_from_increments(inc) - length).abs() <= d.length_per_increment());
        }
        assert_eq!(d.increments_from_length(d.zero_offset_m), 0);
        let v = d.velocity_from_rate(0.01);
        assert!((d.rate_from_velocity(v) - 0.01).abs() <= d.length_per_increment());
    }

    #[test]
    fn reversed_polarity_flips_every_sign_and_still_round_trips() {
        let plus = DriveDatasheet::default();
        let minus = DriveDatasheet {
            polarity: -1,
            ..plus
        };
        assert_eq!(
            minus.permille_from_force(100.0),
            -plus.permille_from_force(100.0)
        );
        assert_eq!(minus.force_from_permille(7), -plus.force_from_permille(7));
        let length = 0.713_667_289_428;
        assert_eq!(
            minus.increments_from_length(length),
            -plus.increments_from_length(length)
        );
        let inc = minus.increments_from_length(length);
        assert!((minus.length_from_increments(inc) - length).abs() <= minus.length_per_increment());
        assert_eq!(
            minus.velocity_from_rate(0.01),
            -plus.velocity_from_rate(0.01)
        );
        let bad = DriveDatasheet {
            polarity: 0,
            ..plus
        };
        assert_eq!(bad.validate().map_err(|e| e.key), Err("polarity"));
    }

    #[test]
    fn validation_names_the_key() {
        let d = DriveDatasheet {
            efficiency: 1.5,
            ..DriveDatasheet::default()
        };
        assert_eq!(d.validate().map_err(|e| e.key), Err("efficiency"));
        assert!(DriveDatasheet::default().validate().is_ok());
    }
}
