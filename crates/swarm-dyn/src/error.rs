//! The error type of `swarm-dyn`.

use thiserror::Error;

/// Everything that can go wrong in `swarm-dyn`.
///
/// Each variant names the input it is about, so that a message points at the faulty
/// datum; errors of `track-core` (discretisation, filter) are wrapped unchanged.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Error {
    /// A scalar parameter is outside its domain.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What the domain is.
        reason: &'static str,
    },
    /// A command is outside the speed-limit disc `|u| <= g Vmax` of the limit or model it
    /// is checked against (a command built under a looser limit is accepted by a model
    /// whenever its norm is within the model's own bound).
    #[error(
        "inadmissible command{}: |u| = {norm} m/s^2 exceeds the bound g*Vmax = {bound} m/s^2",
        index_suffix(*.index)
    )]
    InadmissibleCommand {
        /// The norm `|u|` of the command, m/s².
        norm: f64,
        /// The admissible bound `g Vmax` of the model, m/s².
        bound: f64,
        /// The position of the command in its sequence, if in one.
        index: Option<usize>,
    },
    /// A value that must be finite is NaN or infinite.
    #[error("{what} is not finite (at index {index})")]
    NonFinite {
        /// The input that holds the value.
        what: &'static str,
        /// The position of the first non-finite value.
        index: usize,
    },
    /// Sizes that must agree do not.
    #[error("{what}: expected length {expected}, found {found}")]
    DimensionMismatch {
        /// The input whose size is wrong.
        what: &'static str,
        /// The size that was expected.
        expected: usize,
        /// The size that was given.
        found: usize,
    },
    /// A sequence that must not be empty is empty.
    #[error("{what} is empty")]
    EmptySequence {
        /// The sequence.
        what: &'static str,
    },
    /// The `S_ij` table would hold more commands than can be addressed or allocated.
    #[error(
        "rendezvous table for {drones} drones x {horizon} points needs {drones} x {horizon}^2 commands, more than can be allocated"
    )]
    TableTooLarge {
        /// The number of drones `Nd`.
        drones: usize,
        /// The number of points (the horizon) `T`.
        horizon: usize,
    },
    /// An error of the underlying linear-Gaussian machinery (`track-core`).
    #[error(transparent)]
    Track(#[from] track_core::Error),
    /// The mean wind is at least a drone's airspeed limit: the drone cannot hold its
    /// position (the scenario is meaningless for it).
    #[error(
        "the mean wind of {wind_speed} m/s is not below {}'s airspeed limit vmax = {vmax} m/s: it cannot hold its position",
        drone_name(*.drone)
    )]
    WindExceedsAirspeed {
        /// The drone (its index in the list checked), if known.
        drone: Option<usize>,
        /// `|w̄|`, m/s.
        wind_speed: f64,
        /// The drone's `Vmax`, m/s.
        vmax: f64,
    },
    /// A wind grid is malformed.
    #[error("invalid wind grid: {reason}")]
    InvalidWindGrid {
        /// What is wrong.
        reason: &'static str,
    },
}

fn drone_name(drone: Option<usize>) -> String {
    match drone {
        Some(i) => format!("drone {i}"),
        None => "the drone".to_string(),
    }
}

fn index_suffix(index: Option<usize>) -> String {
    match index {
        Some(k) => format!(" at index {k}"),
        None => String::new(),
    }
}

/// Shorthand for `Result<T, swarm_dyn::Error>`.
pub type Result<T> = core::result::Result<T, Error>;
