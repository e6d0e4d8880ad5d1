//! The error type of `planner`.

use thiserror::Error;

/// Everything that can go wrong in `planner`.
///
/// Bad problems are rejected before any work starts, each variant naming the faulty
/// input; errors of the lower crates are wrapped unchanged.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Error {
    /// A problem without drones.
    #[error("the problem has no drones")]
    NoDrones,
    /// A problem of several targets without any ([`crate::Problem::new_multi`]).
    #[error("the problem has no targets (at least one forecast is needed)")]
    NoTargets,
    /// A planning horizon of zero steps.
    #[error("the planning horizon is 0 steps (at least 1 is needed)")]
    ZeroHorizon,
    /// The target forecast covers fewer steps than the planning horizon.
    #[error("the target forecast covers {forecast} steps, fewer than the horizon of {horizon}")]
    ForecastTooShort {
        /// The forecast's number of steps.
        forecast: usize,
        /// The planning horizon `T`.
        horizon: usize,
    },
    /// A value that must be finite is NaN or infinite.
    #[error("{what} is not finite (at index {index})")]
    NonFinite {
        /// The input that holds the value.
        what: &'static str,
        /// The index of the first non-finite value (a drone, a step, a flat index).
        index: usize,
    },
    /// Sizes that must agree do not.
    #[error("{what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// The input whose size is wrong.
        what: &'static str,
        /// The size that was expected.
        expected: usize,
        /// The size that was given.
        found: usize,
    },
    /// A setting is outside its domain.
    #[error("invalid setting {name} = {value}: {reason}")]
    InvalidSetting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What the domain is.
        reason: &'static str,
    },
    /// A buffer the inputs ask for does not fit: its element count overflows `usize`, or
    /// the allocation fails.
    #[error("{what} is too large: {count:?} elements (overflow or allocation failure)")]
    TooLarge {
        /// The buffer and the sizes it is the product of.
        what: &'static str,
        /// The element count asked for (`None` when it overflows `usize`).
        count: Option<usize>,
    },
    /// An internal invariant failed (a bug of this crate, never bad input): reported
    /// rather than hidden behind a fallback value.
    #[error("internal error: {0}")]
    Internal(&'static str),
    /// A mission with a shrinking horizon has already reached its end.
    #[error("the mission ended after {steps} intervals: nothing is left to plan")]
    MissionComplete {
        /// The number of intervals the mission lasted.
        steps: usize,
    },
    /// A no-fly zone whose polygon is not a simple polygon with area.
    #[error("no-fly zone '{zone}': {defect}")]
    InvalidZone {
        /// The zone's name (empty for a bare [`crate::Polygon`]).
        zone: String,
        /// What is wrong with its polygon.
        defect: crate::no_fly::PolygonDefect,
    },
    /// Two no-fly zones of the same name.
    #[error("two no-fly zones are named '{zone}'")]
    DuplicateZone {
        /// The name.
        zone: String,
    },
    /// A drone whose start (mean position) lies in a no-fly zone: no path from it keeps
    /// out of the zone.
    #[error("drone {drone} starts inside no-fly zone '{zone}'")]
    StartsInZone {
        /// The drone (0-based).
        drone: usize,
        /// The zone's name.
        zone: String,
    },
    /// A combination of options this crate does not plan for yet.
    #[error("unsupported: {0}")]
    Unsupported(&'static str),
    /// Two drones start closer than the separation asked for
    /// ([`crate::Problem::with_separation`]).
    #[error(
        "drones {first} and {second} start {distance} m apart, closer than the separation of {separation} m"
    )]
    DronesTooClose {
        /// The first drone (0-based, the lower index).
        first: usize,
        /// The second drone.
        second: usize,
        /// Their distance, metres.
        distance: f64,
        /// The separation, metres.
        separation: f64,
    },
    /// No plan the planner could form keeps every pair of drones separated at every
    /// instant (the seed's assignments, its stations and coasting all conflict): the
    /// first conflict of the last candidate tried.
    #[error(
        "no separated plan: drones {first} and {second} come closer than the separation over interval {step}"
    )]
    NoSeparatedPlan {
        /// The first drone (0-based, the lower index).
        first: usize,
        /// The second drone.
        second: usize,
        /// The interval (0-based) of the conflict.
        step: usize,
    },
    /// A baseline planner found no candidate plan that keeps out of the no-fly zones and
    /// keeps the separation within its draw limit.
    #[error(
        "{planner}: no admissible candidate (out of the no-fly zones and separated) in {draws} draws"
    )]
    NoAdmissibleCandidate {
        /// The baseline.
        planner: &'static str,
        /// The candidate draws tried.
        draws: usize,
    },
    /// An error of the drone model (`swarm-dyn`): an inadmissible warm-start command, a
    /// bad start covariance.
    #[error(transparent)]
    Dynamics(#[from] swarm_dyn::Error),
    /// An error of the utility machinery (`utility`).
    #[error(transparent)]
    Utility(#[from] utility::Error),
    /// An error of the target filter or forecast (`track-core`).
    #[error(transparent)]
    Track(#[from] track_core::Error),
}

/// Shorthand for `Result<T, planner::Error>`.
pub type Result<T> = core::result::Result<T, Error>;

pub(crate) fn check_finite_slice<const N: usize>(
    values: &[nalgebra::SVector<f64, N>],
    what: &'static str,
) -> Result<()> {
    match values.iter().position(|v| !v.iter().all(|x| x.is_finite())) {
        Some(index) => Err(Error::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// `a * b * c` as a checked element count of the buffer `what`.
pub(crate) fn checked_size(what: &'static str, factors: &[usize]) -> Result<usize> {
    factors
        .iter()
        .try_fold(1usize, |acc, &f| acc.checked_mul(f))
        .ok_or(Error::TooLarge { what, count: None })
}

/// An empty vector with room for `count` elements, or [`Error::TooLarge`].
pub(crate) fn try_vec<T>(what: &'static str, count: usize) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(count).map_err(|_| Error::TooLarge {
        what,
        count: Some(count),
    })?;
    Ok(v)
}

pub(crate) fn setting(
    name: &'static str,
    value: f64,
    ok: bool,
    reason: &'static str,
) -> Result<()> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(Error::InvalidSetting {
            name,
            value,
            reason,
        })
    }
}
