//! The radar log `Y.csv`: `k,y1,y2` (step-indexed) or `t,y1,y2` (timestamped), an empty
//! value for a lost component.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use track_core::Fix;

use crate::error::{Error, Location, Result};

/// How the fixes are placed in time.
#[derive(Debug, Clone, PartialEq)]
pub enum TimeAxis {
    /// `k,y1,y2`: fix `k` at step `k` of the model's interval (`k = 1..n`).
    Steps,
    /// `t,y1,y2`: fix `k` at time `times[k-1]`, seconds, strictly increasing.
    Times(Vec<f64>),
}

/// A parsed radar log: one fix per step `k = 1..n`.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurements {
    /// The file the log came from (for messages).
    pub source: PathBuf,
    /// How the fixes are placed in time.
    pub axis: TimeAxis,
    /// `fixes[k-1]` is `y_k`; a step missing from a `k` log, or an empty value, is lost.
    pub fixes: Vec<Fix<f64, 2>>,
    /// The line of the file each fix came from (0 for a step left out of a `k` log).
    pub lines: Vec<usize>,
}

impl Measurements {
    /// Reads and parses a log.
    ///
    /// # Errors
    ///
    /// [`Error::Read`] when the file cannot be read; [`Error::Input`] naming the line and
    /// the column otherwise (see [`Measurements::parse`]).
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &text)
    }

    /// Parses a log from text; `path` names it in messages.
    ///
    /// Blank lines and lines starting with `#` are skipped. The header is `k,y1,y2` or
    /// `t,y1,y2`. In a `k` log, `k` is an integer `>= 1` that increases strictly; steps
    /// left out are lost fixes. In a `t` log, `t` is a finite time in seconds that
    /// increases strictly. `y1` and `y2` are finite numbers, metres, or empty when lost.
    ///
    /// # Errors
    ///
    /// [`Error::Input`] with the line and column for a wrong header, a wrong number of
    /// values, a value that is not a number, a non-increasing `k` or `t`, or a log
    /// without any line.
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let loc = |line: usize, field: &str| Location::file(path).at_line(line).with_field(field);
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let Some((hline, header)) = lines.next() else {
            return Err(Error::input(
                Location::file(path),
                "empty file: expected the header `k,y1,y2` or `t,y1,y2`",
            ));
        };
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let timed = match names.as_slice() {
            ["k", "y1", "y2"] => false,
            ["t", "y1", "y2"] => true,
            _ => {
                return Err(Error::input(
                    Location::file(path).at_line(hline),
                    format!("header `{header}`: expected `k,y1,y2` or `t,y1,y2`"),
                ));
            }
        };
        let first = if timed { "t" } else { "k" };
        let mut fixes = Vec::new();
        let mut fix_lines = Vec::new();
        let mut times = Vec::new();
        let mut last_k = 0usize;
        for (line, text) in lines {
            let values: Vec<&str> = text.split(',').map(str::trim).collect();
            if values.len() != 3 {
                return Err(Error::input(
                    Location::file(path).at_line(line),
                    format!(
                        "expected 3 comma-separated values ({first},y1,y2), found {}",
                        values.len()
                    ),
                ));
            }
            let y = |i: usize, name: &str| -> Result<Option<f64>> {
                let v = values[i];
                if v.is_empty() {
                    return Ok(None);
                }
                match v.parse::<f64>() {
                    Ok(x) if x.is_finite() => Ok(Some(x)),
                    Ok(_) => Err(Error::input(
                        loc(line, name),
                        format!("`{v}` is not finite (leave the value empty for a lost fix)"),
                    )),
                    Err(_) => Err(Error::input(
                        loc(line, name),
                        format!("`{v}` is not a number (leave the value empty for a lost fix)"),
                    )),
                }
            };
            let fix = Fix::partial([y(1, "y1")?, y(2, "y2")?]);
            if timed {
                let t: f64 = values[0]
                    .parse()
                    .ok()
                    .filter(|t: &f64| t.is_finite())
                    .ok_or_else(|| {
                        Error::input(
                            loc(line, "t"),
                            format!("`{}` is not a finite time in seconds", values[0]),
                        )
                    })?;
                if let Some(&prev) = times.last()
                    && t <= prev
                {
                    return Err(Error::input(
                        loc(line, "t"),
                        format!("t = {t} does not increase (previous t = {prev})"),
                    ));
                }
                times.push(t);
                fixes.push(fix);
                fix_lines.push(line);
            } else {
                let k: usize = values[0].parse().ok().filter(|&k| k >= 1).ok_or_else(|| {
                    Error::input(
                        loc(line, "k"),
                        format!("`{}` is not a step number (an integer >= 1)", values[0]),
                    )
                })?;
                if k <= last_k {
                    return Err(Error::input(
                        loc(line, "k"),
                        format!("k = {k} does not increase (previous k = {last_k})"),
                    ));
                }
                while fixes.len() + 1 < k {
                    fixes.push(Fix::missing());
                    fix_lines.push(0);
                }
                fixes.push(fix);
                fix_lines.push(line);
                last_k = k;
            }
        }
        if fixes.is_empty() {
            return Err(Error::input(
                Location::file(path),
                "no measurements after the header",
            ));
        }
        Ok(Self {
            source: path.to_path_buf(),
            axis: if timed {
                TimeAxis::Times(times)
            } else {
                TimeAxis::Steps
            },
            fixes,
            lines: fix_lines,
        })
    }

    /// The number of steps `n`.
    pub fn len(&self) -> usize {
        self.fixes.len()
    }

    /// Whether there are no fixes (never true for a parsed log).
    pub fn is_empty(&self) -> bool {
        self.fixes.is_empty()
    }
}

/// Writes fixes as a `k,y1,y2` log (an empty value for a lost component), the format
/// [`Measurements::parse`] reads.
pub fn fixes_to_csv(fixes: &[Fix<f64, 2>]) -> String {
    let mut s = String::from("k,y1,y2\n");
    for (i, f) in fixes.iter().enumerate() {
        let c = |j: usize| f.get(j).map(|v| v.to_string()).unwrap_or_default();
        let _ = writeln!(s, "{},{},{}", i + 1, c(0), c(1));
    }
    s
}
