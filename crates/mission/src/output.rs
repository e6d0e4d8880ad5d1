//! Output files: the CSV and JSON formats, and an output folder that is written all at
//! once or not at all.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use track_core::Gaussian;

use crate::error::{Error, Result};

/// The files of one command, kept in memory until [`Output::commit`] writes them.
///
/// Everything is computed and validated first; `commit` then writes the files into a
/// fresh temporary folder next to the destination and moves them into place, so an
/// error never leaves a half-written output folder behind.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Output {
    files: Vec<(String, Vec<u8>)>,
}

impl Output {
    /// No files.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds (or replaces) the file `name` (a plain file name).
    pub fn add(&mut self, name: &str, contents: impl Into<Vec<u8>>) {
        let contents = contents.into();
        match self.files.iter_mut().find(|(n, _)| n == name) {
            Some(slot) => slot.1 = contents,
            None => self.files.push((name.to_owned(), contents)),
        }
    }

    /// The file names, in the order they were added.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.files.iter().map(|(n, _)| n.as_str())
    }

    /// The contents of `name`.
    pub fn get(&self, name: &str) -> Option<&[u8]> {
        self.files
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, c)| c.as_slice())
    }

    /// Writes the files into `dir` (created if needed; files of the same names are
    /// replaced, others left alone).
    ///
    /// The files are first written into a temporary folder in `dir`'s parent, then
    /// renamed into `dir` (or the whole folder renamed when `dir` did not exist), so
    /// `dir` never holds a partly written file.
    ///
    /// # Errors
    ///
    /// [`Error::Write`] naming the path that failed; the temporary folder is removed.
    pub fn commit(&self, dir: &Path) -> Result<()> {
        let werr = |path: &Path| {
            let path = path.to_path_buf();
            move |source| Error::Write { path, source }
        };
        let parent = match dir.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(werr(&parent))?;
        let base = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".to_owned());
        let tmp = parent.join(format!(".{base}.tmp-{}-{}", std::process::id(), unique()));
        let result = (|| -> Result<()> {
            std::fs::create_dir(&tmp).map_err(werr(&tmp))?;
            for (name, contents) in &self.files {
                let p = tmp.join(name);
                std::fs::write(&p, contents).map_err(werr(&p))?;
            }
            if !dir.exists() && std::fs::rename(&tmp, dir).is_ok() {
                return Ok(());
            }
            std::fs::create_dir_all(dir).map_err(werr(dir))?;
            for (name, _) in &self.files {
                let to = dir.join(name);
                std::fs::rename(tmp.join(name), &to).map_err(werr(&to))?;
            }
            Ok(())
        })();
        let _ = std::fs::remove_dir_all(&tmp);
        result
    }
}

fn unique() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos() as u64)
        .unwrap_or(0);
    nanos ^ (COUNTER.fetch_add(1, Ordering::Relaxed) << 32)
}

/// The header of the state CSVs: `k,m1,m2,m3,m4,P11,P12,...,P44` (covariance
/// row-major), with optional extra columns after it.
pub fn state_header(extra: &[&str]) -> String {
    let mut s = String::from("k,m1,m2,m3,m4");
    for i in 1..=4 {
        for j in 1..=4 {
            let _ = write!(s, ",P{i}{j}");
        }
    }
    for e in extra {
        let _ = write!(s, ",{e}");
    }
    s.push('\n');
    s
}

/// One row of a state CSV: `k`, the mean, the covariance row-major, then `extra`. Numbers
/// are written in Rust's shortest round-trip form, so reading them back gives the
/// computed `f64` exactly.
pub fn state_row(out: &mut String, k: usize, g: &Gaussian<f64, 4>, extra: &[f64]) {
    let _ = write!(out, "{k}");
    for i in 0..4 {
        let _ = write!(out, ",{}", g.mean[i]);
    }
    for i in 0..4 {
        for j in 0..4 {
            let _ = write!(out, ",{}", g.cov[(i, j)]);
        }
    }
    for e in extra {
        let _ = write!(out, ",{e}");
    }
    out.push('\n');
}

/// A state CSV from `(k, belief)` pairs, with per-row extra columns named `extra`.
pub fn states_csv<'a>(
    rows: impl IntoIterator<Item = (usize, &'a Gaussian<f64, 4>, Vec<f64>)>,
    extra: &[&str],
) -> String {
    let mut s = state_header(extra);
    for (k, g, e) in rows {
        state_row(&mut s, k, g, &e);
    }
    s
}

/// A matrix as JSON rows.
pub fn matrix_json<const R: usize, const C: usize>(
    m: &nalgebra::SMatrix<f64, R, C>,
) -> serde_json::Value {
    serde_json::Value::Array(
        (0..R)
            .map(|i| serde_json::json!((0..C).map(|j| m[(i, j)]).collect::<Vec<f64>>()))
            .collect(),
    )
}

/// Pretty JSON with a final newline.
pub fn json_text(v: &serde_json::Value) -> String {
    let mut s = serde_json::to_string_pretty(v).unwrap_or_else(|_| "{}".to_owned());
    s.push('\n');
    s
}
