//! Known commands of the target (`track --commands U.csv`, issue 14): an acceleration
//! command per fix step, held over the interval into the step (zero-order hold), turned
//! into the inputs `b_k = F_k u_k` of the batch filter, smoother and forecast.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix4x2, SVector, Vector2};
use track_core::ControlInputs;

use crate::error::{Error, Location, Result};
use crate::measurements::{Measurements, TimeAxis};
use crate::model_file::TargetSpec;

/// The columns of a command file, in this order.
const COLUMNS: [&str; 3] = ["k", "u1", "u2"];

/// The largest command component accepted, m/s² (far beyond any vehicle; a larger value
/// is a unit error, and would overflow the filter's means).
pub const MAX_COMMAND: f64 = 1e9;

/// The commands of a command file: `commands[k - 1] = u_k`, `k = 1..N`, with `N` the
/// number of fixes `n` (the forecast then carries no command) or `n + H` (the forecast's
/// steps carry theirs).
#[derive(Debug, Clone, PartialEq)]
pub struct Commands {
    /// The file they came from.
    pub source: PathBuf,
    /// The commands `u_1 .. u_N`, m/s² per position axis.
    pub commands: Vec<Vector2<f64>>,
    /// The line of each command (parallel to `commands`).
    pub lines: Vec<usize>,
}

impl Commands {
    /// Reads a command file for `n` fixes and a forecast of `horizon` steps.
    ///
    /// # Errors
    ///
    /// As [`Commands::parse`], and [`Error::Read`] when the file cannot be read.
    pub fn read(path: &Path, n: usize, horizon: usize) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &text, n, horizon)
    }

    /// Parses a command file: the header `k,u1,u2`, then one row per step `k = 1, 2, ..`
    /// in order, `u1,u2` the acceleration command (m/s²) on each position axis held from
    /// the fix before step `k` (or the prior) to fix `k`. The rows cover the `n` fixes,
    /// `k = 1..n`, or the fixes and the forecast, `k = 1..n + horizon`. Blank lines and
    /// `#` lines are skipped.
    ///
    /// # Errors
    ///
    /// [`Error::Input`] naming the file, the line and the field for a header that is not
    /// `k,u1,u2`, a wrong number of values, a `k` that is not the next step (a missing
    /// step, a repeated one or one out of order), a `u1` or `u2` that is not a finite
    /// number within `±MAX_COMMAND`, and a number of rows that is neither `n` nor
    /// `n + horizon`.
    pub fn parse(path: &Path, text: &str, n: usize, horizon: usize) -> Result<Self> {
        let loc = |line: usize, field: &str| Location::file(path).at_line(line).with_field(field);
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut rows = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let Some((hline, header)) = rows.next() else {
            return Err(Error::input(
                Location::file(path),
                format!("empty file: expected the header `{}`", COLUMNS.join(",")),
            ));
        };
        let names: Vec<&str> = header
            .split(',')
            .map(|s| s.trim().trim_matches('"'))
            .collect();
        if names != COLUMNS {
            // The first column that is not the expected one (or the first missing one).
            let field = names
                .iter()
                .zip(COLUMNS)
                .find(|(got, want)| *got != want)
                .map(|(_, want)| want)
                .or_else(|| COLUMNS.get(names.len()).copied())
                .unwrap_or("header");
            return Err(Error::input(
                loc(hline, field),
                format!(
                    "the header is `{header}`: expected `{}` (one command per fix step)",
                    COLUMNS.join(",")
                ),
            ));
        }
        let most = n + horizon;
        let mut commands = Vec::with_capacity(most);
        let mut lines = Vec::with_capacity(most);
        for (line, row) in rows {
            let cells: Vec<&str> = row.split(',').map(str::trim).collect();
            if cells.len() != COLUMNS.len() {
                return Err(Error::input(
                    loc(line, "k"),
                    format!(
                        "{} values: expected 3 (`{}`)",
                        cells.len(),
                        COLUMNS.join(",")
                    ),
                ));
            }
            let want = commands.len() + 1;
            let k: usize = cells[0].parse().map_err(|_| {
                Error::input(
                    loc(line, "k"),
                    format!("`{}` is not a step number (expected {want})", cells[0]),
                )
            })?;
            if k != want {
                let message = if k == 0 {
                    "step 0: the steps count from 1 (the prior is x_0)".to_owned()
                } else if k + 1 == want {
                    format!("step {k} repeats line {}", lines[k - 1])
                } else if k < want {
                    format!("step {k} is out of order: the rows go k = 1, 2, .. (expected {want})")
                } else if want > most {
                    format!("step {k} is past the last one a command applies to ({most})")
                } else {
                    format!(
                        "no command for step {want} (rows k = 1, 2, .. one per step; 0,0 for none)"
                    )
                };
                return Err(Error::input(loc(line, "k"), message));
            }
            if k > most {
                return Err(Error::input(
                    loc(line, "k"),
                    format!(
                        "step {k} is past the last one a command applies to: {n} fixes and a \
                         forecast of {horizon} steps ({most})"
                    ),
                ));
            }
            let mut u = Vector2::zeros();
            for (i, field) in ["u1", "u2"].into_iter().enumerate() {
                let cell = cells[i + 1];
                let v: f64 = cell.parse().map_err(|_| {
                    Error::input(loc(line, field), format!("`{cell}` is not a number"))
                })?;
                if !v.is_finite() || v.abs() > MAX_COMMAND {
                    return Err(Error::input(
                        loc(line, field),
                        format!(
                            "{cell}: a command must be finite and within ±{MAX_COMMAND:e} m/s²"
                        ),
                    ));
                }
                u[i] = v;
            }
            commands.push(u);
            lines.push(line);
        }
        let found = commands.len();
        if found != n && found != most {
            let location = match lines.last() {
                Some(&line) => loc(line, "k"),
                None => Location::file(path).with_field("k"),
            };
            return Err(Error::input(
                location,
                format!(
                    "commands for steps 1..{found}: expected one per fix (1..{n}){}",
                    if horizon > 0 {
                        format!(", or for the fixes and the forecast (1..{most})")
                    } else {
                        String::new()
                    }
                ),
            ));
        }
        Ok(Self {
            source: path.to_path_buf(),
            commands,
            lines,
        })
    }

    /// The inputs `b_k = F_k u_k` of the commands on `spec`'s continuous target for the
    /// log `meas` (prior at `prior_time` for a `t` log): `F_k = ∫_0^{D_k} exp(A s) ds [0; I]`
    /// over the interval `D_k` into step `k` (DESIGN.md, paper eq. 8: an acceleration held
    /// over the interval), `D_k = dt` for a `k` log and for the forecast's steps.
    ///
    /// # Errors
    ///
    /// [`Error::Input`] naming the model file's `target.discrete` for a model without a
    /// continuous form (its `A` gives `F`); the library's errors otherwise.
    pub fn inputs(
        &self,
        spec: &TargetSpec,
        meas: &Measurements,
        prior_time: Option<f64>,
        model_file: &Path,
    ) -> Result<ControlInputs<f64, 4>> {
        let Some(c) = &spec.continuous else {
            return Err(Error::input(
                Location::file(model_file).with_field("target.discrete"),
                format!(
                    "{}: commands need the model in continuous form (dt, viscosity, \
                     accel_psd, meas_std): F = ∫ exp(A s) ds [0; I] comes from its A",
                    self.source.display()
                ),
            ));
        };
        let b = acceleration_input();
        let nominal = c.model.input_integral(c.dt)? * b;
        let mut effects: Vec<SVector<f64, 4>> = match (&meas.axis, prior_time) {
            (TimeAxis::Times(times), Some(t0)) => {
                let irregular = spec.irregular(&meas.source)?;
                let measured =
                    irregular.inputs_for_times(t0, times, &b, &self.commands[..n_of(meas)])?;
                measured.effects().to_vec()
            }
            _ => self.commands[..n_of(meas)]
                .iter()
                .map(|u| nominal * u)
                .collect(),
        };
        effects.extend(self.commands[n_of(meas)..].iter().map(|u| nominal * u));
        Ok(ControlInputs::from_effects(effects)?)
    }

    /// Whether the forecast's steps carry commands (`N = n + H`).
    pub fn covers_forecast(&self, n: usize) -> bool {
        self.commands.len() > n
    }
}

fn n_of(meas: &Measurements) -> usize {
    meas.len()
}

/// `B_u = [0; I]`: the command is an acceleration of each position axis.
pub fn acceleration_input() -> Matrix4x2<f64> {
    Matrix4x2::new(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
}
