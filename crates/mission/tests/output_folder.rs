//! The output folder's files are replaced in place: a rerun leaves exactly the new run's
//! files and the user's own files (only the stale files the tool listed in its manifest
//! are removed), a failure leaves the previous folder as it was, and nothing of the
//! tool's temporary or set-aside files stays behind.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{SMALL_SCENARIO, bin, log_args, temp_dir, texts, write_inputs};
use mission::{Error, MANIFEST_FILE_NAME, Output};

/// Every entry of `dir`: a file's name maps to its bytes, a folder's to `None`.
fn snapshot(dir: &Path) -> BTreeMap<String, Option<Vec<u8>>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            let name = e.file_name().into_string().unwrap();
            let contents = if e.path().is_dir() {
                None
            } else {
                Some(std::fs::read(e.path()).unwrap())
            };
            (name, contents)
        })
        .collect()
}

fn names(dir: &Path) -> Vec<String> {
    snapshot(dir).into_keys().collect()
}

/// The entries of `dir` that are the tool's temporary or set-aside files or folders.
fn leftovers(dir: &Path) -> Vec<String> {
    names(dir)
        .into_iter()
        .filter(|n| n.contains("swarm-mission") && n != MANIFEST_FILE_NAME)
        .collect()
}

fn track(dir: &Path, forecast: &str, out: &str) -> std::process::Output {
    bin(dir)
        .args(log_args(
            "track",
            "m.toml",
            "y.csv",
            &["--forecast", forecast, "--out", out],
        ))
        .output()
        .unwrap()
}

#[test]
fn a_rerun_into_an_existing_folder_leaves_exactly_the_new_runs_files_and_the_users_own() {
    let dir = temp_dir("rerun");
    write_inputs(&dir);
    assert!(track(&dir, "6", "out").status.success());
    assert!(dir.join("out/forecast.csv").exists());
    // The user's own files and folders in the output folder.
    std::fs::write(dir.join("out/notes.txt"), "my notes").unwrap();
    std::fs::create_dir(dir.join("out/mine")).unwrap();
    std::fs::write(dir.join("out/mine/plot.py"), "print(1)").unwrap();

    // The rerun has no forecast: the old forecast.csv must not survive it.
    let rerun = track(&dir, "0", "out");
    assert!(rerun.status.success(), "{:?}", texts(&rerun));
    let fresh = track(&dir, "0", "fresh");
    assert!(fresh.status.success());

    let mut expected = snapshot(&dir.join("fresh"));
    assert_eq!(
        expected.keys().collect::<Vec<_>>(),
        [
            MANIFEST_FILE_NAME,
            "filtered.csv",
            "smoothed.csv",
            "summary.json"
        ]
    );
    expected.insert("notes.txt".into(), Some(b"my notes".to_vec()));
    expected.insert("mine".into(), None);
    // Byte for byte the fresh run's files, plus the user's.
    assert_eq!(snapshot(&dir.join("out")), expected);
    assert_eq!(
        std::fs::read_to_string(dir.join("out/mine/plot.py")).unwrap(),
        "print(1)"
    );
    assert_eq!(leftovers(&dir), Vec::<String>::new());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_rerun_into_the_current_folder_replaces_the_tools_files_in_place() {
    // `--out .`, the working folder: stale tool files removed, the inputs kept.
    let dir = temp_dir("rerun-dot");
    write_inputs(&dir);
    assert!(track(&dir, "6", ".").status.success());
    assert!(dir.join("forecast.csv").exists());
    let rerun = track(&dir, "0", ".");
    assert!(rerun.status.success(), "{:?}", texts(&rerun));
    assert_eq!(
        names(&dir),
        [
            MANIFEST_FILE_NAME,
            "filtered.csv",
            "m.toml",
            "smoothed.csv",
            "summary.json",
            "y.csv"
        ]
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_output_symlink_to_a_folder_is_written_through_and_stays_a_link() {
    let dir = temp_dir("symlink");
    write_inputs(&dir);
    std::fs::create_dir(dir.join("real")).unwrap();
    std::fs::write(dir.join("real/summary.json"), "old").unwrap();
    std::os::unix::fs::symlink("real", dir.join("out")).unwrap();
    let run = track(&dir, "0", "out/");
    assert!(run.status.success(), "{:?}", texts(&run));
    assert!(
        std::fs::symlink_metadata(dir.join("out"))
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert_eq!(
        names(&dir.join("real")),
        [
            MANIFEST_FILE_NAME,
            "filtered.csv",
            "smoothed.csv",
            "summary.json"
        ]
    );
    assert_ne!(
        std::fs::read(dir.join("real/summary.json")).unwrap(),
        b"old"
    );
    assert_eq!(leftovers(&dir), Vec::<String>::new());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_failure_on_the_third_file_leaves_the_previous_folder_intact_and_no_temporary_folders() {
    let root = temp_dir("fail-mid-write");
    let dir = root.join("out");
    let mut old = Output::new();
    old.add("a.csv", "old a");
    old.add("b.csv", "old b");
    old.commit(&dir).unwrap();
    std::fs::write(dir.join("keep.txt"), "mine").unwrap();
    let before = snapshot(&dir);

    let mut new = Output::new();
    new.add("a.csv", "new a");
    new.add("c.csv", "new c");
    new.add("d.csv", "new d");
    let mut n = 0;
    let err = new
        .commit_with(&dir, |path, contents| {
            n += 1;
            if n == 3 {
                return Err(std::io::Error::other("disk full (injected)"));
            }
            std::fs::write(path, contents)
        })
        .unwrap_err();
    match &err {
        Error::Write { path, .. } => assert_eq!(path, &dir.join("d.csv")),
        e => panic!("not a write error: {e}"),
    }
    assert!(err.to_string().contains("disk full (injected)"), "{err}");
    assert_eq!(snapshot(&dir), before);
    assert_eq!(names(&root), ["out"]);
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_folder_in_place_of_an_output_file_fails_with_code_2_and_changes_nothing() {
    // Found before anything is written or renamed.
    let dir = temp_dir("folder-in-the-way");
    write_inputs(&dir);
    assert!(track(&dir, "6", "out").status.success());
    std::fs::remove_file(dir.join("out/summary.json")).unwrap();
    std::fs::create_dir(dir.join("out/summary.json")).unwrap();
    let before = snapshot(&dir.join("out"));
    let run = track(&dir, "0", "out");
    assert_eq!(run.status.code(), Some(2), "{:?}", texts(&run));
    let (_, stderr) = texts(&run);
    assert!(
        stderr.contains("summary.json") && stderr.contains("not a file"),
        "{stderr}"
    );
    assert_eq!(snapshot(&dir.join("out")), before);
    assert_eq!(leftovers(&dir), Vec::<String>::new());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_output_path_that_is_a_file_is_refused_with_code_2_and_left_as_it_is() {
    let dir = temp_dir("out-is-file");
    write_inputs(&dir);
    std::fs::write(dir.join("results"), "precious").unwrap();
    let run = track(&dir, "6", "results");
    assert_eq!(run.status.code(), Some(2), "{:?}", texts(&run));
    let (stdout, stderr) = texts(&run);
    assert_eq!(stdout, "");
    assert_eq!(
        stderr.trim_end(),
        "error: results: the output folder exists and is not a folder; it was left as it is"
    );
    assert_eq!(std::fs::read(dir.join("results")).unwrap(), b"precious");
    assert_eq!(leftovers(&dir), Vec::<String>::new());

    // The library refuses it the same way (without the command line's early check).
    let mut out = Output::new();
    out.add("a.csv", "a");
    match out.commit(&dir.join("results")) {
        Err(Error::NotAFolder { path }) => assert_eq!(path, dir.join("results")),
        other => panic!("{other:?}"),
    }
    assert_eq!(std::fs::read(dir.join("results")).unwrap(), b"precious");
    assert_eq!(leftovers(&dir), Vec::<String>::new());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The names the manifest of `dir` lists.
fn listed(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join(MANIFEST_FILE_NAME)).unwrap();
    let mut v: Vec<String> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split_once(' ').unwrap().1.to_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn every_file_a_command_writes_is_listed_in_the_manifest() {
    let dir = temp_dir("names");
    write_inputs(&dir);
    let ts = track(&dir, "6", "out");
    assert!(ts.status.success());
    let sample = bin(&dir)
        .args(log_args(
            "sample",
            "m.toml",
            "y.csv",
            &[
                "--warmup",
                "20",
                "--draws",
                "20",
                "--chains",
                "2",
                "--student-t",
                "4",
                "--out",
                "out2",
            ],
        ))
        .output()
        .unwrap();
    assert!(sample.status.success(), "{:?}", texts(&sample));
    std::fs::write(dir.join("s.toml"), SMALL_SCENARIO).unwrap();
    let plan = bin(&dir)
        .args(["plan", "--scenario", "s.toml", "--out", "out3"])
        .output()
        .unwrap();
    assert!(plan.status.success(), "{:?}", texts(&plan));
    for folder in ["out", "out2", "out3"] {
        let mut files = names(&dir.join(folder));
        files.retain(|n| n != MANIFEST_FILE_NAME);
        assert!(!files.is_empty());
        assert_eq!(listed(&dir.join(folder)), files, "{folder}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn users_files_named_like_tool_files_but_not_in_the_manifest_survive_every_rerun() {
    // The review's data-loss case: `track --measurements data/measurements.csv --out
    // data`, with the user's own report.md next to it.
    let dir = temp_dir("user-named");
    write_inputs(&dir);
    std::fs::create_dir(dir.join("data")).unwrap();
    std::fs::copy(dir.join("y.csv"), dir.join("data/measurements.csv")).unwrap();
    std::fs::write(dir.join("data/report.md"), "my report").unwrap();
    let before_meas = std::fs::read(dir.join("data/measurements.csv")).unwrap();
    for forecast in ["6", "0", "0"] {
        let run = bin(&dir)
            .args(log_args(
                "track",
                "m.toml",
                "data/measurements.csv",
                &["--forecast", forecast, "--out", "data"],
            ))
            .output()
            .unwrap();
        assert!(run.status.success(), "{:?}", texts(&run));
        assert_eq!(
            std::fs::read(dir.join("data/measurements.csv")).unwrap(),
            before_meas
        );
        assert_eq!(
            std::fs::read(dir.join("data/report.md")).unwrap(),
            b"my report"
        );
    }
    // The forecast of the first run was the tool's, listed, and is gone.
    assert!(!dir.join("data/forecast.csv").exists());
    assert_eq!(
        listed(&dir.join("data")),
        ["filtered.csv", "smoothed.csv", "summary.json"]
    );
    assert_eq!(leftovers(&dir.join("data")), Vec::<String>::new());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_stale_tool_file_listed_in_the_manifest_is_removed_unless_it_was_edited() {
    let dir = temp_dir("stale");
    write_inputs(&dir);
    assert!(track(&dir, "6", "out").status.success());
    assert!(listed(&dir.join("out")).contains(&"forecast.csv".to_owned()));
    assert!(track(&dir, "0", "out").status.success());
    assert!(!dir.join("out/forecast.csv").exists());

    // Edited after the tool wrote it: the user's now, kept and no longer listed.
    assert!(track(&dir, "6", "out").status.success());
    std::fs::write(dir.join("out/forecast.csv"), "edited").unwrap();
    assert!(track(&dir, "0", "out").status.success());
    assert_eq!(
        std::fs::read(dir.join("out/forecast.csv")).unwrap(),
        b"edited"
    );
    assert!(!listed(&dir.join("out")).contains(&"forecast.csv".to_owned()));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_input_is_never_removed_as_stale_nor_replaced() {
    let root = temp_dir("input");
    let dir = root.join("data");
    let mut first = Output::new();
    first.add("measurements.csv", "k,y1,y2\n");
    first.add("summary.json", "{}");
    first.commit(&dir).unwrap();

    // Listed in the manifest, unchanged, not written by this run, but an input: kept.
    let mut second = Output::new();
    second.add("summary.json", "{\"second\": 1}");
    second.add_input(dir.join("measurements.csv"));
    second.commit(&dir).unwrap();
    assert_eq!(
        std::fs::read(dir.join("measurements.csv")).unwrap(),
        b"k,y1,y2\n"
    );
    // No longer the tool's: a later run without it as an input keeps it too.
    let mut third = Output::new();
    third.add("summary.json", "{\"third\": 1}");
    third.commit(&dir).unwrap();
    assert!(dir.join("measurements.csv").exists());

    // An output file that is one of the inputs is refused, with nothing changed.
    let before = snapshot(&dir);
    let mut fourth = Output::new();
    fourth.add("measurements.csv", "new");
    fourth.add_input(dir.join("measurements.csv"));
    match fourth.commit(&dir) {
        Err(Error::Write { path, source }) => {
            assert_eq!(path, dir.join("measurements.csv"));
            assert!(source.to_string().contains("inputs"), "{source}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(snapshot(&dir), before);
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn an_existing_output_folder_is_kept_itself_with_its_permissions() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let root = temp_dir("same-folder");
    let dir = root.join("out");
    std::fs::create_dir(&dir).unwrap();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o750)).unwrap();
    let before = std::fs::metadata(&dir).unwrap();
    let mut out = Output::new();
    out.add("a.csv", "a");
    out.commit(&dir).unwrap();
    out.commit(&dir).unwrap();
    let after = std::fs::metadata(&dir).unwrap();
    assert_eq!(after.ino(), before.ino());
    assert_eq!(after.mode() & 0o7777, 0o750);
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn leftovers_of_a_killed_commit_are_left_alone() {
    let root = temp_dir("leftovers");
    let dir = root.join("out");
    let mut out = Output::new();
    out.add("a.csv", "a");
    out.commit(&dir).unwrap();
    let old = ".a.csv.swarm-mission-old-1-2";
    let new = ".a.csv.swarm-mission-new-1-2";
    std::fs::write(dir.join(old), "previous a").unwrap();
    std::fs::write(dir.join(new), "partial").unwrap();
    out.commit(&dir).unwrap();
    assert_eq!(std::fs::read(dir.join(old)).unwrap(), b"previous a");
    assert_eq!(std::fs::read(dir.join(new)).unwrap(), b"partial");
    assert_eq!(leftovers(&dir), [new, old]);
    std::fs::remove_dir_all(&root).unwrap();
}
