//! Geometry and mass properties of the mechanism (SPEC §2, §5; paper §6,
//! eq 43): the immutable model.
//!
//! [`ParamValues`] is a plain record anyone can fill in; [`Params`] is the
//! validated model built from it by [`Params::new`] and the only type the
//! algorithms accept, so an unvalidated parameter set cannot reach them.
//!
//! ## Decisions where SPEC and the paper are silent
//! * **Stroke.** The paper gives no actuator stroke. The `paper` preset uses
//!   `[0.45, 1.05]` m: it contains every length of the paper trajectory
//!   (eq 44: 0.538–0.946 m) and the SPEC §6 test vectors with at least 0.08 m
//!   of margin.
//! * **Platform centre of mass** is at A, the origin of `A-uvw`.
//! * **Inertia checks.** The platform's inertia must be symmetric positive
//!   definite (otherwise `M` can be singular). The sublimbs' inertias need
//!   only be symmetric positive *semi*definite, so that an idealised limb
//!   with zero axial inertia (used to compare the paper and exact models) is
//!   a valid model. The triangle inequality of principal moments is not
//!   enforced for the same reason.
//! * **Centre-of-mass offsets** `e1` (from `B_i`) and `e2` (from `A_i`) must
//!   lie on the limb at its shortest length: `0 ≤ e ≤ stroke_min`.

use crate::error::ParamsError;
use crate::{Mat3, Real, Vec3};
use nalgebra::Cholesky;

/// Unvalidated parameter record. Field names are the ones errors report.
///
/// Inertias are about each body's centre of mass, in its own body frame
/// (SPEC §4): platform = `A-uvw`; limb: x = the limb's base R axis (RPU) or
/// its platform R axis (SPR), z = the limb direction `s_i`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamValues {
    /// Fixed-platform radius `r_B`, centre B to each base joint (m).
    pub base_radius: Real,
    /// Moving-platform radius `r_A`, centre A to each platform joint (m).
    pub platform_radius: Real,
    /// Moving-platform mass `m_a` (kg).
    pub platform_mass: Real,
    /// Lower-sublimb mass `m_1` (kg), the same for every limb.
    pub lower_mass: Real,
    /// Upper-sublimb mass `m_2` (kg), the same for every limb.
    pub upper_mass: Real,
    /// Distance `e_1` from `B_i` to the lower sublimb's centre of mass (m, eq 10).
    pub lower_com: Real,
    /// Distance `e_2` from `A_i` to the upper sublimb's centre of mass (m, eq 11).
    pub upper_com: Real,
    /// Platform inertia `I_p` about A in `A-uvw` (kg·m²).
    pub platform_inertia: Mat3,
    /// Lower-sublimb inertia `I_1` about its centre of mass, limb frame (kg·m²).
    pub lower_inertia: Mat3,
    /// Upper-sublimb inertia `I_2` about its centre of mass, limb frame (kg·m²).
    pub upper_inertia: Mat3,
    /// Shortest admissible limb length (m).
    pub stroke_min: Real,
    /// Longest admissible limb length (m).
    pub stroke_max: Real,
    /// Gravity in the base frame (m/s²); SPEC §1: `[0, 0, −9.807]`.
    pub gravity: Vec3,
}

impl ParamValues {
    /// The paper's numbers (SPEC §5, eq 43) and the stroke chosen in the
    /// module docs.
    #[must_use]
    pub fn paper() -> Self {
        Self {
            base_radius: 0.2,
            platform_radius: 0.339,
            platform_mass: 12.75,
            lower_mass: 0.95,
            upper_mass: 1.1,
            lower_com: 0.23,
            upper_com: 0.22,
            platform_inertia: Mat3::from_diagonal(&Vec3::new(0.77, 1.07, 1.83)) * 1e-1,
            lower_inertia: Mat3::from_diagonal(&Vec3::new(2.88, 2.89, 0.05)) * 1e-2,
            upper_inertia: Mat3::from_diagonal(&Vec3::new(2.65, 2.67, 0.03)) * 1e-2,
            stroke_min: 0.45,
            stroke_max: 1.05,
            gravity: Vec3::new(0.0, 0.0, -9.807),
        }
    }
}

/// The validated, immutable model. Build it with [`Params::new`] or
/// [`Params::paper`]; read it through [`Params::values`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    values: ParamValues,
    base_points: [Vec3; 4],
    platform_points: [Vec3; 4],
}

fn finite(name: &'static str, v: Real) -> Result<Real, ParamsError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ParamsError::NotFinite { name })
    }
}

fn positive(name: &'static str, v: Real) -> Result<(), ParamsError> {
    if finite(name, v)? > 0.0 {
        Ok(())
    } else {
        Err(ParamsError::NotPositive { name, value: v })
    }
}

fn non_negative(name: &'static str, v: Real) -> Result<(), ParamsError> {
    if finite(name, v)? >= 0.0 {
        Ok(())
    } else {
        Err(ParamsError::Negative { name, value: v })
    }
}

/// Symmetric and positive definite (`strict`) or semidefinite.
fn inertia(name: &'static str, m: &Mat3, strict: bool) -> Result<(), ParamsError> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(ParamsError::NotFinite { name });
    }
    let scale = m.amax().max(Real::MIN_POSITIVE);
    if (m - m.transpose()).amax() > 1e-12 * scale {
        return Err(ParamsError::InertiaNotPositive { name });
    }
    // Semidefinite: every principal minor test is awkward; shift by a tiny
    // multiple of the scale and ask Cholesky (definite) instead.
    let shifted = if strict {
        *m
    } else {
        m + Mat3::identity() * (1e-12 * scale)
    };
    if Cholesky::new(shifted).is_some() {
        Ok(())
    } else {
        Err(ParamsError::InertiaNotPositive { name })
    }
}

impl Params {
    /// Validates `values` and builds the model.
    ///
    /// # Errors
    /// [`ParamsError`] naming the first field that is not finite, not
    /// positive (radii, platform mass, stroke), negative (limb masses,
    /// offsets), an inertia that is not symmetric positive definite
    /// (platform) or semidefinite (sublimbs), an empty stroke, or a
    /// centre-of-mass offset outside `[0, stroke_min]`.
    pub fn new(values: ParamValues) -> Result<Self, ParamsError> {
        let v = &values;
        positive("base_radius", v.base_radius)?;
        positive("platform_radius", v.platform_radius)?;
        positive("platform_mass", v.platform_mass)?;
        non_negative("lower_mass", v.lower_mass)?;
        non_negative("upper_mass", v.upper_mass)?;
        non_negative("lower_com", v.lower_com)?;
        non_negative("upper_com", v.upper_com)?;
        positive("stroke_min", v.stroke_min)?;
        positive("stroke_max", v.stroke_max)?;
        inertia("platform_inertia", &v.platform_inertia, true)?;
        inertia("lower_inertia", &v.lower_inertia, false)?;
        inertia("upper_inertia", &v.upper_inertia, false)?;
        if v.gravity.iter().any(|c| !c.is_finite()) {
            return Err(ParamsError::NotFinite { name: "gravity" });
        }
        if v.stroke_min >= v.stroke_max {
            return Err(ParamsError::EmptyStroke {
                min: v.stroke_min,
                max: v.stroke_max,
            });
        }
        for (name, e) in [("lower_com", v.lower_com), ("upper_com", v.upper_com)] {
            if e > v.stroke_min {
                return Err(ParamsError::ComOutsideLimb {
                    name,
                    value: e,
                    stroke_min: v.stroke_min,
                });
            }
        }
        Ok(Self::assemble(values))
    }

    /// The paper's machine (SPEC §5). Infallible: the preset is valid (a
    /// unit test builds it through [`Params::new`]).
    #[must_use]
    pub fn paper() -> Self {
        Self::assemble(ParamValues::paper())
    }

    /// Joint centres from the radii (SPEC §2 table); `values` already valid.
    fn assemble(values: ParamValues) -> Self {
        let square = |r: Real| {
            [
                Vec3::new(0.0, r, 0.0),
                Vec3::new(r, 0.0, 0.0),
                Vec3::new(0.0, -r, 0.0),
                Vec3::new(-r, 0.0, 0.0),
            ]
        };
        Self {
            base_points: square(values.base_radius),
            platform_points: square(values.platform_radius),
            values,
        }
    }

    /// The validated values.
    #[must_use]
    pub fn values(&self) -> &ParamValues {
        &self.values
    }

    /// Base joint centres `b_i` in `B-xyz`, limbs 1–4 (SPEC §2 table).
    #[must_use]
    pub fn base_points(&self) -> &[Vec3; 4] {
        &self.base_points
    }

    /// Platform joint centres `ᴬa_i` in `A-uvw`, limbs 1–4 (SPEC §2 table).
    #[must_use]
    pub fn platform_points(&self) -> &[Vec3; 4] {
        &self.platform_points
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_preset_passes_validation_and_equals_constructor() {
        assert_eq!(Params::new(ParamValues::paper()), Ok(Params::paper()));
    }

    #[test]
    fn each_kind_of_bad_value_is_rejected_by_name() {
        let bad = |f: fn(&mut ParamValues)| {
            let mut v = ParamValues::paper();
            f(&mut v);
            Params::new(v).unwrap_err()
        };
        assert_eq!(
            bad(|v| v.base_radius = 0.0),
            ParamsError::NotPositive {
                name: "base_radius",
                value: 0.0
            }
        );
        assert_eq!(
            bad(|v| v.platform_radius = Real::NAN),
            ParamsError::NotFinite {
                name: "platform_radius"
            }
        );
        assert_eq!(
            bad(|v| v.lower_mass = -1.0),
            ParamsError::Negative {
                name: "lower_mass",
                value: -1.0
            }
        );
        assert_eq!(
            bad(|v| v.platform_inertia[(2, 2)] = -0.1),
            ParamsError::InertiaNotPositive {
                name: "platform_inertia"
            }
        );
        assert_eq!(
            bad(|v| v.upper_inertia[(0, 1)] = 0.01),
            ParamsError::InertiaNotPositive {
                name: "upper_inertia"
            }
        );
        assert_eq!(
            bad(|v| v.stroke_max = 0.4),
            ParamsError::EmptyStroke {
                min: 0.45,
                max: 0.4
            }
        );
        assert_eq!(
            bad(|v| v.upper_com = 0.5),
            ParamsError::ComOutsideLimb {
                name: "upper_com",
                value: 0.5,
                stroke_min: 0.45
            }
        );
        assert_eq!(
            bad(|v| v.gravity.z = Real::INFINITY),
            ParamsError::NotFinite { name: "gravity" }
        );
    }

    #[test]
    fn semidefinite_limb_inertia_is_accepted_but_not_for_the_platform() {
        let mut v = ParamValues::paper();
        v.lower_inertia[(2, 2)] = 0.0;
        v.upper_inertia[(2, 2)] = 0.0;
        assert!(Params::new(v).is_ok());
        v.platform_inertia[(2, 2)] = 0.0;
        assert_eq!(
            Params::new(v),
            Err(ParamsError::InertiaNotPositive {
                name: "platform_inertia"
            })
        );
    }
}
