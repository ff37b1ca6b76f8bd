//! Readers of cutter-location (CL) data (SPEC §8): a CSV of CL points and
//! the APT CLDATA subset CAM systems write. Both give a [`Program`]: the CL
//! points in the part frame P in SI units (m, m/s), each with the line it
//! came from. Any error names the file, the line and the reason
//! ([`ReadError`]); a program is read whole or not at all.
//!
//! ## CSV
//! One point a line, `x,y,z,i,j,k,feed` (mm, the tool vector `(i, j, k)`
//! from the tip toward the holder, any length > 0, feed in mm/min). The
//! feed may be left blank (or the column omitted): the last programmed
//! feed holds. A first line that does not start with a number is a header;
//! blank lines and lines starting with `#` are skipped.
//!
//! ## CLDATA (APT)
//! Statements `WORD/arg,arg,…` or `WORD` alone, one a line; `$` at the end
//! of a line continues the statement on the next, `$$` starts a comment to
//! the end of the line. Understood:
//! * `UNITS/MM` or `UNITS/INCHES` (before the first move);
//! * `MULTAX/ON` (or `MULTAX`): `GOTO` takes six values, `MULTAX/OFF`:
//!   three (the tool vector stays `(0, 0, 1)`); any other argument is
//!   refused;
//! * `GOTO/x,y,z[,i,j,k]` (lengths in the program's units);
//! * `FEDRAT/f[,MMPM|IPM]` or `FEDRAT/MMPM|IPM,f`: the feed of the moves
//!   that follow (per minute; without a unit word, that of `UNITS`);
//! * `RAPID`: the next `GOTO` is a rapid move (the machine's rapid feed);
//! * `CUTTER/d[,…]`: the cutter's diameter (kept, not used by the plan);
//! * `PARTNO`, `PPRINT`, `MACHIN`, `LOADTL`, `SPINDL`, `COOLNT`, `FINI`,
//!   `END`, `CLRSRF`, `INSERT` are read and ignored.
//!
//! Every other statement is refused.

use pm_core::{Real, Vec3};

/// Millimetres per inch.
const MM_PER_INCH: Real = 25.4;

/// A cutter-location point of a program, in the part frame P (SPEC §8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClPoint {
    /// The (first) line of the statement it came from, 1-based.
    pub line: usize,
    /// Tool tip in P (m).
    pub tip: Vec3,
    /// Unit tool vector in P, from the tip toward the holder.
    pub axis: Vec3,
    /// The programmed feed of the move that ends here (m/s); `None` for a
    /// rapid move (the machine's rapid limit).
    pub feed: Option<Real>,
}

/// A read program: its CL points in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Program {
    /// The file's name as given (used in every error).
    pub file: String,
    /// The CL points, at least one.
    pub points: Vec<ClPoint>,
    /// The cutter's diameter from `CUTTER` (m), if given.
    pub cutter_diameter: Option<Real>,
}

/// Why a file, a line or a path is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Reason {
    /// The line is not of the format.
    #[error("malformed: {0}")]
    Malformed(String),
    /// A tool vector of zero length.
    #[error("zero tool vector")]
    ZeroToolVector,
    /// A value that is NaN or infinite.
    #[error("{0} is not finite")]
    NotFinite(&'static str),
    /// A feed ≤ 0 (mm/min or in/min as written).
    #[error("feed {0} is not positive")]
    FeedNotPositive(Real),
    /// A move before any feed was programmed.
    #[error("no feed programmed before this move")]
    NoFeed,
    /// A statement outside the subset.
    #[error("unsupported statement `{0}`")]
    Unsupported(String),
    /// A unit word other than MM or INCHES.
    #[error("unknown units `{0}`")]
    UnknownUnits(String),
    /// `UNITS` after the first move.
    #[error("UNITS after the first move")]
    LateUnits,
    /// A six-value `GOTO` without `MULTAX/ON`.
    #[error("GOTO with a tool vector needs MULTAX/ON")]
    NoMultax,
    /// A continuation `$` on the last line.
    #[error("continuation at the end of the file")]
    DanglingContinuation,
    /// The file has no move.
    #[error("no cutter-location point")]
    Empty,
    /// The path leaves the head's workspace less its margin (or the force
    /// bounds at rest) at this path length (m) (checked along the smoothed
    /// path).
    #[error("out of the head's workspace at path length {s:.6} m: {why}")]
    Workspace {
        /// Path length where it happens (m).
        s: Real,
        /// What is violated.
        why: String,
    },
    /// The file could not be read.
    #[error("{0}")]
    Io(String),
}

/// A refusal: the file, the line (1-based; 0 for the whole file) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {reason}")]
pub struct ReadError {
    /// The file's name as given.
    pub file: String,
    /// The line, 1-based (0: the file as a whole).
    pub line: usize,
    /// Why.
    pub reason: Reason,
}

impl ReadError {
    fn new(file: &str, line: usize, reason: Reason) -> Self {
        Self {
            file: file.to_owned(),
            line,
            reason,
        }
    }

    /// A planner setting out of range for the program `file` (line 0: no
    /// line of the file is at fault).
    pub(crate) fn setting(file: &str, why: &str) -> Self {
        Self::new(file, 0, Reason::Malformed(why.to_owned()))
    }
}

/// Which format a file is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `x,y,z,i,j,k,feed` (module docs).
    Csv,
    /// APT CLDATA (module docs).
    Cldata,
}

impl Format {
    /// By the file's extension: `.csv` is [`Format::Csv`], anything else
    /// (`.cl`, `.cls`, `.apt`) [`Format::Cldata`].
    #[must_use]
    pub fn of(path: &str) -> Self {
        if path.to_ascii_lowercase().ends_with(".csv") {
            Self::Csv
        } else {
            Self::Cldata
        }
    }
}

/// Reads the program in `path`, its format by [`Format::of`].
///
/// # Errors
/// [`ReadError`] naming the file, the line and the reason.
pub fn read_program(path: &std::path::Path) -> Result<Program, ReadError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| ReadError::new(&name, 0, Reason::Io(e.to_string())))?;
    parse_program(&name, &text, Format::of(&name))
}

/// Parses `text` (the file `file`'s content) in `format`.
///
/// # Errors
/// [`ReadError`] naming the file, the line and the reason.
pub fn parse_program(file: &str, text: &str, format: Format) -> Result<Program, ReadError> {
    let program = match format {
        Format::Csv => parse_csv(file, text)?,
        Format::Cldata => parse_cldata(file, text)?,
    };
    if program.points.is_empty() {
        return Err(ReadError::new(file, 0, Reason::Empty));
    }
    Ok(program)
}

fn number(text: &str, name: &'static str) -> Result<Real, Reason> {
    let v: Real = text
        .trim()
        .parse()
        .map_err(|_| Reason::Malformed(format!("{name} `{}` is not a number", text.trim())))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Reason::NotFinite(name))
    }
}

fn unit_axis(i: Real, j: Real, k: Real) -> Result<Vec3, Reason> {
    let v = Vec3::new(i, j, k);
    let n = v.norm();
    if !(n > 0.0) {
        return Err(Reason::ZeroToolVector);
    }
    Ok(v / n)
}

fn feed_value(f: Real, per_mm: Real) -> Result<Real, Reason> {
    if f <= 0.0 {
        return Err(Reason::FeedNotPositive(f));
    }
    // per minute, in the program's length unit -> m/s
    Ok(f * per_mm * 1e-3 / 60.0)
}

const CSV_NAMES: [&str; 7] = ["x", "y", "z", "i", "j", "k", "feed"];

fn parse_csv(file: &str, text: &str) -> Result<Program, ReadError> {
    let mut points = Vec::new();
    let mut feed = None;
    let mut first_row = true;
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let row = raw.trim();
        if row.is_empty() || row.starts_with('#') {
            continue;
        }
        let first = row.chars().next().unwrap_or(' ');
        if core::mem::take(&mut first_row)
            && !(first.is_ascii_digit() || matches!(first, '-' | '+' | '.'))
        {
            continue; // the header, only as the first row
        }
        let at = |reason| ReadError::new(file, line, reason);
        let cells: Vec<&str> = row.split(',').collect();
        if !(cells.len() == 6 || cells.len() == 7) {
            return Err(at(Reason::Malformed(format!(
                "{} fields, expected x,y,z,i,j,k[,feed]",
                cells.len()
            ))));
        }
        let mut v = [0.0; 6];
        for (k, cell) in cells.iter().take(6).enumerate() {
            v[k] = number(cell, CSV_NAMES[k]).map_err(at)?;
        }
        if let Some(cell) = cells.get(6).filter(|c| !c.trim().is_empty()) {
            let f = number(cell, "feed").map_err(at)?;
            feed = Some(feed_value(f, 1.0).map_err(at)?);
        }
        let axis = unit_axis(v[3], v[4], v[5]).map_err(at)?;
        let Some(f) = feed else {
            return Err(at(Reason::NoFeed));
        };
        points.push(ClPoint {
            line,
            tip: Vec3::new(v[0], v[1], v[2]) * 1e-3,
            axis,
            feed: Some(f),
        });
    }
    Ok(Program {
        file: file.to_owned(),
        points,
        cutter_diameter: None,
    })
}

/// The statements of a CLDATA text with their first lines: comments
/// dropped, continuations joined.
fn statements(file: &str, text: &str) -> Result<Vec<(usize, String)>, ReadError> {
    let mut out = Vec::new();
    let mut pending: Option<(usize, String)> = None;
    let mut last = 0;
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        last = line;
        let body = raw.find("$$").map_or(raw, |k| &raw[..k]).trim_end();
        let (body, continues) = match body.strip_suffix('$') {
            Some(b) => (b, true),
            None => (body, false),
        };
        let (start, mut acc) = pending.take().unwrap_or((line, String::new()));
        acc.push_str(body.trim());
        if continues {
            pending = Some((start, acc));
        } else if !acc.trim().is_empty() {
            out.push((start, acc));
        }
    }
    if let Some((start, _)) = pending {
        return Err(ReadError::new(
            file,
            start.max(last),
            Reason::DanglingContinuation,
        ));
    }
    Ok(out)
}

fn parse_cldata(file: &str, text: &str) -> Result<Program, ReadError> {
    let mut points = Vec::new();
    let mut per_unit = 1.0; // mm per program length unit
    let mut multax = false;
    let mut rapid = false;
    let mut feed: Option<Real> = None;
    let mut cutter = None;
    for (line, statement) in statements(file, text)? {
        let at = |reason| ReadError::new(file, line, reason);
        let (word, args) = match statement.split_once('/') {
            Some((w, a)) => (w.trim().to_ascii_uppercase(), Some(a)),
            None => (statement.trim().to_ascii_uppercase(), None),
        };
        let list = || -> Vec<String> {
            args.map(|a| {
                a.split(',')
                    .map(|s| s.trim().to_ascii_uppercase())
                    .collect()
            })
            .unwrap_or_default()
        };
        match word.as_str() {
            "UNITS" => {
                if !points.is_empty() {
                    return Err(at(Reason::LateUnits));
                }
                let l = list();
                per_unit = match l.first().map(String::as_str) {
                    Some("MM") => 1.0,
                    Some("INCHES" | "INCH") => MM_PER_INCH,
                    other => {
                        return Err(at(Reason::UnknownUnits(
                            other.unwrap_or_default().to_owned(),
                        )));
                    }
                };
            }
            "MULTAX" => {
                multax = match list().first().map(String::as_str) {
                    None | Some("ON") => true,
                    Some("OFF") => false,
                    Some(other) => {
                        return Err(at(Reason::Malformed(format!(
                            "MULTAX/{other}, expected ON or OFF"
                        ))));
                    }
                };
            }
            "RAPID" => rapid = true,
            "FEDRAT" => {
                let l = list();
                let mut value = None;
                let mut unit = per_unit;
                for a in &l {
                    match a.as_str() {
                        "MMPM" => unit = 1.0,
                        "IPM" => unit = MM_PER_INCH,
                        text => value = Some(number(text, "feed").map_err(at)?),
                    }
                }
                let Some(f) = value else {
                    return Err(at(Reason::Malformed("FEDRAT without a feed".into())));
                };
                feed = Some(feed_value(f, unit).map_err(at)?);
            }
            "GOTO" => {
                let l = list();
                const NAMES: [&str; 6] = ["x", "y", "z", "i", "j", "k"];
                if !(l.len() == 3 || l.len() == 6) {
                    return Err(at(Reason::Malformed(format!(
                        "GOTO with {} values, expected 3 or 6",
                        l.len()
                    ))));
                }
                if l.len() == 6 && !multax {
                    return Err(at(Reason::NoMultax));
                }
                let mut v = [0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
                for (k, a) in l.iter().enumerate() {
                    v[k] = number(a, NAMES[k]).map_err(at)?;
                }
                let axis = unit_axis(v[3], v[4], v[5]).map_err(at)?;
                let f = if rapid {
                    None
                } else {
                    Some(feed.ok_or_else(|| at(Reason::NoFeed))?)
                };
                rapid = false;
                points.push(ClPoint {
                    line,
                    tip: Vec3::new(v[0], v[1], v[2]) * (per_unit * 1e-3),
                    axis,
                    feed: f,
                });
            }
            "CUTTER" => {
                let l = list();
                let d = l
                    .first()
                    .ok_or_else(|| at(Reason::Malformed("CUTTER without a diameter".into())))?;
                cutter = Some(number(d, "cutter diameter").map_err(at)? * per_unit * 1e-3);
            }
            "PARTNO" | "PPRINT" | "MACHIN" | "LOADTL" | "SPINDL" | "COOLNT" | "FINI" | "END"
            | "CLRSRF" | "INSERT" => {}
            other => return Err(at(Reason::Unsupported(other.to_owned()))),
        }
    }
    Ok(Program {
        file: file.to_owned(),
        points,
        cutter_diameter: cutter,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statements_join_continuations_and_drop_comments_at_their_first_line() {
        let text = "PARTNO/A $$ x\n\n$$ only a comment\nGOTO/1,$\n2,$ $$ c\n3\nFINI\n";
        let got = statements("f", text).expect("statements");
        assert_eq!(
            got,
            vec![
                (1, "PARTNO/A".to_owned()),
                (4, "GOTO/1,2,3".to_owned()),
                (7, "FINI".to_owned())
            ]
        );
    }
}
