//! Output files: the CSV and JSON formats, and an output folder that is replaced all at
//! once or not at all.

use std::ffi::{OsStr, OsString};
use std::fmt::Write as _;
use std::io::ErrorKind;
use std::path::{Component, Path, PathBuf};

use track_core::Gaussian;

use crate::error::{Error, Result};

/// The files of one command, kept in memory until [`Output::commit`] writes them.
///
/// Everything is computed and validated first; `commit` then writes the files into a
/// fresh temporary folder next to the destination and swaps it into place, so an error
/// never leaves a half-written output folder, nor one mixing two runs' files, behind.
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

    /// Checks, before anything is computed, that `dir` can be an output folder: it is
    /// a folder (or a link to one) or does not exist yet.
    ///
    /// # Errors
    ///
    /// [`Error::NotAFolder`] when `dir` exists and is not a folder.
    pub fn check_destination(dir: &Path) -> Result<()> {
        match std::fs::metadata(dir) {
            Ok(m) if !m.is_dir() => Err(Error::NotAFolder {
                path: dir.to_path_buf(),
            }),
            _ => Ok(()),
        }
    }

    /// Replaces the output folder `dir` by these files, all at once.
    ///
    /// Afterwards `dir` holds exactly these files plus the entries that are not the
    /// tool's: an entry whose name is neither in [`OUTPUT_FILE_NAMES`] nor one of these
    /// files (a user's notes, a sub-folder) is kept as it is; the tool's files of an
    /// earlier run that this one does not write are removed. `dir` and its missing
    /// parents are created; a link to a folder is followed.
    ///
    /// The files are written into a temporary folder next to `dir` (same parent, so
    /// same file system). If `dir` exists it is renamed aside to a backup folder next to
    /// it, the user's entries are moved from the backup into the temporary folder, the
    /// temporary folder is renamed to `dir`, and only then the backup (the previous
    /// run's files) is removed. On an error every step is undone: `dir` is put back as
    /// it was and the temporary folder removed. `dir` thus never mixes two runs' files;
    /// it is missing only between two renames.
    ///
    /// When `dir` cannot be renamed (it is the working folder or contains it, or it is
    /// a mount point), the files are replaced one by one inside it instead: each file
    /// is written in full before it is renamed into place, the previous files are
    /// parked in a backup folder inside `dir` and put back on an error.
    ///
    /// # Errors
    ///
    /// * [`Error::NotAFolder`] when `dir` exists and is not a folder (it is left alone);
    /// * [`Error::NotAFile`] when one of the files to write exists in `dir` as a folder;
    /// * [`Error::Write`] naming the path that failed (an output file as it would be
    ///   named in `dir`, or `dir` itself, or the temporary folder); `dir` is as before;
    /// * [`Error::Restore`], rarely (another run writing the same folder at the same
    ///   time), when the previous folder could not be put back: it names where the
    ///   previous contents are kept; nothing is deleted.
    pub fn commit(&self, dir: &Path) -> Result<()> {
        self.commit_with(dir, |path, contents| std::fs::write(path, contents))
    }

    /// [`Output::commit`] with each file written by `write(path, contents)` instead of
    /// [`std::fs::write`]: to sync files to disk, set their permissions, or inject
    /// failures in tests. `path` is the file in the temporary folder.
    ///
    /// # Errors
    ///
    /// As [`Output::commit`]; an error of `write` is an [`Error::Write`] naming the
    /// file as it would be named in `dir`.
    pub fn commit_with<W>(&self, dir: &Path, mut write: W) -> Result<()>
    where
        W: FnMut(&Path, &[u8]) -> std::io::Result<()>,
    {
        let dest = resolve(dir)?;
        let mode = mode_of(&dest)?;
        self.commit_inner(&dest, mode, &mut write, &mut |_| Ok(()))
    }

    /// The commit proper; `fault(step)` is called before each step that changes the
    /// file system, so tests can fail any of them.
    fn commit_inner(
        &self,
        dest: &Path,
        mode: Mode,
        write: &mut dyn FnMut(&Path, &[u8]) -> std::io::Result<()>,
        fault: &mut dyn FnMut(Step) -> std::io::Result<()>,
    ) -> Result<()> {
        for (name, _) in &self.files {
            let plain = matches!(
                Path::new(name).components().collect::<Vec<_>>().as_slice(),
                [Component::Normal(n)] if *n == OsStr::new(name)
            );
            if !plain {
                return Err(Error::Write {
                    path: dest.join(name),
                    source: std::io::Error::new(
                        std::io::ErrorKind::InvalidInput,
                        "an output file name must be a plain file name",
                    ),
                });
            }
        }
        let tag = format!("{}-{}", std::process::id(), unique());
        match mode {
            Mode::Swap => {
                let parent = parent_of(dest);
                std::fs::create_dir_all(&parent).map_err(werr(&parent))?;
                let base = dest
                    .file_name()
                    .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
                let stage = parent.join(format!(".{base}.swarm-mission-new-{tag}"));
                let backup = parent.join(format!(".{base}.swarm-mission-old-{tag}"));
                self.write_stage(dest, &stage, write)?;
                let result = self.swap(dest, &stage, &backup, fault);
                if result.is_err() {
                    self.remove_stage(&stage);
                }
                result
            }
            Mode::InPlace => {
                let stage = dest.join(format!(".swarm-mission-new-{tag}"));
                let old = dest.join(format!(".swarm-mission-old-{tag}"));
                self.write_stage(dest, &stage, write)?;
                let result = self.in_place(dest, &stage, &old, fault);
                self.remove_stage(&stage);
                result
            }
        }
    }

    /// Creates `stage` and writes every file into it; on an error removes it again.
    fn write_stage(
        &self,
        dest: &Path,
        stage: &Path,
        write: &mut dyn FnMut(&Path, &[u8]) -> std::io::Result<()>,
    ) -> Result<()> {
        std::fs::create_dir(stage).map_err(werr(stage))?;
        for (name, contents) in &self.files {
            if let Err(source) = write(&stage.join(name), contents) {
                self.remove_stage(stage);
                return Err(Error::Write {
                    path: dest.join(name),
                    source,
                });
            }
        }
        Ok(())
    }

    /// Removes the files of this output from `stage`, then `stage` if it is empty
    /// (never anything else: a user's file that is still there stays).
    fn remove_stage(&self, stage: &Path) {
        let names: Vec<OsString> = self.files.iter().map(|(n, _)| n.into()).collect();
        remove_named(stage, &names);
    }

    /// Whether `name` in an existing output folder is the tool's file (replaced or
    /// removed) rather than the user's (kept).
    fn owns(&self, name: &OsStr) -> bool {
        name.to_str()
            .is_some_and(|n| OUTPUT_FILE_NAMES.contains(&n) || self.get(n).is_some())
    }

    /// The entries of `dir` split into the tool's files and the others.
    fn classify(&self, dir: &Path, shown: &Path) -> Result<(Vec<OsString>, Vec<OsString>)> {
        let mut owned = Vec::new();
        let mut other = Vec::new();
        for entry in std::fs::read_dir(dir).map_err(werr(shown))? {
            let entry = entry.map_err(werr(shown))?;
            let name = entry.file_name();
            if self.owns(&name) {
                let kind = entry.file_type().map_err(werr(&shown.join(&name)))?;
                if kind.is_dir() {
                    return Err(Error::NotAFile {
                        path: shown.join(&name),
                    });
                }
                owned.push(name);
            } else {
                other.push(name);
            }
        }
        Ok((owned, other))
    }

    /// Moves the complete `stage` into place at `dest` (see [`Output::commit`]).
    fn swap(
        &self,
        dest: &Path,
        stage: &Path,
        backup: &Path,
        fault: &mut dyn FnMut(Step) -> std::io::Result<()>,
    ) -> Result<()> {
        // A few attempts: another run may create or move `dest` in between.
        for _ in 0..3 {
            match std::fs::symlink_metadata(dest) {
                Err(e) if e.kind() == ErrorKind::NotFound => {
                    match fault(Step::Swap).and_then(|()| std::fs::rename(stage, dest)) {
                        Ok(()) => return Ok(()),
                        Err(_) if std::fs::symlink_metadata(dest).is_ok() => continue,
                        Err(source) => return Err(werr(dest)(source)),
                    }
                }
                Err(source) => return Err(werr(dest)(source)),
                Ok(m) if !m.is_dir() => {
                    return Err(Error::NotAFolder {
                        path: dest.to_path_buf(),
                    });
                }
                Ok(_) => {}
            }
            match fault(Step::Backup).and_then(|()| std::fs::rename(dest, backup)) {
                Ok(()) => return self.swap_from_backup(dest, stage, backup, fault),
                Err(e) if e.kind() == ErrorKind::NotFound => continue,
                Err(source) => return Err(werr(dest)(source)),
            }
        }
        Err(werr(dest)(std::io::Error::other(
            "it kept changing while it was being replaced (another run writing it?)",
        )))
    }

    /// The swap once the previous folder is at `backup`: carries the user's entries
    /// over, renames `stage` to `dest`, removes `backup`; or undoes it all.
    fn swap_from_backup(
        &self,
        dest: &Path,
        stage: &Path,
        backup: &Path,
        fault: &mut dyn FnMut(Step) -> std::io::Result<()>,
    ) -> Result<()> {
        let mut carried: Vec<OsString> = Vec::new();
        let mut attempt = || -> Result<Vec<OsString>> {
            let (owned, other) = self.classify(backup, dest)?;
            for name in other {
                let to = stage.join(&name);
                fault(Step::Carry)
                    .and_then(|()| std::fs::rename(backup.join(&name), &to))
                    .map_err(werr(&dest.join(&name)))?;
                carried.push(name);
            }
            fault(Step::Swap)
                .and_then(|()| std::fs::rename(stage, dest))
                .map_err(werr(dest))?;
            Ok(owned)
        };
        match attempt() {
            Ok(owned) => {
                // The previous run's files; the new folder is in place whatever happens.
                remove_named(backup, &owned);
                Ok(())
            }
            Err(cause) => {
                let mut kept = Vec::new();
                let mut failure = None;
                for name in carried.iter().rev() {
                    if let Err(e) = std::fs::rename(stage.join(name), backup.join(name)) {
                        failure.get_or_insert(e);
                        if !kept.iter().any(|k| k == stage) {
                            kept.push(stage.to_path_buf());
                        }
                    }
                }
                if let Err(e) = std::fs::rename(backup, dest) {
                    failure.get_or_insert(e);
                    kept.insert(0, backup.to_path_buf());
                }
                match failure {
                    None => Err(cause),
                    Some(source) => Err(Error::Restore {
                        path: dest.to_path_buf(),
                        kept,
                        cause: Box::new(cause),
                        source,
                    }),
                }
            }
        }
    }

    /// Replaces the tool's files inside `dest` one by one (see [`Output::commit`]).
    fn in_place(
        &self,
        dest: &Path,
        stage: &Path,
        old: &Path,
        fault: &mut dyn FnMut(Step) -> std::io::Result<()>,
    ) -> Result<()> {
        // The staging folders (ours and a concurrent run's) are not the tool's files.
        let (owned, _) = self.classify(dest, dest)?;
        std::fs::create_dir(old).map_err(werr(old))?;
        let mut parked: Vec<OsString> = Vec::new();
        let mut placed: Vec<OsString> = Vec::new();
        let mut attempt = || -> Result<()> {
            for name in &owned {
                fault(Step::Park)
                    .and_then(|()| std::fs::rename(dest.join(name), old.join(name)))
                    .map_err(werr(&dest.join(name)))?;
                parked.push(name.clone());
            }
            for (name, _) in &self.files {
                let to = dest.join(name);
                fault(Step::Place)
                    .and_then(|()| std::fs::rename(stage.join(name), &to))
                    .map_err(werr(&to))?;
                placed.push(name.into());
            }
            Ok(())
        };
        let result = attempt();
        if let Err(cause) = result {
            let mut failure = None;
            for name in placed.iter().filter(|n| !parked.contains(n)) {
                if let Err(e) = std::fs::remove_file(dest.join(name)) {
                    failure.get_or_insert(e);
                }
            }
            for name in parked.iter().rev() {
                if let Err(e) = std::fs::rename(old.join(name), dest.join(name)) {
                    failure.get_or_insert(e);
                }
            }
            return match failure {
                None => {
                    let _ = std::fs::remove_dir(old);
                    Err(cause)
                }
                Some(source) => Err(Error::Restore {
                    path: dest.to_path_buf(),
                    kept: vec![old.to_path_buf()],
                    cause: Box::new(cause),
                    source,
                }),
            };
        }
        remove_named(old, &parked);
        Ok(())
    }
}

/// Every file name a command of this crate writes. In an existing output folder, an
/// entry of one of these names is the tool's (replaced, or removed when the new run
/// does not write it); any other entry is the user's and kept.
pub const OUTPUT_FILE_NAMES: &[&str] = &[
    "fig2_tracking.svg",
    "fig4_strategies.svg",
    "fig_mission_utility.svg",
    "measurements.csv",
    "truth.csv",
    "filtered.csv",
    "smoothed.csv",
    "forecast.csv",
    "posterior.csv",
    "fix_weights.csv",
    "plan.csv",
    "plan_closest.csv",
    "plan_tiers.csv",
    "plan_area.csv",
    "plan.json",
    "mission.csv",
    "montecarlo.csv",
    "summary.json",
    "report.md",
];

/// How an output folder is replaced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Write a sibling folder and rename it into place.
    Swap,
    /// Replace the files inside the folder (it cannot be renamed).
    InPlace,
}

/// The steps that change the file system, for the fault injection of the tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    /// Rename the previous folder to the backup.
    Backup,
    /// Move one of the user's entries into the new folder.
    Carry,
    /// Rename the new folder into place.
    Swap,
    /// (In place) move one of the previous files into the backup.
    Park,
    /// (In place) rename one new file into place.
    Place,
}

fn werr(path: &Path) -> impl FnOnce(std::io::Error) -> Error + use<> {
    let path = path.to_path_buf();
    move |source| Error::Write { path, source }
}

/// `dir`, or the folder it links to; a path without a final name (`.`, `a/..`) made
/// absolute.
fn resolve(dir: &Path) -> Result<PathBuf> {
    // Without a trailing `/`, which would follow a link where it should not.
    let dir: &Path = &dir.components().collect::<PathBuf>();
    let link = std::fs::symlink_metadata(dir).is_ok_and(|m| m.file_type().is_symlink());
    if link || dir.file_name().is_none() {
        std::fs::canonicalize(dir).map_err(werr(dir))
    } else {
        Ok(dir.to_path_buf())
    }
}

fn parent_of(dir: &Path) -> PathBuf {
    match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// How `dest` is replaced: in place when it cannot be renamed (it holds the working
/// folder, or it is a mount point), else swapped.
fn mode_of(dest: &Path) -> Result<Mode> {
    let meta = match std::fs::symlink_metadata(dest) {
        Err(e) if e.kind() == ErrorKind::NotFound => return Ok(Mode::Swap),
        Err(source) => return Err(werr(dest)(source)),
        Ok(m) => m,
    };
    if !meta.is_dir() {
        return Err(Error::NotAFolder {
            path: dest.to_path_buf(),
        });
    }
    let canonical = match std::fs::canonicalize(dest) {
        // Moved away meanwhile (another run's swap): the swap copes with that.
        Err(e) if e.kind() == ErrorKind::NotFound => return Ok(Mode::Swap),
        Err(source) => return Err(werr(dest)(source)),
        Ok(c) => c,
    };
    let holds_cwd = std::env::current_dir()
        .and_then(std::fs::canonicalize)
        .is_ok_and(|cwd| cwd.starts_with(&canonical));
    if holds_cwd || is_mount_point(&canonical, &meta) {
        Ok(Mode::InPlace)
    } else {
        Ok(Mode::Swap)
    }
}

#[cfg(unix)]
fn is_mount_point(dir: &Path, meta: &std::fs::Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    match dir.parent() {
        None => true,
        Some(p) => std::fs::metadata(p).is_ok_and(|pm| pm.dev() != meta.dev()),
    }
}

#[cfg(not(unix))]
fn is_mount_point(dir: &Path, _meta: &std::fs::Metadata) -> bool {
    dir.parent().is_none()
}

/// A number that differs between the calls of one process.
fn unique() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| u64::from(d.subsec_nanos()))
        .unwrap_or(0);
    nanos ^ (COUNTER.fetch_add(1, Ordering::Relaxed) << 32)
}

/// Removes the files `names` from `dir`, then `dir` if it is empty: best effort, and
/// never anything else.
fn remove_named(dir: &Path, names: &[OsString]) {
    for name in names {
        let _ = std::fs::remove_file(dir.join(name));
    }
    let _ = std::fs::remove_dir(dir);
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

#[cfg(test)]
mod tests {
    //! Every step of a commit that changes the file system is failed in turn: the
    //! previous folder must come back exactly, with no temporary or backup folder left.

    use super::*;
    use std::collections::BTreeMap;

    fn root(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!(
            "mission-unit-{name}-{}-{}",
            std::process::id(),
            unique()
        ));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// Every entry under `dir`, recursively: a file's relative path maps to its bytes, a
    /// folder's to `None`.
    fn tree(dir: &Path) -> BTreeMap<PathBuf, Option<Vec<u8>>> {
        let mut out = BTreeMap::new();
        let mut todo = vec![dir.to_path_buf()];
        while let Some(d) = todo.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                let rel = p.strip_prefix(dir).unwrap().to_path_buf();
                if p.is_dir() {
                    out.insert(rel, None);
                    todo.push(p);
                } else {
                    out.insert(rel, Some(std::fs::read(&p).unwrap()));
                }
            }
        }
        out
    }

    /// A previous run's folder with the user's file and sub-folder; returns the root.
    fn previous(name: &str) -> PathBuf {
        let root = root(name);
        let dest = root.join("out");
        std::fs::create_dir(&dest).unwrap();
        std::fs::write(dest.join("summary.json"), "old summary").unwrap();
        std::fs::write(dest.join("forecast.csv"), "old forecast").unwrap();
        std::fs::write(dest.join("notes.txt"), "mine").unwrap();
        std::fs::write(dest.join("zz.txt"), "mine too").unwrap();
        std::fs::create_dir(dest.join("sub")).unwrap();
        std::fs::write(dest.join("sub/x"), "x").unwrap();
        root
    }

    fn new_output() -> Output {
        let mut o = Output::new();
        o.add("summary.json", "new summary");
        o.add("filtered.csv", "new filtered");
        o.add("smoothed.csv", "new smoothed");
        o
    }

    /// Commits `new_output()` in `mode` failing the `nth` (0-based) call of `step`.
    fn fail_at(mode: Mode, step: Step, nth: usize) {
        let root = previous(&format!("{step:?}-{nth}"));
        let dest = root.join("out");
        let before = tree(&root);
        let mut seen = 0;
        let mut fault = |s: Step| {
            if s == step {
                seen += 1;
                if seen == nth + 1 {
                    return Err(std::io::Error::other("injected"));
                }
            }
            Ok(())
        };
        let err = new_output()
            .commit_inner(&dest, mode, &mut |p, c| std::fs::write(p, c), &mut fault)
            .unwrap_err();
        assert!(
            matches!(err, Error::Write { .. }),
            "{mode:?} {step:?} {nth}: {err}"
        );
        assert!(err.to_string().contains("injected"), "{err}");
        assert_eq!(tree(&root), before, "{mode:?} {step:?} {nth}");
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_failure_at_any_step_of_a_swap_restores_the_previous_folder() {
        fail_at(Mode::Swap, Step::Backup, 0);
        // Three user entries (notes.txt, sub, zz.txt): fail the first and the last.
        fail_at(Mode::Swap, Step::Carry, 0);
        fail_at(Mode::Swap, Step::Carry, 2);
        fail_at(Mode::Swap, Step::Swap, 0);
    }

    #[test]
    fn a_failure_at_any_step_in_place_restores_the_previous_files() {
        fail_at(Mode::InPlace, Step::Park, 0);
        fail_at(Mode::InPlace, Step::Park, 1);
        fail_at(Mode::InPlace, Step::Place, 0);
        fail_at(Mode::InPlace, Step::Place, 2);
    }

    #[test]
    fn both_ways_give_the_same_folder() {
        let mut expected: BTreeMap<PathBuf, Option<Vec<u8>>> = BTreeMap::new();
        for (name, contents) in [
            ("summary.json", "new summary"),
            ("filtered.csv", "new filtered"),
            ("smoothed.csv", "new smoothed"),
            ("notes.txt", "mine"),
            ("zz.txt", "mine too"),
            ("sub/x", "x"),
        ] {
            expected.insert(name.into(), Some(contents.as_bytes().to_vec()));
        }
        expected.insert("sub".into(), None);
        for mode in [Mode::Swap, Mode::InPlace] {
            let root = previous(&format!("{mode:?}"));
            let dest = root.join("out");
            new_output()
                .commit_inner(&dest, mode, &mut |p, c| std::fs::write(p, c), &mut |_| {
                    Ok(())
                })
                .unwrap();
            assert_eq!(tree(&dest), expected, "{mode:?}");
            assert_eq!(
                tree(&root)
                    .keys()
                    .filter(|k| k.parent() == Some(Path::new("")))
                    .count(),
                1
            );
            std::fs::remove_dir_all(&root).unwrap();
        }
    }

    #[test]
    fn a_file_name_with_a_folder_in_it_is_refused() {
        let root = root("bad-name");
        let mut o = Output::new();
        o.add("../escape.csv", "x");
        assert!(matches!(
            o.commit(&root.join("out")),
            Err(Error::Write { .. })
        ));
        assert_eq!(tree(&root), BTreeMap::new());
        std::fs::remove_dir_all(&root).unwrap();
    }
}
