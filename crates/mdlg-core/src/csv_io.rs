//! The project's trajectory CSV: header `t,q1,...,qN`, time in seconds,
//! positions in radians, one sample per line.
//!
//! [`read_csv`] returns a typed [`CsvError`] naming the line and column of the
//! first problem; it never panics. Blank lines and lines starting with `#` are
//! skipped; fields may carry surrounding spaces.

use crate::trajectory::{Trajectory, TrajectoryError};
use std::io::{Read, Write};
use std::string::String;
use std::vec::Vec;

/// Why a trajectory CSV could not be read. Lines count from 1 (the header).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CsvError {
    /// The underlying reader failed.
    #[error("I/O error: {0}")]
    Io(#[from] std::io::Error),
    /// The bytes are not CSV the parser understands (for example invalid UTF-8).
    #[error("line {line}: malformed CSV: {message}")]
    Malformed {
        /// Line number.
        line: u64,
        /// The parser's message.
        message: String,
    },
    /// The input has no header line.
    #[error("empty input: expected a header `t,q1,...,qN`")]
    MissingHeader,
    /// A header field is not the expected name (`t`, then `q1`, `q2`, ...).
    #[error("header column {column}: expected `{expected}`, found `{found}`")]
    BadHeader {
        /// Column, from 1.
        column: usize,
        /// The name expected there.
        expected: String,
        /// The name found.
        found: String,
    },
    /// The header names no joint column.
    #[error("header has no joint column: expected `t,q1,...,qN`")]
    NoJoints,
    /// A data line has more or fewer fields than the header.
    #[error("line {line}: {found} fields, the header has {expected}")]
    ColumnCount {
        /// Line number.
        line: u64,
        /// Fields in the header.
        expected: usize,
        /// Fields on this line.
        found: usize,
    },
    /// A field is not a number.
    #[error("line {line}, column {column}: `{text}` is not a number")]
    NotANumber {
        /// Line number.
        line: u64,
        /// Column, from 1.
        column: usize,
        /// The offending text.
        text: String,
    },
    /// A field is NaN or infinite.
    #[error("line {line}, column {column}: NaN or infinite value")]
    NonFinite {
        /// Line number.
        line: u64,
        /// Column, from 1.
        column: usize,
    },
    /// Time on this line is not greater than on the previous data line.
    #[error("line {line}: time {t} does not increase (previous {previous})")]
    TimeNotIncreasing {
        /// Line number.
        line: u64,
        /// Time on this line \[s\].
        t: f64,
        /// Time on the previous data line \[s\].
        previous: f64,
    },
    /// Fewer than 3 data lines.
    #[error("{found} samples: a trajectory needs at least 3")]
    TooFewSamples {
        /// Data lines found.
        found: usize,
    },
}

/// Reads a trajectory CSV (see the module docs for the format).
pub fn read_csv<R: Read>(reader: R) -> Result<Trajectory, CsvError> {
    // One byte record reused for every line, and the fields trimmed here:
    // csv's own trimming and string records allocated twice per line, which
    // was a quarter of `mdlg encode --effort fast` on a generated file
    // (callgrind).
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .comment(Some(b'#'))
        .from_reader(reader);
    let malformed = |e: csv::Error| {
        let line = e.position().map(|p| p.line()).unwrap_or(0);
        match e.into_kind() {
            csv::ErrorKind::Io(io) => CsvError::Io(io),
            kind => CsvError::Malformed {
                line,
                message: std::format!("{kind:?}"),
            },
        }
    };
    let mut rec = csv::ByteRecord::new();
    if !rdr.read_byte_record(&mut rec).map_err(malformed)? {
        return Err(CsvError::MissingHeader);
    }
    let width = rec.len();
    let line = rec.position().map_or(0, |p| p.line());
    for (i, name) in rec.iter().enumerate() {
        let name = field_text(name, line, i)?;
        let expected = if i == 0 {
            String::from("t")
        } else {
            std::format!("q{i}")
        };
        if !name.eq_ignore_ascii_case(&expected) {
            return Err(CsvError::BadHeader {
                column: i + 1,
                expected,
                found: name.into(),
            });
        }
    }
    if width < 2 {
        return Err(CsvError::NoJoints);
    }
    let mut t = Vec::new();
    let mut q: Vec<Vec<f64>> = (1..width).map(|_| Vec::new()).collect();
    while rdr.read_byte_record(&mut rec).map_err(malformed)? {
        let line = rec.position().map_or(0, |p| p.line());
        if rec.len() != width {
            return Err(CsvError::ColumnCount {
                line,
                expected: width,
                found: rec.len(),
            });
        }
        for (c, field) in rec.iter().enumerate() {
            let field = field_text(field, line, c)?;
            let v: f64 = field.parse().map_err(|_| CsvError::NotANumber {
                line,
                column: c + 1,
                text: field.into(),
            })?;
            if !v.is_finite() {
                return Err(CsvError::NonFinite {
                    line,
                    column: c + 1,
                });
            }
            if c == 0 {
                if let Some(&previous) = t.last() {
                    if v <= previous {
                        return Err(CsvError::TimeNotIncreasing {
                            line,
                            t: v,
                            previous,
                        });
                    }
                }
                t.push(v);
            } else {
                q[c - 1].push(v);
            }
        }
    }
    Trajectory::new(t, q).map_err(|e| match e {
        TrajectoryError::TooFewSamples { found } => CsvError::TooFewSamples { found },
        // Every other invariant was checked line by line above.
        other => CsvError::Malformed {
            line: 0,
            message: std::format!("{other}"),
        },
    })
}

/// A field as text without surrounding whitespace; bytes that are not
/// UTF-8 are a malformed line.
fn field_text(field: &[u8], line: u64, column: usize) -> Result<&str, CsvError> {
    match core::str::from_utf8(field) {
        Ok(s) => Ok(s.trim()),
        Err(e) => Err(CsvError::Malformed {
            line,
            message: std::format!("column {}: not UTF-8 ({e})", column + 1),
        }),
    }
}

/// Reads a trajectory CSV file.
pub fn read_csv_file(path: impl AsRef<std::path::Path>) -> Result<Trajectory, CsvError> {
    read_csv(std::io::BufReader::new(std::fs::File::open(path)?))
}

/// Writes `traj` in the format [`read_csv`] reads, with enough digits
/// (17 significant) that reading it back gives the same `f64` values.
pub fn write_csv<W: Write>(traj: &Trajectory, mut out: W) -> std::io::Result<()> {
    write!(out, "t")?;
    for j in 0..traj.joints() {
        write!(out, ",q{}", j + 1)?;
    }
    writeln!(out)?;
    for (k, t) in traj.times().iter().enumerate() {
        write!(out, "{t:?}")?;
        for j in 0..traj.joints() {
            write!(out, ",{:?}", traj.joint(j)[k])?;
        }
        writeln!(out)?;
    }
    Ok(())
}
