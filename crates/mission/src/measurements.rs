//! The radar log `Y.csv`: `k,y1,y2` (step-indexed) or `t,y1,y2` (timestamped), an empty
//! value for a lost component.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use track_core::Fix;

use crate::error::{Error, Location, Result};
use crate::limits::{Culprit, Limits, Need};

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
    /// What the fixes measure: Cartesian positions `(y1, y2)` or `(range, bearing)`.
    pub quantity: Quantity,
    /// The line of the header (for messages; 0 for a log not read from a file).
    pub header_line: usize,
}

/// What the two components of a fix are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Quantity {
    /// `y1,y2`: the target's position, metres (the paper's radar).
    #[default]
    Position,
    /// `range,bearing`: the range, metres (`>= 0`), and the bearing, radians in
    /// `(-π, π]`, counter-clockwise from the `p1` axis, of a range-bearing radar. A
    /// column `bearing_deg` instead of `bearing` gives the bearing in degrees
    /// (`[-180, 180]`), converted to radians when read.
    RangeBearing,
}

impl Quantity {
    /// The names of the two measured columns, as in the header.
    pub fn columns(self) -> [&'static str; 2] {
        match self {
            Quantity::Position => ["y1", "y2"],
            Quantity::RangeBearing => ["range", "bearing"],
        }
    }
}

impl Measurements {
    /// The largest magnitude of a position, metres (`1e9`, 2.6 times the distance to the
    /// Moon): beyond it the filter's squares leave the range where a covariance keeps
    /// any precision, and such a value is a unit or a typing error.
    pub const MAX_POSITION: f64 = 1e9;
    /// The largest magnitude of a time stamp, seconds (`1e12`, 31 700 years).
    pub const MAX_TIME: f64 = 1e12;
    /// How far beyond `±π` a bearing in radians is accepted (and wrapped into `(-π, π]`):
    /// `1e-6` rad, for a `π` printed with a few digits (`3.1415927`); anything further
    /// out is refused (it is most likely in degrees).
    pub const BEARING_SLACK: f64 = 1e-6;

    /// Reads and parses a log with the default [`Limits`].
    ///
    /// # Errors
    ///
    /// As [`Measurements::read`].
    pub fn from_file(path: &Path) -> Result<Self> {
        Self::read(path, &Limits::default())
    }

    /// Reads and parses a log, refusing a file or a step number whose tracking would
    /// exceed `limits` before reading or allocating for it.
    ///
    /// # Errors
    ///
    /// [`Error::Read`] when the file cannot be read; [`Error::TooLarge`] for a file or a
    /// step number beyond `limits`; [`Error::Input`] naming the line and the column
    /// otherwise (see [`Measurements::parse`]).
    pub fn read(path: &Path, limits: &Limits) -> Result<Self> {
        let read_error = |source| Error::Read {
            path: path.to_path_buf(),
            source,
        };
        let size = std::fs::metadata(path).map_err(read_error)?.len();
        // The text, its lines and the parsed fixes: a few copies of the file's bytes.
        limits.check(&Need::new(
            Culprit::Field(Location::file(path)),
            format!("reading a file of {}", crate::limits::bytes(size as f64)),
            size as f64 * 4.0,
            size as f64,
        ))?;
        let text = std::fs::read_to_string(path).map_err(read_error)?;
        Self::parse_with(path, &text, limits)
    }

    /// Parses a log from text with the default [`Limits`]; `path` names it in messages.
    ///
    /// Blank lines and lines starting with `#` are skipped, and a leading UTF-8
    /// byte-order mark (as spreadsheets write) is ignored. The header names the columns,
    /// in any order: `k` or `t`, then `y1` and `y2` (`k,y1,y2`, `y2,y1,t`, ...; a name may
    /// be quoted) or, for a range-bearing radar, `range` and `bearing` (`k,range,bearing`;
    /// or `bearing_deg` for degrees). `range` is in metres, `>= 0`; `bearing` in radians,
    /// within `[-π, π]` (up to [`Measurements::BEARING_SLACK`]), wrapped into `(-π, π]`:
    /// degrees are refused unless the column says so (`bearing_deg`, `[-180, 180]`). In a `k` log, `k` is an integer `>= 1` that increases strictly; steps
    /// left out are lost fixes. In a `t` log, `t` is a time in seconds,
    /// `|t| <= MAX_TIME`, that increases strictly. `y1` and `y2` are positions, metres,
    /// `|y| <= MAX_POSITION`, or empty when lost.
    ///
    /// # Errors
    ///
    /// [`Error::Input`] with the line and column for a wrong header (with a hint when the
    /// file is separated by `;` or tabs), a wrong number of values, a value that is not a
    /// number or out of its range (a negative range, a bearing outside `[-π, π]`), a non-increasing `k` or `t`, or a log without any
    /// line; [`Error::TooLarge`] for a step number whose tracking exceeds the default
    /// [`Limits`].
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        Self::parse_with(path, text, &Limits::default())
    }

    /// [`Measurements::parse`] with explicit `limits`: a step number `k` whose tracking
    /// would exceed them is refused before the lost steps up to it are allocated.
    ///
    /// # Errors
    ///
    /// As [`Measurements::parse`].
    pub fn parse_with(path: &Path, text: &str, limits: &Limits) -> Result<Self> {
        let loc = |line: usize, field: &str| Location::file(path).at_line(line).with_field(field);
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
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
        let columns = Columns::of(header)
            .map_err(|message| Error::input(Location::file(path).at_line(hline), message))?;
        let timed = columns.timed;
        let mut fixes = Vec::new();
        let mut fix_lines = Vec::new();
        let mut times = Vec::new();
        let mut last_k = 0usize;
        for (line, text) in lines {
            let values: Vec<&str> = text.split(',').map(unquote).collect();
            if values.len() != columns.count {
                let hint = separator_hint(text);
                return Err(Error::input(
                    Location::file(path).at_line(line),
                    format!(
                        "expected {} comma-separated values (as the header `{header}`), found {}{hint}",
                        columns.count,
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
                    Ok(x) if x.is_finite() && x.abs() <= Self::MAX_POSITION => Ok(Some(x)),
                    Ok(x) if x.is_finite() => Err(Error::input(
                        loc(line, name),
                        format!(
                            "{v} m is out of range: a position must be within ±{:e} m \
                             (check the unit)",
                            Self::MAX_POSITION
                        ),
                    )),
                    Ok(_) => Err(Error::input(
                        loc(line, name),
                        format!("`{v}` is not finite (leave the value empty for a lost fix)"),
                    )),
                    Err(_) => Err(Error::input(
                        loc(line, name),
                        format!(
                            "`{v}` is not a number (leave the value empty for a lost fix){}",
                            separator_hint(text)
                        ),
                    )),
                }
            };
            let fix = match columns.quantity {
                Quantity::Position => Fix::partial([y(columns.y1, "y1")?, y(columns.y2, "y2")?]),
                Quantity::RangeBearing => {
                    let range = y(columns.y1, "range")?;
                    if let Some(r) = range
                        && r < 0.0
                    {
                        return Err(Error::input(
                            loc(line, "range"),
                            format!("{} m: a range must be >= 0 metres", values[columns.y1]),
                        ));
                    }
                    let bearing_name = if columns.degrees {
                        "bearing_deg"
                    } else {
                        "bearing"
                    };
                    let bearing = match y(columns.y2, bearing_name)? {
                        Some(b) => Some(bearing_radians(b, columns.degrees).map_err(|m| {
                            Error::input(
                                loc(line, bearing_name),
                                format!("{}{m}", values[columns.y2]),
                            )
                        })?),
                        None => None,
                    };
                    Fix::partial([range, bearing])
                }
            };
            let axis = values[columns.axis];
            if timed {
                let t: f64 = axis
                    .parse()
                    .ok()
                    .filter(|t: &f64| t.is_finite() && t.abs() <= Self::MAX_TIME)
                    .ok_or_else(|| {
                        Error::input(
                            loc(line, "t"),
                            format!(
                                "`{axis}` is not a time in seconds (a number within ±{:e})",
                                Self::MAX_TIME
                            ),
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
                if (times.len() + 1) as f64 > limits.max_track_steps() {
                    let n = times.len() + 1;
                    limits.check(&Need::track(n, 0, Culprit::Field(loc(line, "t"))))?;
                }
                times.push(t);
                fixes.push(fix);
                fix_lines.push(line);
            } else {
                let k: usize = axis.parse().ok().filter(|&k| k >= 1).ok_or_else(|| {
                    Error::input(
                        loc(line, "k"),
                        format!(
                            "`{axis}` is not a step number (an integer >= 1){}",
                            separator_hint(text)
                        ),
                    )
                })?;
                if k <= last_k {
                    return Err(Error::input(
                        loc(line, "k"),
                        format!("k = {k} does not increase (previous k = {last_k})"),
                    ));
                }
                // Every step up to k is stored (the ones left out as lost fixes) and
                // tracked: refuse a step number beyond the limits before allocating.
                if k as f64 > limits.max_track_steps() {
                    limits.check(&Need::track(k, 0, Culprit::Field(loc(line, "k"))))?;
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
            quantity: columns.quantity,
            header_line: hline,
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

/// The positions of the columns named by a header.
#[derive(Debug, Clone, Copy)]
struct Columns {
    /// Whether the first column is `t` (else `k`).
    timed: bool,
    /// The column of `k` or `t`.
    axis: usize,
    /// The column of `y1` (or `range`).
    y1: usize,
    /// The column of `y2` (or `bearing`).
    y2: usize,
    /// The number of columns.
    count: usize,
    /// What the fixes measure.
    quantity: Quantity,
    /// Whether the bearing is in degrees (`bearing_deg`).
    degrees: bool,
}

impl Columns {
    /// The columns of `header`, by name in any order, or a message saying what is wrong.
    fn of(header: &str) -> core::result::Result<Self, String> {
        let expected = "expected the columns `k,y1,y2` or `t,y1,y2` (in any order), or \
                        `k,range,bearing` or `t,range,bearing` for a range-bearing radar";
        let names: Vec<&str> = header.split(',').map(unquote).collect();
        let hint = separator_hint(header);
        if names.len() == 1 && !hint.is_empty() {
            return Err(format!(
                "header `{header}`: the columns are not separated by commas{hint}"
            ));
        }
        let find = |name: &str| names.iter().position(|n| *n == name);
        let mut seen: Vec<&str> = Vec::new();
        for n in &names {
            if !matches!(
                *n,
                "k" | "t" | "y1" | "y2" | "range" | "bearing" | "bearing_deg"
            ) {
                let unit = if n.starts_with("bearing") {
                    " (a bearing is `bearing` in radians or `bearing_deg` in degrees)"
                } else {
                    ""
                };
                return Err(format!(
                    "header `{header}`: unknown column `{n}`{unit}; {expected}{hint}"
                ));
            }
            if seen.contains(n) {
                return Err(format!("header `{header}`: column `{n}` appears twice"));
            }
            seen.push(n);
        }
        let (axis, timed) = match (find("k"), find("t")) {
            (Some(_), Some(_)) => {
                return Err(format!(
                    "header `{header}`: give `k` (step numbers) or `t` (seconds), not both"
                ));
            }
            (Some(i), None) => (i, false),
            (None, Some(i)) => (i, true),
            (None, None) => {
                return Err(format!(
                    "header `{header}`: no column `k` or `t`; {expected}{hint}"
                ));
            }
        };
        let cartesian = find("y1").is_some() || find("y2").is_some();
        let polar = ["range", "bearing", "bearing_deg"]
            .iter()
            .any(|n| find(n).is_some());
        if cartesian && polar {
            return Err(format!(
                "header `{header}`: give positions (`y1,y2`) or range and bearing \
                 (`range,bearing`), not both"
            ));
        }
        if polar {
            if find("bearing").is_some() && find("bearing_deg").is_some() {
                return Err(format!(
                    "header `{header}`: give `bearing` (radians) or `bearing_deg` (degrees), \
                     not both"
                ));
            }
            let bearing = find("bearing").or(find("bearing_deg"));
            let (Some(y1), Some(y2)) = (find("range"), bearing) else {
                let missing = if find("range").is_none() {
                    "range"
                } else {
                    "bearing"
                };
                return Err(format!(
                    "header `{header}`: no column `{missing}`; {expected}{hint}"
                ));
            };
            return Ok(Self {
                timed,
                axis,
                y1,
                y2,
                count: names.len(),
                quantity: Quantity::RangeBearing,
                degrees: find("bearing_deg").is_some(),
            });
        }
        let (Some(y1), Some(y2)) = (find("y1"), find("y2")) else {
            let missing = if find("y1").is_none() { "y1" } else { "y2" };
            return Err(format!(
                "header `{header}`: no column `{missing}`; {expected}{hint}"
            ));
        };
        Ok(Self {
            timed,
            axis,
            y1,
            y2,
            count: names.len(),
            quantity: Quantity::Position,
            degrees: false,
        })
    }
}

/// A bearing read from a log in radians (`degrees = false`, within `[-π, π]` up to
/// [`Measurements::BEARING_SLACK`]) or degrees (`[-180, 180]`), as radians in `(-π, π]`;
/// else the end of the message after the value.
fn bearing_radians(b: f64, degrees: bool) -> core::result::Result<f64, String> {
    use std::f64::consts::PI;
    if degrees {
        if b.abs() > 180.0 {
            return Err(" degrees is outside [-180, 180]".into());
        }
        return Ok(track_core::wrap_angle(b.to_radians()));
    }
    if b.abs() > PI + Measurements::BEARING_SLACK {
        return Err(
            " is outside [-pi, pi]: a bearing is in radians (degrees are accepted \
                    only in a column named `bearing_deg`)"
                .into(),
        );
    }
    Ok(track_core::wrap_angle(b))
}

/// A value or column name without surrounding blanks and double quotes (`"y1"`).
fn unquote(v: &str) -> &str {
    let v = v.trim();
    v.strip_prefix('"')
        .and_then(|x| x.strip_suffix('"'))
        .map_or(v, str::trim)
}

/// A hint for a line that looks separated by `;` or tabs (as spreadsheets write in
/// locales with a decimal comma), or nothing.
fn separator_hint(line: &str) -> &'static str {
    if line.contains(';') {
        " (the line is separated by `;`: save the file with commas as separators and \
         points as decimal marks, e.g. `k,y1,y2` and `1,2.5,0.7`)"
    } else if line.contains('\t') {
        " (the line is separated by tabs: save the file with commas as separators, \
         e.g. `k,y1,y2`)"
    } else {
        ""
    }
}

/// Writes fixes as a `k,y1,y2` log (an empty value for a lost component), the format
/// [`Measurements::parse`] reads.
pub fn fixes_to_csv(fixes: &[Fix<f64, 2>]) -> String {
    quantity_to_csv(fixes, Quantity::Position)
}

/// Writes fixes as a `k,y1,y2` or `k,range,bearing` log (an empty value for a lost
/// component; the bearing in radians), the format [`Measurements::parse`] reads.
pub fn quantity_to_csv(fixes: &[Fix<f64, 2>], quantity: Quantity) -> String {
    let [a, b] = quantity.columns();
    let mut s = format!("k,{a},{b}\n");
    for (i, f) in fixes.iter().enumerate() {
        let c = |j: usize| f.get(j).map(|v| v.to_string()).unwrap_or_default();
        let _ = writeln!(s, "{},{},{}", i + 1, c(0), c(1));
    }
    s
}
