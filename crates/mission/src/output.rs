//! Output files: the CSV and JSON formats, and the output folder, whose files are each
//! replaced atomically and only once every new file is written in full.

use std::fmt::Write as _;
use std::io::ErrorKind;
use std::path::{Component, Path, PathBuf};

use track_core::Gaussian;

use crate::error::{Error, Result};

/// The files of one command, kept in memory until [`Output::commit`] writes them.
///
/// Everything is computed and validated first; `commit` then writes every file in full
/// under a temporary name before any file of the output folder is replaced, so an error
/// while writing leaves the output folder as it was. See [`Output::commit`] for exactly
/// what is and is not guaranteed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Output {
    files: Vec<(String, Vec<u8>)>,
    inputs: Vec<PathBuf>,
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

    /// Marks `path` as one of the command's inputs: [`Output::commit`] never removes it
    /// as a stale file, and refuses to replace it by an output file.
    pub fn add_input(&mut self, path: impl Into<PathBuf>) {
        self.inputs.push(path.into());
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

    /// Writes these files into the output folder `dir`, each replacing the file of the
    /// same name, and removes the stale files the tool itself wrote there last time.
    ///
    /// * A missing `dir` is created (with its missing parents) whole: the files are
    ///   written into a hidden temporary folder next to it, which is then renamed to
    ///   `dir`. On an error nothing is left behind.
    /// * An existing `dir` (a link to a folder is followed) is never renamed, removed or
    ///   recreated: its permissions, owner and mount stay as they are. Every new file is
    ///   first written in full to a hidden temporary name inside `dir`
    ///   (`.NAME.swarm-mission-new-*`); if any write fails, the temporary files are
    ///   removed and `dir` is left untouched. Then each file is renamed into place, one
    ///   rename each (a reader sees the old or the new file, never a partial one); the
    ///   file it replaces is first renamed aside (`.NAME.swarm-mission-old-*`), so that
    ///   an error in the middle puts every previous file back. Once all are in place the
    ///   set-aside files are removed.
    /// * Stale files: `dir` holds a hidden manifest, [`MANIFEST_FILE_NAME`], listing the
    ///   files the tool wrote there and a hash of each. A file the tool wrote last time
    ///   and this run does not write is removed only if it is listed there, is still a
    ///   plain file with exactly the bytes the tool wrote, and is not one of the inputs
    ///   ([`Output::add_input`]). Every other entry of `dir` (your notes, a sub-folder,
    ///   an edited or a hand-copied file that happens to be called `report.md`) is kept.
    ///   The manifest is rewritten, atomically, on every commit.
    ///
    /// Not guaranteed: during the rename pass (a few renames) `dir` briefly holds files
    /// of both runs; concurrent commits into one folder are not supported (they may mix
    /// files or fail, though they never remove a file the tool did not write). A process
    /// killed during a commit leaves the hidden `.NAME.swarm-mission-new-*` /
    /// `-old-*` files (and, on creation, a `.DIR.swarm-mission-new-*` folder) behind; a
    /// later commit neither uses nor removes them. An `-old-` file holds the previous
    /// version of `NAME`: if `NAME` is missing, rename it back. The manifest is renamed
    /// into place first and then lists both runs' files, so the next commit still
    /// removes the stale ones; only a kill between setting the old manifest aside and
    /// placing that one leaves no manifest, and the next commit then keeps every file.
    ///
    /// # Errors
    ///
    /// * [`Error::NotAFolder`] when `dir` exists and is not a folder (it is left alone);
    /// * [`Error::NotAFile`] when one of the files to write (or the manifest) exists in
    ///   `dir` as a folder; `dir` is left alone;
    /// * [`Error::Write`] naming the path that failed (an output file as it would be
    ///   named in `dir`, `dir` itself or the temporary folder next to it), or an output
    ///   file that is one of the inputs; `dir` is as before;
    /// * [`Error::Restore`], rarely (the folder changed under the commit), when a
    ///   previous file could not be put back after an error: it names the set-aside
    ///   files that still hold the previous contents; nothing is deleted.
    pub fn commit(&self, dir: &Path) -> Result<()> {
        self.commit_with(dir, |path, contents| std::fs::write(path, contents))
    }

    /// [`Output::commit`] with each file written by `write(path, contents)` instead of
    /// [`std::fs::write`]: to sync files to disk, set their permissions, or inject
    /// failures in tests. `path` is the file's temporary name (the manifest is written
    /// this way too).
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
        self.commit_inner(&dest, &mut write, &mut |_| Ok(()))
    }

    /// The commit proper; `fault(step)` is called before each rename, so tests can fail
    /// any of them.
    fn commit_inner(
        &self,
        dest: &Path,
        write: &mut dyn FnMut(&Path, &[u8]) -> std::io::Result<()>,
        fault: &mut dyn FnMut(Step) -> std::io::Result<()>,
    ) -> Result<()> {
        for (name, _) in &self.files {
            let plain = matches!(
                Path::new(name).components().collect::<Vec<_>>().as_slice(),
                [Component::Normal(n)] if *n == std::ffi::OsStr::new(name)
            ) && !name.contains('\n')
                && !name.contains(".swarm-mission-");
            let reason = if !plain {
                "an output file name must be a plain file name"
            } else if name == MANIFEST_FILE_NAME {
                "this name is the tool's manifest"
            } else {
                continue;
            };
            return Err(Error::Write {
                path: dest.join(name),
                source: std::io::Error::new(ErrorKind::InvalidInput, reason),
            });
        }
        let tag = format!("{}-{}", std::process::id(), unique());
        match std::fs::symlink_metadata(dest) {
            Err(e) if e.kind() == ErrorKind::NotFound => {
                if self.create(dest, &tag, write, fault)? {
                    return Ok(());
                }
                // Created meanwhile by someone else: write into it in place.
            }
            Err(source) => return Err(werr(dest)(source)),
            Ok(m) if !m.is_dir() => {
                return Err(Error::NotAFolder {
                    path: dest.to_path_buf(),
                });
            }
            Ok(_) => {}
        }
        self.in_place(dest, &tag, write, fault)
    }

    /// The manifest listing exactly these files.
    fn manifest(&self) -> Vec<(u64, String)> {
        self.files
            .iter()
            .map(|(n, c)| (fnv1a(c), n.clone()))
            .collect()
    }

    /// Creates the missing `dest` through a sibling temporary folder; `Ok(false)` when
    /// `dest` appeared meanwhile (nothing was changed).
    fn create(
        &self,
        dest: &Path,
        tag: &str,
        write: &mut dyn FnMut(&Path, &[u8]) -> std::io::Result<()>,
        fault: &mut dyn FnMut(Step) -> std::io::Result<()>,
    ) -> Result<bool> {
        let parent = parent_of(dest);
        std::fs::create_dir_all(&parent).map_err(werr(&parent))?;
        let base = dest
            .file_name()
            .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
        let stage = parent.join(format!(".{base}.swarm-mission-new-{tag}"));
        std::fs::create_dir(&stage).map_err(werr(&stage))?;
        let manifest = manifest_text(&self.manifest());
        let all = self
            .files
            .iter()
            .map(|(n, c)| (n.as_str(), c.as_slice()))
            .chain([(MANIFEST_FILE_NAME, manifest.as_bytes())]);
        let mut written: Vec<PathBuf> = Vec::new();
        let cleanup = |written: &[PathBuf]| {
            for p in written {
                let _ = std::fs::remove_file(p);
            }
            let _ = std::fs::remove_dir(&stage);
        };
        for (name, contents) in all {
            let path = stage.join(name);
            written.push(path.clone());
            if let Err(source) = write(&path, contents) {
                cleanup(&written);
                return Err(Error::Write {
                    path: dest.join(name),
                    source,
                });
            }
        }
        match fault(Step::Create).and_then(|()| std::fs::rename(&stage, dest)) {
            Ok(()) => Ok(true),
            Err(source) => {
                cleanup(&written);
                if std::fs::symlink_metadata(dest).is_ok() {
                    Ok(false)
                } else {
                    Err(werr(dest)(source))
                }
            }
        }
    }

    /// Replaces the files inside the existing folder `dest` (see [`Output::commit`]).
    fn in_place(
        &self,
        dest: &Path,
        tag: &str,
        write: &mut dyn FnMut(&Path, &[u8]) -> std::io::Result<()>,
        fault: &mut dyn FnMut(Step) -> std::io::Result<()>,
    ) -> Result<()> {
        let inputs: Vec<FileId> = self.inputs.iter().filter_map(|p| input_id(p)).collect();
        let is_input = |p: &Path| entry_id(p).is_some_and(|id| inputs.contains(&id));
        for name in self.names().chain([MANIFEST_FILE_NAME]) {
            let path = dest.join(name);
            match std::fs::symlink_metadata(&path) {
                Ok(m) if m.is_dir() => return Err(Error::NotAFile { path }),
                Ok(_) if is_input(&path) => {
                    return Err(Error::Write {
                        path,
                        source: std::io::Error::new(
                            ErrorKind::InvalidInput,
                            "it is one of this command's inputs and is not replaced; \
                             choose another output folder",
                        ),
                    });
                }
                _ => {}
            }
        }
        // The previous run's files that this one does not write, exactly as it left them.
        let stale: Vec<(u64, String)> = read_manifest(dest)?
            .into_iter()
            .filter(|(hash, name)| {
                let path = dest.join(name);
                self.get(name).is_none()
                    && std::fs::symlink_metadata(&path).is_ok_and(|m| m.is_file())
                    && !is_input(&path)
                    && std::fs::read(&path).is_ok_and(|c| fnv1a(&c) == *hash)
            })
            .collect();
        let fresh = self.manifest();
        // Placed first: while the files are renamed, it lists both runs' files, so a
        // commit killed half-way leaves no tool file unlisted.
        let mut union = fresh.clone();
        union.extend(stale.iter().cloned());
        let (union, fresh) = (manifest_text(&union), manifest_text(&fresh));

        // 1. Every new file in full under a temporary name.
        let union_temp = side(MANIFEST_FILE_NAME, "new", tag);
        let fresh_temp = side(MANIFEST_FILE_NAME, "next", tag);
        let mut temps: Vec<(&str, String)> = Vec::new();
        let all = self
            .files
            .iter()
            .map(|(n, c)| (n.as_str(), side(n, "new", tag), c.as_slice()))
            .chain([
                (MANIFEST_FILE_NAME, union_temp.clone(), union.as_bytes()),
                (MANIFEST_FILE_NAME, fresh_temp.clone(), fresh.as_bytes()),
            ]);
        for (name, temp, contents) in all {
            let path = dest.join(&temp);
            temps.push((name, temp));
            if let Err(source) = write(&path, contents) {
                remove_all(dest, temps.iter().map(|(_, t)| t));
                return Err(Error::Write {
                    path: dest.join(name),
                    source,
                });
            }
        }

        // 2. The renames, each journalled so that an error undoes the earlier ones.
        let mut journal: Vec<Undo> = Vec::new();
        let mut attempt = || -> Result<()> {
            // The union manifest first, then the files.
            let placing = [(MANIFEST_FILE_NAME, union_temp.as_str())]
                .into_iter()
                .chain(
                    temps
                        .iter()
                        .filter(|(n, _)| *n != MANIFEST_FILE_NAME)
                        .map(|(n, t)| (*n, t.as_str())),
                );
            for (name, temp) in placing {
                let to = dest.join(name);
                if std::fs::symlink_metadata(&to).is_ok() {
                    fault(Step::Aside)
                        .and_then(|()| std::fs::rename(&to, dest.join(side(name, "old", tag))))
                        .map_err(werr(&to))?;
                    journal.push(Undo::SetAside(name.to_owned()));
                }
                fault(Step::Place)
                    .and_then(|()| std::fs::rename(dest.join(temp), &to))
                    .map_err(werr(&to))?;
                journal.push(Undo::Placed(name.to_owned()));
            }
            for (_, name) in &stale {
                let from = dest.join(name);
                fault(Step::Aside)
                    .and_then(|()| std::fs::rename(&from, dest.join(side(name, "old", tag))))
                    .map_err(werr(&from))?;
                journal.push(Undo::SetAside(name.clone()));
            }
            let manifest = dest.join(MANIFEST_FILE_NAME);
            fault(Step::Finish)
                .and_then(|()| std::fs::rename(dest.join(&fresh_temp), &manifest))
                .map_err(werr(&manifest))
        };
        let result = attempt();
        if let Err(cause) = result {
            let mut failure = None;
            let mut kept = Vec::new();
            for undo in journal.iter().rev() {
                let done = match undo {
                    Undo::Placed(name) => std::fs::remove_file(dest.join(name)),
                    Undo::SetAside(name) => {
                        let aside = dest.join(side(name, "old", tag));
                        let r = std::fs::rename(&aside, dest.join(name));
                        if r.is_err() {
                            kept.push(aside);
                        }
                        r
                    }
                };
                if let Err(e) = done {
                    failure.get_or_insert(e);
                }
            }
            remove_all(dest, temps.iter().map(|(_, t)| t));
            return match failure {
                None => Err(cause),
                Some(source) => Err(Error::Restore {
                    path: dest.to_path_buf(),
                    kept,
                    cause: Box::new(cause),
                    source,
                }),
            };
        }
        // 3. The previous files, now replaced or stale.
        let asides: Vec<String> = journal
            .iter()
            .filter_map(|u| match u {
                Undo::SetAside(name) => Some(side(name, "old", tag)),
                Undo::Placed(_) => None,
            })
            .collect();
        remove_all(dest, asides.iter());
        Ok(())
    }
}

/// The hidden file in an output folder that lists the files [`Output::commit`] wrote
/// there, one `HASH NAME` line each (`HASH` the 64-bit FNV-1a hash of the contents, 16
/// hex digits). Only a file listed there with unchanged contents is ever removed as
/// stale.
pub const MANIFEST_FILE_NAME: &str = ".swarm-mission-files";

const MANIFEST_HEADER: &str =
    "# swarm-mission: the files it wrote into this folder (HASH NAME); do not edit\n";

fn manifest_text(entries: &[(u64, String)]) -> String {
    let mut s = String::from(MANIFEST_HEADER);
    for (hash, name) in entries {
        let _ = writeln!(s, "{hash:016x} {name}");
    }
    s
}

/// The entries of `dir`'s manifest; none if it is missing. Lines that do not parse, or
/// that name anything but a plain file name, are skipped (so never removed).
fn read_manifest(dir: &Path) -> Result<Vec<(u64, String)>> {
    let path = dir.join(MANIFEST_FILE_NAME);
    let bytes = match std::fs::read(&path) {
        Err(e) if e.kind() == ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => return Err(werr(&path)(source)),
        Ok(b) => b,
    };
    let text = String::from_utf8_lossy(&bytes);
    Ok(text
        .lines()
        .filter_map(|line| {
            let (hash, name) = line.split_once(' ')?;
            if hash.len() != 16 || !hash.bytes().all(|b| b.is_ascii_hexdigit()) {
                return None;
            }
            let hash = u64::from_str_radix(hash, 16).ok()?;
            let plain = matches!(
                Path::new(name).components().collect::<Vec<_>>().as_slice(),
                [Component::Normal(n)] if *n == std::ffi::OsStr::new(name)
            );
            (plain && name != MANIFEST_FILE_NAME).then(|| (hash, name.to_owned()))
        })
        .collect())
}

/// The 64-bit FNV-1a hash.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The hidden name of `name`'s temporary (`kind` "new"/"next") or set-aside ("old") file.
fn side(name: &str, kind: &str, tag: &str) -> String {
    let dot = if name.starts_with('.') { "" } else { "." };
    format!("{dot}{name}.swarm-mission-{kind}-{tag}")
}

/// Removes the files `names` from `dir`: best effort.
fn remove_all<'a>(dir: &Path, names: impl Iterator<Item = &'a String>) {
    for name in names {
        let _ = std::fs::remove_file(dir.join(name));
    }
}

/// One rename of the commit, as undone on an error.
enum Undo {
    /// The new file was renamed to this name: remove it.
    Placed(String),
    /// The previous file of this name was set aside: rename it back.
    SetAside(String),
}

/// The renames, for the fault injection of the tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Step {
    /// Rename the new folder into place (a missing output folder).
    Create,
    /// Set a previous file aside.
    Aside,
    /// Rename a new file into place.
    Place,
    /// Rename the final manifest into place.
    Finish,
}

#[cfg(unix)]
type FileId = (u64, u64);
#[cfg(not(unix))]
type FileId = PathBuf;

/// The file an input path names (links followed).
#[cfg(unix)]
fn input_id(p: &Path) -> Option<FileId> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(p).ok().map(|m| (m.dev(), m.ino()))
}

/// The file an entry of the output folder is (a link is itself, not its target).
#[cfg(unix)]
fn entry_id(p: &Path) -> Option<FileId> {
    use std::os::unix::fs::MetadataExt;
    std::fs::symlink_metadata(p)
        .ok()
        .filter(|m| !m.file_type().is_symlink())
        .map(|m| (m.dev(), m.ino()))
}

#[cfg(not(unix))]
fn input_id(p: &Path) -> Option<FileId> {
    std::fs::canonicalize(p).ok()
}

#[cfg(not(unix))]
fn entry_id(p: &Path) -> Option<FileId> {
    std::fs::symlink_metadata(p)
        .ok()
        .filter(|m| !m.file_type().is_symlink())
        .and_then(|_| std::fs::canonicalize(p).ok())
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
    //! Every rename of a commit is failed in turn, and every write: the previous folder
    //! must come back exactly, with no temporary or set-aside file left.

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

    fn plain(o: &Output, dest: &Path) -> Result<()> {
        o.commit_inner(dest, &mut |p, c| std::fs::write(p, c), &mut |_| Ok(()))
    }

    /// A previous run's folder (summary.json and forecast.csv, committed by the tool)
    /// with the user's files and sub-folder; returns the root.
    fn previous(name: &str) -> PathBuf {
        let root = root(name);
        let dest = root.join("out");
        let mut o = Output::new();
        o.add("summary.json", "old summary");
        o.add("forecast.csv", "old forecast");
        plain(&o, &dest).unwrap();
        std::fs::write(dest.join("notes.txt"), "mine").unwrap();
        std::fs::write(dest.join("report.md"), "my report").unwrap();
        std::fs::create_dir(dest.join("sub")).unwrap();
        std::fs::write(dest.join("sub/x"), "x").unwrap();
        root
    }

    /// Writes summary.json, filtered.csv (new) and smoothed.csv (new); forecast.csv is
    /// stale.
    fn new_output() -> Output {
        let mut o = Output::new();
        o.add("summary.json", "new summary");
        o.add("filtered.csv", "new filtered");
        o.add("smoothed.csv", "new smoothed");
        o
    }

    /// Commits `new_output()` failing the `nth` (0-based) call of `step`.
    fn fail_at(step: Step, nth: usize) {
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
            .commit_inner(&dest, &mut |p, c| std::fs::write(p, c), &mut fault)
            .unwrap_err();
        assert_eq!(seen, nth + 1, "{step:?} {nth}: the step was not reached");
        assert!(matches!(err, Error::Write { .. }), "{step:?} {nth}: {err}");
        assert!(err.to_string().contains("injected"), "{err}");
        assert_eq!(tree(&root), before, "{step:?} {nth}");
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_failure_at_any_rename_restores_the_previous_files() {
        // Set aside: the manifest, summary.json, then the stale forecast.csv.
        for nth in 0..3 {
            fail_at(Step::Aside, nth);
        }
        // Placed: the union manifest, then the three files.
        for nth in 0..4 {
            fail_at(Step::Place, nth);
        }
        fail_at(Step::Finish, 0);
    }

    #[test]
    fn a_failure_at_any_write_leaves_the_folder_untouched() {
        // Two manifests and three files.
        for nth in 0..5 {
            let root = previous(&format!("write-{nth}"));
            let dest = root.join("out");
            let before = tree(&root);
            let mut n = 0;
            let err = new_output()
                .commit_inner(
                    &dest,
                    &mut |p, c| {
                        n += 1;
                        if n == nth + 1 {
                            return Err(std::io::Error::other("injected"));
                        }
                        std::fs::write(p, c)
                    },
                    &mut |_| Ok(()),
                )
                .unwrap_err();
            assert!(matches!(err, Error::Write { .. }), "{nth}: {err}");
            assert_eq!(tree(&root), before, "{nth}");
            std::fs::remove_dir_all(&root).unwrap();
        }
    }

    #[test]
    fn a_commit_replaces_the_tools_files_removes_its_stale_ones_and_keeps_the_users() {
        let root = previous("ok");
        let dest = root.join("out");
        let o = new_output();
        plain(&o, &dest).unwrap();
        let mut expected: BTreeMap<PathBuf, Option<Vec<u8>>> = BTreeMap::new();
        for (name, contents) in [
            ("summary.json", "new summary"),
            ("filtered.csv", "new filtered"),
            ("smoothed.csv", "new smoothed"),
            ("notes.txt", "mine"),
            ("report.md", "my report"),
            ("sub/x", "x"),
        ] {
            expected.insert(name.into(), Some(contents.as_bytes().to_vec()));
        }
        expected.insert("sub".into(), None);
        expected.insert(
            MANIFEST_FILE_NAME.into(),
            Some(manifest_text(&o.manifest()).into_bytes()),
        );
        assert_eq!(tree(&dest), expected);
        assert_eq!(
            tree(&root)
                .keys()
                .filter(|k| k.parent() == Some(Path::new("")))
                .count(),
            1
        );
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_failure_to_create_a_missing_folder_leaves_nothing() {
        let root = root("create");
        let err = new_output()
            .commit_inner(
                &root.join("a/out"),
                &mut |p, c| std::fs::write(p, c),
                &mut |_| Err(std::io::Error::other("injected")),
            )
            .unwrap_err();
        assert!(err.to_string().contains("injected"), "{err}");
        // The missing parent is created; nothing else.
        assert_eq!(tree(&root), BTreeMap::from([("a".into(), None)]));
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn the_manifest_reads_back_what_was_written_and_skips_bad_lines() {
        let root = root("manifest");
        let entries = vec![(fnv1a(b"a"), "a.csv".to_owned()), (7, "b c.csv".to_owned())];
        let mut text = manifest_text(&entries);
        text.push_str("zz not-hex\n0000000000000001 ../escape\n0000000000000001 sub/x\n");
        std::fs::write(root.join(MANIFEST_FILE_NAME), text).unwrap();
        assert_eq!(read_manifest(&root).unwrap(), entries);
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn fnv1a_matches_its_published_test_vectors() {
        // From the FNV reference test suite (Fowler, Noll, Vo).
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn a_file_name_with_a_folder_in_it_or_the_manifests_name_is_refused() {
        let root = root("bad-name");
        for bad in ["../escape.csv", MANIFEST_FILE_NAME, "a.swarm-mission-old-1"] {
            let mut o = Output::new();
            o.add(bad, "x");
            assert!(
                matches!(o.commit(&root.join("out")), Err(Error::Write { .. })),
                "{bad}"
            );
        }
        assert_eq!(tree(&root), BTreeMap::new());
        std::fs::remove_dir_all(&root).unwrap();
    }
}
