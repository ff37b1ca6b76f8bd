//! Controller building blocks (paper §5): the BP-neural-network PID tuner of
//! eq 36 / Fig 3 ([`bp_network`]) and a fixed-gain N-channel PID
//! ([`pid`], the conventional baseline of eq 45).
//!
//! Every block follows the same shape:
//! * a plain configuration record, validated once by the block's `new`
//!   (an invalid configuration cannot reach the loop);
//! * `step(reference, measurement, ts)` once per sample, with the sample
//!   time `ts` (s) an argument rather than a constant, returning every term of
//!   its output for logging (as the `pid` crate's `ControlOutput`);
//! * `reset()`, which restores the state right after `new` bit for bit, so
//!   two runs from a reset are identical.
//!
//! ## Failure
//! A step either returns finite numbers or a [`ControlError`] and leaves the
//! block's state exactly as it was: a non-finite input is rejected before it
//! touches the state, and a result that overflowed (possible only for
//! absurdly large finite inputs) is discarded rather than returned. No NaN
//! ever comes out.

use crate::Real;
use core::fmt;

pub mod adaptive;
pub mod bp_network;
pub mod drive;
pub mod force;
pub mod friction;
pub mod gains;
pub mod hybrid;
pub mod observer;
pub mod pid;
pub mod rng;
pub mod tuning;

/// Failure of a controller building block.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum ControlError {
    /// A reference, measurement or supplied rate is NaN or infinite.
    NonFiniteInput,
    /// The sample time is not finite and strictly positive.
    InvalidSampleTime {
        /// The rejected sample time (s).
        ts: Real,
    },
    /// A configuration value is outside its documented range. `name` is the
    /// configuration field.
    InvalidConfig {
        /// Field name.
        name: &'static str,
    },
    /// Finite inputs produced a non-finite result (floating-point overflow).
    /// The result was discarded and the state left unchanged.
    NonFiniteResult,
}

impl fmt::Display for ControlError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NonFiniteInput => write!(f, "controller input is not finite"),
            Self::InvalidSampleTime { ts } => {
                write!(f, "sample time {ts} s is not finite and positive")
            }
            Self::InvalidConfig { name } => {
                write!(f, "controller configuration `{name}` is out of range")
            }
            Self::NonFiniteResult => write!(
                f,
                "controller result overflowed; step discarded, state unchanged"
            ),
        }
    }
}

impl core::error::Error for ControlError {}

/// `Ok(())` if `ts` is finite and `> 0`.
///
/// # Errors
/// [`ControlError::InvalidSampleTime`] otherwise.
fn check_sample_time(ts: Real) -> Result<(), ControlError> {
    if ts.is_finite() && ts > 0.0 {
        Ok(())
    } else {
        Err(ControlError::InvalidSampleTime { ts })
    }
}

/// `value` limited to `[min, max]` (`min < max` validated by the caller;
/// never panics, unlike `f64::clamp` on bad bounds).
fn saturate(value: Real, min: Real, max: Real) -> Real {
    if value > max {
        max
    } else if value < min {
        min
    } else {
        value
    }
}

/// `Ok(())` if `min < max` and neither is NaN (infinite bounds mean "no
/// limit").
///
/// # Errors
/// [`ControlError::InvalidConfig`] named `name` otherwise.
fn check_limits(min: Real, max: Real, name: &'static str) -> Result<(), ControlError> {
    if min < max {
        Ok(())
    } else {
        Err(ControlError::InvalidConfig { name })
    }
}
