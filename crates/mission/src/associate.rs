//! `swarm-mission associate`: several targets tracked from a log of unlabelled detections
//! with clutter (`track-multi`'s GNN or JPDA tracker with M-of-N track management).
//!
//! Inputs: `M.toml` with `[target]` (the motion, the radar and the prior, whose velocity
//! block is a new track's velocity prior) and the optional `[detections]` (`p_detect`,
//! `clutter_density`, `gate_probability`), `[area]` (`min`, `max`) and `[tracks]`
//! (`confirm = [M, N]`, `delete_after`); `Y.csv` with header `k,y1,y2` and any number of
//! rows per `k` (a scan with no detection is the row `k,,`). Outputs: `tracks.csv`
//! (`k,track,m1..m4,P11..P44`, confirmed tracks only), `summary.json` and `tracks.svg`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use plotters::prelude::*;
use serde::Deserialize;
use toml::Spanned;
use track_multi::{
    Area, DetectionSettings, JpdaSettings, Method, Scans, TrackEstimate, TrackRules, Tracker,
};

use crate::error::{Error, Location, Result, num};
use crate::model_file::{TargetSection, TargetSpec};
use crate::output::Output;
use crate::toml_input::{self, Doc};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct MultiFile {
    target: TargetSection,
    detections: Option<DetectionsSection>,
    area: Option<AreaSection>,
    tracks: Option<TracksSection>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct DetectionsSection {
    p_detect: Option<Spanned<f64>>,
    clutter_density: Option<Spanned<f64>>,
    gate_probability: Option<Spanned<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct AreaSection {
    min: Spanned<Vec<f64>>,
    max: Spanned<Vec<f64>>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TracksSection {
    confirm: Option<Spanned<Vec<i64>>>,
    delete_after: Option<Spanned<i64>>,
    tentative_delete_after: Option<Spanned<i64>>,
}

/// A validated multi-target model file: the target model and prior, the detection
/// settings, the area (if given) and the track rules. Missing sections take the defaults
/// of [`DetectionSettings`] and [`TrackRules`].
#[derive(Debug, Clone, PartialEq)]
pub struct MultiTargetSpec {
    /// `[target]`: the motion and radar model, and the prior (its velocity block starts
    /// new tracks).
    pub target: TargetSpec,
    /// `[detections]`.
    pub detections: DetectionSettings,
    /// `[area]`, when given.
    pub area: Option<Area<2>>,
    /// `[tracks]`.
    pub tracks: TrackRules,
}

impl MultiTargetSpec {
    /// Reads and validates a model file.
    ///
    /// # Errors
    ///
    /// [`Error::Read`] when it cannot be read; [`Error::Input`] naming the line and field
    /// for anything [`TargetSpec::from_file`] rejects, an unknown field, `p_detect`
    /// outside (0, 1], a `clutter_density` that is not > 0, a `gate_probability` outside
    /// (0, 1), an area with `min >= max` on an axis, `confirm` not `[M, N]` with
    /// `1 <= M <= N`, or `delete_after < 1`.
    pub fn from_file(path: &Path) -> Result<Self> {
        Self::from_doc(&Doc::read(path)?)
    }

    /// Reads a model from TOML text; `name` stands for the file in messages.
    ///
    /// # Errors
    ///
    /// As [`MultiTargetSpec::from_file`].
    pub fn from_toml(name: &str, text: &str) -> Result<Self> {
        Self::from_doc(&Doc::from_text(name, text))
    }

    fn from_doc(doc: &Doc) -> Result<Self> {
        let file: MultiFile = doc.parse()?;
        let target = TargetSpec::from_section(doc, &file.target, "target")?;
        target.require_linear_radar(doc, "target", "associate")?;
        if !target.observes_position() {
            return Err(Error::input(
                doc.table("target")
                    .with_field("target.discrete.observation"),
                "associate needs the position radar C = [I 0] (new tracks start at a detection)",
            ));
        }
        let (detections, area, tracks) = multi_sections(
            doc,
            file.detections.as_ref(),
            file.area.as_ref(),
            file.tracks.as_ref(),
        )?;
        Ok(Self {
            target,
            detections,
            area,
            tracks,
        })
    }
}

/// `[detections]`, `[area]` and `[tracks]` of a model or scenario file, validated (the
/// defaults of [`DetectionSettings`] and [`TrackRules`] for missing sections).
pub(crate) fn multi_sections(
    doc: &Doc,
    detections_section: Option<&DetectionsSection>,
    area_section: Option<&AreaSection>,
    tracks_section: Option<&TracksSection>,
) -> Result<(DetectionSettings, Option<Area<2>>, TrackRules)> {
    let mut detections = DetectionSettings::default();
    if let Some(d) = detections_section {
        let unit = |doc: &Doc, v: &Spanned<f64>, field: &str, ok: bool, what: &str| {
            if ok {
                Ok(())
            } else {
                Err(Error::input(
                    doc.loc(v.span(), field),
                    format!("{} is outside {what}", num(*v.get_ref())),
                ))
            }
        };
        if let Some(v) = &d.p_detect {
            let p = toml_input::finite(doc, v, "detections.p_detect")?;
            unit(doc, v, "detections.p_detect", p > 0.0 && p <= 1.0, "(0, 1]")?;
            detections.p_detect = p;
        }
        if let Some(v) = &d.clutter_density {
            let c = toml_input::finite(doc, v, "detections.clutter_density")?;
            if c <= 0.0 {
                return Err(Error::input(
                    doc.loc(v.span(), "detections.clutter_density"),
                    format!(
                        "{} must be > 0 false alarms per m² per scan (association weighs \
                             every detection against clutter)",
                        num(c)
                    ),
                ));
            }
            detections.clutter_density = c;
        }
        if let Some(v) = &d.gate_probability {
            let g = toml_input::finite(doc, v, "detections.gate_probability")?;
            unit(
                doc,
                v,
                "detections.gate_probability",
                g > 0.0 && g < 1.0,
                "(0, 1)",
            )?;
            detections.gate_probability = g;
        }
    }
    let area = match area_section {
        Some(a) => {
            let min = toml_input::vector::<2>(doc, &a.min, "area.min")?;
            let max = toml_input::vector::<2>(doc, &a.max, "area.max")?;
            Some(Area::new([min[0], min[1]], [max[0], max[1]]).map_err(|e| {
                Error::input(
                    doc.loc(a.min.span(), "area.min"),
                    match e {
                        track_multi::Error::InvalidArea { axis, min, max } => format!(
                            "min must be below max on every axis: axis {} has min {} >= max {}",
                            axis + 1,
                            num(min),
                            num(max)
                        ),
                        other => other.to_string(),
                    },
                )
            })?)
        }
        None => None,
    };
    let mut tracks = TrackRules::default();
    if let Some(t) = tracks_section {
        if let Some(c) = &t.confirm {
            let v = c.get_ref();
            let ok = v.len() == 2 && v[0] >= 1 && v[0] <= v[1] && v[1] <= 64;
            if !ok {
                return Err(Error::input(
                    doc.loc(c.span(), "tracks.confirm"),
                    format!("{v:?}: expected [M, N] with 1 <= M <= N <= 64"),
                ));
            }
            tracks.confirm = [v[0] as usize, v[1] as usize];
        }
        if let Some(d) = &t.delete_after {
            let v = *d.get_ref();
            if !(1..=1_000_000).contains(&v) {
                return Err(Error::input(
                    doc.loc(d.span(), "tracks.delete_after"),
                    format!("{v}: expected 1 to 1000000 missed scans"),
                ));
            }
            tracks.delete_after = v as usize;
        }
        if let Some(d) = &t.tentative_delete_after {
            let v = *d.get_ref();
            if !(1..=1_000_000).contains(&v) {
                return Err(Error::input(
                    doc.loc(d.span(), "tracks.tentative_delete_after"),
                    format!("{v}: expected 1 to 1000000 missed scans"),
                ));
            }
            tracks.tentative_delete_after = Some(v as usize);
        }
    }
    Ok((detections, area, tracks))
}

/// A detections log: scans `k = 1..n` of unlabelled position detections, with the line
/// of each detection for messages.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectionLog {
    /// The file as named.
    pub source: PathBuf,
    /// The scans.
    pub scans: Scans<2>,
}

impl DetectionLog {
    /// Reads a detections log.
    ///
    /// # Errors
    ///
    /// [`Error::Read`] when it cannot be read; as [`DetectionLog::parse`] otherwise.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &text)
    }

    /// Parses `k,y1,y2` text: several rows per `k`, `k` starting at 1 and never
    /// decreasing nor skipping a step (a scan with no detection is the row `k,,`); blank
    /// lines and `#` comments ignored.
    ///
    /// # Errors
    ///
    /// [`Error::Input`] naming the file, line and field (`k`, `y1`, `y2`): a wrong
    /// header, a wrong number of values, a `k` out of order, a value that is not a finite
    /// number within ±1e9 m, one coordinate given without the other.
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let loc = |line: usize, field: &str| Location::file(path).at_line(line).with_field(field);
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let Some((hline, header)) = lines.next() else {
            return Err(Error::input(
                Location::file(path),
                "empty file: expected the header `k,y1,y2`",
            ));
        };
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        if names != ["k", "y1", "y2"] {
            return Err(Error::input(
                Location::file(path).at_line(hline),
                format!("header `{header}`: expected `k,y1,y2` (one row per detection)"),
            ));
        }
        let mut rows: Vec<(usize, Option<[f64; 2]>)> = Vec::new();
        let mut last_k = 0usize;
        for (line, text) in lines {
            let values: Vec<&str> = text
                .split(',')
                .map(|v| v.trim().trim_matches('"'))
                .collect();
            if values.len() != 3 {
                return Err(Error::input(
                    Location::file(path).at_line(line),
                    format!(
                        "expected 3 comma-separated values (k,y1,y2), found {}",
                        values.len()
                    ),
                ));
            }
            let k: usize = values[0].parse().ok().filter(|&k| k >= 1).ok_or_else(|| {
                Error::input(
                    loc(line, "k"),
                    format!("`{}` is not a step number (an integer >= 1)", values[0]),
                )
            })?;
            if k < last_k || k > last_k + 1 {
                let expected = if last_k == 0 {
                    "the first scan is k = 1".to_string()
                } else {
                    format!(
                        "k = {last_k} or {} after k = {last_k} (a scan with no detection is a row `k,,`)",
                        last_k + 1
                    )
                };
                return Err(Error::input(
                    loc(line, "k"),
                    format!("k = {k} is out of order: expected {expected}"),
                ));
            }
            last_k = k;
            let y = |i: usize, name: &str| -> Result<Option<f64>> {
                let v = values[i];
                if v.is_empty() {
                    return Ok(None);
                }
                match v.parse::<f64>() {
                    Ok(x) if x.is_finite() && x.abs() <= crate::Measurements::MAX_POSITION => {
                        Ok(Some(x))
                    }
                    _ => Err(Error::input(
                        loc(line, name),
                        format!(
                            "`{v}` is not a finite position within ±{:e} m",
                            crate::Measurements::MAX_POSITION
                        ),
                    )),
                }
            };
            match (y(1, "y1")?, y(2, "y2")?) {
                (Some(a), Some(b)) => rows.push((k, Some([a, b]))),
                (None, None) => rows.push((k, None)),
                (None, Some(_)) => {
                    return Err(Error::input(
                        loc(line, "y1"),
                        "a detection needs both coordinates (`k,,` for a scan with none)",
                    ));
                }
                (Some(_), None) => {
                    return Err(Error::input(
                        loc(line, "y2"),
                        "a detection needs both coordinates (`k,,` for a scan with none)",
                    ));
                }
            }
        }
        if rows.is_empty() {
            return Err(Error::input(
                Location::file(path),
                "no scans after the header",
            ));
        }
        // The order and the values were checked above, so this cannot fail.
        let scans = Scans::from_rows(&rows)
            .map_err(|e| Error::input(Location::file(path), e.to_string()))?;
        Ok(Self {
            source: path.to_path_buf(),
            scans,
        })
    }
}

/// The association method of `associate`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AssociationMethod {
    /// Global nearest neighbour.
    Gnn,
    /// Joint probabilistic data association (exact, per cluster).
    Jpda,
}

impl AssociationMethod {
    /// `gnn` or `jpda`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Gnn => "gnn",
            Self::Jpda => "jpda",
        }
    }
}

/// The result of `associate`.
#[derive(Debug, Clone)]
pub struct AssociateResult {
    /// The method used.
    pub method: AssociationMethod,
    /// The confirmed tracks' estimates after each scan, by scan then id.
    pub estimates: Vec<TrackEstimate<4>>,
    /// `explained[k - 1][j]`: whether detection `j` of scan `k` was explained by a track
    /// (else it was taken for clutter or started a new track).
    pub explained: Vec<Vec<bool>>,
    /// The detections, by scan.
    pub scans: Scans<2>,
    /// Tracks born (tentative), confirmed, deleted over the run.
    pub born: usize,
    /// Tracks confirmed.
    pub confirmed: usize,
    /// Tracks deleted.
    pub deleted: usize,
    /// The model's settings, echoed in `summary.json`.
    pub spec: MultiTargetSpec,
    /// Wall time of the tracking, seconds.
    pub seconds: f64,
}

/// Tracks several targets through a detections log.
///
/// # Errors
///
/// The tracker's errors as [`Error::Multi`] (a numerical failure, or a JPDA cluster with
/// more than a million joint events).
pub fn associate(
    spec: &MultiTargetSpec,
    log: &DetectionLog,
    method: AssociationMethod,
) -> Result<AssociateResult> {
    let clock = Instant::now();
    let m = match method {
        AssociationMethod::Gnn => Method::Gnn,
        AssociationMethod::Jpda => Method::Jpda(JpdaSettings::default()),
    };
    let mut tracker = Tracker::new(
        &spec.target.model,
        &spec.target.prior,
        spec.detections,
        spec.tracks,
        m,
    )?;
    let mut estimates = Vec::new();
    let mut explained = Vec::with_capacity(log.scans.len());
    let (mut born, mut confirmed, mut deleted) = (0, 0, 0);
    for scan in log.scans.as_slice() {
        let report = tracker.step(&scan.detections)?;
        born += report.born.len();
        confirmed += report.confirmed.len();
        deleted += report.deleted.len();
        explained.push(report.explained);
        estimates.extend(tracker.confirmed().map(|t| TrackEstimate {
            k: scan.k,
            id: t.id,
            state: t.state,
        }));
    }
    Ok(AssociateResult {
        method,
        estimates,
        explained,
        scans: log.scans.clone(),
        born,
        confirmed,
        deleted,
        spec: spec.clone(),
        seconds: clock.elapsed().as_secs_f64(),
    })
}

impl AssociateResult {
    /// `tracks.csv`: `k,track,m1..m4,P11..P44` (covariance row-major), confirmed tracks.
    pub fn tracks_csv(&self) -> String {
        let mut s = String::from("k,track,m1,m2,m3,m4");
        for i in 1..=4 {
            for j in 1..=4 {
                let _ = write!(s, ",P{i}{j}");
            }
        }
        s.push('\n');
        for e in &self.estimates {
            let _ = write!(s, "{},{}", e.k, e.id);
            for i in 0..4 {
                let _ = write!(s, ",{}", e.state.mean[i]);
            }
            for i in 0..4 {
                for j in 0..4 {
                    let _ = write!(s, ",{}", e.state.cov[(i, j)]);
                }
            }
            s.push('\n');
        }
        s
    }

    /// The distinct confirmed track ids, increasing.
    pub fn track_ids(&self) -> Vec<u64> {
        let mut ids: Vec<u64> = self.estimates.iter().map(|e| e.id).collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    /// `summary.json`.
    pub fn summary(&self) -> serde_json::Value {
        let detections: usize = self
            .scans
            .as_slice()
            .iter()
            .map(|s| s.detections.len())
            .sum();
        let unexplained: usize = self.explained.iter().flatten().filter(|e| !**e).count();
        let d = &self.spec.detections;
        serde_json::json!({
            "method": self.method.name(),
            "scans": self.scans.len(),
            "detections": detections,
            "unexplained_detections": unexplained,
            "confirmed_tracks": self.track_ids(),
            "tracks_born": self.born,
            "tracks_confirmed": self.confirmed,
            "tracks_deleted": self.deleted,
            "p_detect": d.p_detect,
            "clutter_density": d.clutter_density,
            "gate_probability": d.gate_probability,
            "confirm": self.spec.tracks.confirm,
            "delete_after": self.spec.tracks.delete_after,
            "tentative_delete_after": self.spec.tracks.tentative_delete_after,
            "seconds": self.seconds,
        })
    }

    /// The files: `tracks.csv`, `summary.json`, `tracks.svg`.
    ///
    /// # Errors
    ///
    /// [`Error::Plot`] if the figure cannot be drawn.
    pub fn output(&self) -> Result<Output> {
        let mut out = Output::new();
        out.add("tracks.csv", self.tracks_csv());
        out.add("summary.json", crate::output::json_text(&self.summary()));
        out.add("tracks.svg", self.figure()?);
        Ok(out)
    }

    /// The figure: every detection (explained by a track: dark dot; unexplained, taken
    /// for clutter or a new track: grey cross) and each confirmed track's path.
    ///
    /// # Errors
    ///
    /// [`Error::Plot`] if the backend fails.
    pub fn figure(&self) -> Result<String> {
        const NAME: &str = "tracks.svg";
        let err = |e: DrawingAreaErrorKind<std::io::Error>| Error::Plot {
            figure: NAME,
            message: format!("{e:?}"),
        };
        let mut explained_pts = Vec::new();
        let mut clutter_pts = Vec::new();
        for (scan, ex) in self.scans.as_slice().iter().zip(&self.explained) {
            for (z, e) in scan.detections.iter().zip(ex) {
                if *e {
                    explained_pts.push((z[0], z[1]));
                } else {
                    clutter_pts.push((z[0], z[1]));
                }
            }
        }
        let all: Vec<(f64, f64)> = explained_pts
            .iter()
            .chain(&clutter_pts)
            .copied()
            .chain(
                self.estimates
                    .iter()
                    .map(|e| (e.state.mean[0], e.state.mean[1])),
            )
            .collect();
        let (x, y) = match &self.spec.area {
            Some(a) => (a.min()[0]..a.max()[0], a.min()[1]..a.max()[1]),
            None => bounds(&all),
        };
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (900, 800)).into_drawing_area();
            root.fill(&WHITE).map_err(err)?;
            let mut chart = ChartBuilder::on(&root)
                .caption(
                    format!(
                        "{} tracks ({}), detections explained and not",
                        self.track_ids().len(),
                        self.method.name().to_uppercase()
                    ),
                    ("sans-serif", 20),
                )
                .margin(15)
                .x_label_area_size(40)
                .y_label_area_size(60)
                .build_cartesian_2d(x, y)
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("p1 (m)")
                .y_desc("p2 (m)")
                .label_style(("sans-serif", 14))
                .draw()
                .map_err(err)?;
            let grey = RGBColor(170, 170, 170);
            chart
                .draw_series(
                    clutter_pts
                        .iter()
                        .map(|&p| Cross::new(p, 3, grey.stroke_width(1))),
                )
                .map_err(err)?
                .label("unexplained detection (clutter, new track)")
                .legend(move |(a, b)| Cross::new((a + 10, b), 3, grey.stroke_width(1)));
            let dark = RGBColor(40, 40, 40);
            chart
                .draw_series(
                    explained_pts
                        .iter()
                        .map(|&p| Circle::new(p, 2, dark.filled())),
                )
                .map_err(err)?
                .label("detection explained by a track")
                .legend(move |(a, b)| Circle::new((a + 10, b), 2, dark.filled()));
            for (n, id) in self.track_ids().iter().enumerate() {
                let colour = Palette99::pick(n).to_rgba();
                let path: Vec<(f64, f64)> = self
                    .estimates
                    .iter()
                    .filter(|e| e.id == *id)
                    .map(|e| (e.state.mean[0], e.state.mean[1]))
                    .collect();
                chart
                    .draw_series(LineSeries::new(path, colour.stroke_width(2)))
                    .map_err(err)?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 14))
                .draw()
                .map_err(err)?;
            root.present().map_err(err)?;
        }
        Ok(svg)
    }
}

/// Axis ranges covering `points` with a 5% margin (a unit square around the origin when
/// there are none).
fn bounds(points: &[(f64, f64)]) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    if points.is_empty() {
        return (-1.0..1.0, -1.0..1.0);
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in points {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let pad = |a: f64, b: f64| ((b - a) * 0.05).max(1.0);
    let (px, py) = (pad(x0, x1), pad(y0, y1));
    (x0 - px..x1 + px, y0 - py..y1 + py)
}
