//! The params file: one TOML schema for a machine's model, written by
//! `pm-sim identify` and read by `pm-sim paper --params` (the controller's
//! model) and the daemon's `params = "file.toml"`.
//!
//! ```toml
//! [geometry]
//! base_radius = 0.2          # r_B (m)
//! platform_radius = 0.339    # r_A (m)
//! stroke_min = 0.45          # m
//! stroke_max = 1.05          # m
//! gravity = [0.0, 0.0, -9.807]
//!
//! [platform]                 # centre of mass at A; inertia about A in A-uvw
//! mass = 12.75
//! inertia = [[0.077, 0.0, 0.0], [0.0, 0.107, 0.0], [0.0, 0.0, 0.183]]
//!
//! [lower]                    # each limb's lower sublimb (eq 10): com = e_1
//! mass = 0.95
//! com = 0.23
//! inertia = [[0.0288, 0.0, 0.0], [0.0, 0.0289, 0.0], [0.0, 0.0, 0.0005]]
//!
//! [upper]                    # upper sublimb (eq 11): com = e_2
//! mass = 1.1
//! com = 0.22
//! inertia = [[0.0265, 0.0, 0.0], [0.0, 0.0267, 0.0], [0.0, 0.0, 0.0003]]
//!
//! [[friction]]               # optional: four entries, limbs 1–4 (limb 1 shown)
//! viscous = 40.0             # N·s/m
//! coulomb = 15.0             # N
//! offset = 2.0               # N
//! ```
//!
//! An optional `[identification]` table records where the values came from
//! (rank, condition number, each base parameter with its σ); readers ignore
//! it. Unknown keys are errors that name the key.
//!
//! An optional `[calibration]` table, written by `pm-sim calibrate`, holds
//! the calibrated per-joint geometry (`crate::calibration`): one
//! `[[calibration.parameter]]` entry per geometric parameter, in
//! `geometric_names()` order (`b1.x` … `o4`), with its nominal value, the
//! estimate, σ (absent for an unidentifiable one) and whether the data
//! could identify it, plus the fit's figures. [`ParamsFile::geometry`]
//! returns that geometry (the nominal one of `[geometry]` without the
//! table); the controllers and the daemon use `[geometry]` (their `Params`
//! has one radius per joint square).

use crate::calibration::{self, Calibration, GEOMETRIC, geometric_names};
use crate::identification::{Identification, LimbFrictions};
use pm_core::friction::LimbFriction;
use pm_core::{LIMBS, Mat3, ParamValues, Params, Real, Vec3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Why a params file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ParamsFileError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The TOML is malformed or has a wrong or unknown key (named).
    #[error("{path}: {message}")]
    Toml {
        /// The file.
        path: String,
        /// The parser's message, naming the key.
        message: String,
    },
    /// The values are not a valid model (the field is named).
    #[error("{path}: {source}")]
    Model {
        /// The file.
        path: String,
        /// The validation error.
        source: pm_core::ParamsError,
    },
    /// The `[calibration]` table is not the 28 parameters in order, or a
    /// value is not finite.
    #[error("{path}: [calibration]: {message}")]
    Calibration {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// `friction` must have exactly four entries.
    #[error("{path}: `friction` has {count} entries, not 4")]
    FrictionCount {
        /// The file.
        path: String,
        /// Entries found.
        count: usize,
    },
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Geometry {
    base_radius: Real,
    platform_radius: Real,
    stroke_min: Real,
    stroke_max: Real,
    gravity: [Real; 3],
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Platform {
    mass: Real,
    inertia: [[Real; 3]; 3],
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Sublimb {
    mass: Real,
    com: Real,
    inertia: [[Real; 3]; 3],
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Friction {
    viscous: Real,
    coulomb: Real,
    offset: Real,
}

/// One identified base parameter, as recorded in the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseRecord {
    /// The combination of original parameters.
    pub name: String,
    /// The estimate.
    pub value: Real,
    /// Its standard deviation.
    pub std_dev: Real,
}

/// Where an identified file's values came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// Numerical rank of the structured regressor.
    pub rank: usize,
    /// Condition number of the scaled, weighted base regressor.
    pub condition: Real,
    /// Motion samples used.
    pub samples: usize,
    /// Residual RMS per task coordinate.
    pub residual_rms: [Real; 3],
    /// The base parameters.
    pub base: Vec<BaseRecord>,
}

/// One calibrated geometric parameter, as recorded in the file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterRecord {
    /// Its name (`b1.x`, `a3.z`, `o2`, …).
    pub name: String,
    /// The nominal value (m).
    pub nominal: Real,
    /// The estimate (m; the nominal value if not identifiable).
    pub value: Real,
    /// Its standard deviation (m); absent if not identifiable.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std_dev: Option<Real>,
    /// Whether the data identified it.
    pub identifiable: bool,
}

/// The calibrated geometry and where it came from (`[calibration]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationRecord {
    /// Where the measurements came from (file name or `simulated …`).
    pub source: String,
    /// Measurements used.
    pub measurements: usize,
    /// Rank of the identification Jacobian.
    pub rank: usize,
    /// `χ²/dof` of the weighted fit.
    pub chi2_dof: Real,
    /// RMS length residual before and after (m).
    pub residual_rms: [Real; 2],
    /// The parameters, in `geometric_names()` order.
    pub parameter: Vec<ParameterRecord>,
}

impl CalibrationRecord {
    /// The record of a calibration from `nominal` on `source`'s data.
    #[must_use]
    pub fn new(cal: &Calibration, nominal: &calibration::Geometry, source: &str) -> Self {
        let value = cal.geometry.to_array();
        let parameter = geometric_names()
            .into_iter()
            .zip(nominal.to_array())
            .enumerate()
            .map(|(j, (name, nominal))| ParameterRecord {
                name,
                nominal,
                value: value[j],
                std_dev: cal.std_dev[j],
                identifiable: cal.std_dev[j].is_some(),
            })
            .collect();
        Self {
            source: source.into(),
            measurements: cal.measurements,
            rank: cal.rank,
            chi2_dof: cal.chi2_dof,
            residual_rms: [cal.residual_rms.0, cal.residual_rms.1],
            parameter,
        }
    }

    /// The calibrated geometry; `None` unless the parameters are the 28 of
    /// `geometric_names()` in order with finite values.
    #[must_use]
    pub fn geometry(&self) -> Option<calibration::Geometry> {
        let names = geometric_names();
        let ok = self.parameter.len() == GEOMETRIC
            && self
                .parameter
                .iter()
                .zip(&names)
                .all(|(p, n)| p.name == *n && p.value.is_finite());
        let values: Vec<Real> = self.parameter.iter().map(|p| p.value).collect();
        ok.then(|| calibration::Geometry::from_slice(&values))
            .flatten()
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRepr {
    geometry: Geometry,
    platform: Platform,
    lower: Sublimb,
    upper: Sublimb,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    friction: Vec<Friction>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    identification: Option<Provenance>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    calibration: Option<CalibrationRecord>,
}

/// A validated params file.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamsFile {
    /// The model.
    pub params: Params,
    /// Limb friction and offsets (zero if the file has none).
    pub friction: LimbFrictions,
    /// Provenance of identified values.
    pub identification: Option<Provenance>,
    /// The calibrated geometry, if calibrated.
    pub calibration: Option<CalibrationRecord>,
}

fn rows(m: &Mat3) -> [[Real; 3]; 3] {
    core::array::from_fn(|i| core::array::from_fn(|j| m[(i, j)]))
}

fn matrix(r: &[[Real; 3]; 3]) -> Mat3 {
    Mat3::from_fn(|i, j| r[i][j])
}

impl ParamsFile {
    /// The friction table for a controller's friction feed-forward, `None`
    /// if the file has none (every value zero).
    #[must_use]
    pub fn known_friction(&self) -> Option<&LimbFrictions> {
        (self.friction != LimbFrictions::default()).then_some(&self.friction)
    }

    /// A file of `params` with no friction.
    #[must_use]
    pub fn of(params: Params) -> Self {
        Self {
            params,
            friction: LimbFrictions::default(),
            identification: None,
            calibration: None,
        }
    }

    /// A file of an identification's model, friction and provenance.
    ///
    /// # Errors
    /// [`crate::identification::IdentificationError::Model`] if the estimate
    /// is not a valid model.
    pub fn identified(
        id: &Identification,
        nominal: &Params,
    ) -> Result<Self, crate::identification::IdentificationError> {
        let (params, friction) = id.model(nominal)?;
        Ok(Self {
            params,
            friction,
            calibration: None,
            identification: Some(Provenance {
                rank: id.base.rank,
                condition: id.estimate.condition,
                samples: id.samples,
                residual_rms: id.estimate.residual_rms,
                base: (0..id.base.rank)
                    .map(|j| BaseRecord {
                        name: id.base.describe(j),
                        value: id.estimate.values[j],
                        std_dev: id.estimate.std_dev[j],
                    })
                    .collect(),
            }),
        })
    }

    /// Parses and validates TOML text; `path` only labels errors.
    ///
    /// # Errors
    /// [`ParamsFileError`] naming the key or field at fault.
    pub fn from_toml(text: &str, path: &str) -> Result<Self, ParamsFileError> {
        let repr: FileRepr = toml::from_str(text).map_err(|e| ParamsFileError::Toml {
            path: path.into(),
            message: e.to_string(),
        })?;
        let values = ParamValues {
            base_radius: repr.geometry.base_radius,
            platform_radius: repr.geometry.platform_radius,
            platform_mass: repr.platform.mass,
            lower_mass: repr.lower.mass,
            upper_mass: repr.upper.mass,
            lower_com: repr.lower.com,
            upper_com: repr.upper.com,
            platform_inertia: matrix(&repr.platform.inertia),
            lower_inertia: matrix(&repr.lower.inertia),
            upper_inertia: matrix(&repr.upper.inertia),
            stroke_min: repr.geometry.stroke_min,
            stroke_max: repr.geometry.stroke_max,
            gravity: Vec3::from(repr.geometry.gravity),
        };
        let params = Params::new(values).map_err(|source| ParamsFileError::Model {
            path: path.into(),
            source,
        })?;
        let mut friction = LimbFrictions::default();
        match repr.friction.len() {
            0 => {}
            LIMBS => {
                for (f, r) in friction.iter_mut().zip(&repr.friction) {
                    *f = LimbFriction {
                        viscous: r.viscous,
                        coulomb: r.coulomb,
                        offset: r.offset,
                    };
                }
            }
            count => {
                return Err(ParamsFileError::FrictionCount {
                    path: path.into(),
                    count,
                });
            }
        }
        if let Some(c) = &repr.calibration
            && c.geometry().is_none()
        {
            return Err(ParamsFileError::Calibration {
                path: path.into(),
                message: format!(
                    "needs the {GEOMETRIC} parameters {} … o4 in order, with finite values",
                    geometric_names()[0]
                ),
            });
        }
        Ok(Self {
            params,
            friction,
            identification: repr.identification,
            calibration: repr.calibration,
        })
    }

    /// The TOML text of the file.
    #[must_use]
    pub fn to_toml(&self) -> String {
        let v = self.params.values();
        let repr = FileRepr {
            geometry: Geometry {
                base_radius: v.base_radius,
                platform_radius: v.platform_radius,
                stroke_min: v.stroke_min,
                stroke_max: v.stroke_max,
                gravity: [v.gravity.x, v.gravity.y, v.gravity.z],
            },
            platform: Platform {
                mass: v.platform_mass,
                inertia: rows(&v.platform_inertia),
            },
            lower: Sublimb {
                mass: v.lower_mass,
                com: v.lower_com,
                inertia: rows(&v.lower_inertia),
            },
            upper: Sublimb {
                mass: v.upper_mass,
                com: v.upper_com,
                inertia: rows(&v.upper_inertia),
            },
            friction: self
                .friction
                .iter()
                .map(|f| Friction {
                    viscous: f.viscous,
                    coulomb: f.coulomb,
                    offset: f.offset,
                })
                .collect(),
            identification: self.identification.clone(),
            calibration: self.calibration.clone(),
        };
        // Serialising plain numbers, strings and arrays cannot fail.
        toml::to_string(&repr).unwrap_or_default()
    }

    /// The machine's per-joint geometry: the `[calibration]` table's, or
    /// the nominal one of the model's radii without it.
    #[must_use]
    pub fn geometry(&self) -> calibration::Geometry {
        self.calibration
            .as_ref()
            .and_then(CalibrationRecord::geometry)
            .unwrap_or_else(|| calibration::Geometry::nominal(&self.params))
    }

    /// Reads and validates a file.
    ///
    /// # Errors
    /// As [`Self::from_toml`], or [`ParamsFileError::Io`].
    pub fn read(path: impl AsRef<Path>) -> Result<Self, ParamsFileError> {
        let p = path.as_ref();
        let text = std::fs::read_to_string(p).map_err(|source| ParamsFileError::Io {
            path: p.display().to_string(),
            source,
        })?;
        Self::from_toml(&text, &p.display().to_string())
    }

    /// Writes the file.
    ///
    /// # Errors
    /// [`ParamsFileError::Io`].
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), ParamsFileError> {
        let p = path.as_ref();
        std::fs::write(p, self.to_toml()).map_err(|source| ParamsFileError::Io {
            path: p.display().to_string(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_exact_and_the_doc_example_is_the_paper_model() {
        let mut file = ParamsFile::of(Params::paper());
        file.friction[2].viscous = 41.5;
        let back = ParamsFile::from_toml(&file.to_toml(), "x").expect("parse");
        assert_eq!(back, file);
        let doc = include_str!("params_file.rs");
        let example: String = doc
            .lines()
            .skip_while(|l| !l.starts_with("//! ```toml"))
            .skip(1)
            .take_while(|l| !l.starts_with("//! ```"))
            .map(|l| l.trim_start_matches("//!").trim_start().to_owned() + "\n")
            .collect();
        // The example shows limb 1's friction; limbs 2–4 follow the same way.
        let example =
            example + &"[[friction]]\nviscous = 40.0\ncoulomb = 15.0\noffset = 2.0\n".repeat(3);
        let parsed = ParamsFile::from_toml(&example, "doc").expect("doc example parses");
        let paper = Params::paper();
        let (a, b) = (parsed.params.values(), paper.values());
        assert!((a.platform_inertia - b.platform_inertia).amax() < 1e-15);
        assert_eq!(a.platform_mass, b.platform_mass);
        assert_eq!(parsed.friction[0].coulomb, 15.0);
    }

    #[test]
    fn a_calibrated_file_round_trips_and_a_bad_table_is_named() {
        use crate::calibration::{Noise, calibrate, calibration_poses, perturbed, simulate};
        use crate::scenario::Preset;
        let params = Params::paper();
        let nominal = calibration::Geometry::nominal(&params);
        let truth = perturbed(&nominal, 1e-3, 3, &["b1.x", "b3.x", "a2.y", "a4.y"]);
        let data = simulate(&truth, &calibration_poses(40, 4), Preset::Ideal, 0).expect("set");
        let cal =
            calibrate(&params, &nominal, &data, &Noise::of_preset(Preset::Ideal)).expect("cal");
        let mut file = ParamsFile::of(params);
        assert_eq!(file.geometry(), nominal);
        file.calibration = Some(CalibrationRecord::new(&cal, &nominal, "set.csv"));
        let text = file.to_toml();
        let back = ParamsFile::from_toml(&text, "x").expect("parse");
        assert_eq!(back, file);
        assert_eq!(back.geometry(), cal.geometry);
        let renamed = text.replacen("name = \"b2.y\"", "name = \"b2.w\"", 1);
        let e = ParamsFile::from_toml(&renamed, "f.toml").unwrap_err();
        assert!(matches!(e, ParamsFileError::Calibration { .. }), "{e}");
        assert!(e.to_string().contains("[calibration]"), "{e}");
    }

    #[test]
    fn bad_files_name_the_problem() {
        let good = ParamsFile::of(Params::paper()).to_toml();
        let unknown = good.replace("mass = 12.75", "mass = 12.75\ncolour = 1");
        let e = ParamsFile::from_toml(&unknown, "f.toml").unwrap_err();
        assert!(e.to_string().contains("colour"), "{e}");
        let negative = good.replace("mass = 12.75", "mass = -1.0");
        let e = ParamsFile::from_toml(&negative, "f.toml").unwrap_err();
        assert!(e.to_string().contains("platform_mass"), "{e}");
        let missing = good.replace("stroke_min = 0.45\n", "");
        let e = ParamsFile::from_toml(&missing, "f.toml").unwrap_err();
        assert!(e.to_string().contains("stroke_min"), "{e}");
        // The written file has four entries; three more make seven.
        let seven = format!(
            "{good}{}",
            "[[friction]]\nviscous = 1.0\ncoulomb = 1.0\noffset = 0.0\n".repeat(3)
        );
        assert!(matches!(
            ParamsFile::from_toml(&seven, "f.toml"),
            Err(ParamsFileError::FrictionCount { count: 7, .. })
        ));
    }
}
