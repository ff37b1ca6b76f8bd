//! # pm-core: the 2RPU-2SPR tilting head, without an allocator
//!
//! Kinematics (and, in later modules, dynamics, force distribution and
//! control) of the redundantly actuated 2RPU-2SPR parallel mechanism of the
//! paper *Trajectory Tracking Control Study of a New Parallel Mechanism with
//! Redundant Actuation*. The project's `SPEC.md` fixes frames, limb numbering
//! and the places where the paper is wrong; equation numbers `(eq N)` refer to
//! the paper.
//!
//! ## Shape of the API
//! * [`Params`] is the immutable model: built and validated once
//!   ([`Params::new`], [`Params::paper`]), never changed in a loop.
//! * Algorithms are free functions taking the model by `&`, then the inputs,
//!   and returning small fixed-size result structs by value (the caller owns
//!   them; nothing is allocated, nothing is global). A step that needs an
//!   earlier step's output takes that output's type as its argument
//!   (e.g. [`jacobian::inverse_jacobian`] takes an
//!   [`inverse_kinematics::LimbGeometry`]), so there are no hidden "call A
//!   before B" rules.
//! * Every fallible call returns a typed, `#[non_exhaustive]` error; no
//!   function panics on bad input.
//!
//! ## Units and frames
//! SI units throughout (m, rad, kg, N, s). Vectors are expressed in the fixed
//! base frame `B-xyz` (z up) unless a name says otherwise. Task coordinates
//! are `X = [z, α, β]` ([`TaskVector`]), joint coordinates the four limb
//! lengths `q = [d_1, d_2, d_3, d_4]` ([`JointVector`]).
//!
//! ```
//! use pm_core::{Params, TaskVector, inverse_kinematics::inverse_kinematics};
//! let params = Params::paper();
//! let limbs = inverse_kinematics(&params, &TaskVector::new(0.7, 0.0, 0.0))?;
//! assert!((limbs.lengths[0] - 0.713667289428).abs() < 1e-12);
//! # Ok::<(), pm_core::KinematicsError>(())
//! ```
//!
//! ## Targets
//! `#![no_std]` without `alloc` (`scripts/check-no-std.sh` checks the
//! dependency graph and the source) and cross-built for
//! `thumbv7em-none-eabihf` (Cortex-M4F/M7) and `thumbv8m.main-none-eabihf`
//! (Cortex-M33). The firmware in `embedded/` runs both controllers under
//! QEMU on a Cortex-M4F (`f64` in software) and a Cortex-M7 (`f64` in its
//! FPU); their commands equal the host's bit for bit, and a step costs
//! what the repository's `docs/embedded.md` reports.
#![no_std]
#![deny(missing_docs)]

pub mod control;
pub mod distribution;
pub mod dynamics;
pub mod error;
pub mod forward_kinematics;
pub mod friction;
pub mod inverse_kinematics;
pub mod jacobian;
pub mod math;
pub mod params;
pub mod pose;
pub mod regressor;
pub mod tool;
pub mod trajectory;

pub use error::{DistributionError, DynamicsError, KinematicsError, ParamsError, TrajectoryError};
pub use params::{ParamValues, Params};

/// The one floating-point type of the crate.
pub type Real = f64;
/// Task coordinates `X = [z, α, β]` (m, rad, rad), SPEC §1.
pub type TaskVector = nalgebra::Vector3<Real>;
/// One value per limb, in limb order 1–4 (lengths in m, forces in N, …).
pub type JointVector = nalgebra::Vector4<Real>;
/// A 3-vector in the base frame.
pub type Vec3 = nalgebra::Vector3<Real>;
/// A 3×3 matrix.
pub type Mat3 = nalgebra::Matrix3<Real>;
/// Number of limbs (actuators).
pub const LIMBS: usize = 4;
