//! The output folder is replaced whole: a rerun leaves exactly the new run's files (and
//! the user's own files), a failure leaves the previous folder as it was, and nothing
//! of the tool's temporary or backup folders stays behind.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{SMALL_SCENARIO, bin, log_args, temp_dir, texts, write_inputs};
use mission::{Error, OUTPUT_FILE_NAMES, Output};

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

/// The entries of `dir` that are the tool's temporary or backup folders.
fn leftovers(dir: &Path) -> Vec<String> {
    names(dir)
        .into_iter()
        .filter(|n| n.contains("swarm-mission"))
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
        ["filtered.csv", "smoothed.csv", "summary.json"]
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
    // `--out .` cannot be swapped whole (it is the working folder): the files are
    // replaced one by one, stale ones removed, the inputs kept.
    let dir = temp_dir("rerun-dot");
    write_inputs(&dir);
    assert!(track(&dir, "6", ".").status.success());
    assert!(dir.join("forecast.csv").exists());
    let rerun = track(&dir, "0", ".");
    assert!(rerun.status.success(), "{:?}", texts(&rerun));
    assert_eq!(
        names(&dir),
        [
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
        ["filtered.csv", "smoothed.csv", "summary.json"]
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
    // The failure comes after the new files are written (at the swap): the previous
    // folder must come back whole.
    let dir = temp_dir("fail-swap");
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

#[test]
fn concurrent_commits_never_mix_two_runs_files() {
    let root = temp_dir("concurrent");
    let dir = root.join("out");
    // Both write summary.json, each a file of its own; all are the tool's files.
    let outputs: Vec<Output> = [("x", "filtered.csv"), ("y", "posterior.csv")]
        .iter()
        .map(|(tag, own)| {
            let mut o = Output::new();
            o.add("summary.json", *tag);
            o.add(own, format!("{tag} only"));
            o
        })
        .collect();
    let kept: Vec<_> = std::thread::scope(|s| {
        let handles: Vec<_> = outputs
            .iter()
            .map(|o| {
                let dir = &dir;
                s.spawn(move || {
                    let mut kept = Vec::new();
                    for _ in 0..100 {
                        match o.commit(dir) {
                            Ok(()) => {}
                            // Losing a race is allowed, with the previous folder kept.
                            Err(Error::Restore { kept: k, .. }) => kept.extend(k),
                            Err(Error::Write { .. }) => {}
                            Err(e) => panic!("{e}"),
                        }
                    }
                    kept
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    });
    let found = snapshot(&dir);
    let whole = outputs.iter().any(|o| {
        let expected: BTreeMap<_, _> = o
            .names()
            .map(|n| (n.to_owned(), o.get(n).map(<[u8]>::to_vec)))
            .collect();
        expected == found
    });
    assert!(whole, "a mixed folder: {:?}", found.keys());
    for k in &kept {
        assert!(k.starts_with(&root), "{}", k.display());
    }
    let kept_names: Vec<String> = kept
        .iter()
        .filter(|k| k.exists())
        .map(|k| k.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let mut stray = leftovers(&root);
    stray.retain(|n| !kept_names.contains(n));
    assert_eq!(stray, Vec::<String>::new());
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn every_file_a_command_writes_is_one_of_the_tools_file_names() {
    // The rerun semantics rely on this list: a name missing from it would be kept as a
    // user file, stale, by the next run.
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
    for folder in ["out", "out2"] {
        for n in names(&dir.join(folder)) {
            assert!(OUTPUT_FILE_NAMES.contains(&n.as_str()), "{n}");
        }
    }
    let scn = mission::Scenario::from_toml("s.toml", SMALL_SCENARIO).unwrap();
    let mc = mission::monte_carlo(&scn, 2, &|| {}).unwrap();
    let reports = [
        mission::full_report(&scn).unwrap(),
        mission::plan_report(&scn, true).unwrap(),
        mission::plan_report(&scn, false).unwrap(),
        mission::run_report(&scn).unwrap(),
        mission::monte_carlo_report(&scn, &mc, 0.0),
    ];
    for r in &reports {
        for n in r.output.names() {
            assert!(OUTPUT_FILE_NAMES.contains(&n), "{n}");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
