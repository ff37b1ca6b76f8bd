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

/// Failure of a dynamics computation.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum DynamicsError {
    /// The kinematics underneath failed (pose, limb geometry, `J_0`).
    Kinematics(KinematicsError),
    /// An input (velocity, acceleration, force, wrench) is NaN or infinite.
    NotFinite,
    /// The task-space mass matrix `M(X)` is not numerically positive definite.
    MassMatrixNotPositiveDefinite,
}

impl From<KinematicsError> for DynamicsError {
    fn from(e: KinematicsError) -> Self {
        Self::Kinematics(e)
    }
}

impl fmt::Display for DynamicsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Kinematics(e) => write!(f, "kinematics: {e}"),
            Self::NotFinite => write!(f, "input is not finite"),
            Self::MassMatrixNotPositiveDefinite => {
                write!(f, "mass matrix M(X) is not positive definite")
            }
        }
    }
}

impl core::error::Error for DynamicsError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            Self::Kinematics(e) => Some(e),
            _ => None,
        }
    }
}

/// Failure of a force distribution.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum DistributionError {
    /// The task force or a bound is NaN or infinite.
    NotFinite,
    /// A limb's bounds are empty (`min > max`).
    EmptyBounds {
        /// Limb number, 1–4.
        limb: usize,
    },
    /// `J_0` is singular, so the task force has no (unique) minimum-norm
    /// distribution.
    Kinematics(KinematicsError),
    /// No internal preload puts every limb inside its bounds. `lower_limb` is
    /// the limb whose bound requires the largest preload λ, `upper_limb` the
    /// one whose bound allows the smallest; they collide (`lower > upper`).
    /// Equal limbs mean that limb alone cannot be satisfied (it does not
    /// take part in the internal preload and its force is out of bounds).
    Infeasible {
        /// Limb (1–4) setting the binding lower limit on λ.
        lower_limb: usize,
        /// Limb (1–4) setting the binding upper limit on λ.
        upper_limb: usize,
        /// Required λ ≥ this (N).
        lambda_min: f64,
        /// Allowed λ ≤ this (N).
        lambda_max: f64,
    },
}

impl From<KinematicsError> for DistributionError {
    fn from(e: KinematicsError) -> Self {
        Self::Kinematics(e)
    }
}

impl fmt::Display for DistributionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NotFinite => write!(f, "task force or bounds not finite"),
            Self::EmptyBounds { limb } => write!(f, "limb {limb} has min > max"),
            Self::Kinematics(e) => write!(f, "kinematics: {e}"),
            Self::Infeasible {
                lower_limb,
                upper_limb,
                lambda_min,
                lambda_max,
            } => {
                if lower_limb == upper_limb {
                    write!(
                        f,
                        "limb {lower_limb}'s force limits cannot be met by any internal preload"
                    )
                } else {
                    write!(
                        f,
                        "limits of limb {lower_limb} (preload >= {lambda_min} N) and limb {upper_limb} (preload <= {lambda_max} N) collide"
                    )
                }
            }
        }
    }
}

impl core::error::Error for DistributionError {}

/// A machine-tool test path (`crate::trajectory`, SPEC §7) the head cannot
/// run as configured.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum TrajectoryError {
    /// A setting is NaN or infinite. `name` is the configuration field.
    NotFinite {
        /// Field name.
        name: &'static str,
    },
    /// A setting is outside the open interval `(min, max)` it must lie in.
    OutOfRange {
        /// Field name.
        name: &'static str,
        /// The rejected value (SI).
        value: f64,
        /// Exclusive lower limit (SI).
        min: f64,
        /// Exclusive upper limit (SI).
        max: f64,
    },
    /// A point of the path is out of the head's reach: the pose putting the
    /// tip there fails inverse kinematics or leaves the stroke.
    Unreachable {
        /// Path parameter φ of the first such point found (rad).
        phi: f64,
        /// Why: the kinematic error of that pose.
        error: KinematicsError,
    },
}

impl fmt::Display for TrajectoryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NotFinite { name } => write!(f, "`{name}` is not finite"),
            Self::OutOfRange {
                name,
                value,
                min,
                max,
            } => write!(f, "`{name}` = {value} is outside ({min}, {max})"),
            Self::Unreachable { phi, error } => {
                write!(f, "the path is out of reach at phi = {phi} rad: {error}")
            }
        }
    }
}

impl core::error::Error for TrajectoryError {
    fn source(&self) -> Option<&(dyn core::error::Error + 'static)> {
        match self {
            Self::Unreachable { error, .. } => Some(error),
            _ => None,
        }
    }
}
