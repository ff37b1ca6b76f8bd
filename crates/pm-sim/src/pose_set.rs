//! Measurement sets for kinematic calibration ([`crate::calibration`]):
//! pairs of an external pose measurement and the four limb lengths, read
//! from a CSV file or a recording, written as CSV.
//!
//! ## CSV
//! A header `z,alpha,beta,d1,d2,d3,d4`, then one measurement per row: the
//! measured task coordinates `X = [z, α, β]` (m, rad; SPEC §1) and the
//! measured lengths of limbs 1–4 (m; SPEC §2 numbering).
//!
//! ## Recording
//! A pm-sim or pm-daemon MCAP: the pose of `/task` (`z`, `alpha`, `beta`)
//! and the lengths of `/joints` (`d1` … `d4`) at the same time stamp, every
//! `every`-th pair kept (a 1 kHz run has thousands of nearly equal
//! neighbours). In a pm-sim recording `/task` is the plant's true pose; in a
//! pm-daemon recording it is the controller's pose estimate, which is an
//! external measurement only with the vision pose source (from forward
//! kinematics it would be computed from the same lengths).

use crate::calibration::PoseMeasurement;
use crate::recording::{Recording, RecordingError};
use pm_core::{JointVector, Real, TaskVector};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Why a measurement set could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum PoseSetError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A CSV row is malformed (the parser's message names line and field).
    #[error("{path}: {message}")]
    Csv {
        /// The file.
        path: String,
        /// What is wrong, with its line.
        message: String,
    },
    /// The recording could not be read.
    #[error("{path}: {source}")]
    Recording {
        /// The file.
        path: String,
        /// The cause.
        source: Box<RecordingError>,
    },
    /// A value is not finite (1-based measurement number).
    #[error("{path}: measurement {row}: {field} is not finite")]
    NotFinite {
        /// The file.
        path: String,
        /// The measurement (1-based, in file order).
        row: usize,
        /// The column.
        field: &'static str,
    },
    /// No measurement at all (for a recording: no `/task` and `/joints`
    /// samples at the same time).
    #[error("{path}: no measurements ({detail})")]
    Empty {
        /// The file.
        path: String,
        /// Why.
        detail: String,
    },
    /// Neither `.csv` nor `.mcap`.
    #[error("{path}: unknown kind of file (expected .csv or .mcap)")]
    Kind {
        /// The file.
        path: String,
    },
}

/// The CSV row (module docs).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Row {
    z: Real,
    alpha: Real,
    beta: Real,
    d1: Real,
    d2: Real,
    d3: Real,
    d4: Real,
}

const FIELDS: [&str; 7] = ["z", "alpha", "beta", "d1", "d2", "d3", "d4"];

fn measurement(r: &Row) -> PoseMeasurement {
    PoseMeasurement {
        task: TaskVector::new(r.z, r.alpha, r.beta),
        lengths: JointVector::new(r.d1, r.d2, r.d3, r.d4),
    }
}

fn checked(path: &str, data: Vec<PoseMeasurement>) -> Result<Vec<PoseMeasurement>, PoseSetError> {
    for (k, m) in data.iter().enumerate() {
        let values = m.task.iter().chain(m.lengths.iter());
        if let Some(f) = values.zip(FIELDS).find(|(v, _)| !v.is_finite()) {
            return Err(PoseSetError::NotFinite {
                path: path.into(),
                row: k + 1,
                field: f.1,
            });
        }
    }
    Ok(data)
}

/// Parses CSV text (module docs); `path` only labels errors.
///
/// # Errors
/// [`PoseSetError::Csv`] for a wrong header or row, naming its line;
/// [`PoseSetError::NotFinite`]; [`PoseSetError::Empty`] for no rows.
pub fn from_csv(text: &str, path: &str) -> Result<Vec<PoseMeasurement>, PoseSetError> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let csv_err = |e: csv::Error| PoseSetError::Csv {
        path: path.into(),
        message: e.to_string(),
    };
    let header = reader.headers().map_err(csv_err)?.clone();
    if header.iter().ne(FIELDS) {
        return Err(PoseSetError::Csv {
            path: path.into(),
            message: format!(
                "line 1: header must be `{}`, got `{}`",
                FIELDS.join(","),
                header.iter().collect::<Vec<_>>().join(",")
            ),
        });
    }
    let rows = reader
        .deserialize::<Row>()
        .map(|r| r.map(|r| measurement(&r)).map_err(csv_err))
        .collect::<Result<Vec<_>, _>>()?;
    if rows.is_empty() {
        return Err(PoseSetError::Empty {
            path: path.into(),
            detail: "a header but no rows".into(),
        });
    }
    checked(path, rows)
}

/// The measurements of a recording (module docs), every `every`-th
/// (`every ≥ 1`); `path` only labels errors.
///
/// # Errors
/// [`PoseSetError::Empty`] if no `/task` and `/joints` samples share a time
/// stamp; [`PoseSetError::NotFinite`].
pub fn from_recording(
    recording: &Recording,
    every: usize,
    path: &str,
) -> Result<Vec<PoseMeasurement>, PoseSetError> {
    let mut joints = recording.joints.iter().peekable();
    let mut pairs = Vec::new();
    for t in &recording.task {
        while joints.next_if(|j| j.t < t.t).is_some() {}
        if let Some(j) = joints.next_if(|j| j.t == t.t) {
            pairs.push(PoseMeasurement {
                task: TaskVector::new(t.z, t.alpha, t.beta),
                lengths: JointVector::new(j.d1, j.d2, j.d3, j.d4),
            });
        }
    }
    if pairs.is_empty() {
        return Err(PoseSetError::Empty {
            path: path.into(),
            detail: format!(
                "{} /task and {} /joints samples, none at the same time",
                recording.task.len(),
                recording.joints.len()
            ),
        });
    }
    let kept = pairs.into_iter().step_by(every.max(1)).collect();
    checked(path, kept)
}

/// Reads a `.csv` set or the measurements of a `.mcap` recording (every
/// `every`-th pair).
///
/// # Errors
/// As [`from_csv`] and [`from_recording`], [`PoseSetError::Io`],
/// [`PoseSetError::Recording`], or [`PoseSetError::Kind`] for another
/// extension.
pub fn read(path: impl AsRef<Path>, every: usize) -> Result<Vec<PoseMeasurement>, PoseSetError> {
    let p = path.as_ref();
    let label = p.display().to_string();
    match p.extension().and_then(|e| e.to_str()) {
        Some("csv") => {
            let text = std::fs::read_to_string(p).map_err(|source| PoseSetError::Io {
                path: label.clone(),
                source,
            })?;
            from_csv(&text, &label)
        }
        Some("mcap") => {
            let recording = Recording::read(p).map_err(|e| PoseSetError::Recording {
                path: label.clone(),
                source: Box::new(e),
            })?;
            from_recording(&recording, every, &label)
        }
        _ => Err(PoseSetError::Kind { path: label }),
    }
}

/// The CSV text of a set (module docs), full precision.
#[must_use]
pub fn to_csv(data: &[PoseMeasurement]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    for m in data {
        let row = Row {
            z: m.task[0],
            alpha: m.task[1],
            beta: m.task[2],
            d1: m.lengths[0],
            d2: m.lengths[1],
            d3: m.lengths[2],
            d4: m.lengths[3],
        };
        // Serialising plain numbers into memory cannot fail.
        w.serialize(row).unwrap_or_default();
    }
    String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
}

/// Writes a set as CSV.
///
/// # Errors
/// [`PoseSetError::Io`].
pub fn write(path: impl AsRef<Path>, data: &[PoseMeasurement]) -> Result<(), PoseSetError> {
    let p = path.as_ref();
    std::fs::write(p, to_csv(data)).map_err(|source| PoseSetError::Io {
        path: p.display().to_string(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::{Geometry, calibration_poses, simulate};
    use crate::scenario::Preset;
    use pm_core::Params;

    #[test]
    fn csv_round_trip_is_exact_and_bad_rows_name_their_line() {
        let g = Geometry::nominal(&Params::paper());
        let data = simulate(&g, &calibration_poses(5, 1), Preset::Realistic, 3).expect("set");
        let text = to_csv(&data);
        assert_eq!(from_csv(&text, "x").expect("parse"), data);
        let bad = text.replacen("\n", "\n0.7,0.1,zero,0.7,0.7,0.7,0.7\n", 2);
        let e = from_csv(&bad, "x.csv").unwrap_err().to_string();
        assert!(e.contains("line") && e.contains("x.csv"), "{e}");
        let short = text + "0.7,0.1\n";
        assert!(matches!(
            from_csv(&short, "x"),
            Err(PoseSetError::Csv { .. })
        ));
        let e = from_csv("z,alpha,d1\n", "x").unwrap_err().to_string();
        assert!(e.contains("header"), "{e}");
        assert!(matches!(
            from_csv("z,alpha,beta,d1,d2,d3,d4\n", "x"),
            Err(PoseSetError::Empty { .. })
        ));
        let nan = "z,alpha,beta,d1,d2,d3,d4\n0.7,0,0,0.7,NaN,0.7,0.7\n";
        assert!(matches!(
            from_csv(nan, "x"),
            Err(PoseSetError::NotFinite {
                row: 1,
                field: "d2",
                ..
            })
        ));
    }
}
