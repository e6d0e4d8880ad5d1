//! Closed-loop surveillance missions, scenario files, the `swarm-mission` command line and
//! the paper's figures.
//!
//! This crate composes the workspace into the loop of the paper (RTSI 2016): the target
//! is tracked from radar fixes (`track-core`'s Kalman filter and RTS smoother,
//! `track-mcmc`'s Gibbs samplers), its forecast is handed to the planner (`planner`'s
//! heuristic seed and hill-climb over `swarm-dyn`'s drones and `utility`'s utilities),
//! and a receding-horizon loop measures, predicts, re-plans and commands.
//!
//! * Inputs: [`TargetSpec`] (`M.toml`), [`Measurements`] (`Y.csv`, `k,y1,y2` or
//!   `t,y1,y2`), [`Scenario`] (`S.toml`, with the embedded paper-like
//!   [`DEFAULT_SCENARIO`]). Every bad input is an [`Error::Input`] naming the file, the
//!   line and the field ([`Location`]); [`Error::exit_code`] is 2 for them.
//! * Commands: [`track`], [`sample`], [`fit`], [`plan_report`], [`run_report`], [`monte_carlo`],
//!   [`full_report`] (the default run). Each returns its files as an [`Output`];
//!   [`Output::commit`] writes them all in full under temporary names, then renames
//!   each into place (a file is never half-written; an error puts the previous files
//!   back), and removes only the stale files it wrote there itself, never the user's.
//! * Limits: [`Limits`] (`--max-memory`, `--max-work`) and [`Need`]: the memory and
//!   work of a command estimated from its inputs and refused, naming the input, before
//!   anything is computed ([`Scenario::check_limits`], [`Measurements::read`]).
//! * Figures: [`tracking_figure`] (paper Fig. 2), [`strategies_figure`] (Fig. 4),
//!   [`mission_figure`] (the closed loop), [`sensors_figure`] (the drones' sensors fused
//!   into the track, issue 16), SVG text from plotters without system fonts.
//!
//! File formats and the command line: `docs/cli.md`; the metrics and their formulas:
//! `docs/model/mission.md`.
//!
//! # Example
//!
//! Track a short radar log given as text, then run a closed-loop mission of the embedded
//! scenario with a smaller budget:
//!
//! ```
//! use std::path::Path;
//! use mission::{Measurements, Scenario, TargetSpec, run_mission, track};
//!
//! # fn main() -> Result<(), mission::Error> {
//! let model = TargetSpec::from_toml("M.toml", r#"
//! [target]
//! dt = 1.0
//! viscosity = 0.1
//! accel_psd = 0.5
//! meas_std = 4.0
//! prior_mean = [0.0, 0.0, 2.0, 1.0]
//! prior_cov = [[10.0, 0, 0, 0], [0, 10.0, 0, 0], [0, 0, 4.0, 0], [0, 0, 0, 4.0]]
//! "#)?;
//! let log = Measurements::parse(Path::new("Y.csv"), "k,y1,y2\n1,2.1,0.7\n2,4.5,\n3,5.9,2.8\n")?;
//! let result = track(&model, &log, 6)?;
//! assert_eq!(result.smoothed.states.len(), 4); // x_0 .. x_3
//! assert_eq!(result.forecast.as_ref().map(|f| f.horizon()), Some(6));
//!
//! // A bad field is named with its line.
//! let bad = TargetSpec::from_toml("M.toml", "[target]\ndt = 1.0\nspeed = 3.0\n");
//! assert!(bad.unwrap_err().to_string().starts_with("M.toml:3: field `target.speed`"));
//!
//! let mut scn = Scenario::paper()?;
//! scn.mission_steps = 3;
//! scn.planner.evaluation.scenarios = 50;
//! let run = run_mission(&scn)?;
//! assert_eq!(run.steps.len(), 3);
//! assert!(run.metrics.rmse.is_finite());
//! # Ok(())
//! # }
//! ```

mod airspace_input;
mod associate;
pub mod close_pass;
mod commands;
mod drone_fixes;
mod error;
mod figures;
mod fit;
mod limits;
mod measurements;
mod mission;
mod model_file;
mod multi_mission;
mod no_fly_input;
mod output;
mod report;
mod sample;
mod scenario;
mod toml_input;
mod track;
mod wind_input;

pub use airspace_input::AirspaceSpec;
pub use associate::{AssociateResult, AssociationMethod, DetectionLog, MultiTargetSpec, associate};
pub use commands::{Commands, MAX_COMMAND, acceleration_input};
pub use drone_fixes::{DroneFixes, ModelDrone};
pub use error::{Error, Location, Result};
pub use figures::{
    GibbsTrack, SENSORS_FIGURE, mission_figure, sensors_figure, strategies_figure, tracking_figure,
    wind_figure,
};
pub use fit::{FIT_FILTER_PASSES, FitResult, fit, fit_with};
pub use limits::{Culprit, Limits, Need, Resource, ScenarioCommand};
pub use measurements::{Measurements, Quantity, TimeAxis, fixes_to_csv, quantity_to_csv};
pub use mission::{
    Meeting, Metrics, MissionRun, MissionStep, MonteCarlo, PresentPlan, SCENARIO_LINEARISATION,
    Spread, Stream, Tracked, WindStep, monte_carlo, plan_at_present, run_mission,
    run_mission_after, stream, track_history,
};
pub use model_file::{ContinuousTarget, TargetSpec};
pub use multi_mission::{
    DEFAULT_AREA_MARGIN, MultiRun, MultiScan, MultiStep, TargetSplit, TargetsSpec,
    run_multi_mission,
};
pub use output::{
    MANIFEST_FILE_NAME, Output, json_text, matrix_json, state_header, state_row, states_csv,
};
pub use report::{
    Report, full_report, gibbs_on_history, mission_csv, monte_carlo_report, plan_csv, plan_json,
    plan_report, run_report,
};
pub use sample::{
    DIAGNOSTIC_BUDGET, ESS_WARNING, NoiseSummary, ParameterSummary, PosteriorRow, RHAT_WARNING,
    SampleEstimate, SampleResult, SampleSettings, SamplerKind, Warning, WarningKind,
    check_commands_sampler, diagnosed_states, sample, sample_commanded, sample_fused,
};
pub use scenario::{
    BoxedUtility, DEFAULT_SCENARIO, DroneSpec, PlannerSpec, Scenario, UtilityKind, UtilitySpec,
};
pub use track::{
    TrackResult, check_filter, filter_name, track, track_commanded, track_fused, track_with,
};
pub use wind_input::{DEFAULT_GUST_TIME, MEAN_WIND_PRIOR_STD, WindSpec};

/// The workspace README's examples, compiled and run as doctests (this crate depends on
/// every other crate of the workspace).
#[doc = include_str!("../../../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;
