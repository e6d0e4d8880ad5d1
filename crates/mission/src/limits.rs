//! Resource limits: the memory and the work a command needs, estimated from its inputs
//! before anything is computed, and checked against documented, overridable limits.
//!
//! Every command of `swarm-mission` builds a [`Need`] from its inputs (the largest step
//! `k` of a radar log, `--forecast`, a scenario's `horizon`, `scenarios`, drone count,
//! ...) and calls [`Limits::check`] *before* it allocates: an input that asks for more is
//! refused within milliseconds with exit code 2 and one line naming the file and field
//! (or the flag) that asked for it, instead of exhausting the machine. The limits are
//! [`Limits::DEFAULT_MAX_MEMORY`] (4 GiB) and [`Limits::DEFAULT_MAX_WORK`] (`1e12`
//! elementary operations); `--max-memory SIZE` and `--max-work N` override them.
//!
//! The estimates are upper bounds of the same order as the real use (the constants below
//! say where each comes from), not exact accounting: their job is to tell a plausible
//! run from a typo (a step number `10^9`, a horizon of `100000`).
//!
//! # Example
//!
//! ```
//! use mission::{Culprit, Limits, Need};
//!
//! let limits = Limits::default();
//! // A 10 000-step radar log with a 6-step forecast is fine ...
//! let ok = Need::track(10_000, 6, Culprit::flag("--forecast"));
//! assert!(limits.check(&ok).is_ok());
//! // ... a forecast of 10^8 steps is refused, naming the flag.
//! let e = limits.check(&Need::track(10, 100_000_000, Culprit::flag("--forecast"))).unwrap_err();
//! assert!(e.to_string().starts_with("--forecast: "));
//! assert_eq!(e.exit_code(), 2);
//! ```

use std::fmt;

use crate::error::{Error, Location, Result};
use crate::scenario::Scenario;

/// The memory a command may use, bytes, and the work it may do, elementary operations.
///
/// Settings with public fields and a [`Default`]; the command line sets them from
/// `--max-memory` and `--max-work`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// The most memory a command may need, bytes.
    pub max_memory: f64,
    /// The most work a command may need, elementary operations (about one floating-point
    /// operation each).
    pub max_work: f64,
}

impl Default for Limits {
    /// [`Limits::DEFAULT_MAX_MEMORY`] and [`Limits::DEFAULT_MAX_WORK`].
    fn default() -> Self {
        Self {
            max_memory: Self::DEFAULT_MAX_MEMORY,
            max_work: Self::DEFAULT_MAX_WORK,
        }
    }
}

/// What a command asks for, and which input asks for it.
#[derive(Debug, Clone, PartialEq)]
pub struct Need {
    /// The input to blame when the need exceeds a limit.
    pub culprit: Culprit,
    /// What is being computed, for the message (`"the Kalman filter and smoother of
    /// 1000000000 steps"`).
    pub what: String,
    /// Estimated peak memory, bytes.
    pub memory: f64,
    /// Estimated work, elementary operations.
    pub work: f64,
}

/// The input a [`Need`] comes from: a field of a file or a command-line flag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Culprit {
    /// A field of an input file (with its line when known).
    Field(Location),
    /// A command-line flag (`--forecast`).
    Flag(&'static str),
}

impl Culprit {
    /// A command-line flag.
    pub fn flag(name: &'static str) -> Self {
        Culprit::Flag(name)
    }
}

impl fmt::Display for Culprit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Culprit::Field(l) => write!(f, "{l}"),
            Culprit::Flag(name) => write!(f, "{name}"),
        }
    }
}

/// Which limit a [`Need`] exceeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resource {
    /// [`Limits::max_memory`] (`--max-memory`).
    Memory,
    /// [`Limits::max_work`] (`--max-work`).
    Work,
}

impl Limits {
    /// The default memory limit: 4 GiB, half of a small laptop, far above the embedded
    /// scenario's needs (a few MB); `sample` with its defaults on a radar log of a million
    /// fixes fits (about 2.8 GiB, `docs/benchmarks/mission.md`).
    pub const DEFAULT_MAX_MEMORY: f64 = 4.0 * 1024.0 * 1024.0 * 1024.0;
    /// The default work limit: `10^12` elementary operations, 250 times the embedded
    /// default run's estimate (`4e9`; it takes 6.5 s in a debug build, well under that
    /// in a release build): minutes of work in a release build.
    pub const DEFAULT_MAX_WORK: f64 = 1e12;

    /// Bytes per step of a radar log for the filter, the smoother and their CSV text:
    /// the predicted and filtered Gaussians (2 x 20 `f64`), the smoothed one and its gain
    /// (36 `f64`), the fix and its line, and two CSV rows of 21 numbers (~ 900 bytes).
    /// `track` on a 200 000-step log peaked at 1.1 KB per step (measured, max RSS); this
    /// is twice the measured figure.
    pub const BYTES_PER_TRACK_STEP: f64 = 2048.0;
    /// Bytes per forecast step: a Gaussian and a CSV row; `track --forecast 200000`
    /// peaked at 1.0 KB per step (measured), this is twice that.
    pub const BYTES_PER_FORECAST_STEP: f64 = 2048.0;
    /// Operations per step of the filter and smoother (4x4 products, a 2x2 Cholesky).
    pub const WORK_PER_TRACK_STEP: f64 = 2000.0;
    /// Operations per sweep and state of a Gibbs sampler (a backward draw, or a filter
    /// step and a draw): the FFBS and single-site samplers took about 40 ns of CPU per
    /// state update, the noise sampler about 375 ns (`docs/benchmarks/mission.md`); 100
    /// operations is the FFBS figure at about 2.5 operations per ns, so the default work
    /// limit allows `10^10` state updates (the defaults on a million fixes need
    /// `6 · 10^9`).
    pub const WORK_PER_SAMPLE_STEP: f64 = 100.0;
    /// Operations of one utility evaluation at one scenario, step and drone (a distance,
    /// a kernel, the tier counts).
    pub const WORK_PER_UTILITY_TERM: f64 = 50.0;

    /// Checks `need` against both limits.
    ///
    /// # Errors
    ///
    /// [`Error::TooLarge`] (exit code 2) naming the culprit, the estimate, the limit and
    /// the flag that raises it.
    pub fn check(&self, need: &Need) -> Result<()> {
        let over = |resource, estimate: f64, limit: f64| Error::TooLarge {
            culprit: need.culprit.clone(),
            what: need.what.clone(),
            resource,
            estimate,
            limit,
        };
        // A NaN estimate (never from the constructors) is refused too.
        let fits = |estimate: f64, limit: f64| estimate.is_finite() && estimate <= limit;
        if !fits(need.memory, self.max_memory) {
            return Err(over(Resource::Memory, need.memory, self.max_memory));
        }
        if !fits(need.work, self.max_work) {
            return Err(over(Resource::Work, need.work, self.max_work));
        }
        Ok(())
    }

    /// The most steps a radar log may have so that `track` on it fits the memory limit
    /// (the measurement reader refuses a larger step number before allocating).
    pub fn max_track_steps(&self) -> f64 {
        self.max_memory / Self::BYTES_PER_TRACK_STEP
    }

    /// Parses a size with an optional unit: `2147483648`, `512M`, `8G`, `8GiB`, `1.5T`
    /// (powers of 1024; `K`, `M`, `G`, `T`, each optionally followed by `B` or `iB`).
    ///
    /// # Errors
    ///
    /// A message for a value that is not a positive finite size.
    pub fn parse_size(text: &str) -> core::result::Result<f64, String> {
        let t = text.trim();
        let split = t.find(|c: char| c.is_ascii_alphabetic()).unwrap_or(t.len());
        let (number, unit) = t.split_at(split);
        let scale = match unit.to_ascii_uppercase().as_str() {
            "" | "B" => 1.0,
            "K" | "KB" | "KIB" => 1024.0,
            "M" | "MB" | "MIB" => 1024.0f64.powi(2),
            "G" | "GB" | "GIB" => 1024.0f64.powi(3),
            "T" | "TB" | "TIB" => 1024.0f64.powi(4),
            _ => return Err(format!("`{text}`: unknown unit (use K, M, G or T)")),
        };
        match number.trim().parse::<f64>() {
            Ok(v) if v.is_finite() && v > 0.0 => Ok(v * scale),
            _ => Err(format!("`{text}` is not a positive size (e.g. 512M, 8G)")),
        }
    }

    /// Parses a positive, finite operation count (`1e13`).
    ///
    /// # Errors
    ///
    /// A message for a value that is not a positive finite number.
    pub fn parse_work(text: &str) -> core::result::Result<f64, String> {
        match text.trim().parse::<f64>() {
            Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
            _ => Err(format!(
                "`{text}` is not a positive number of operations (e.g. 1e13)"
            )),
        }
    }
}

impl Need {
    /// A need from its parts.
    pub fn new(culprit: Culprit, what: impl Into<String>, memory: f64, work: f64) -> Self {
        Self {
            culprit,
            what: what.into(),
            memory,
            work,
        }
    }

    /// The filter, smoother and `forecast`-step forecast of an `n`-step log (`track`,
    /// and the Kalman part of `sample`).
    pub fn track(n: usize, forecast: usize, culprit: Culprit) -> Self {
        let (n, h) = (n as f64, forecast as f64);
        Self::new(
            culprit,
            if forecast == 0 {
                format!("tracking {n} steps")
            } else {
                format!("tracking {n} steps and a {h}-step forecast")
            },
            n * Limits::BYTES_PER_TRACK_STEP + h * Limits::BYTES_PER_FORECAST_STEP,
            (n + h) * Limits::WORK_PER_TRACK_STEP,
        )
    }

    /// A Gibbs run of `settings` on an `n`-step log, as `sample` estimates it
    /// ([`crate::SampleSettings::estimate`]: streamed summaries, the diagnosed states'
    /// draws, the predictive ensemble; state updates at
    /// [`Limits::WORK_PER_SAMPLE_STEP`]).
    pub fn sample(settings: &crate::SampleSettings, n: usize, culprit: Culprit) -> Self {
        let e = settings.estimate(n);
        Self::new(
            culprit,
            format!(
                "{} chains x ({} warm-up + {} draws x thin {}) of {n} steps",
                settings.chains, settings.warmup, settings.draws, settings.thin
            ),
            e.bytes,
            e.state_updates * Limits::WORK_PER_SAMPLE_STEP,
        )
    }

    /// One plan: `scenarios x horizon` target positions and `x drones` offsets (stored
    /// in the scenarios and in the evaluation engine's lanes, about three copies), the
    /// rendezvous command sets `S_ij` (`drones x horizon^2` positions and commands), and
    /// the evaluations of the seed and the hill-climb, each `scenarios x horizon x
    /// drones` utility terms.
    pub fn plan(
        scenarios: usize,
        horizon: usize,
        drones: usize,
        seed_evaluations: f64,
        climb_evaluations: usize,
        culprit: Culprit,
    ) -> Self {
        let (n, t, nd) = (scenarios as f64, horizon as f64, drones as f64);
        let per_scenario_step = 8.0 * 2.0 * (1.0 + nd) * 3.0 + 8.0 * 4.0;
        let memory = n * t * per_scenario_step + nd * t * t * 64.0;
        let terms = n * t * nd;
        // The rendezvous sets: a least-norm solve per (drone, step), O(T) each, and a
        // T-step rollout.
        let sets = nd * t * t * 100.0;
        let work = (seed_evaluations + climb_evaluations as f64 + 1.0)
            * terms
            * Limits::WORK_PER_UTILITY_TERM
            + sets;
        Self::new(
            culprit,
            format!("a plan of {drones} drones over {horizon} steps on {scenarios} scenarios"),
            memory,
            work,
        )
    }

    /// The same need repeated `times` times in sequence (re-plans of a closed loop,
    /// Monte Carlo runs): the work adds up, the memory does not.
    #[must_use]
    pub fn repeated(mut self, times: usize) -> Self {
        self.work *= times as f64;
        self
    }

    /// The same need `copies` times at once (parallel Monte Carlo runs): memory and work
    /// add up.
    #[must_use]
    pub fn in_parallel(mut self, copies: usize) -> Self {
        self.memory *= copies as f64;
        self
    }

    /// This need and `other` one after the other, blaming `self`'s culprit: the work
    /// adds up, and so does the memory (the commands keep the first step's results, the
    /// tracked history or the Gibbs draws, while the next one runs).
    #[must_use]
    pub fn then(mut self, other: &Need) -> Self {
        self.memory += other.memory;
        self.work += other.work;
        self
    }
}

/// What a command does with a scenario, for [`Scenario::check_limits`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScenarioCommand {
    /// The default run: tracking and a Gibbs run on the history, a plan per utility, one
    /// closed-loop mission.
    Report,
    /// `plan`: one plan (`all_utilities`: three).
    Plan {
        /// Whether all three utilities are planned.
        all_utilities: bool,
    },
    /// `run`: one closed-loop mission.
    Run,
    /// `run --monte-carlo N`: `runs` missions, `threads` at a time.
    MonteCarlo {
        /// The number of missions.
        runs: usize,
        /// How many run at once.
        threads: usize,
    },
}

/// The size fields of a scenario that [`Scenario::check_limits`] may blame, with the
/// value the embedded scenario gives each (the reference a field is reset to when
/// finding which one makes a need too large).
const SIZE_FIELDS: [(&str, usize); 8] = [
    ("horizon", 6),
    ("history", 12),
    ("mission_steps", 12),
    ("drones", 3),
    ("planner.scenarios", 200),
    ("planner.max_evaluations", 1000),
    ("sampler.chains", 4),
    ("sampler.draws", 1000),
];

impl Scenario {
    /// The estimated memory and work of `command` on this scenario (blaming the
    /// `horizon` field; [`Scenario::check_limits`] finds the field to blame).
    pub fn need(&self, command: ScenarioCommand) -> Need {
        let culprit = Culprit::Field(self.field_location("horizon"));
        let t = self.horizon;
        let nd = self.drones.len();
        let total = self.history + self.mission_steps + t;
        let simulate = Need::track(total, t, culprit.clone());
        let seed = &self.planner.planner.seed;
        let assignments = (t as f64).powi(nd.min(1 << 20) as i32);
        let seed_evaluations = if assignments <= seed.enumeration_limit as f64 {
            assignments
        } else {
            (seed.starts * seed.max_sweeps) as f64 * nd as f64 * t as f64
        };
        let plan = Need::plan(
            self.planner.evaluation.scenarios,
            t,
            nd,
            seed_evaluations,
            self.planner.planner.climb.max_evaluations,
            culprit.clone(),
        );
        let mission = simulate
            .clone()
            .then(&plan.clone().repeated(self.mission_steps + 1));
        let what = match command {
            ScenarioCommand::Plan {
                all_utilities: false,
            } => "a plan".to_owned(),
            ScenarioCommand::Plan {
                all_utilities: true,
            } => "three plans".to_owned(),
            ScenarioCommand::Run => "a closed-loop mission".to_owned(),
            ScenarioCommand::MonteCarlo { runs, .. } => format!("{runs} closed-loop missions"),
            ScenarioCommand::Report => "the default run".to_owned(),
        };
        let mut need = match command {
            ScenarioCommand::Plan { all_utilities } => {
                let plans = if all_utilities { 3 } else { 1 };
                simulate.then(&plan.repeated(plans))
            }
            ScenarioCommand::Run => mission,
            ScenarioCommand::MonteCarlo { runs, threads } => mission
                .in_parallel(threads.clamp(1, runs.max(1)))
                .repeated(runs),
            ScenarioCommand::Report => {
                // As `report::gibbs_on_history` runs it: forecast over the horizon.
                let s = crate::SampleSettings {
                    forecast: t,
                    ..self.sampler.clone()
                };
                let gibbs = Need::sample(&s, self.history, culprit.clone());
                mission.then(&plan.repeated(3)).then(&gibbs)
            }
        };
        need.what = format!(
            "{what} of {nd} drones over {t} steps on {} scenarios per plan",
            self.planner.evaluation.scenarios
        );
        need
    }

    /// Checks `command` on this scenario against `limits` before anything is computed.
    ///
    /// # Errors
    ///
    /// [`Error::TooLarge`] naming the size field (`horizon`, `planner.scenarios`,
    /// `drones`, ...) with its line: of the fields larger than in the embedded scenario,
    /// the one whose reset to the embedded value lowers the exceeded estimate most (the
    /// file alone when none is larger).
    pub fn check_limits(&self, limits: &Limits, command: ScenarioCommand) -> Result<()> {
        let need = self.need(command);
        let Err(e) = limits.check(&need) else {
            return Ok(());
        };
        let Error::TooLarge { resource, .. } = e else {
            return Err(e);
        };
        let amount = |n: &Need| match resource {
            Resource::Memory => n.memory,
            Resource::Work => n.work,
        };
        let mut blame: Option<(&str, f64)> = None;
        for (field, reference) in SIZE_FIELDS {
            let mut smaller = self.clone();
            let value = match field {
                "horizon" => &mut smaller.horizon,
                "history" => &mut smaller.history,
                "mission_steps" => &mut smaller.mission_steps,
                "planner.scenarios" => &mut smaller.planner.evaluation.scenarios,
                "planner.max_evaluations" => &mut smaller.planner.planner.climb.max_evaluations,
                "sampler.chains" => &mut smaller.sampler.chains,
                "sampler.draws" => &mut smaller.sampler.draws,
                _ => {
                    if smaller.drones.len() > reference {
                        smaller.drones.truncate(reference);
                    }
                    &mut 0
                }
            };
            if *value > reference {
                *value = reference;
            }
            let saved = amount(&need) - amount(&smaller.need(command));
            if saved > 0.0 && blame.is_none_or(|(_, best)| saved > best) {
                blame = Some((field, saved));
            }
        }
        // No size field above the embedded scenario's: the limit is below what even a
        // scenario of the embedded size needs, so blame the file as a whole.
        let culprit = Culprit::Field(match blame {
            Some((field, _)) => self.field_location(field),
            None => Location::file(&self.field_location("horizon").file),
        });
        let estimate = amount(&need);
        Err(Error::TooLarge {
            culprit,
            what: need.what,
            resource,
            estimate,
            limit: match resource {
                Resource::Memory => limits.max_memory,
                Resource::Work => limits.max_work,
            },
        })
    }
}

/// A byte count for messages: `1.2 TB`, `38.1 GB`, `512 KB` (powers of 1024, one decimal).
pub(crate) fn bytes(b: f64) -> String {
    const UNITS: [&str; 6] = ["bytes", "KB", "MB", "GB", "TB", "PB"];
    let mut v = b;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{v:.0} bytes")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

/// An operation count for messages: `3.2e13`.
pub(crate) fn operations(w: f64) -> String {
    format!("{w:.1e}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(Limits::parse_size("512").unwrap(), 512.0);
        assert_eq!(Limits::parse_size("8G").unwrap(), 8.0 * 1024.0f64.powi(3));
        assert_eq!(Limits::parse_size("8GiB").unwrap(), 8.0 * 1024.0f64.powi(3));
        assert_eq!(Limits::parse_size("1.5m").unwrap(), 1.5 * 1024.0 * 1024.0);
        assert!(Limits::parse_size("-1G").is_err());
        assert!(Limits::parse_size("8X").is_err());
        assert!(Limits::parse_size("G").is_err());
        assert!(Limits::parse_work("1e13").is_ok());
        assert!(Limits::parse_work("inf").is_err());
    }

    #[test]
    fn byte_counts_are_written_with_binary_units() {
        assert_eq!(bytes(100.0), "100 bytes");
        assert_eq!(bytes(2048.0), "2.0 KB");
        assert_eq!(bytes(Limits::DEFAULT_MAX_MEMORY), "4.0 GB");
    }

    #[test]
    fn the_reference_sizes_are_the_embedded_scenarios() {
        let s = Scenario::paper().unwrap();
        let actual = [
            s.horizon,
            s.history,
            s.mission_steps,
            s.drones.len(),
            s.planner.evaluation.scenarios,
            s.planner.planner.climb.max_evaluations,
            s.sampler.chains,
            s.sampler.draws,
        ];
        for ((field, reference), value) in SIZE_FIELDS.iter().zip(actual) {
            assert_eq!(*reference, value, "{field}");
        }
        // So the embedded scenario itself blames no field when a limit is lowered.
        let e = s
            .check_limits(
                &Limits {
                    max_memory: 1.0,
                    max_work: 1.0,
                },
                ScenarioCommand::Report,
            )
            .unwrap_err();
        assert!(
            e.to_string().starts_with("<embedded default scenario>: "),
            "{e}"
        );
    }

    #[test]
    fn a_nan_estimate_is_refused() {
        let need = Need::new(Culprit::flag("--x"), "x", f64::NAN, 0.0);
        assert!(Limits::default().check(&need).is_err());
    }
}
