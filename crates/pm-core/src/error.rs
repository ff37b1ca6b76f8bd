//! Typed errors of the crate. Every variant says what was wrong with the
//! input, with the offending value where there is one.

use core::fmt;

/// A parameter set that does not describe a physical machine
/// (returned by [`crate::Params::new`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum ParamsError {
    /// A value is NaN or infinite. `name` is the [`crate::ParamValues`] field.
    NotFinite {
        /// Field name.
        name: &'static str,
    },
    /// A length or mass that must be strictly positive is not.
    NotPositive {
        /// Field name.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A mass that must be non-negative is negative.
    Negative {
        /// Field name.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// An inertia tensor is not symmetric, or not positive (semi)definite as
    /// required for that body.
    InertiaNotPositive {
        /// Field name.
        name: &'static str,
    },
    /// The stroke range is empty (`stroke_min >= stroke_max`).
    EmptyStroke {
        /// Shortest allowed length (m).
        min: f64,
        /// Longest allowed length (m).
        max: f64,
    },
    /// A centre-of-mass offset (`e1`, `e2`) does not lie on the limb at its
    /// shortest length: it must be in `[0, stroke_min]`.
    ComOutsideLimb {
        /// Field name.
        name: &'static str,
        /// The rejected value (m).
        value: f64,
        /// The shortest limb length (m).
        stroke_min: f64,
    },
}

impl fmt::Display for ParamsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NotFinite { name } => write!(f, "parameter `{name}` is not finite"),
            Self::NotPositive { name, value } => {
                write!(f, "parameter `{name}` must be > 0, got {value}")
            }
            Self::Negative { name, value } => {
                write!(f, "parameter `{name}` must be >= 0, got {value}")
            }
            Self::InertiaNotPositive { name } => write!(
                f,
                "inertia `{name}` is not symmetric positive (semi)definite"
            ),
            Self::EmptyStroke { min, max } => {
                write!(f, "stroke range is empty: min {min} m >= max {max} m")
            }
            Self::ComOutsideLimb {
                name,
                value,
                stroke_min,
            } => write!(
                f,
                "centre-of-mass offset `{name}` = {value} m is outside [0, stroke_min = {stroke_min}] m"
            ),
        }
    }
}

impl core::error::Error for ParamsError {}

/// Failure of a kinematic computation (pose, inverse or forward kinematics,
/// Jacobians).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum KinematicsError {
    /// An input (pose, velocity, measured length or rotation) is NaN or
    /// infinite.
    NotFinite,
    /// `|α|` is at or beyond the representation limit (cos α ≈ 0, where
    /// `p = [0, −z tan α, z]` (eq 1) and `J_vp` (eq 4) blow up).
    AlphaOutOfRange {
        /// The rejected tilt α (rad).
        alpha: f64,
    },
    /// A limb has (numerically) zero length, so its direction `s_i` is
    /// undefined.
    DegenerateLimb {
        /// Limb number, 1–4.
        limb: usize,
    },
    /// A limb length is outside the stroke `[stroke_min, stroke_max]`.
    OutOfStroke {
        /// Limb number, 1–4.
        limb: usize,
        /// The offending length (m).
        length: f64,
    },
    /// A measured rotation is not a rotation of the mechanism's form
    /// `Rot(x, α)·Rot(y, β)` (eq 1): it is not orthonormal, or its
    /// constrained entries (`R12 = 0`) are violated beyond the tolerance.
    NotAMechanismRotation {
        /// Largest deviation found.
        deviation: f64,
    },
    /// `J_0` has (numerically) lost column rank: a singular configuration.
    SingularJacobian {
        /// Smallest singular value of `J_0` found.
        sigma_min: f64,
    },
    /// Forward kinematics did not converge within the iteration cap.
    NotConverged {
        /// Iterations performed.
        iterations: usize,
        /// Norm of the length residual at the last iterate (m).
        residual: f64,
    },
    /// Forward kinematics converged, but the four measured lengths do not
    /// belong to one pose: the least-squares residual exceeds the tolerance
    /// (a sensor fault or a wrong length).
    InconsistentLengths {
        /// Norm of the length residual at the solution (m).
        residual: f64,
        /// The tolerance it exceeded (m).
        tolerance: f64,
    },
}

impl fmt::Display for KinematicsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NotFinite => write!(f, "input is not finite"),
            Self::AlphaOutOfRange { alpha } => {
                write!(f, "tilt alpha = {alpha} rad is outside (-pi/2, pi/2)")
            }
            Self::DegenerateLimb { limb } => write!(f, "limb {limb} has zero length"),
            Self::OutOfStroke { limb, length } => {
                write!(f, "limb {limb} length {length} m is outside the stroke")
            }
            Self::NotAMechanismRotation { deviation } => write!(
                f,
                "rotation is not of the form Rot(x,a)Rot(y,b) (deviation {deviation})"
            ),
            Self::SingularJacobian { sigma_min } => {
                write!(f, "J_0 is singular (smallest singular value {sigma_min})")
            }
            Self::NotConverged {
                iterations,
                residual,
            } => write!(
                f,
                "forward kinematics did not converge in {iterations} iterations (residual {residual} m)"
            ),
            Self::InconsistentLengths {
                residual,
                tolerance,
            } => write!(
                f,
                "measured lengths are inconsistent: residual {residual} m exceeds {tolerance} m"
            ),
        }
    }
}

impl core::error::Error for KinematicsError {}
