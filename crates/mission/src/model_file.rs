//! The target model file `M.toml`: a continuous model discretised at the radar interval
//! (Van Loan), or the discrete matrices, plus the prior.

use std::path::Path;

use nalgebra::{Matrix2, Matrix2x4};
use serde::Deserialize;
use toml::Spanned;
use track_core::{
    ContinuousModel, Gaussian, IrregularModel, Iterations, LinearGaussian, Linearisation,
    RangeBearing, SigmaPoints, position_observation,
};

use crate::error::{Error, Result};
use crate::toml_input::{self, Doc};

/// The `[target]` table as written in a file (continuous or `[target.discrete]` form).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TargetSection {
    dt: Option<Spanned<f64>>,
    viscosity: Option<Spanned<f64>>,
    accel_psd: Option<Spanned<f64>>,
    meas_std: Option<Spanned<f64>>,
    prior_mean: Spanned<Vec<f64>>,
    prior_cov: Spanned<Vec<Vec<f64>>>,
    prior_time: Option<Spanned<f64>>,
    discrete: Option<DiscreteSection>,
    radar: Option<RadarSection>,
}

/// `[target.radar]`: a range-bearing radar at a known position (DESIGN.md, "Beyond the
/// paper").
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RadarSection {
    kind: Spanned<String>,
    position: Spanned<Vec<f64>>,
    range_std: Spanned<f64>,
    bearing_std: Spanned<f64>,
    /// A scenario's tracker: `"ekf"`, `"iekf"` or `"ukf"` (the default).
    #[serde(default)]
    filter: Option<Spanned<String>>,
    /// The UKF's sigma-point parameters (Wan and van der Merwe 2000), as `track --ukf-*`.
    #[serde(default)]
    ukf_alpha: Option<Spanned<f64>>,
    #[serde(default)]
    ukf_beta: Option<Spanned<f64>>,
    #[serde(default)]
    ukf_kappa: Option<Spanned<f64>>,
}

impl RadarSection {
    /// The first tracker key given (`filter` or a `ukf_*`), with its span.
    fn tracker_key(&self) -> Option<(&'static str, std::ops::Range<usize>)> {
        if let Some(f) = &self.filter {
            return Some(("filter", f.span()));
        }
        [
            ("ukf_alpha", &self.ukf_alpha),
            ("ukf_beta", &self.ukf_beta),
            ("ukf_kappa", &self.ukf_kappa),
        ]
        .into_iter()
        .find_map(|(name, v)| v.as_ref().map(|v| (name, v.span())))
    }
}

/// `[target.discrete]`: the matrices of `x_k = T x_{k-1} + φ_k`, `y_k = C x_k + M_k`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct DiscreteSection {
    transition: Spanned<Vec<Vec<f64>>>,
    process_cov: Spanned<Vec<Vec<f64>>>,
    observation: Spanned<Vec<Vec<f64>>>,
    obs_cov: Spanned<Vec<Vec<f64>>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelFile {
    target: TargetSection,
    /// The drones of `track --drone-fixes` (read by `ModelDrone::from_model_file`).
    #[serde(default)]
    #[allow(dead_code)]
    drones: Option<toml::Value>,
}

/// The continuous parameters of a target model (paper eq. 1-6, section II.B).
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousTarget {
    /// The radar interval `D`, seconds.
    pub dt: f64,
    /// The viscosity `g`, 1/s (0 for uniform motion).
    pub viscosity: f64,
    /// The white-acceleration density `q`, m²/s³ (`Σ_B = diag(0, 0, q, q)`).
    pub accel_psd: f64,
    /// The radar's standard deviation per position component, metres (`H = σ² I`).
    pub meas_std: f64,
    /// The continuous model `(A, Σ_B)`.
    pub model: ContinuousModel<f64, 4>,
}

/// A validated target model: the discrete model at the nominal interval, its continuous
/// form when given, and the prior of `x_0`.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetSpec {
    /// The discrete model `(T, Q, C, H)` at the nominal interval.
    pub model: LinearGaussian<f64, 4, 2>,
    /// The continuous form, when the file gave one (needed for `t,y1,y2` logs).
    pub continuous: Option<ContinuousTarget>,
    /// The prior `x_0 ~ N(m0, P0)`.
    pub prior: Gaussian<f64, 4>,
    /// The nominal interval, seconds, when known (`dt`).
    pub dt: Option<f64>,
    /// The time of the prior `x_0`, seconds, for timestamped logs (`prior_time`).
    pub prior_time: Option<f64>,
    /// The range-bearing radar of `[target.radar]`, when given: the fixes are then
    /// `(range, bearing)` and the observation of [`TargetSpec::model`] is not used (it
    /// holds the paper's `C = [I 0]` with `H = range_std² I`, a placeholder that only the
    /// dynamics are read from).
    pub radar: Option<RangeBearing<f64>>,
    /// The tracker of a scenario's range-bearing radar (`[target.radar]` keys `filter`,
    /// `ukf_alpha`, `ukf_beta`, `ukf_kappa`): by default the UKF with the default sigma
    /// points, [`crate::SCENARIO_LINEARISATION`]. A model file (`M.toml`) refuses the keys
    /// (`track` takes `--filter` and `--ukf-*`), so there it is always the default.
    pub radar_filter: Linearisation<f64>,
}

impl TargetSpec {
    /// Reads and validates a model file.
    ///
    /// # Errors
    ///
    /// [`Error::Read`] when the file cannot be read; [`Error::Input`] naming the line
    /// and field for a syntax error, an unknown or missing field, a matrix of the wrong
    /// size, a covariance that is not symmetric positive semi-definite, a parameter out
    /// of its domain or a mixture of the two forms.
    pub fn from_file(path: &Path) -> Result<Self> {
        let doc = Doc::read(path)?;
        Self::from_doc(&doc)
    }

    /// Reads a model from TOML text; `name` stands for the file in messages.
    ///
    /// # Errors
    ///
    /// As [`TargetSpec::from_file`].
    pub fn from_toml(name: &str, text: &str) -> Result<Self> {
        Self::from_doc(&Doc::from_text(name, text))
    }

    fn from_doc(doc: &Doc) -> Result<Self> {
        let file: ModelFile = doc.parse()?;
        if let Some((key, span)) = file
            .target
            .radar
            .as_ref()
            .and_then(RadarSection::tracker_key)
        {
            return Err(Error::input(
                doc.loc(span, &format!("target.radar.{key}")),
                format!(
                    "{key} chooses a scenario's tracker; in a model file give the filter on the \
                     command line instead (track --filter ekf|iekf|ukf --ukf-alpha A --ukf-beta B \
                     --ukf-kappa K)"
                ),
            ));
        }
        Self::from_section(doc, &file.target, "target")
    }

    /// An irregular-interval model for timestamped logs.
    ///
    /// # Errors
    ///
    /// [`Error::Input`] (naming `file`) when the model was given in discrete form only.
    pub(crate) fn irregular(&self, file: &Path) -> Result<IrregularModel<f64, 4, 2>> {
        let Some(c) = &self.continuous else {
            return Err(Error::input(
                crate::error::Location::file(file).with_field("t"),
                "a timestamped log (t,y1,y2) needs the model in continuous form \
                 (dt, viscosity, accel_psd, meas_std), not [target.discrete]",
            ));
        };
        Ok(IrregularModel::new(
            c.model.clone(),
            c.dt,
            *self.model.observation(),
            *self.model.obs_cov(),
        )?)
    }

    pub(crate) fn from_section(doc: &Doc, s: &TargetSection, table: &str) -> Result<Self> {
        let f = |name: &str| format!("{table}.{name}");
        let prior_mean = toml_input::vector::<4>(doc, &s.prior_mean, &f("prior_mean"))?;
        let prior_cov = toml_input::covariance::<4>(doc, &s.prior_cov, &f("prior_cov"))?;
        let prior = Gaussian::new(prior_mean, prior_cov)?;
        let dt = match &s.dt {
            Some(v) => Some(toml_input::positive(doc, v, &f("dt"), "seconds")?),
            None => None,
        };
        let prior_time = match &s.prior_time {
            Some(v) => {
                let t = toml_input::finite(doc, v, &f("prior_time"))?;
                if t.abs() > crate::Measurements::MAX_TIME {
                    return Err(Error::input(
                        doc.loc(v.span(), &f("prior_time")),
                        format!(
                            "{} s is out of range: expected a magnitude of at most {:e} s",
                            crate::error::num(t),
                            crate::Measurements::MAX_TIME
                        ),
                    ));
                }
                Some(t)
            }
            None => None,
        };
        match &s.discrete {
            Some(d) => {
                for (given, name) in [
                    (&s.viscosity, "viscosity"),
                    (&s.accel_psd, "accel_psd"),
                    (&s.meas_std, "meas_std"),
                ] {
                    if let Some(v) = given {
                        return Err(Error::input(
                            doc.loc(v.span(), &f(name)),
                            format!(
                                "give either the continuous form or [{table}.discrete], not both"
                            ),
                        ));
                    }
                }
                if s.radar.is_some() {
                    return Err(Error::input(
                        doc.table(&f("radar")),
                        format!(
                            "[{table}.radar] needs the continuous form of the model (dt, \
                             viscosity, accel_psd), not [{table}.discrete]"
                        ),
                    ));
                }
                let df = |name: &str| format!("{table}.discrete.{name}");
                let transition = toml_input::matrix::<4, 4>(doc, &d.transition, &df("transition"))?;
                let process_cov =
                    toml_input::covariance::<4>(doc, &d.process_cov, &df("process_cov"))?;
                let observation =
                    toml_input::matrix::<2, 4>(doc, &d.observation, &df("observation"))?;
                let obs_cov = toml_input::covariance::<2>(doc, &d.obs_cov, &df("obs_cov"))?;
                if nalgebra::Cholesky::new(obs_cov).is_none() {
                    return Err(Error::input(
                        doc.loc(d.obs_cov.span(), &df("obs_cov")),
                        "the measurement covariance must be positive definite",
                    ));
                }
                let model =
                    LinearGaussian::from_matrices(transition, process_cov, observation, obs_cov)?;
                Ok(Self {
                    model,
                    continuous: None,
                    prior,
                    dt,
                    prior_time,
                    radar: None,
                    radar_filter: crate::SCENARIO_LINEARISATION,
                })
            }
            None => {
                let need = |v: &Option<Spanned<f64>>, name: &str| -> Result<Spanned<f64>> {
                    v.clone().ok_or_else(|| {
                        Error::input(
                            doc.table(table).with_field(f(name)),
                            format!(
                                "missing field `{name}` (or give the model as [{table}.discrete])"
                            ),
                        )
                    })
                };
                let dt = dt.ok_or_else(|| {
                    Error::input(
                        doc.table(table).with_field(f("dt")),
                        format!("missing field `dt` (or give the model as [{table}.discrete])"),
                    )
                })?;
                let viscosity = match &s.viscosity {
                    Some(v) => toml_input::non_negative(doc, v, &f("viscosity"), "1/s")?,
                    None => 0.0,
                };
                let accel_psd = toml_input::non_negative(
                    doc,
                    &need(&s.accel_psd, "accel_psd")?,
                    &f("accel_psd"),
                    "m^2/s^3",
                )?;
                let radar_filter = match &s.radar {
                    Some(r) => radar_filter(doc, r, &f("radar"))?,
                    None => crate::SCENARIO_LINEARISATION,
                };
                let radar = match &s.radar {
                    Some(r) => {
                        if let Some(m) = &s.meas_std {
                            return Err(Error::input(
                                doc.loc(m.span(), &f("meas_std")),
                                format!(
                                    "give meas_std (a Cartesian radar) or [{table}.radar] \
                                     (range_std, bearing_std), not both"
                                ),
                            ));
                        }
                        Some(radar(doc, r, &f("radar"))?)
                    }
                    None => None,
                };
                // With a range-bearing radar the linear observation is a placeholder
                // (never used): the paper's C with the range's variance.
                let meas_std = match &radar {
                    Some(r) => r.range_std(),
                    None => toml_input::positive(
                        doc,
                        &need(&s.meas_std, "meas_std")?,
                        &f("meas_std"),
                        "metres",
                    )?,
                };
                let continuous = ContinuousModel::viscous(viscosity, accel_psd)?;
                let model = LinearGaussian::from_continuous(
                    &continuous,
                    dt,
                    position_observation::<f64, 4, 2>()?,
                    Matrix2::identity() * (meas_std * meas_std),
                )?;
                Ok(Self {
                    model,
                    continuous: Some(ContinuousTarget {
                        dt,
                        viscosity,
                        accel_psd,
                        meas_std,
                        model: continuous,
                    }),
                    prior,
                    dt: Some(dt),
                    prior_time,
                    radar,
                    radar_filter,
                })
            }
        }
    }

    /// Refuses a model with a range-bearing radar where only the linear radar is
    /// supported yet (`what` names the command or file kind in the message).
    ///
    /// # Errors
    ///
    /// [`Error::Input`] naming the table `{table}.radar` of `doc`.
    pub(crate) fn require_linear_radar(&self, doc: &Doc, table: &str, what: &str) -> Result<()> {
        if self.radar.is_some() {
            return Err(Error::input(
                doc.table(&format!("{table}.radar")),
                format!(
                    "{what} supports only the Cartesian radar (meas_std) so far, not a \
                     range-bearing [{table}.radar]"
                ),
            ));
        }
        Ok(())
    }

    /// Whether the observation is the paper's `C = [I 0]` (position only), which the
    /// planner and the figures assume (false with a range-bearing radar).
    pub fn observes_position(&self) -> bool {
        if self.radar.is_some() {
            return false;
        }
        position_observation::<f64, 4, 2>()
            .map(|c: Matrix2x4<f64>| c == *self.model.observation())
            .unwrap_or(false)
    }
}

/// The largest `bearing_std`, radians (π: a larger spread covers the whole circle, and
/// such a value is most likely given in degrees).
const MAX_BEARING_STD: f64 = std::f64::consts::PI;

/// A validated `[target.radar]`.
fn radar(doc: &Doc, r: &RadarSection, table: &str) -> Result<RangeBearing<f64>> {
    let f = |name: &str| format!("{table}.{name}");
    if r.kind.get_ref() != "range-bearing" {
        return Err(Error::input(
            doc.loc(r.kind.span(), &f("kind")),
            format!(
                "unknown radar kind `{}`: expected \"range-bearing\" (a Cartesian radar is \
                 given by meas_std without a radar table)",
                r.kind.get_ref()
            ),
        ));
    }
    let position = toml_input::vector::<2>(doc, &r.position, &f("position"))?;
    let range_std = toml_input::positive(doc, &r.range_std, &f("range_std"), "metres")?;
    let bearing_std = toml_input::positive(doc, &r.bearing_std, &f("bearing_std"), "radians")?;
    if bearing_std > MAX_BEARING_STD {
        return Err(Error::input(
            doc.loc(r.bearing_std.span(), &f("bearing_std")),
            format!(
                "{} rad is more than pi: bearing_std is in radians (not degrees), e.g. 0.01 \
                 for about 0.57 degrees",
                crate::error::num(bearing_std)
            ),
        ));
    }
    Ok(RangeBearing::new(
        [position[0], position[1]],
        range_std,
        bearing_std,
    )?)
}

/// The tracker chosen in a scenario's `[target.radar]`: `filter = "ekf" | "iekf" | "ukf"`
/// (default `"ukf"`) and, for the UKF only, `ukf_alpha`, `ukf_beta`, `ukf_kappa` with the
/// defaults and meanings of `track --ukf-*` (`α = 1, β = 2, κ = 0`; sigma-point keys
/// without `filter` imply the UKF, as the options imply `--filter ukf`). The IEKF takes
/// `track --filter iekf`'s stopping rule ([`track_core::Iterations::default`]).
fn radar_filter(doc: &Doc, r: &RadarSection, table: &str) -> Result<Linearisation<f64>> {
    let f = |name: &str| format!("{table}.{name}");
    let sigma = [
        ("ukf_alpha", &r.ukf_alpha),
        ("ukf_beta", &r.ukf_beta),
        ("ukf_kappa", &r.ukf_kappa),
    ];
    let kind = match &r.filter {
        None => "ukf",
        Some(v) => match v.get_ref().as_str() {
            k @ ("ekf" | "iekf" | "ukf") => k,
            other => {
                return Err(Error::input(
                    doc.loc(v.span(), &f("filter")),
                    format!("unknown filter `{other}`: expected \"ekf\", \"iekf\" or \"ukf\""),
                ));
            }
        },
    };
    if kind != "ukf"
        && let Some((name, Some(v))) = sigma.iter().find(|(_, v)| v.is_some())
    {
        return Err(Error::input(
            doc.loc(v.span(), &f(name)),
            format!("{name} applies to filter = \"ukf\" only, not to filter = \"{kind}\""),
        ));
    }
    Ok(match kind {
        "ekf" => Linearisation::Extended,
        "iekf" => Linearisation::Iterated(Iterations::default()),
        _ => {
            let d = SigmaPoints::default();
            let value = |v: &Option<Spanned<f64>>, default: f64| {
                v.as_ref().map_or(default, |v| *v.get_ref())
            };
            let points = SigmaPoints {
                alpha: value(&r.ukf_alpha, d.alpha),
                beta: value(&r.ukf_beta, d.beta),
                kappa: value(&r.ukf_kappa, d.kappa),
            };
            if let Err(e) = points.weights(4) {
                let name = match &e {
                    track_core::Error::InvalidParameter {
                        name: "ukf alpha", ..
                    } => "ukf_alpha",
                    track_core::Error::InvalidParameter {
                        name: "ukf beta", ..
                    } => "ukf_beta",
                    _ => "ukf_kappa",
                };
                let span = sigma
                    .iter()
                    .find(|(n, _)| *n == name)
                    .and_then(|(_, v)| v.as_ref().map(Spanned::span))
                    .unwrap_or_else(|| r.kind.span());
                return Err(Error::input(doc.loc(span, &f(name)), e.to_string()));
            }
            Linearisation::Unscented(points)
        }
    })
}
