//! The error type of `track-multi`.

use thiserror::Error;

/// Everything that can go wrong in `track-multi`.
///
/// Each variant names the input and, where there is one, the row or scan of the datum, so
/// that a command-line front end can point at the faulty line.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Error {
    /// An error of the single-target layer (a model, a Gaussian, a filter step).
    #[error(transparent)]
    Core(#[from] track_core::Error),
    /// A scalar setting is outside its domain (or not finite).
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// The setting (`p_detect`, `clutter_density`, `gate_probability`, ...).
        name: &'static str,
        /// Its value.
        value: f64,
        /// What the domain is.
        reason: &'static str,
    },
    /// An area whose lower corner is not strictly below its upper corner on some axis, or
    /// whose corners are not finite.
    #[error("invalid area on axis {axis}: min = {min}, max = {max} (need finite min < max)")]
    InvalidArea {
        /// The axis (0-based).
        axis: usize,
        /// The lower bound given.
        min: f64,
        /// The upper bound given.
        max: f64,
    },
    /// A detection with a non-finite component.
    #[error("detection at row {row} (scan k = {k}) has a non-finite component {component}")]
    NonFinite {
        /// The row in the list of detections given (0-based).
        row: usize,
        /// The scan it belongs to.
        k: usize,
        /// The component (0-based).
        component: usize,
    },
    /// Scans out of order: each row's `k` must equal the previous row's or follow it by
    /// one, starting at 1 (a scan with no detection is still listed, as an empty row).
    #[error("row {row}: scan k = {found} out of order (expected {expected})")]
    ScanOrder {
        /// The row in the list of detections given (0-based).
        row: usize,
        /// The scan index found.
        found: usize,
        /// What was expected there.
        expected: String,
    },
    /// A track-management rule that cannot work (`confirm = [M, N]` with `M > N`, ...).
    #[error("invalid track rule {name}: {reason}")]
    InvalidTrackRule {
        /// The rule (`confirm`, `delete_after`).
        name: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A model the multi-target layer cannot use as is.
    #[error("unsupported model: {reason}")]
    UnsupportedModel {
        /// What is missing.
        reason: &'static str,
    },
    /// A cluster of gated tracks and detections has more joint events than the exact JPDA
    /// enumeration was allowed to visit.
    #[error(
        "JPDA cluster of {tracks} tracks and {detections} detections has more than {limit} joint events"
    )]
    ClusterTooLarge {
        /// Tracks in the cluster.
        tracks: usize,
        /// Detections in the cluster.
        detections: usize,
        /// The limit on the events enumerated.
        limit: u64,
    },
    /// The optimal assignment solver failed (a cost it cannot handle).
    #[error("assignment failed: {reason}")]
    Assignment {
        /// What went wrong.
        reason: &'static str,
    },
    /// Two inputs that must have the same length do not.
    #[error("{what}: expected length {expected}, found {found}")]
    DimensionMismatch {
        /// The input whose size is wrong.
        what: &'static str,
        /// The size that was expected.
        expected: usize,
        /// The size that was given.
        found: usize,
    },
}

/// Shorthand for `Result<T, track_multi::Error>`.
pub type Result<T> = core::result::Result<T, Error>;
