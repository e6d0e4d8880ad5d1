//! The error type of `mission`.

use std::fmt;
use std::path::{Path, PathBuf};

use thiserror::Error;

/// Where in an input file a problem is: the file, the line (1-based) and the field.
///
/// Displayed as `file:line: field` (the parts that are known), the prefix of every
/// bad-input message, so that an editor or a person can jump to it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// The file as the user named it.
    pub file: PathBuf,
    /// The 1-based line, when known.
    pub line: Option<usize>,
    /// The field: a dotted TOML key (`target.prior_cov`, `drones[2].vmax`) or a CSV
    /// column (`y2`), when known.
    pub field: Option<String>,
}

impl Location {
    /// A location in `file` with neither line nor field.
    pub fn file(file: &Path) -> Self {
        Self {
            file: file.to_path_buf(),
            line: None,
            field: None,
        }
    }

    /// The same location at `line`.
    #[must_use]
    pub fn at_line(mut self, line: usize) -> Self {
        self.line = Some(line);
        self
    }

    /// The same location naming `field`.
    #[must_use]
    pub fn with_field(mut self, field: impl Into<String>) -> Self {
        self.field = Some(field.into());
        self
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        if let Some(field) = &self.field {
            write!(f, ": field `{field}`")?;
        }
        Ok(())
    }
}

/// Everything that can go wrong in `mission`.
///
/// Bad inputs (a file that cannot be read, a malformed or inconsistent file, a flag that
/// is not supported yet, an output path that is not a folder, an input that asks for more
/// memory or work than the [`crate::Limits`]) are
/// [`Error::is_input_error`]: the command line prints them on one line and exits with
/// code 2, before anything is written. Errors of the lower
/// crates on validated inputs are numerical failures and exit with code 1.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum Error {
    /// An input file cannot be read (missing, not readable, not UTF-8).
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The system's reason.
        source: std::io::Error,
    },
    /// An input file is malformed or its contents are inconsistent.
    #[error("{location}: {message}")]
    Input {
        /// Where the problem is.
        location: Location,
        /// What is wrong, in one line.
        message: String,
    },
    /// A command-line option that belongs to a later release.
    #[error("{flag} is not supported yet: {reason}")]
    Unsupported {
        /// The option.
        flag: &'static str,
        /// Why, and what to use instead.
        reason: &'static str,
    },
    /// A command-line value outside its domain.
    #[error("invalid value for {option}: {message}")]
    InvalidOption {
        /// The option.
        option: &'static str,
        /// What is wrong.
        message: String,
    },
    /// An output cannot be written.
    #[error("{}: cannot write: {source}", path.display())]
    Write {
        /// The file or folder.
        path: PathBuf,
        /// The system's reason.
        source: std::io::Error,
    },
    /// The output folder's path exists and is not a folder (a file, say). It is left as
    /// it is.
    #[error("{}: the output folder exists and is not a folder; it was left as it is", path.display())]
    NotAFolder {
        /// The output folder's path.
        path: PathBuf,
    },
    /// A file the command writes exists in the output folder as something else than a
    /// file (a folder, say). The output folder is left as it was.
    #[error("{}: exists and is not a file; the output folder was left as it was", path.display())]
    NotAFile {
        /// The entry in the output folder.
        path: PathBuf,
    },
    /// Replacing the output folder's files failed (`cause`) and undoing the renames
    /// done so far failed too; nothing was deleted: the previous files not back in place
    /// are in `kept` (their hidden set-aside names in the output folder).
    #[error(
        "{}: {cause}; the previous files could not all be put back ({source}); still set aside: {}",
        path.display(),
        paths(kept)
    )]
    Restore {
        /// The output folder.
        path: PathBuf,
        /// The set-aside files (`.NAME.swarm-mission-old-*` in the output folder) that
        /// hold previous contents not back under their names; empty when only a new
        /// file could not be removed again.
        kept: Vec<PathBuf>,
        /// Why the replacement failed.
        cause: Box<Error>,
        /// Why putting the previous files back failed.
        source: std::io::Error,
    },
    /// A command would need more memory or work than [`crate::Limits`] allows: refused
    /// before anything is computed, naming the input that asks for it.
    #[error("{culprit}: {what} would need about {}, more than the limit of {} (raise it with {})",
        resource_amount(*resource, *estimate), resource_limit(*resource, *limit), resource_flag(*resource))]
    TooLarge {
        /// The field or flag that asks for it.
        culprit: crate::limits::Culprit,
        /// What would be computed.
        what: String,
        /// The limit exceeded.
        resource: crate::limits::Resource,
        /// The estimate, bytes or operations.
        estimate: f64,
        /// The limit, bytes or operations.
        limit: f64,
    },
    /// A figure could not be drawn.
    #[error("figure {figure}: {message}")]
    Plot {
        /// The figure's file name.
        figure: &'static str,
        /// The drawing backend's message.
        message: String,
    },
    /// An error of the target model, filter or forecast (`track-core`).
    #[error(transparent)]
    Track(#[from] track_core::Error),
    /// An error of the samplers (`track-mcmc`).
    #[error(transparent)]
    Mcmc(#[from] track_mcmc::Error),
    /// An error of the drone model (`swarm-dyn`).
    #[error(transparent)]
    Dynamics(#[from] swarm_dyn::Error),
    /// An error of the utilities (`utility`).
    #[error(transparent)]
    Utility(#[from] utility::Error),
    /// An error of the planner (`planner`).
    #[error(transparent)]
    Planner(#[from] planner::Error),
    /// An error of the multi-target tracker (`track-multi`).
    #[error(transparent)]
    Multi(#[from] track_multi::Error),
}

impl Error {
    /// Whether the error is the user's input (exit code 2) rather than a failure of
    /// the computation (exit code 1).
    pub fn is_input_error(&self) -> bool {
        matches!(
            self,
            Error::Read { .. }
                | Error::Input { .. }
                | Error::Unsupported { .. }
                | Error::InvalidOption { .. }
                | Error::NotAFolder { .. }
                | Error::NotAFile { .. }
                | Error::TooLarge { .. }
        )
    }

    /// The process exit code for this error: 2 for bad input, 1 otherwise.
    pub fn exit_code(&self) -> i32 {
        if self.is_input_error() { 2 } else { 1 }
    }

    pub(crate) fn input(location: Location, message: impl Into<String>) -> Self {
        Error::Input {
            location,
            message: message.into(),
        }
    }
}

/// A number for messages: plain when moderate (`0.25`, `150000`), in scientific notation
/// when huge or tiny (`1e200`, `1e-200`), so that a message stays one readable line.
pub(crate) fn num(v: f64) -> String {
    if v == 0.0 || (1e-4..1e9).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

fn resource_amount(r: crate::limits::Resource, v: f64) -> String {
    match r {
        crate::limits::Resource::Memory => format!("{} of memory", crate::limits::bytes(v)),
        crate::limits::Resource::Work => format!("{} operations", crate::limits::operations(v)),
    }
}

fn resource_limit(r: crate::limits::Resource, v: f64) -> String {
    match r {
        crate::limits::Resource::Memory => crate::limits::bytes(v),
        crate::limits::Resource::Work => crate::limits::operations(v),
    }
}

fn resource_flag(r: crate::limits::Resource) -> &'static str {
    match r {
        crate::limits::Resource::Memory => "--max-memory SIZE",
        crate::limits::Resource::Work => "--max-work N",
    }
}

fn paths(ps: &[PathBuf]) -> String {
    if ps.is_empty() {
        return "none".to_owned();
    }
    let v: Vec<String> = ps.iter().map(|p| p.display().to_string()).collect();
    v.join(" and ")
}

/// Shorthand for `Result<T, mission::Error>`.
pub type Result<T> = core::result::Result<T, Error>;
