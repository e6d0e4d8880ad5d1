//! Scenario files (TOML): the target, the drones, the utility, the planner and the
//! mission, with an embedded paper-like default.

use std::path::Path;

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use serde::Deserialize;
use swarm_dyn::{DroneParams, DroneSensor, PlanarDrone, RangeSensor};
use toml::Spanned;
use track_core::{Gaussian, Observation};
use utility::{
    AreaSettings, AreaSurveillance, ClosestDrone, Discount, Edge, FixModel, InformationUtility,
    Kernel, KernelShape, RadiusTiers, TierSettings, Utility, WeightedSum, radar_only_position_covs,
};

use crate::error::{Error, Location, Result};
use crate::model_file::{TargetSection, TargetSpec};
use crate::sample::{SampleSettings, SamplerKind};
use crate::toml_input::{self, Doc};

/// The embedded paper-like scenario (three drones at different distances, horizon 6),
/// used when `swarm-mission` runs without arguments.
pub const DEFAULT_SCENARIO: &str = include_str!("default_scenario.toml");

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: Option<String>,
    seed: Option<u64>,
    history: Option<Spanned<Count>>,
    mission_steps: Option<Spanned<Count>>,
    horizon: Spanned<Count>,
    horizon_mode: Option<Spanned<String>>,
    fix_loss: Option<Spanned<f64>>,
    drone_fix_loss: Option<Spanned<f64>>,
    rendezvous_radius: Option<Spanned<f64>>,
    target: Option<TargetSection>,
    targets: Option<Spanned<Vec<TargetSection>>>,
    detections: Option<crate::associate::DetectionsSection>,
    area: Option<crate::associate::AreaSection>,
    tracks: Option<crate::associate::TracksSection>,
    drones: Spanned<Vec<DroneSection>>,
    utility: Option<UtilitySection>,
    planner: Option<PlannerSection>,
    sampler: Option<SamplerSection>,
    wind: Option<crate::wind_input::WindSection>,
    airspace: Option<crate::airspace_input::AirspaceSection>,
}

/// A count as written in a file: an integer, or a float with an integral value (`1e8`,
/// as people write large numbers).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(untagged)]
enum Count {
    Int(i64),
    Float(f64),
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct DroneSection {
    name: Option<String>,
    position: Spanned<Vec<f64>>,
    velocity: Option<Spanned<Vec<f64>>>,
    position_std: Option<Spanned<f64>>,
    velocity_std: Option<Spanned<f64>>,
    viscosity: Option<Spanned<f64>>,
    vmax: Option<Spanned<f64>>,
    accel_psd: Option<Spanned<f64>>,
    fix_std: Option<Spanned<f64>>,
    sensor: Option<SensorSection>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SensorSection {
    range_std0: Spanned<f64>,
    range_scale: Spanned<f64>,
    p_detect: Option<Spanned<f64>>,
    max_range: Option<Spanned<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct InformationSection {
    combine: Option<Spanned<String>>,
    weight: Option<Spanned<f64>>,
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct UtilitySection {
    kind: Option<Spanned<String>>,
    kernel: Option<Spanned<String>>,
    length_scale: Option<Spanned<f64>>,
    discount: Option<Spanned<f64>>,
    edge_width: Option<Spanned<f64>>,
    tiers: Option<TiersSection>,
    area: Option<AreaSection>,
    information: Option<InformationSection>,
    over_targets: Option<Spanned<String>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct TiersSection {
    inner_radius: Option<Spanned<f64>>,
    outer_radius: Option<Spanned<f64>>,
    inner_weight: Option<Spanned<f64>>,
    outer_weight: Option<Spanned<f64>>,
    inner_cap: Option<Spanned<Count>>,
    outer_cap: Option<Spanned<Count>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct AreaSection {
    close_radius: Option<Spanned<f64>>,
    close_weight: Option<Spanned<f64>>,
    standoff_radius: Option<Spanned<f64>>,
    band_half_width: Option<Spanned<f64>>,
    band_weight: Option<Spanned<f64>>,
    band_cap: Option<Spanned<Count>>,
    /// Issue 15: the area-by-bearing option (`docs/model.md`, "Area by bearing").
    by_bearing: Option<Spanned<bool>>,
    bearing_sectors: Option<Spanned<Count>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlannerSection {
    scenarios: Option<Spanned<Count>>,
    drone_noise: Option<bool>,
    max_evaluations: Option<Spanned<Count>>,
    initial_step: Option<Spanned<f64>>,
    min_step: Option<Spanned<f64>>,
    enumeration_limit: Option<Spanned<Count>>,
    warm_start: Option<Spanned<String>>,
    speed_limit: Option<Spanned<String>>,
    wind_aware: Option<bool>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct SamplerSection {
    kind: Option<Spanned<String>>,
    chains: Option<Spanned<Count>>,
    warmup: Option<Spanned<Count>>,
    draws: Option<Spanned<Count>>,
}

/// One drone of a scenario: its model parameters and the belief of its start state.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneSpec {
    /// A name for tables and figures.
    pub name: String,
    /// The physical parameters (the interval is the target's `dt`).
    pub params: DroneParams,
    /// The belief of the start state `(p1, p2, v1, v2)`; the true start is drawn from it.
    pub start: Gaussian<f64, 4>,
    /// The drone's own sensor (`[drones.sensor]`); `None`: the drone only flies (the
    /// paper's case).
    pub sensor: Option<RangeSensor>,
}

/// The three utilities of the paper (section III), and the information utility of the
/// drones' sensors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UtilityKind {
    /// Closest drone (eq. 10).
    Closest,
    /// Radius tiers (eq. 11).
    Tiers,
    /// Area surveillance.
    Area,
    /// The expected reduction of the target's position uncertainty by the drones'
    /// sensors (`utility::InformationUtility`), optionally plus a weighted paper utility
    /// (`[utility.information]`). Needs at least one `[drones.sensor]`.
    Information,
}

impl UtilityKind {
    /// The paper's three, in the paper's order (the default run plans with each; the
    /// information utility is not among them).
    pub const ALL: [UtilityKind; 3] = [UtilityKind::Closest, UtilityKind::Tiers, UtilityKind::Area];

    /// The name used in files.
    pub fn name(self) -> &'static str {
        match self {
            UtilityKind::Closest => "closest",
            UtilityKind::Tiers => "tiers",
            UtilityKind::Area => "area",
            UtilityKind::Information => "information",
        }
    }

    /// A label for figures and tables.
    pub fn label(self) -> &'static str {
        match self {
            UtilityKind::Closest => "closest drone (eq. 10)",
            UtilityKind::Tiers => "radius tiers (eq. 11)",
            UtilityKind::Area => "area surveillance",
            UtilityKind::Information => "information gain",
        }
    }

    /// The index of the kind's random sub-streams ([`crate::Stream::Plans`] + index):
    /// the paper's three keep 0, 1, 2.
    pub(crate) fn stream_index(self) -> u64 {
        match self {
            UtilityKind::Closest => 0,
            UtilityKind::Tiers => 1,
            UtilityKind::Area => 2,
            UtilityKind::Information => 3,
        }
    }
}

/// A utility as the planner uses it: any of the three behind one type.
pub type BoxedUtility = Box<dyn Utility<2> + Send + Sync>;

/// The utility settings of a scenario: the kind used by `plan` and `run`, and the
/// parameters of all three (the default run plans with each).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UtilitySpec {
    /// The utility of `plan` and `run`.
    pub kind: UtilityKind,
    /// The distance map `F`.
    pub kernel: Kernel,
    /// The parameters of the radius tiers.
    pub tiers: TierSettings,
    /// The parameters of the area surveillance.
    pub area: AreaSettings,
    /// `[utility.area] by_bearing = true`: the area utility's band drones count only as
    /// far as their bearings from the target are `2π / N` apart, `N` =
    /// `bearing_sectors` (`utility::AreaSurveillance::with_bearing_sectors`); `None`:
    /// the paper's band count.
    pub area_bearing_sectors: Option<usize>,
    /// The discount of the mission utility.
    pub discount: Discount,
    /// `[utility.information]`: the paper utility added to the information utility and
    /// its weight (`combine`, `weight`); `None`: the information utility alone.
    pub information_plus: Option<(UtilityKind, f64)>,
}

impl UtilitySpec {
    /// The paper utility of `kind`.
    ///
    /// # Errors
    ///
    /// The utility's validation ([`Error::Utility`]); never for a parsed scenario.
    /// [`Error::Unsupported`] for [`UtilityKind::Information`], which needs the drones and
    /// the target's belief: [`Scenario::build_utility`] builds it.
    pub fn build(&self, kind: UtilityKind) -> Result<BoxedUtility> {
        Ok(match kind {
            UtilityKind::Closest => Box::new(ClosestDrone::new(self.kernel)),
            UtilityKind::Tiers => Box::new(RadiusTiers::new(self.kernel, self.tiers)?),
            UtilityKind::Area => {
                let area = AreaSurveillance::new(self.kernel, self.area)?;
                Box::new(match self.area_bearing_sectors {
                    Some(n) => area.with_bearing_sectors(n)?,
                    None => area,
                })
            }
            UtilityKind::Information => {
                return Err(Error::Unsupported {
                    flag: "utility.kind = \"information\"",
                    reason: "the information utility needs the drones and the target's belief: \
                             build it with Scenario::build_utility",
                });
            }
        })
    }
}

/// What a drone's sensor would report (the information utility's fix model): the
/// range-scaled sensor's detection probability and the covariance `R_rel + P_d` of the
/// absolute fix, `P_d = fix_std² I` the drone's own navigation fix (the closed loop forms
/// the sensor fix from it, see `docs/drone-sensors.md`). A drone without a sensor never
/// detects.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SensorLook {
    sensor: Option<RangeSensor>,
    nav_cov: Matrix2<f64>,
}

impl FixModel<2> for SensorLook {
    fn look(&self, drone: &Vector2<f64>, target: &Vector2<f64>) -> (f64, Matrix2<f64>) {
        match &self.sensor {
            None => (0.0, Matrix2::identity()),
            Some(s) => {
                let r = DroneSensor::<2>::response(s, drone, target);
                (r.p_detect, r.relative_cov + self.nav_cov)
            }
        }
    }
}

/// The planner settings of a scenario (the budget of the seed and the hill-climb).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerSpec {
    /// The planner.
    pub planner: planner::SeedAndClimb,
    /// How the expected utility is estimated.
    pub evaluation: planner::EvaluationSettings,
    /// The drones' admissible commands (`[planner] speed_limit`): the paper's fixed disc
    /// `|u| <= g Vmax` (`"disc"`, the default) or the exact disc that moves with the
    /// velocity (`"exact"`, see `swarm_dyn::SpeedLimitKind`).
    pub speed_limit: swarm_dyn::SpeedLimitKind,
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// A name for the report.
    pub name: String,
    /// The one seed every random stream derives from.
    pub seed: u64,
    /// The radar intervals tracked before the present `t_p` (`n`).
    pub history: usize,
    /// The closed-loop intervals of `run`.
    pub mission_steps: usize,
    /// The planning horizon `T`.
    pub horizon: usize,
    /// Sliding or shrinking horizon in the closed loop.
    pub horizon_mode: planner::HorizonMode,
    /// The probability that a target fix is lost.
    pub fix_loss: f64,
    /// The probability that a drone's own fix is lost.
    pub drone_fix_loss: f64,
    /// A drone within this distance of the target (metres) is at a rendezvous.
    pub rendezvous_radius: f64,
    /// The target model (continuous form) and the prior of `x_0`.
    pub target: TargetSpec,
    /// The drones.
    pub drones: Vec<DroneSpec>,
    /// The utilities.
    pub utility: UtilitySpec,
    /// The planner.
    pub planner: PlannerSpec,
    /// The Gibbs sampler of the report's Fig. 2 analogue.
    pub sampler: SampleSettings,
    /// Where the size fields (`horizon`, `planner.scenarios`, `drones`, ...) are in the
    /// file, for messages about [`crate::Limits`].
    pub(crate) locations: Vec<(&'static str, Location)>,
    /// The wind (`[wind]`); `None`: still air, the paper's case.
    pub wind: Option<crate::wind_input::WindSpec>,
    /// `[planner] wind_aware` (default `true`): plan in the estimated wind; `false` plans
    /// as if the air were still (the baseline).
    pub wind_aware: bool,
    /// The no-fly zones (`[[airspace.no_fly]]`); empty: open airspace, the paper's case.
    pub no_fly: planner::NoFlyZones,
    /// The separation between drones (`[airspace] separation`); the default (no
    /// section) lets drones pass through each other, the paper's case.
    pub airspace: crate::airspace_input::AirspaceSpec,
    /// Several targets (`[[targets]]`, issue 19): `None` for `[target]`, the paper's
    /// case. With it, [`Scenario::target`] is the first of them.
    pub multi: Option<crate::multi_mission::TargetsSpec>,
}

impl Scenario {
    /// The embedded paper-like scenario.
    ///
    /// # Errors
    ///
    /// Never in a released build (a test parses it).
    pub fn paper() -> Result<Self> {
        Self::from_toml("<embedded default scenario>", DEFAULT_SCENARIO)
    }

    /// Reads and validates a scenario file.
    ///
    /// # Errors
    ///
    /// [`Error::Read`] when the file cannot be read; [`Error::Input`] naming the line and
    /// field for a syntax error, an unknown or missing field, a wrong size, a bad
    /// covariance or a value out of its domain.
    pub fn from_file(path: &Path) -> Result<Self> {
        Self::from_doc(&Doc::read(path)?)
    }

    /// A scenario from TOML text; `name` stands for the file in messages.
    ///
    /// # Errors
    ///
    /// As [`Scenario::from_file`].
    pub fn from_toml(name: &str, text: &str) -> Result<Self> {
        Self::from_doc(&Doc::from_text(name, text))
    }

    fn from_doc(doc: &Doc) -> Result<Self> {
        let f: ScenarioFile = doc.parse()?;
        let (section, table) = match (&f.target, &f.targets) {
            (Some(_), Some(ts)) => {
                return Err(Error::input(
                    doc.loc(ts.span(), "targets"),
                    "give either [target] (one target) or [[targets]] (several), not both",
                ));
            }
            (None, None) => {
                return Err(Error::input(
                    doc.field("target"),
                    "missing field `target` (a [target] table, or [[targets]] tables for \
                     several targets)",
                ));
            }
            (Some(t), None) => (t, "target".to_owned()),
            (None, Some(ts)) => match ts.get_ref().first() {
                Some(t) => (t, "targets[0]".to_owned()),
                None => {
                    return Err(Error::input(
                        doc.loc(ts.span(), "targets"),
                        "[[targets]] needs at least one table",
                    ));
                }
            },
        };
        if f.targets.is_none() {
            for (present, name) in [
                (f.detections.is_some(), "detections"),
                (f.area.is_some(), "area"),
                (f.tracks.is_some(), "tracks"),
            ] {
                if present {
                    return Err(Error::input(
                        doc.table(name),
                        format!(
                            "[{name}] is for several targets: it needs [[targets]] tables \
                             instead of [target]"
                        ),
                    ));
                }
            }
            if let Some(o) = f.utility.as_ref().and_then(|u| u.over_targets.as_ref()) {
                return Err(Error::input(
                    doc.loc(o.span(), "utility.over_targets"),
                    "utility.over_targets is for several targets: it needs [[targets]] tables",
                ));
            }
        }
        let target = TargetSpec::from_section(doc, section, &table)?;
        if f.targets.is_some() {
            target.require_linear_radar(
                doc,
                &table,
                "a scenario with [[targets]] (tracked from detections)",
            )?;
        }
        if let Some(radar) = target.radar.as_ref() {
            // The radar at the target's start: the range is zero there, so the bearing
            // and the Jacobian are undefined (a typed error, never NaN).
            let start = target.prior.mean;
            if Observation::<f64, 4, 2>::measure(radar, &start).is_err() {
                return Err(Error::input(
                    doc.table(&format!("{table}.radar"))
                        .with_field(format!("{table}.radar.position")),
                    format!(
                        "the radar is at the target's start (prior_mean position [{}, {}]): \
                         the range is zero there and the bearing undefined; move the radar",
                        crate::error::num(start[0]),
                        crate::error::num(start[1])
                    ),
                ));
            }
        }
        let Some(dt) = target.continuous.as_ref().map(|c| c.dt) else {
            return Err(Error::input(
                doc.table("target.discrete"),
                "a scenario needs the target in continuous form (dt, viscosity, accel_psd, \
                 meas_std): the drones share its interval",
            ));
        };
        let horizon = opt_count(doc, &Some(f.horizon.clone()), "horizon", 6, 1)?;
        let history = opt_count(doc, &f.history, "history", 20, 1)?;
        let mission_steps = opt_count(doc, &f.mission_steps, "mission_steps", 12, 1)?;
        let horizon_mode = match &f.horizon_mode {
            None => planner::HorizonMode::Sliding,
            Some(s) => choice(
                doc,
                s,
                "horizon_mode",
                &[
                    ("sliding", planner::HorizonMode::Sliding),
                    ("mission", planner::HorizonMode::Mission),
                ],
            )?,
        };
        let probability = |v: &Option<Spanned<f64>>, field: &str| -> Result<f64> {
            match v {
                None => Ok(0.0),
                Some(s) => {
                    let p = toml_input::finite(doc, s, field)?;
                    if (0.0..=1.0).contains(&p) {
                        Ok(p)
                    } else {
                        Err(Error::input(
                            doc.loc(s.span(), field),
                            format!("{p} is not a probability in [0, 1]"),
                        ))
                    }
                }
            }
        };
        let fix_loss = probability(&f.fix_loss, "fix_loss")?;
        let drone_fix_loss = probability(&f.drone_fix_loss, "drone_fix_loss")?;
        let rendezvous_radius = match &f.rendezvous_radius {
            None => 25.0,
            Some(s) => toml_input::positive(doc, s, "rendezvous_radius", "metres")?,
        };

        if f.drones.get_ref().is_empty() {
            return Err(Error::input(
                doc.loc(f.drones.span(), "drones"),
                "a scenario needs at least one [[drones]] entry",
            ));
        }
        let mut drones = Vec::new();
        for (i, d) in f.drones.get_ref().iter().enumerate() {
            drones.push(drone(doc, d, i, dt)?);
        }
        let starts: Vec<_> = f
            .drones
            .get_ref()
            .iter()
            .zip(&drones)
            .enumerate()
            .map(|(i, (d, spec))| {
                let at = doc.loc(
                    d.position.span(),
                    &toml_input::indexed("drones", i, "position"),
                );
                (
                    spec.name.clone(),
                    Vector2::new(spec.start.mean[0], spec.start.mean[1]),
                    at,
                )
            })
            .collect();
        let no_fly = crate::no_fly_input::no_fly_zones(doc, f.airspace.as_ref(), &starts)?;
        if !no_fly.is_empty() && f.wind.is_some() {
            return Err(Error::input(
                doc.table("wind"),
                "no-fly zones together with [wind] are not planned for yet (the zones are on \
                 the ground, the plan in the air frame): remove one of them",
            ));
        }
        let utility = utility_spec(doc, f.utility.as_ref())?;
        if utility.kind == UtilityKind::Information {
            let sensing = drones.iter().filter(|d| d.sensor.is_some()).count();
            let at = f
                .utility
                .as_ref()
                .and_then(|u| u.kind.as_ref())
                .map_or_else(
                    || doc.field("utility.kind"),
                    |k| doc.loc(k.span(), "utility.kind"),
                );
            if sensing == 0 {
                return Err(Error::input(
                    at,
                    "the information utility needs at least one drone with a [drones.sensor]",
                ));
            }
            if drones.len() > utility::MAX_SENSING_DRONES {
                return Err(Error::input(
                    at,
                    format!(
                        "the information utility takes at most {} drones ({} given)",
                        utility::MAX_SENSING_DRONES,
                        drones.len()
                    ),
                ));
            }
        }
        if target.radar.is_some()
            && let Some(i) = drones.iter().position(|d| d.sensor.is_some())
        {
            // The first [drones.sensor] header is the first sensing drone's.
            return Err(Error::input(
                doc.table("drones.sensor")
                    .with_field(toml_input::indexed("drones", i, "sensor")),
                format!(
                    "drone sensors together with a range-bearing [{table}.radar] are not \
                     supported yet (the fused update is linear): remove one of them"
                ),
            ));
        }
        let planner = planner_spec(doc, f.planner.as_ref())?;
        let wind = match &f.wind {
            None => None,
            Some(w) => {
                let named: Vec<(String, DroneParams)> =
                    drones.iter().map(|d| (d.name.clone(), d.params)).collect();
                Some(crate::wind_input::wind_spec(doc, w, &named)?)
            }
        };
        let wind_aware = f
            .planner
            .as_ref()
            .and_then(|p| p.wind_aware)
            .unwrap_or(true);
        let airspace = match &f.airspace {
            None => crate::airspace_input::AirspaceSpec::default(),
            Some(a) => crate::airspace_input::airspace_spec(doc, a, &drones)?,
        };
        let sampler = sampler_spec(doc, f.sampler.as_ref())?;
        let multi = match &f.targets {
            None => None,
            Some(ts) => Some(crate::multi_mission::targets_spec(
                doc,
                crate::multi_mission::TargetsInput {
                    targets: ts,
                    first: &target,
                    detections: f.detections.as_ref(),
                    area: f.area.as_ref(),
                    tracks: f.tracks.as_ref(),
                    over_targets: f.utility.as_ref().and_then(|u| u.over_targets.as_ref()),
                    fix_loss,
                },
                &drones,
                &utility,
                (f.wind.is_some(), f.airspace.is_some()),
            )?),
        };
        let at = |field: &'static str, v: Option<&Spanned<Count>>| {
            (
                field,
                v.map_or_else(|| doc.field(field), |s| doc.loc(s.span(), field)),
            )
        };
        let p = f.planner.as_ref();
        let smp = f.sampler.as_ref();
        let locations = vec![
            at("horizon", Some(&f.horizon)),
            at("history", f.history.as_ref()),
            at("mission_steps", f.mission_steps.as_ref()),
            ("drones", doc.loc(f.drones.span(), "drones")),
            at("planner.scenarios", p.and_then(|p| p.scenarios.as_ref())),
            at(
                "planner.max_evaluations",
                p.and_then(|p| p.max_evaluations.as_ref()),
            ),
            at(
                "planner.enumeration_limit",
                p.and_then(|p| p.enumeration_limit.as_ref()),
            ),
            at("sampler.chains", smp.and_then(|s| s.chains.as_ref())),
            at("sampler.warmup", smp.and_then(|s| s.warmup.as_ref())),
            at("sampler.draws", smp.and_then(|s| s.draws.as_ref())),
            ("target.radar", doc.table(&format!("{table}.radar"))),
        ];
        Ok(Self {
            name: f.name.unwrap_or_else(|| "scenario".to_owned()),
            seed: f.seed.unwrap_or(0),
            history,
            mission_steps,
            horizon,
            horizon_mode,
            fix_loss,
            drone_fix_loss,
            rendezvous_radius,
            target,
            drones,
            utility,
            planner,
            sampler,
            locations,
            wind,
            wind_aware,
            no_fly,
            airspace,
            multi,
        })
    }

    /// Where `field` (a size field such as `horizon` or `planner.scenarios`) is in the
    /// scenario's file: its line when the file gives it, else the file and the field.
    pub fn field_location(&self, field: &str) -> Location {
        self.locations
            .iter()
            .find(|(f, _)| *f == field)
            .map_or_else(
                || {
                    let file = self.locations.first().map(|(_, l)| l.file.clone());
                    Location::file(&file.unwrap_or_default()).with_field(field)
                },
                |(_, l)| l.clone(),
            )
    }

    /// The drone models, one per drone.
    ///
    /// # Errors
    ///
    /// [`Error::Dynamics`]; never for a parsed scenario.
    pub fn drone_models(&self) -> Result<Vec<PlanarDrone>> {
        self.drones
            .iter()
            .map(
                |d| Ok(PlanarDrone::new(d.params)?.with_speed_limit_kind(self.planner.speed_limit)),
            )
            .collect()
    }

    /// `plan.json`'s `command_bound` of the drone `d` (one of [`Scenario::drones`]), m/s²: the largest admissible first
    /// command from the mean of its start belief (the state its plans at the present
    /// start from).
    ///
    /// # Math
    ///
    /// The far edge of the admissible disc of the first interval
    /// (`swarm_dyn::DroneModel::admissible_disc`):
    ///
    /// ```text
    /// disc  (the paper's):  g Vmax
    /// exact:                |c(v_0)| + r = (b / f_v) |v_0| + Vmax / f_v,
    ///                       b = e^{-g D},  f_v = (1 - b) / g  (D at g = 0)
    /// ```
    ///
    /// From rest with `g D = 1` the exact bound is `1.582 g Vmax`. Later commands have
    /// their own discs (they move with the velocity), so under the exact limit a plan's
    /// `max_command` may exceed this bound; every command keeps `|v(t)| <= Vmax`.
    ///
    /// # Errors
    ///
    /// [`Error::Dynamics`]; never for a parsed scenario.
    pub fn first_command_bound(&self, d: &DroneSpec) -> Result<f64> {
        match self.planner.speed_limit {
            // Today's number, as it always was.
            swarm_dyn::SpeedLimitKind::Disc => Ok(d.params.viscosity * d.params.vmax),
            _ => {
                let model =
                    PlanarDrone::new(d.params)?.with_speed_limit_kind(self.planner.speed_limit);
                let v0 = PlanarDrone::velocity(&d.start.mean);
                Ok(model.admissible_disc(&v0).max_norm())
            }
        }
    }

    /// Whether any drone carries a sensor (`[drones.sensor]`): then `run` fuses the
    /// drones' fixes into the target's track.
    pub fn has_sensors(&self) -> bool {
        self.drones.iter().any(|d| d.sensor.is_some())
    }

    /// The covariance `P_d = fix_std² I` of drone `i`'s own navigation fix, the drone
    /// position uncertainty of its sensor fixes.
    ///
    /// # Panics
    ///
    /// If `i` is not a drone of the scenario.
    pub fn navigation_cov(&self, i: usize) -> Matrix2<f64> {
        let s = self.drones[i].params.fix_std;
        Matrix2::identity() * (s * s)
    }

    /// The utility of `kind` for plans from the target belief `present`: a paper utility
    /// ([`UtilitySpec::build`]) or the information utility, whose radar-only position
    /// covariances `P_1 .. P_T` are those after `present` (radar fixes at every step,
    /// `utility::radar_only_position_covs`), plus the `[utility.information]` paper
    /// utility with its weight.
    ///
    /// # Errors
    ///
    /// [`Error::Utility`] or [`Error::Track`] for a belief that is not a proper
    /// covariance; never for a parsed scenario and a filtered belief.
    pub fn build_utility(
        &self,
        kind: UtilityKind,
        present: &Gaussian<f64, 4>,
    ) -> Result<BoxedUtility> {
        if kind != UtilityKind::Information {
            return self.utility.build(kind);
        }
        let kf = track_core::KalmanFilter::new(&self.target.model);
        let covs = radar_only_position_covs::<4, 2, 2>(&kf, present, self.horizon, true)?;
        let looks: Vec<SensorLook> = (0..self.drones.len())
            .map(|i| SensorLook {
                sensor: self.drones[i].sensor,
                nav_cov: self.navigation_cov(i),
            })
            .collect();
        let info = InformationUtility::new(&covs, looks)?;
        Ok(match self.utility.information_plus {
            None => Box::new(info),
            Some((k, w)) => Box::new(WeightedSum::new(info, 1.0, self.utility.build(k)?, w)?),
        })
    }

    /// The same scenario with another seed.
    #[must_use]
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
}

fn opt_f64(
    doc: &Doc,
    v: &Option<Spanned<f64>>,
    field: &str,
    default: f64,
    positive: bool,
    unit: &str,
) -> Result<f64> {
    match v {
        None => Ok(default),
        Some(s) if positive => toml_input::positive(doc, s, field, unit),
        Some(s) => toml_input::non_negative(doc, s, field, unit),
    }
}

fn opt_count(
    doc: &Doc,
    v: &Option<Spanned<Count>>,
    field: &str,
    default: usize,
    min: i64,
) -> Result<usize> {
    match v {
        None => Ok(default),
        Some(s) => {
            let bad = |what: String| Err(Error::input(doc.loc(s.span(), field), what));
            let x = match *s.get_ref() {
                Count::Int(x) => x,
                // Integral floats up to 2^53 are exact; larger ones are far beyond every
                // limit anyway and are refused below as such.
                Count::Float(x) if x.is_finite() && x.fract() == 0.0 && x.abs() < 9.0e15 => {
                    x as i64
                }
                Count::Float(x) => return bad(format!("{x} is not an integer")),
            };
            if x < min {
                bad(format!("{x} must be an integer >= {min}"))
            } else {
                Ok(x as usize)
            }
        }
    }
}

/// The value of `options` named by the keyword `s`, or an input error naming `field`
/// and listing the accepted keywords (`expected "a", "b" or "c"`).
pub(crate) fn choice<T: Copy>(
    doc: &Doc,
    s: &Spanned<String>,
    field: &str,
    options: &[(&str, T)],
) -> Result<T> {
    let word = s.get_ref().as_str();
    if let Some((_, v)) = options.iter().find(|(name, _)| *name == word) {
        return Ok(*v);
    }
    let quoted: Vec<String> = options.iter().map(|(n, _)| format!("\"{n}\"")).collect();
    let expected = match quoted.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
        _ => quoted.join(""),
    };
    Err(Error::input(
        doc.loc(s.span(), field),
        format!("`{word}`: expected {expected}"),
    ))
}

fn drone(doc: &Doc, d: &DroneSection, i: usize, dt: f64) -> Result<DroneSpec> {
    let f = |name: &str| toml_input::indexed("drones", i, name);
    let defaults = DroneParams::default();
    let params = DroneParams {
        interval: dt,
        viscosity: opt_f64(
            doc,
            &d.viscosity,
            &f("viscosity"),
            defaults.viscosity,
            false,
            "1/s",
        )?,
        vmax: opt_f64(doc, &d.vmax, &f("vmax"), defaults.vmax, true, "m/s")?,
        accel_psd: opt_f64(
            doc,
            &d.accel_psd,
            &f("accel_psd"),
            defaults.accel_psd,
            false,
            "m^2/s^3",
        )?,
        fix_std: opt_f64(
            doc,
            &d.fix_std,
            &f("fix_std"),
            defaults.fix_std,
            true,
            "metres",
        )?,
    };
    if params.viscosity == 0.0
        && let Some(v) = &d.viscosity
    {
        return Err(Error::input(
            doc.loc(v.span(), &f("viscosity")),
            "must be > 0 1/s for a drone: with g = 0 the only command that respects the speed \
             limit is zero",
        ));
    }
    params.validate().map_err(|e| {
        Error::input(
            doc.loc(d.position.span(), &format!("drones[{i}]")),
            e.to_string(),
        )
    })?;
    let p = toml_input::vector::<2>(doc, &d.position, &f("position"))?;
    let v = match &d.velocity {
        Some(s) => toml_input::vector::<2>(doc, s, &f("velocity"))?,
        None => Vector2::zeros(),
    };
    if v.norm() > params.vmax {
        let s = d.velocity.as_ref().map(Spanned::span).unwrap_or(0..0);
        return Err(Error::input(
            doc.loc(s, &f("velocity")),
            format!("speed {} m/s exceeds vmax = {} m/s", v.norm(), params.vmax),
        ));
    }
    let ps = opt_f64(
        doc,
        &d.position_std,
        &f("position_std"),
        params.fix_std,
        false,
        "metres",
    )?;
    let vs = opt_f64(doc, &d.velocity_std, &f("velocity_std"), 0.5, false, "m/s")?;
    let cov = Matrix4::from_diagonal(&Vector4::new(ps * ps, ps * ps, vs * vs, vs * vs));
    Ok(DroneSpec {
        name: d.name.clone().unwrap_or_else(|| format!("drone {}", i + 1)),
        params,
        start: Gaussian::new(Vector4::new(p[0], p[1], v[0], v[1]), cov)?,
        sensor: match &d.sensor {
            None => None,
            Some(s) => Some(sensor(doc, s, i)?),
        },
    })
}

/// `[drones.sensor]` of drone `i`: `range_std0` and `range_scale` (metres, > 0),
/// `p_detect` (in `[0, 1]`, default 1) and `max_range` (metres, > 0, default unlimited).
pub(crate) fn sensor(doc: &Doc, s: &SensorSection, i: usize) -> Result<RangeSensor> {
    let f = |name: &str| toml_input::indexed("drones", i, &format!("sensor.{name}"));
    let range_std0 = toml_input::positive(doc, &s.range_std0, &f("range_std0"), "metres")?;
    let range_scale = toml_input::positive(doc, &s.range_scale, &f("range_scale"), "metres")?;
    let p_detect = match &s.p_detect {
        None => 1.0,
        Some(v) => {
            let p = toml_input::finite(doc, v, &f("p_detect"))?;
            if !(0.0..=1.0).contains(&p) {
                return Err(Error::input(
                    doc.loc(v.span(), &f("p_detect")),
                    format!("{p} is not a probability in [0, 1]"),
                ));
            }
            p
        }
    };
    let max_range = match &s.max_range {
        None => toml_input::MAX_MAGNITUDE,
        Some(v) => toml_input::positive(doc, v, &f("max_range"), "metres")?,
    };
    RangeSensor::new(range_std0, range_scale, p_detect, max_range).map_err(|e| {
        Error::input(
            doc.loc(s.range_std0.span(), &f("range_std0")),
            e.to_string(),
        )
    })
}

fn utility_spec(doc: &Doc, u: Option<&UtilitySection>) -> Result<UtilitySpec> {
    let empty = UtilitySection::default();
    let u = u.unwrap_or(&empty);
    let all_kinds = [
        UtilityKind::Closest,
        UtilityKind::Tiers,
        UtilityKind::Area,
        UtilityKind::Information,
    ];
    let kind = match &u.kind {
        None => UtilityKind::Tiers,
        Some(s) => choice(doc, s, "utility.kind", &all_kinds.map(|k| (k.name(), k)))?,
    };
    let information_plus = match &u.information {
        None => None,
        Some(info) => {
            let weight = match &info.weight {
                None => 1.0,
                Some(w) => toml_input::non_negative(doc, w, "utility.information.weight", "")?,
            };
            match &info.combine {
                None => {
                    if let Some(w) = &info.weight {
                        return Err(Error::input(
                            doc.loc(w.span(), "utility.information.weight"),
                            "a weight needs `combine`, the paper utility it weighs",
                        ));
                    }
                    None
                }
                Some(c) => Some((
                    choice(
                        doc,
                        c,
                        "utility.information.combine",
                        &UtilityKind::ALL.map(|k| (k.name(), k)),
                    )?,
                    weight,
                )),
            }
        }
    };
    let shape = match &u.kernel {
        None => KernelShape::Gaussian,
        Some(s) => choice(
            doc,
            s,
            "utility.kernel",
            &[
                ("gaussian", KernelShape::Gaussian),
                ("cauchy", KernelShape::Cauchy),
                ("exponential", KernelShape::Exponential),
            ],
        )?,
    };
    let length = opt_f64(
        doc,
        &u.length_scale,
        "utility.length_scale",
        50.0,
        true,
        "metres",
    )?;
    let kernel = Kernel::new(shape, length).map_err(|e| {
        let loc = match &u.length_scale {
            Some(v) => doc.loc(v.span(), "utility.length_scale"),
            None => doc.table("utility"),
        };
        Error::input(loc, e.to_string())
    })?;
    let discount = match &u.discount {
        None => Discount::NONE,
        Some(s) => {
            let g = toml_input::finite(doc, s, "utility.discount")?;
            Discount::new(g)
                .map_err(|e| Error::input(doc.loc(s.span(), "utility.discount"), e.to_string()))?
        }
    };
    let edge = match &u.edge_width {
        None => Edge::HARD,
        Some(s) => {
            let w = toml_input::non_negative(doc, s, "utility.edge_width", "metres")?;
            if w == 0.0 {
                Edge::HARD
            } else {
                Edge::logistic(w).map_err(|e| {
                    Error::input(doc.loc(s.span(), "utility.edge_width"), e.to_string())
                })?
            }
        }
    };
    let td = TierSettings::default();
    let tiers = match &u.tiers {
        None => TierSettings { edge, ..td },
        Some(t) => TierSettings {
            inner_radius: opt_f64(
                doc,
                &t.inner_radius,
                "utility.tiers.inner_radius",
                td.inner_radius,
                false,
                "metres",
            )?,
            outer_radius: opt_f64(
                doc,
                &t.outer_radius,
                "utility.tiers.outer_radius",
                td.outer_radius,
                false,
                "metres",
            )?,
            inner_weight: opt_f64(
                doc,
                &t.inner_weight,
                "utility.tiers.inner_weight",
                td.inner_weight,
                false,
                "",
            )?,
            outer_weight: opt_f64(
                doc,
                &t.outer_weight,
                "utility.tiers.outer_weight",
                td.outer_weight,
                false,
                "",
            )?,
            inner_cap: opt_count(
                doc,
                &t.inner_cap,
                "utility.tiers.inner_cap",
                td.inner_cap,
                0,
            )?,
            outer_cap: opt_count(
                doc,
                &t.outer_cap,
                "utility.tiers.outer_cap",
                td.outer_cap,
                0,
            )?,
            edge,
        },
    };
    RadiusTiers::new(kernel, tiers).map_err(|e| {
        // The only joint condition is r2 >= r1: point at the outer radius, else the inner.
        let t = u.tiers.as_ref();
        let loc = match (
            t.and_then(|t| t.outer_radius.as_ref()),
            t.and_then(|t| t.inner_radius.as_ref()),
        ) {
            (Some(v), _) => doc.loc(v.span(), "utility.tiers.outer_radius"),
            (None, Some(v)) => doc.loc(v.span(), "utility.tiers.inner_radius"),
            (None, None) => doc.table("utility.tiers"),
        };
        Error::input(loc, e.to_string())
    })?;
    let ad = AreaSettings::default();
    let area = match &u.area {
        None => AreaSettings { edge, ..ad },
        Some(a) => AreaSettings {
            close_radius: opt_f64(
                doc,
                &a.close_radius,
                "utility.area.close_radius",
                ad.close_radius,
                false,
                "metres",
            )?,
            close_weight: opt_f64(
                doc,
                &a.close_weight,
                "utility.area.close_weight",
                ad.close_weight,
                false,
                "",
            )?,
            standoff_radius: opt_f64(
                doc,
                &a.standoff_radius,
                "utility.area.standoff_radius",
                ad.standoff_radius,
                false,
                "metres",
            )?,
            band_half_width: opt_f64(
                doc,
                &a.band_half_width,
                "utility.area.band_half_width",
                ad.band_half_width,
                true,
                "metres",
            )?,
            band_weight: opt_f64(
                doc,
                &a.band_weight,
                "utility.area.band_weight",
                ad.band_weight,
                false,
                "",
            )?,
            band_cap: opt_count(doc, &a.band_cap, "utility.area.band_cap", ad.band_cap, 0)?,
            edge,
        },
    };
    AreaSurveillance::new(kernel, area).map_err(|e| {
        // The only joint condition is standoff_radius - band_half_width > close_radius:
        // point at the first of them the file gives.
        let a = u.area.as_ref();
        let given = [
            (
                "utility.area.band_half_width",
                a.and_then(|a| a.band_half_width.as_ref()),
            ),
            (
                "utility.area.standoff_radius",
                a.and_then(|a| a.standoff_radius.as_ref()),
            ),
            (
                "utility.area.close_radius",
                a.and_then(|a| a.close_radius.as_ref()),
            ),
        ];
        let loc = given
            .iter()
            .find_map(|(f, v)| v.map(|v| doc.loc(v.span(), f)))
            .unwrap_or_else(|| doc.table("utility.area"));
        Error::input(loc, e.to_string())
    })?;
    let area_bearing_sectors = area_bearing(doc, u.area.as_ref(), &area, kernel)?;
    Ok(UtilitySpec {
        kind,
        kernel,
        tiers,
        area,
        area_bearing_sectors,
        discount,
        information_plus,
    })
}

/// The default `N` of `[utility.area] bearing_sectors`: drones 90° apart count.
const DEFAULT_BEARING_SECTORS: usize = 4;

/// `[utility.area] by_bearing` and `bearing_sectors`: `Some(N)` with the option on.
/// `bearing_sectors` without `by_bearing = true` is an error (it would be ignored), and
/// so is the option with logistic edges.
fn area_bearing(
    doc: &Doc,
    a: Option<&AreaSection>,
    area: &AreaSettings,
    kernel: Kernel,
) -> Result<Option<usize>> {
    let Some(a) = a else {
        return Ok(None);
    };
    let on = a.by_bearing.as_ref().is_some_and(|b| *b.get_ref());
    if !on {
        return match &a.bearing_sectors {
            Some(s) => Err(Error::input(
                doc.loc(s.span(), "utility.area.bearing_sectors"),
                "is only used with `by_bearing = true`".to_string(),
            )),
            None => Ok(None),
        };
    }
    let n = opt_count(
        doc,
        &a.bearing_sectors,
        "utility.area.bearing_sectors",
        DEFAULT_BEARING_SECTORS,
        1,
    )?;
    AreaSurveillance::new(kernel, *area)
        .and_then(|u| u.with_bearing_sectors(n))
        .map_err(|e| {
            let loc = match (&a.by_bearing, &a.bearing_sectors) {
                (_, Some(s)) => doc.loc(s.span(), "utility.area.bearing_sectors"),
                (Some(b), None) => doc.loc(b.span(), "utility.area.by_bearing"),
                (None, None) => doc.table("utility.area"),
            };
            Error::input(loc, e.to_string())
        })?;
    Ok(Some(n))
}

/// The default hill-climb budget of a scenario's plans (`planner.max_evaluations`): the
/// embedded scenario's plans converge within it (they need 430 to 720 after their seed).
const DEFAULT_MAX_EVALUATIONS: usize = 1000;

fn planner_spec(doc: &Doc, p: Option<&PlannerSection>) -> Result<PlannerSpec> {
    let mut planner = planner::SeedAndClimb::default();
    let mut evaluation = planner::EvaluationSettings {
        scenarios: 200,
        drone_noise: true,
    };
    planner.climb.max_evaluations = DEFAULT_MAX_EVALUATIONS;
    let mut speed_limit = swarm_dyn::SpeedLimitKind::Disc;
    if let Some(p) = p {
        if let Some(s) = &p.speed_limit {
            speed_limit = choice(
                doc,
                s,
                "planner.speed_limit",
                &[
                    ("disc", swarm_dyn::SpeedLimitKind::Disc),
                    ("exact", swarm_dyn::SpeedLimitKind::Exact),
                ],
            )?;
        }
        evaluation.scenarios = opt_count(doc, &p.scenarios, "planner.scenarios", 200, 2)?;
        evaluation.drone_noise = p.drone_noise.unwrap_or(true);
        planner.climb.max_evaluations = opt_count(
            doc,
            &p.max_evaluations,
            "planner.max_evaluations",
            DEFAULT_MAX_EVALUATIONS,
            0,
        )?;
        planner.seed.enumeration_limit = opt_count(
            doc,
            &p.enumeration_limit,
            "planner.enumeration_limit",
            planner.seed.enumeration_limit,
            1,
        )?;
        planner.climb.initial_step = opt_f64(
            doc,
            &p.initial_step,
            "planner.initial_step",
            planner.climb.initial_step,
            true,
            "(fraction of g Vmax)",
        )?;
        planner.climb.min_step = opt_f64(
            doc,
            &p.min_step,
            "planner.min_step",
            planner.climb.min_step,
            true,
            "(fraction of g Vmax)",
        )?;
        if let Some(s) = &p.warm_start {
            planner.warm_start = choice(
                doc,
                s,
                "planner.warm_start",
                &[
                    ("compare", planner::WarmStartPolicy::CompareWithSeed),
                    ("skip-seed", planner::WarmStartPolicy::SkipSeed),
                ],
            )?;
        }
        let check = planner::SeedAndClimb::new(planner.seed, planner.climb);
        if let Err(e) = check {
            return Err(Error::input(doc.table("planner"), e.to_string()));
        }
        let most = planner::EvaluationSettings::MAX_SCENARIOS;
        if evaluation.scenarios > most
            && let Some(v) = &p.scenarios
        {
            return Err(Error::input(
                doc.loc(v.span(), "planner.scenarios"),
                format!(
                    "{} scenarios: at most {most} (2^24) per plan",
                    evaluation.scenarios
                ),
            ));
        }
    }
    Ok(PlannerSpec {
        planner,
        evaluation,
        speed_limit,
    })
}

fn sampler_spec(doc: &Doc, s: Option<&SamplerSection>) -> Result<SampleSettings> {
    let mut out = SampleSettings {
        sampler: SamplerKind::SingleSite,
        chains: 4,
        warmup: 200,
        draws: 500,
        seed: 0,
        forecast: 0,
        learn_noise: false,
        student_t: None,
        ..SampleSettings::default()
    };
    if let Some(s) = s {
        if let Some(k) = &s.kind {
            out.sampler = choice(
                doc,
                k,
                "sampler.kind",
                &[SamplerKind::Ffbs, SamplerKind::SingleSite].map(|k| (k.name(), k)),
            )?;
        }
        out.chains = opt_count(doc, &s.chains, "sampler.chains", out.chains, 1)?;
        out.warmup = opt_count(doc, &s.warmup, "sampler.warmup", out.warmup, 0)?;
        out.draws = opt_count(doc, &s.draws, "sampler.draws", out.draws, 4)?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_keyword_lists_every_accepted_one() {
        let doc = Doc::from_text("s.toml", "\nkind = \"nearest\"\n");
        let two = Spanned::new(6..15, "nearest".to_owned());
        let e = choice(
            &doc,
            &two,
            "sampler.kind",
            &[("ffbs", 1), ("single-site", 2)],
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "s.toml:2: field `sampler.kind`: `nearest`: expected \"ffbs\" or \"single-site\""
        );
        let three = [("closest", 1), ("tiers", 2), ("area", 3)];
        let e = choice(&doc, &two, "utility.kind", &three).unwrap_err();
        assert!(
            e.to_string()
                .ends_with("`nearest`: expected \"closest\", \"tiers\" or \"area\""),
            "{e}"
        );
        let tiers = Spanned::new(0..1, "tiers".to_owned());
        assert_eq!(choice(&doc, &tiers, "utility.kind", &three).unwrap(), 2);
    }
}
