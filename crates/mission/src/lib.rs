//! Closed-loop surveillance missions, scenario files, the `swarm-mission` command line and
//! the paper's figures.

mod error;
mod figures;
mod measurements;
mod mission;
mod model_file;
mod output;
mod report;
mod sample;
mod scenario;
mod toml_input;
mod track;

pub use error::{Error, Location, Result};
pub use figures::{GibbsTrack, mission_figure, strategies_figure, tracking_figure};
pub use measurements::{Measurements, TimeAxis, fixes_to_csv};
pub use mission::{
    Metrics, MissionRun, MissionStep, MonteCarlo, PresentPlan, Spread, Stream, Tracked,
    monte_carlo, plan_at_present, run_mission, run_mission_after, stream, track_history,
};
pub use model_file::{ContinuousTarget, TargetSpec};
pub use output::{Output, json_text, matrix_json, state_header, state_row, states_csv};
pub use report::{
    Report, full_report, gibbs_on_history, mission_csv, monte_carlo_report, plan_csv, plan_json,
    plan_report, run_report,
};
pub use sample::{PosteriorRow, SampleResult, SampleSettings, SamplerKind, sample};
pub use scenario::{
    BoxedUtility, DEFAULT_SCENARIO, DroneSpec, PlannerSpec, Scenario, UtilityKind, UtilitySpec,
};
pub use track::{TrackResult, track};
