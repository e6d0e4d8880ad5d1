//! Helpers shared by the end-to-end tests: temporary folders, the binary, CSV reading,
//! an SVG well-formedness check and the tolerances.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::Output;

/// Tolerances, each with when it applies.
pub mod tolerance {
    /// CSV numbers are written in Rust's shortest round-trip form, so a value read back
    /// is the computed `f64` exactly; the binary and the test run the same code, so the
    /// only allowed difference is none.
    pub const EXACT: f64 = 0.0;
    /// A number read back from JSON: serde_json writes the shortest round-trip form but
    /// its default parser may be one unit in the last place off; relative.
    pub const JSON: f64 = 4.0 * f64::EPSILON;
    /// A command's norm against its bound `g Vmax`: the planner projects onto the disc,
    /// which can land one rounding above the bound.
    pub const COMMAND_BOUND: f64 = 1e-9;
    /// A drone mean path recomputed from the commands by `swarm-dyn` against the planner's
    /// (same arithmetic in another order): relative to the path's scale, metres.
    pub const PATH: f64 = 1e-9;
    /// A distance `plan.json` reports against the same distance recomputed from
    /// `plan.csv`'s positions, relative: both come from the same `f64` positions (the CSV
    /// round-trips exactly), `norm` and `hypot` differ by a few units in the last place
    /// and the JSON read-back by at most one more; 1e-12 leaves a margin of ~1000.
    pub const RECOMPUTED_DISTANCE: f64 = 1e-12;
    /// Bonferroni z-bound for the sampler-vs-Kalman comparisons: about 100 comparisons
    /// at a family-wise level of 1e-3 gives a per-comparison two-sided level of 1e-5,
    /// z = 4.42; rounded up.
    pub const Z_BONFERRONI: f64 = 4.5;
}

/// A fresh, empty folder under the system's temporary folder, named
/// `mission-test-<name>-<random>`, removed with everything in it when the value is
/// dropped (at the end of the test, passed or failed: `tempfile::TempDir`). It derefs to
/// its [`Path`], so `dir.join(..)` and `bin(&dir)` read as with a `PathBuf`. Set
/// `MISSION_TEST_KEEP=1` to keep the folders for a post-mortem.
pub fn temp_dir(name: &str) -> TestDir {
    let mut builder = tempfile::Builder::new();
    let prefix = format!("mission-test-{name}-");
    builder.prefix(&prefix);
    builder.disable_cleanup(std::env::var_os("MISSION_TEST_KEEP").is_some_and(|v| v == "1"));
    TestDir(builder.tempdir().unwrap())
}

/// A test's temporary folder ([`temp_dir`]): removed when dropped.
#[derive(Debug)]
pub struct TestDir(tempfile::TempDir);

impl std::ops::Deref for TestDir {
    type Target = Path;

    fn deref(&self) -> &Path {
        self.0.path()
    }
}

impl AsRef<Path> for TestDir {
    fn as_ref(&self) -> &Path {
        self.0.path()
    }
}

impl AsRef<std::ffi::OsStr> for TestDir {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.path().as_os_str()
    }
}

/// The largest z-scores of `posterior.csv`'s rows (`k,mean1..4,sd1..4,rhat1..4,ess1..4`,
/// consecutive `k` in order) against the exact posterior marginals `expected` (one per
/// row): each mean's distance from the exact mean in Monte Carlo standard errors
/// `sqrt(P_ii / ESS)`,
/// each sd's relative distance from `sqrt(P_ii)` in units of its standard error
/// `1 / sqrt(2 ESS)` (normal theory). `ess`: the effective sample size from theory
/// (independent draws: their number), or `None` for each row's bulk ESS column (the
/// sampler's own estimate, for an autocorrelated chain; at least 100 required).
/// Returns (worst mean z, worst sd z).
pub fn posterior_z_scores(
    rows: &[Vec<f64>],
    expected: &[track_core::Gaussian<f64, 4>],
    ess: Option<f64>,
) -> (f64, f64) {
    assert_eq!(rows.len(), expected.len(), "rows");
    let (mut zm, mut zs) = (0.0f64, 0.0f64);
    let first = rows.first().map_or(0.0, |r| r[0]);
    for (row, (r, g)) in rows.iter().zip(expected).enumerate() {
        let k = first + row as f64;
        assert_eq!(r[0], k, "row {row}");
        for i in 0..4 {
            let e = ess.unwrap_or(r[13 + i]);
            assert!(e.is_finite() && e >= 100.0, "k={k} ess{}={e}", i + 1);
            let p = g.cov[(i, i)];
            zm = zm.max((r[1 + i] - g.mean[i]).abs() / (p / e).sqrt());
            zs = zs.max((r[5 + i] / p.sqrt() - 1.0).abs() * (2.0 * e).sqrt());
        }
    }
    (zm, zs)
}

/// The `swarm-mission` binary, run in `dir`.
pub fn bin(dir: &Path) -> assert_cmd::Command {
    let mut c = assert_cmd::Command::cargo_bin("swarm-mission").unwrap();
    c.current_dir(dir);
    c
}

/// Writes `MODEL_TOML` as `m.toml` and `FIXES_CSV` as `y.csv` into `dir`.
pub fn write_inputs(dir: &Path) {
    std::fs::write(dir.join("m.toml"), MODEL_TOML).unwrap();
    std::fs::write(dir.join("y.csv"), FIXES_CSV).unwrap();
}

/// The arguments of `cmd` (`track` or `sample`) on the model file `model` and the radar
/// log `log`, followed by `extra`.
pub fn log_args<'a>(cmd: &'a str, model: &'a str, log: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec![cmd, "--model", model, "--measurements", log];
    args.extend_from_slice(extra);
    args
}

/// A JSON file, parsed.
pub fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Whether a number read back from JSON equals `expected` within [`tolerance::JSON`].
pub fn json_close(read: f64, expected: f64) -> bool {
    (read - expected).abs() <= tolerance::JSON * expected.abs()
}

/// Stdout and stderr as text.
pub fn texts(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A numeric CSV: the header and the rows (empty cells are NaN).
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|v| {
                    if v.is_empty() {
                        f64::NAN
                    } else {
                        v.parse().unwrap_or(f64::NAN)
                    }
                })
                .collect()
        })
        .collect();
    (header, rows)
}

/// Checks that `svg` is well-formed XML as far as an SVG writer can get it wrong: every
/// tag closes in order, attribute values are quoted, the root is `<svg>`. Returns the
/// text contents of the `<text>` elements.
pub fn check_svg(svg: &str) -> Vec<String> {
    let body = svg.trim_start();
    let body = if body.starts_with("<?xml") {
        &body[body.find("?>").unwrap() + 2..]
    } else {
        body
    };
    assert!(body.trim_start().starts_with("<svg"), "root is not <svg>");
    let mut stack: Vec<String> = Vec::new();
    let mut texts = Vec::new();
    let mut rest = body;
    let mut last_text_start: Option<usize> = None;
    let mut pos = 0usize;
    while let Some(i) = rest.find('<') {
        let j = rest[i..].find('>').expect("unterminated tag") + i;
        let tag = &rest[i + 1..j];
        let abs = pos + i;
        if let Some(name) = tag.strip_prefix('/') {
            let open = stack.pop().expect("closing tag without an open one");
            assert_eq!(open, name.trim(), "mismatched closing tag");
            if name.trim() == "text" {
                let s = last_text_start.take().unwrap();
                texts.push(body[s..abs].to_owned());
            }
        } else if !tag.starts_with('!') && !tag.starts_with('?') {
            let self_closing = tag.ends_with('/');
            let name: String = tag
                .split_whitespace()
                .next()
                .unwrap()
                .trim_end_matches('/')
                .to_owned();
            assert_eq!(
                tag.matches('"').count() % 2,
                0,
                "unbalanced quotes in <{tag}>"
            );
            if !self_closing {
                if name == "text" {
                    last_text_start = Some(abs + (j - i) + 1);
                }
                stack.push(name);
            }
        }
        pos += j + 1;
        rest = &rest[j + 1..];
    }
    assert!(stack.is_empty(), "unclosed tags: {stack:?}");
    texts
}

/// The paper-like target model used by the small tests (continuous form).
pub const MODEL_TOML: &str = "\
[target]
dt = 1.0
viscosity = 0.1
accel_psd = 0.5
meas_std = 4.0
prior_mean = [0.0, 0.0, 2.0, 1.0]
prior_cov = [
  [10.0, 0.0, 0.0, 0.0],
  [0.0, 10.0, 0.0, 0.0],
  [0.0, 0.0, 4.0, 0.0],
  [0.0, 0.0, 0.0, 4.0],
]
";

/// Eight fixes, the fourth lost in its second component, the sixth lost entirely.
pub const FIXES_CSV: &str = "\
k,y1,y2
1,2.1,0.7
2,4.5,2.2
3,5.9,2.8
4,8.4,
5,10.2,5.1
6,,
7,14.9,6.6
8,16.1,8.3
";

/// A tiny scenario: 2 drones, horizon 3, few scenarios, a small budget.
pub const SMALL_SCENARIO: &str = "\
name = \"small\"
seed = 5
history = 6
mission_steps = 4
horizon = 3
fix_loss = 0.2
rendezvous_radius = 20.0

[target]
dt = 1.0
viscosity = 0.05
accel_psd = 0.5
meas_std = 5.0
prior_mean = [0.0, 0.0, 5.0, 1.0]
prior_cov = [[25.0, 0.0, 0.0, 0.0], [0.0, 25.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]

[[drones]]
name = \"a\"
position = [40.0, -20.0]
viscosity = 1.0
vmax = 25.0

[[drones]]
name = \"b\"
position = [-30.0, 60.0]
velocity = [3.0, 0.0]
viscosity = 0.5
vmax = 15.0

[utility]
kind = \"tiers\"
length_scale = 30.0

[planner]
scenarios = 20
max_evaluations = 40

[sampler]
kind = \"ffbs\"
chains = 2
warmup = 10
draws = 100
";
