//! The `[wind]` section of a scenario (DESIGN.md, "Beyond the paper"): the mean wind, an
//! optional Ornstein-Uhlenbeck gust and an optional mean wind field on a grid.

use nalgebra::Vector2;
use serde::Deserialize;
use swarm_dyn::{DroneParams, Wind, WindGrid};
use toml::Spanned;

use crate::error::{Error, Result};
use crate::toml_input::{self, Doc};

/// The `[wind]` table as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct WindSection {
    velocity: Spanned<Vec<f64>>,
    gust_std: Option<Spanned<f64>>,
    gust_time: Option<Spanned<f64>>,
    grid: Option<Spanned<GridSection>>,
}

/// The `[wind.grid]` table as written: `nx x ny` node winds in row-major order.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct GridSection {
    origin: Spanned<Vec<f64>>,
    spacing: Spanned<Vec<f64>>,
    nx: Spanned<i64>,
    ny: Spanned<i64>,
    values: Spanned<Vec<Vec<f64>>>,
}

/// The wind of a scenario: the mean wind and gust acting on the drones, and an optional
/// mean wind field that replaces the uniform mean where given.
#[derive(Debug, Clone, PartialEq)]
pub struct WindSpec {
    /// The mean wind (m/s) and the gust.
    pub wind: Wind<2>,
    /// The mean wind field on a grid (m/s), if given.
    pub grid: Option<WindGrid>,
    /// The standard deviation (m/s, per axis) of the forecast error of the mean wind in
    /// the closed loop ([`MEAN_WIND_PRIOR_STD`] for a parsed scenario): the true mean
    /// wind of a mission is `velocity + δ`, `δ ~ N(0, forecast_std² I)` drawn from its
    /// seed, and the command centre's prior of it is `N(velocity, forecast_std² I)`.
    /// `0`: the mean wind is known. Must be finite and `>= 0`.
    pub forecast_std: f64,
}

/// The forecast error of the mean wind of a parsed scenario (m/s per axis, see
/// [`WindSpec::forecast_std`]): a forecast good to about 2 m/s, which the drones' own
/// fixes then refine.
pub const MEAN_WIND_PRIOR_STD: f64 = 2.0;

/// The default gust correlation time when `gust_time` is absent, seconds.
pub const DEFAULT_GUST_TIME: f64 = 10.0;

/// Validates the `[wind]` section against the drones (each must hold its position: its
/// `vmax`, the airspeed limit, above the fastest mean wind).
pub(crate) fn wind_spec(
    doc: &Doc,
    section: &WindSection,
    drones: &[(String, DroneParams)],
) -> Result<WindSpec> {
    let mean = toml_input::vector::<2>(doc, &section.velocity, "wind.velocity")?;
    let gust_std = match &section.gust_std {
        None => 0.0,
        Some(s) => toml_input::non_negative(doc, s, "wind.gust_std", "m/s")?,
    };
    let gust_time = match &section.gust_time {
        None => DEFAULT_GUST_TIME,
        Some(s) => toml_input::positive(doc, s, "wind.gust_time", "seconds")?,
    };
    let wind = Wind {
        mean,
        gust_std,
        gust_time,
    };
    wind.validate()
        .map_err(|e| Error::input(doc.table("wind"), e.to_string()))?;
    let grid = match &section.grid {
        None => None,
        Some(g) => Some(grid(doc, g)?),
    };
    let fastest = grid
        .as_ref()
        .map_or(0.0, WindGrid::max_speed)
        .max(mean.norm());
    if let Some((name, p)) = drones.iter().find(|(_, p)| p.vmax <= fastest) {
        let field = if grid.as_ref().is_some_and(|g| g.max_speed() > mean.norm()) {
            "wind.grid.values"
        } else {
            "wind.velocity"
        };
        let span = if field == "wind.velocity" {
            section.velocity.span()
        } else {
            section
                .grid
                .as_ref()
                .map_or(section.velocity.span(), |g| g.get_ref().values.span())
        };
        return Err(Error::input(
            doc.loc(span, field),
            format!(
                "a mean wind of {fastest} m/s is not below {name}'s airspeed limit vmax = {} \
                 m/s: {name} cannot hold its position",
                p.vmax
            ),
        ));
    }
    Ok(WindSpec {
        wind,
        grid,
        forecast_std: MEAN_WIND_PRIOR_STD,
    })
}

fn grid(doc: &Doc, g: &Spanned<GridSection>) -> Result<WindGrid> {
    let s = g.get_ref();
    let origin = toml_input::vector::<2>(doc, &s.origin, "wind.grid.origin")?;
    let spacing = toml_input::vector::<2>(doc, &s.spacing, "wind.grid.spacing")?;
    let count = |v: &Spanned<i64>, field: &str| -> Result<usize> {
        let n = *v.get_ref();
        if (2..=100_000).contains(&n) {
            Ok(n as usize)
        } else {
            Err(Error::input(
                doc.loc(v.span(), field),
                format!("{n} must be an integer from 2 to 100000 (nodes on the axis)"),
            ))
        }
    };
    let (nx, ny) = (count(&s.nx, "wind.grid.nx")?, count(&s.ny, "wind.grid.ny")?);
    let loc = || doc.loc(s.values.span(), "wind.grid.values");
    let mut values = Vec::with_capacity(s.values.get_ref().len());
    for (k, v) in s.values.get_ref().iter().enumerate() {
        if v.len() != 2 {
            return Err(Error::input(
                loc(),
                format!("node {} has {} numbers, expected [u, v]", k + 1, v.len()),
            ));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::input(loc(), format!("node {} is not finite", k + 1)));
        }
        values.push(Vector2::new(v[0], v[1]));
    }
    WindGrid::new(origin, spacing, nx, ny, values).map_err(|e| {
        let field = match e {
            swarm_dyn::Error::InvalidWindGrid { reason } if reason.contains("spacing") => {
                "wind.grid.spacing"
            }
            _ => "wind.grid.values",
        };
        let span = if field == "wind.grid.spacing" {
            s.spacing.span()
        } else {
            s.values.span()
        };
        Error::input(
            doc.loc(span, field),
            format!(
                "{e} (nx = {nx}, ny = {ny}: expected nx * ny = {} nodes)",
                nx * ny
            ),
        )
    })
}

/// The wind as `plan` sees it at the present: the scenario's mean wind known, the gust
/// now at its stationary law `N(0, σ² I)`; `None` without `[wind]`.
pub(crate) fn present_drift(
    scn: &crate::Scenario,
    models: &[swarm_dyn::PlanarDrone],
) -> Result<Option<swarm_dyn::WindDrift<2>>> {
    let (Some(spec), Some(model)) = (&scn.wind, models.first()) else {
        return Ok(None);
    };
    let windy = swarm_dyn::WindyDrone::new(model.clone(), spec.wind)
        .map_err(|e| Error::input(scn.field_location("wind.velocity"), e.to_string()))?;
    let m = &spec.wind.mean;
    let mean = nalgebra::DVector::from_vec(vec![m[0], m[1], 0.0, 0.0]);
    let s2 = spec.wind.gust_std * spec.wind.gust_std;
    let cov =
        nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![0.0, 0.0, s2, s2]));
    let drift = swarm_dyn::WindDrift::new(&windy, &mean, &cov)
        .map_err(|e| Error::input(scn.field_location("wind"), e.to_string()))?;
    Ok(Some(drift))
}
