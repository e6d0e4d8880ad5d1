//! Radar logs as spreadsheets write them: a UTF-8 byte-order mark, CRLF line ends, quoted
//! names, the columns in another order. Each is read to exactly the files of the plain
//! `k,y1,y2` log; the negative control reads the columns by position (the data swapped
//! under an unswapped header) and must give different files.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;

use std::path::Path;

use common::{FIXES_CSV, MODEL_TOML, bin, log_args, temp_dir, texts};

/// `track`'s filtered.csv and smoothed.csv for the log text `log`.
fn track_files(log: &[u8]) -> (String, String) {
    let dir = temp_dir("sheet");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), log).unwrap();
    let out = bin(&dir)
        .args(log_args("track", "m.toml", "y.csv", &["--out", "res"]))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", texts(&out).1);
    let read =
        |name: &str| std::fs::read_to_string(Path::new(&dir).join("res").join(name)).unwrap();
    (read("filtered.csv"), read("smoothed.csv"))
}

/// `FIXES_CSV` with its columns in the order `k,y2,y1` (the values moved with them).
fn reordered(quote: bool, crlf: bool) -> String {
    let mut s = String::new();
    for (i, line) in FIXES_CSV.lines().enumerate() {
        let v: Vec<&str> = line.split(',').collect();
        let row = if i == 0 && quote {
            "\"k\",\"y2\",\"y1\"".to_owned()
        } else {
            format!("{},{},{}", v[0], v[2], v[1])
        };
        s.push_str(&row);
        s.push_str(if crlf { "\r\n" } else { "\n" });
    }
    s
}

#[test]
fn a_log_with_a_bom_crlf_quoted_names_and_columns_k_y2_y1_gives_the_plain_logs_files() {
    let plain = track_files(FIXES_CSV.as_bytes());
    let mut sheet = "\u{feff}".as_bytes().to_vec();
    sheet.extend(reordered(true, true).as_bytes());
    assert_eq!(track_files(&sheet), plain);
    assert_eq!(track_files(reordered(false, false).as_bytes()), plain);
}

#[test]
fn a_log_read_by_position_rejects_the_swapped_columns() {
    // The negative control: the data of `k,y2,y1` under the header `k,y1,y2` is another
    // log, and its files differ.
    let plain = track_files(FIXES_CSV.as_bytes());
    let swapped = reordered(false, false).replacen("k,y2,y1", "k,y1,y2", 1);
    assert_ne!(track_files(swapped.as_bytes()), plain);
}

#[test]
fn a_bad_header_after_a_bom_is_quoted_without_the_invisible_mark() {
    let dir = temp_dir("sheet-bom");
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), "\u{feff}step,y1,y2\n1,2,3\n").unwrap();
    let out = bin(&dir)
        .args(log_args("track", "m.toml", "y.csv", &["--out", "res"]))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = texts(&out).1;
    assert!(
        e.contains("header `step,y1,y2`") && !e.contains('\u{feff}'),
        "{e}"
    );
}
