//! Drone fix files (`track --drone-fixes F.csv`, `sample --drone-fixes F.csv`): what the
//! drones' sensors reported about the target, read against the drones of the model file,
//! and turned into the fusion's per-step sensor fixes.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix2, Vector2};
use serde::Deserialize;
use swarm_dyn::{DroneSensor, RangeSensor};
use toml::Spanned;
use track_core::{Fix, SensorFix};

use crate::error::{Error, Location, Result};
use crate::measurements::Measurements;
use crate::toml_input::Doc;

/// A drone of the model file (`[[drones]]` in `M.toml`): its name and its sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelDrone {
    /// The name rows of a drone fix file refer to it by (or by its 1-based index).
    pub name: String,
    /// The range-scaled sensor of `[drones.sensor]`: its `σ(d)` gives each fix's
    /// relative covariance.
    pub sensor: RangeSensor,
}

#[derive(Debug, Clone, Deserialize)]
struct DronesFile {
    #[serde(default)]
    drones: Vec<DroneTable>,
}

#[derive(Debug, Clone, Deserialize)]
struct DroneTable {
    name: Spanned<String>,
    sensor: Option<crate::scenario::SensorSection>,
}

impl ModelDrone {
    /// The `[[drones]]` tables of a model file (none when it has none).
    ///
    /// # Errors
    ///
    /// [`Error::Read`] when the file cannot be read; [`Error::Input`] naming the line and
    /// field for a drone without `[drones.sensor]`, a bad sensor value (as in a
    /// scenario), an empty or repeated name.
    pub fn from_model_file(path: &Path) -> Result<Vec<Self>> {
        let doc = Doc::read(path)?;
        Self::from_doc(&doc)
    }

    /// [`ModelDrone::from_model_file`] from TOML text; `name` stands for the file.
    ///
    /// # Errors
    ///
    /// As [`ModelDrone::from_model_file`].
    pub fn from_toml(name: &str, text: &str) -> Result<Vec<Self>> {
        Self::from_doc(&Doc::from_text(name, text))
    }

    fn from_doc(doc: &Doc) -> Result<Vec<Self>> {
        let file: DronesFile = doc.parse()?;
        let mut out: Vec<Self> = Vec::with_capacity(file.drones.len());
        for (i, d) in file.drones.iter().enumerate() {
            let field = crate::toml_input::indexed("drones", i, "name");
            let name = d.name.get_ref().trim().to_string();
            if name.is_empty() || name.parse::<usize>().is_ok() {
                return Err(Error::input(
                    doc.loc(d.name.span(), &field),
                    "a drone's name must be non-empty and not a number (rows may refer to \
                     drones by their 1-based index)",
                ));
            }
            if out.iter().any(|o| o.name == name) {
                return Err(Error::input(
                    doc.loc(d.name.span(), &field),
                    format!("two drones are named '{name}'"),
                ));
            }
            let Some(s) = &d.sensor else {
                return Err(Error::input(
                    doc.loc(
                        d.name.span(),
                        &crate::toml_input::indexed("drones", i, "sensor"),
                    ),
                    "a drone of the model file needs a [drones.sensor] (range_std0, \
                     range_scale): its fixes' covariance comes from it",
                ));
            };
            out.push(Self {
                name,
                sensor: crate::scenario::sensor(doc, s, i)?,
            });
        }
        Ok(out)
    }
}

/// The drone fixes of a log, per radar step: `steps[k - 1]` holds the sensor fixes of
/// step `k`, in the file's order.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneFixes {
    /// The file they came from.
    pub source: PathBuf,
    /// The fixes of each step `1..=n`.
    pub steps: Vec<Vec<SensorFix<f64, 2>>>,
    /// The line of each fix (parallel to `steps`).
    pub lines: Vec<Vec<usize>>,
}

/// The columns of a drone fix file.
const COLUMNS: [&str; 7] = ["k", "drone", "z1", "z2", "drone_x", "drone_y", "drone_std"];

impl DroneFixes {
    /// The number of fixes in all.
    pub fn len(&self) -> usize {
        self.steps.iter().map(Vec::len).sum()
    }

    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Reads a drone fix file for a radar log of `meas.len()` steps and the model's
    /// `drones`.
    ///
    /// # Errors
    ///
    /// As [`DroneFixes::parse`], and [`Error::Read`] when the file cannot be read.
    pub fn read(path: &Path, drones: &[ModelDrone], meas: &Measurements) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &text, drones, meas.len())
    }

    /// Parses a drone fix file: the header `k,drone,z1,z2,drone_x,drone_y,drone_std`
    /// (columns in any order), one row per fix a drone reported.
    ///
    /// `k` is the radar step (`1..=n`), non-decreasing; `drone` a drone of the model
    /// file, by name or 1-based index, at most once per step; `z1,z2` the target's
    /// position relative to the drone as its sensor measured it, metres; `drone_x,
    /// drone_y` the drone's own position estimate and `drone_std` its standard deviation
    /// per axis, metres (`>= 0`). The fused fix is
    ///
    /// ```text
    /// y = (drone_x, drone_y) + (z1, z2),   cov = σ(|z|)² I + drone_std² I
    /// ```
    ///
    /// with `σ` the drone's sensor (`DroneSensor::fix_cov` at the drone's estimate: what
    /// the closed loop's drones report, `docs/drone-sensors.md`). A step without rows has
    /// no drone fix. Blank lines and `#` lines are skipped.
    ///
    /// # Errors
    ///
    /// [`Error::Input`] naming the file, the line and the column for a wrong header, a
    /// wrong number of values, a value that is not a finite number (or out of
    /// `±Measurements::MAX_POSITION`), a negative `drone_std`, a `k` outside `1..=n` or
    /// smaller than the row before, an unknown drone, a drone twice in one step, and a
    /// covariance that is not positive definite.
    pub fn parse(path: &Path, text: &str, drones: &[ModelDrone], n: usize) -> Result<Self> {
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
        let mut index = [0usize; 7];
        for (slot, want) in index.iter_mut().zip(COLUMNS) {
            *slot = names.iter().position(|c| *c == want).ok_or_else(|| {
                Error::input(
                    Location::file(path).at_line(hline).with_field(want),
                    format!(
                        "the header `{header}` has no column `{want}`: expected `{}`",
                        COLUMNS.join(",")
                    ),
                )
            })?;
        }
        if let Some(extra) = names.iter().find(|c| !COLUMNS.contains(c)) {
            return Err(Error::input(
                Location::file(path).at_line(hline).with_field(*extra),
                format!("unknown column `{extra}`: expected `{}`", COLUMNS.join(",")),
            ));
        }
        let by_name: HashMap<&str, usize> = drones
            .iter()
            .enumerate()
            .map(|(i, d)| (d.name.as_str(), i))
            .collect();
        let mut steps = vec![Vec::new(); n];
        let mut lines = vec![Vec::new(); n];
        let mut seen: Vec<usize> = Vec::new();
        let mut last_k = 0usize;
        for (line, row) in rows {
            let values: Vec<&str> = row.split(',').map(|s| s.trim().trim_matches('"')).collect();
            if values.len() != names.len() {
                return Err(Error::input(
                    Location::file(path).at_line(line),
                    format!(
                        "expected {} comma-separated values (as the header), found {}",
                        names.len(),
                        values.len()
                    ),
                ));
            }
            let value = |c: usize| values[index[c]];
            let k: usize = value(0)
                .parse()
                .ok()
                .filter(|&k| (1..=n).contains(&k))
                .ok_or_else(|| {
                    Error::input(
                        loc(line, "k"),
                        format!(
                            "`{}` is not a radar step in 1..={n} (the radar log's steps)",
                            value(0)
                        ),
                    )
                })?;
            if k < last_k {
                return Err(Error::input(
                    loc(line, "k"),
                    format!("k = {k} comes after k = {last_k}: rows must be in step order"),
                ));
            }
            if k != last_k {
                seen.clear();
            }
            last_k = k;
            let name = value(1);
            let drone = match name.parse::<usize>() {
                Ok(i) if (1..=drones.len()).contains(&i) => Some(i - 1),
                Ok(_) => None,
                Err(_) => by_name.get(name).copied(),
            };
            let Some(drone) = drone else {
                let known: Vec<&str> = drones.iter().map(|d| d.name.as_str()).collect();
                return Err(Error::input(
                    loc(line, "drone"),
                    if known.is_empty() {
                        format!(
                            "unknown drone `{name}`: the model file has no [[drones]] \
                             (each with a name and a [drones.sensor])"
                        )
                    } else {
                        format!(
                            "unknown drone `{name}`: the model file's drones are {} (or their \
                             1-based index)",
                            known.join(", ")
                        )
                    },
                ));
            };
            if seen.contains(&drone) {
                return Err(Error::input(
                    loc(line, "drone"),
                    format!(
                        "drone `{}` has two fixes at k = {k} (one per drone and step)",
                        drones[drone].name
                    ),
                ));
            }
            seen.push(drone);
            let number = |c: usize| -> Result<f64> {
                let v = value(c);
                match v.parse::<f64>() {
                    Ok(x) if x.is_finite() && x.abs() <= Measurements::MAX_POSITION => Ok(x),
                    _ => Err(Error::input(
                        loc(line, COLUMNS[c]),
                        format!(
                            "`{v}` is not a finite number of metres within ±{:e}",
                            Measurements::MAX_POSITION
                        ),
                    )),
                }
            };
            let z = Vector2::new(number(2)?, number(3)?);
            let at = Vector2::new(number(4)?, number(5)?);
            let std = number(6)?;
            if std < 0.0 {
                return Err(Error::input(
                    loc(line, "drone_std"),
                    format!("{std}: a standard deviation must be >= 0 metres"),
                ));
            }
            let y = at + z;
            let cov = DroneSensor::<2>::fix_cov(
                &drones[drone].sensor,
                &at,
                &(Matrix2::identity() * (std * std)),
                &y,
            );
            let fix = SensorFix::new(Fix::full(y), cov).map_err(|e| {
                Error::input(
                    loc(line, "z1"),
                    format!("the fix's covariance is not usable ({e})"),
                )
            })?;
            steps[k - 1].push(fix);
            lines[k - 1].push(line);
        }
        Ok(Self {
            source: path.to_path_buf(),
            steps,
            lines,
        })
    }
}
