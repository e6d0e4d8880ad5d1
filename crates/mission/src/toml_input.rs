//! Reading TOML files with errors that name the file, the line and the field.

use std::ops::Range;
use std::path::{Path, PathBuf};

use nalgebra::{SMatrix, SVector};
use serde::de::DeserializeOwned;
use toml::Spanned;
use track_core::check_covariance;

use crate::error::{Error, Location, Result, num};

/// A TOML document being read: its path (for messages) and its text (for line numbers).
#[derive(Debug, Clone)]
pub(crate) struct Doc {
    pub(crate) path: PathBuf,
    pub(crate) text: String,
}

impl Doc {
    /// Reads `path`.
    pub(crate) fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            text,
        })
    }

    /// A document from text (an embedded scenario); `name` stands for the path.
    pub(crate) fn from_text(name: &str, text: &str) -> Self {
        Self {
            path: PathBuf::from(name),
            text: text.to_owned(),
        }
    }

    /// The 1-based line of byte `offset`.
    pub(crate) fn line_of(&self, offset: usize) -> usize {
        let end = offset.min(self.text.len());
        self.text.as_bytes()[..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    }

    /// The location of a spanned value, naming `field`.
    pub(crate) fn loc(&self, span: Range<usize>, field: &str) -> Location {
        Location::file(&self.path)
            .at_line(self.line_of(span.start))
            .with_field(field)
    }

    /// The location of the table `name` (`utility.tiers`), at the line of its header
    /// `[name]` when the file has one.
    pub(crate) fn table(&self, name: &str) -> Location {
        let header = format!("[{name}]");
        let line = self.text.lines().position(|l| {
            let code = l.split('#').next().unwrap_or("").trim();
            code.replace(' ', "") == header
        });
        let loc = Location::file(&self.path).with_field(name);
        match line {
            Some(i) => loc.at_line(i + 1),
            None => loc,
        }
    }

    /// The location of `field` without a line (a missing field, a whole-file problem).
    pub(crate) fn field(&self, field: &str) -> Location {
        Location::file(&self.path).with_field(field)
    }

    /// Deserialises the document, mapping a TOML or schema error to one line naming the
    /// line and the field (the dotted key the error points at).
    pub(crate) fn parse<T: DeserializeOwned>(&self) -> Result<T> {
        toml::from_str::<T>(&self.text).map_err(|e| {
            let message = e.message().trim().replace('\n', " ");
            let mut location = Location::file(&self.path);
            if let Some(span) = e.span() {
                let line = self.line_of(span.start);
                location = location.at_line(line);
                if let Some(field) = self.key_at_line(line) {
                    location = location.with_field(field);
                }
            }
            Error::input(location, message)
        })
    }

    /// The dotted key defined on `line` (`target.prior_cov`, `drones[1].vmax`), or the
    /// table whose header is on that line.
    fn key_at_line(&self, line: usize) -> Option<String> {
        let mut table = String::new();
        let mut arrays: Vec<(String, usize)> = Vec::new();
        let mut last_key: Option<String> = None;
        for (i, raw) in self.text.lines().enumerate() {
            let text = raw.trim();
            let is_header = is_table_header(text);
            if is_header {
                let array = text.starts_with("[[");
                let name = text
                    .trim_start_matches('[')
                    .split(']')
                    .next()
                    .unwrap_or("")
                    .trim()
                    .to_owned();
                table = if array {
                    let count = match arrays.iter_mut().find(|(n, _)| *n == name) {
                        Some((_, c)) => {
                            *c += 1;
                            *c
                        }
                        None => {
                            arrays.push((name.clone(), 0));
                            0
                        }
                    };
                    format!("{name}[{count}]")
                } else {
                    // A sub-table of an array of tables keeps the element's index.
                    let mut qualified = name.clone();
                    for (n, c) in &arrays {
                        if let Some(rest) = name.strip_prefix(&format!("{n}.")) {
                            qualified = format!("{n}[{c}].{rest}");
                        }
                    }
                    qualified
                };
            }
            if is_header {
                last_key = None;
            } else if let Some((key, _)) = text.split_once('=')
                && !text.starts_with('#')
            {
                let key = key.trim().trim_matches('"');
                last_key = Some(if table.is_empty() {
                    key.to_owned()
                } else {
                    format!("{table}.{key}")
                });
            }
            if i + 1 == line {
                // A line inside a multi-line value belongs to the last key above it.
                return if is_header { Some(table) } else { last_key };
            }
        }
        None
    }
}

/// Whether a trimmed line is a table header (`[target]`, `[[drones]]`, `[utility.area]`)
/// rather than a row of a multi-line array (`[0.0, 1.0],`).
fn is_table_header(text: &str) -> bool {
    let inner = text.trim_start_matches('[');
    let Some(end) = inner.find(']') else {
        return false;
    };
    let name = inner[..end].trim();
    text.starts_with('[')
        && !text.contains('=')
        && name.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_' || c == '"')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '"' | ' '))
}

/// The field name of an element of an array of tables: `drones[2].vmax`.
pub(crate) fn indexed(array: &str, index: usize, field: &str) -> String {
    format!("{array}[{index}].{field}")
}

/// A finite number.
pub(crate) fn finite(doc: &Doc, value: &Spanned<f64>, field: &str) -> Result<f64> {
    let v = *value.get_ref();
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::input(
            doc.loc(value.span(), field),
            format!("{v} is not a finite number"),
        ))
    }
}

/// The largest magnitude of a scalar parameter, of a vector entry (a position, a
/// velocity) and of a time (`1e9`: metres, m/s, seconds, 1/s, m²/s³, ...): beyond it the
/// squares and products of the filters leave the range where `f64` keeps precision, and
/// such a value is a unit or typing error.
pub(crate) const MAX_MAGNITUDE: f64 = 1e9;
/// The smallest value of a parameter that must be `> 0` (`1e-9`: a standard deviation of
/// a nanometre, an interval of a nanosecond): its square must stay a normal `f64` far
/// from underflow (`1e-200` squared is 0).
pub(crate) const MIN_POSITIVE: f64 = 1e-9;
/// The largest magnitude of a matrix entry (`1e18`, a variance of `(1e9 m)²`).
pub(crate) const MAX_MATRIX_ENTRY: f64 = 1e18;

/// A finite number in `[MIN_POSITIVE, MAX_MAGNITUDE]` (so `> 0`).
pub(crate) fn positive(doc: &Doc, value: &Spanned<f64>, field: &str, unit: &str) -> Result<f64> {
    let v = finite(doc, value, field)?;
    if v <= 0.0 {
        Err(Error::input(
            doc.loc(value.span(), field),
            format!("{} must be > 0 {unit}", num(v)),
        ))
    } else if !(MIN_POSITIVE..=MAX_MAGNITUDE).contains(&v) {
        Err(Error::input(
            doc.loc(value.span(), field),
            format!(
                "{} is out of range: expected {MIN_POSITIVE:e} to {MAX_MAGNITUDE:e} {unit} \
                 (check the unit)",
                num(v)
            ),
        ))
    } else {
        Ok(v)
    }
}

/// A finite number `>= 0`.
pub(crate) fn non_negative(
    doc: &Doc,
    value: &Spanned<f64>,
    field: &str,
    unit: &str,
) -> Result<f64> {
    let v = finite(doc, value, field)?;
    if v < 0.0 {
        Err(Error::input(
            doc.loc(value.span(), field),
            format!("{} must be >= 0 {unit}", num(v)),
        ))
    } else if v > MAX_MAGNITUDE {
        Err(Error::input(
            doc.loc(value.span(), field),
            format!(
                "{} is out of range: expected at most {MAX_MAGNITUDE:e} {unit} (check the unit)",
                num(v)
            ),
        ))
    } else {
        Ok(v)
    }
}

/// A vector of exactly `R` finite numbers of magnitude at most `MAX_MAGNITUDE`.
pub(crate) fn vector<const R: usize>(
    doc: &Doc,
    value: &Spanned<Vec<f64>>,
    field: &str,
) -> Result<SVector<f64, R>> {
    let v = value.get_ref();
    let loc = || doc.loc(value.span(), field);
    if v.len() != R {
        return Err(Error::input(
            loc(),
            format!("expected {R} numbers, found {}", v.len()),
        ));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(Error::input(
            loc(),
            format!("entry {} is not a finite number", i + 1),
        ));
    }
    if let Some(i) = v.iter().position(|x| x.abs() > MAX_MAGNITUDE) {
        return Err(Error::input(
            loc(),
            format!(
                "entry {} = {} is out of range: expected a magnitude of at most \
                 {MAX_MAGNITUDE:e} (metres, m/s; check the unit)",
                i + 1,
                num(v[i])
            ),
        ));
    }
    Ok(SVector::<f64, R>::from_column_slice(v))
}

/// A matrix of exactly `R` rows of `C` finite numbers of magnitude at most
/// `MAX_MATRIX_ENTRY`, given as rows.
pub(crate) fn matrix<const R: usize, const C: usize>(
    doc: &Doc,
    value: &Spanned<Vec<Vec<f64>>>,
    field: &str,
) -> Result<SMatrix<f64, R, C>> {
    let rows = value.get_ref();
    let loc = || doc.loc(value.span(), field);
    if rows.len() != R {
        return Err(Error::input(
            loc(),
            format!(
                "expected a {R}x{C} matrix ({R} rows), found {} rows",
                rows.len()
            ),
        ));
    }
    for (i, row) in rows.iter().enumerate() {
        if row.len() != C {
            return Err(Error::input(
                loc(),
                format!(
                    "expected a {R}x{C} matrix: row {} has {} entries, expected {C}",
                    i + 1,
                    row.len()
                ),
            ));
        }
        if let Some(j) = row.iter().position(|x| !x.is_finite()) {
            return Err(Error::input(
                loc(),
                format!("entry ({}, {}) is not a finite number", i + 1, j + 1),
            ));
        }
        if let Some(j) = row.iter().position(|x| x.abs() > MAX_MATRIX_ENTRY) {
            return Err(Error::input(
                loc(),
                format!(
                    "entry ({}, {}) = {} is out of range: expected a magnitude of at most \
                     {MAX_MATRIX_ENTRY:e} (check the unit)",
                    i + 1,
                    j + 1,
                    num(row[j])
                ),
            ));
        }
    }
    Ok(SMatrix::<f64, R, C>::from_fn(|i, j| rows[i][j]))
}

/// A covariance matrix: `R x R`, finite, symmetric and positive semi-definite.
pub(crate) fn covariance<const R: usize>(
    doc: &Doc,
    value: &Spanned<Vec<Vec<f64>>>,
    field: &str,
) -> Result<SMatrix<f64, R, R>> {
    let m = matrix::<R, R>(doc, value, field)?;
    check_covariance(&m, "covariance").map_err(|e| {
        Error::input(
            doc.loc(value.span(), field),
            covariance_message(&e).unwrap_or_else(|| e.to_string()),
        )
    })?;
    Ok(m)
}

/// A one-line description of a covariance check failure without track-core's generic
/// matrix name (the field already names it).
pub(crate) fn covariance_message(e: &track_core::Error) -> Option<String> {
    match e {
        track_core::Error::NotPositiveSemiDefinite { min_eigenvalue, .. } => Some(format!(
            "not a covariance: not positive semi-definite (smallest eigenvalue {min_eigenvalue:e})"
        )),
        track_core::Error::NotSymmetric {
            row,
            col,
            asymmetry,
            ..
        } => Some(format!(
            "not a covariance: not symmetric (entries ({}, {}) and ({}, {}) differ by {asymmetry:e})",
            row + 1,
            col + 1,
            col + 1,
            row + 1
        )),
        track_core::Error::NotPositiveDefinite { .. } => Some("not positive definite".to_owned()),
        _ => None,
    }
}
