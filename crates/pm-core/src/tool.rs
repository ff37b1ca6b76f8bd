//! The tool on the platform and its tip (SPEC §7).
//!
//! The spindle axis is the platform's w axis, so the tool axis in the base
//! frame is `R e_z` (the third column of `R`, eq 1) and the tool tip, a tool
//! length `L` out along it, is `t = p + L R e_z` (B frame, pointing away
//! from the base). At home, `X = [0.7, 0, 0]`, the tip of the default
//! 0.2 m tool is at `[0, 0, 0.9]`.
//!
//! The machine-tool figures of merit compare an actual pose with a desired
//! one at the tip: the tip error `|t(X) − t(X_d)|` (m) and the tool-axis
//! error, the angle between `R e_z` and `R_d e_z` (rad), computed as
//! `atan2(|a × b|, a · b)`, which stays accurate for the microradian angles
//! a controller leaves (an `acos` of the dot product loses half the digits
//! there).
//!
//! ```
//! use pm_core::TaskVector;
//! use pm_core::pose::pose;
//! use pm_core::tool::{Tool, tool_tip};
//! let tip = tool_tip(&Tool::default(), &pose(&TaskVector::new(0.7, 0.0, 0.0))?);
//! assert!((tip - pm_core::Vec3::new(0.0, 0.0, 0.9)).amax() < 1e-15);
//! # Ok::<(), pm_core::KinematicsError>(())
//! ```

use crate::error::{KinematicsError, ParamsError};
use crate::pose::{Pose, pose};
use crate::{Real, TaskVector, Vec3};

/// The SPEC's tool length `L` (m, SPEC §7).
pub const DEFAULT_TOOL_LENGTH: Real = 0.20;

/// The tool: its length from the platform centre A along the platform's w
/// axis to the tip (SPEC §7). Only [`Tool::new`] and [`Tool::default`]
/// make one, so the length is always finite and positive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tool {
    length: Real,
}

impl Tool {
    /// A tool `length` m long.
    ///
    /// # Errors
    /// [`ParamsError::NotFinite`] or [`ParamsError::NotPositive`], named
    /// `tool_length`.
    pub fn new(length: Real) -> Result<Self, ParamsError> {
        let name = "tool_length";
        if !length.is_finite() {
            return Err(ParamsError::NotFinite { name });
        }
        if length <= 0.0 {
            return Err(ParamsError::NotPositive {
                name,
                value: length,
            });
        }
        Ok(Self { length })
    }

    /// The tool length `L` (m).
    #[must_use]
    pub const fn length(&self) -> Real {
        self.length
    }
}

impl Default for Tool {
    /// The SPEC's tool, [`DEFAULT_TOOL_LENGTH`] long.
    fn default() -> Self {
        Self {
            length: DEFAULT_TOOL_LENGTH,
        }
    }
}

/// The tool axis `R e_z` of `pose` (unit vector, B frame, SPEC §7): the
/// platform's w axis, the third column of `R` (eq 1).
#[must_use]
pub fn tool_axis(pose: &Pose) -> Vec3 {
    pose.rotation.column(2).into_owned()
}

/// The tool tip `t = p + L R e_z` of `pose` (B frame, m, SPEC §7).
#[must_use]
pub fn tool_tip(tool: &Tool, pose: &Pose) -> Vec3 {
    pose.position + tool_axis(pose) * tool.length
}

/// The angle between two directions `a` and `b` (rad, in `[0, π]`):
/// `atan2(|a × b|, a · b)`, accurate for small and large angles alike.
/// Neither needs to be a unit vector; the angle to a zero vector is 0.
#[must_use]
pub fn angle_between(a: &Vec3, b: &Vec3) -> Real {
    libm::atan2(a.cross(b).norm(), a.dot(b))
}

/// The tool at an actual and a desired pose (SPEC §7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolTracking {
    /// Actual tip `t(X)` (B frame, m).
    pub tip: Vec3,
    /// Desired tip `t(X_d)` (B frame, m).
    pub tip_desired: Vec3,
    /// Tip error `|t(X) − t(X_d)|` (m).
    pub tip_error: Real,
    /// Tool-axis error: the angle between `R e_z` and `R_d e_z` (rad).
    pub axis_error: Real,
}

/// The tool of `tool` at the actual task coordinates `x` against the
/// desired `x_d` (SPEC §7): both tips, the tip error and the tool-axis
/// error.
///
/// # Errors
/// Those of [`pose`] for either pose (a non-finite coordinate, a tilt at
/// the representation limit).
pub fn tool_tracking(
    tool: &Tool,
    x: &TaskVector,
    x_d: &TaskVector,
) -> Result<ToolTracking, KinematicsError> {
    let (actual, desired) = (pose(x)?, pose(x_d)?);
    let (tip, tip_desired) = (tool_tip(tool, &actual), tool_tip(tool, &desired));
    Ok(ToolTracking {
        tip,
        tip_desired,
        tip_error: (tip - tip_desired).norm(),
        axis_error: angle_between(&tool_axis(&actual), &tool_axis(&desired)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tool_length_is_validated() {
        assert_eq!(Tool::new(0.15).map(|t| t.length()), Ok(0.15));
        assert_eq!(Tool::default().length(), DEFAULT_TOOL_LENGTH);
        assert_eq!(
            Tool::new(0.0),
            Err(ParamsError::NotPositive {
                name: "tool_length",
                value: 0.0
            })
        );
        assert_eq!(
            Tool::new(Real::NAN),
            Err(ParamsError::NotFinite {
                name: "tool_length"
            })
        );
    }

    #[test]
    fn the_angle_is_accurate_where_acos_is_not() {
        let a = Vec3::new(0.0, 0.0, 1.0);
        for angle in [1e-9, 1e-6, 0.3, 3.1] {
            let b = Vec3::new(libm::sin(angle), 0.0, libm::cos(angle)) * 2.5;
            let got = angle_between(&a, &b);
            assert!(
                (got - angle).abs() <= 1e-15 * angle.max(1.0),
                "{angle}: {got}"
            );
        }
        assert_eq!(angle_between(&a, &Vec3::zeros()), 0.0);
    }
}
