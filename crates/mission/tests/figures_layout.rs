//! The strategy figure's layout: its title fits the figure's width, its legend lies
//! below every drone's start (so it covers none), and every step is labelled. Each check
//! has its control: the same check on elements that are inside the plot must fail.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use mission::{Scenario, UtilityKind, plan_at_present, strategies_figure, track_history};

/// A `<text>` element: its position, font size and content.
struct Text {
    x: f64,
    y: f64,
    size: f64,
    content: String,
}

fn attr(tag: &str, name: &str) -> Option<f64> {
    let key = format!(" {name}=\"");
    let start = tag.find(&key)? + key.len();
    let end = tag[start..].find('"')? + start;
    tag[start..end].parse().ok()
}

fn texts(svg: &str) -> Vec<Text> {
    let mut out = Vec::new();
    let mut rest = svg;
    while let Some(i) = rest.find("<text") {
        let close = rest[i..].find('>').unwrap() + i;
        let tag = &rest[i..close];
        let end = rest[close..].find("</text>").unwrap() + close;
        out.push(Text {
            x: attr(tag, "x").unwrap(),
            y: attr(tag, "y").unwrap(),
            size: attr(tag, "font-size").unwrap(),
            content: rest[close + 1..end].trim().to_owned(),
        });
        rest = &rest[end..];
    }
    out
}

/// The largest pixel `y` of the drone start triangles (`<polygon>`s).
fn lowest_triangle(svg: &str) -> f64 {
    let mut y = f64::NEG_INFINITY;
    for part in svg.split("<polygon").skip(1) {
        let start = part.find("points=\"").unwrap() + 8;
        let end = part[start..].find('"').unwrap() + start;
        for pt in part[start..end].split_whitespace() {
            y = y.max(pt.split(',').nth(1).unwrap().parse().unwrap());
        }
    }
    y
}

fn width(svg: &str) -> f64 {
    attr(&svg[..svg.find('>').unwrap()], "width").unwrap()
}

/// The figure for `kinds` of the embedded scenario.
fn figure(kinds: &[UtilityKind]) -> String {
    let scn = Scenario::paper().unwrap();
    let tracked = track_history(&scn).unwrap();
    let plans: Vec<_> = kinds
        .iter()
        .map(|&k| plan_at_present(&scn, &tracked, k).unwrap())
        .collect();
    let refs: Vec<_> = plans.iter().map(|p| (p.kind, &p.plan)).collect();
    strategies_figure(&scn, &refs).unwrap()
}

/// A sans-serif glyph is at most about 0.6 em wide on average (digits and lower case).
const GLYPH_EM: f64 = 0.6;

#[test]
fn the_title_fits_the_width_for_one_and_three_panels() {
    for kinds in [&[UtilityKind::Tiers][..], &UtilityKind::ALL[..]] {
        let svg = figure(kinds);
        let title = &texts(&svg)[0];
        let needed = GLYPH_EM * title.size * title.content.chars().count() as f64;
        assert!(needed <= width(&svg), "{} needs {needed} px", title.content);
        assert!(title.content.contains("Plan") || title.content.contains("paths"));
    }
}

#[test]
fn the_legend_lies_below_every_drones_start() {
    let svg = figure(&UtilityKind::ALL);
    let floor = lowest_triangle(&svg);
    let legend: Vec<Text> = texts(&svg)
        .into_iter()
        .filter(|t| t.content.contains("(start ▲)") || t.content.contains("1-sigma"))
        .collect();
    assert_eq!(legend.len(), 3 * (3 + 2));
    for t in legend {
        assert!(
            t.y > floor,
            "`{}` at y {} above a start at {floor}",
            t.content,
            t.y
        );
    }
}

#[test]
fn the_legend_check_rejects_labels_inside_the_plot() {
    // The step numbers are drawn on the paths, above the lowest start: the same check
    // on them fails.
    let svg = figure(&UtilityKind::ALL);
    let floor = lowest_triangle(&svg);
    let steps: Vec<Text> = texts(&svg)
        .into_iter()
        .filter(|t| t.content.parse::<usize>().is_ok())
        .collect();
    assert!(steps.iter().any(|t| t.y <= floor));
}

#[test]
fn every_step_of_the_target_and_of_every_drone_is_labelled() {
    let svg = figure(&[UtilityKind::Closest]);
    let horizon = Scenario::paper().unwrap().horizon;
    for h in 1..=horizon {
        let n = texts(&svg)
            .iter()
            .filter(|t| t.content == h.to_string() && t.x > 60.0)
            .count();
        // The target and the three drones; the axes' tick labels are not integers here
        // ("20.0"), so they are not counted.
        assert_eq!(n, 4, "step {h}");
    }
}

#[test]
fn the_title_check_rejects_the_old_title_in_one_panel() {
    // The title the figure had before, at the size plotters wrote it (20 pt requested,
    // 16.1 written), in one 560-pixel panel: the same check fails.
    let old = "Planned strategies at t_p for the three utilities, horizon 6 (cf. paper Fig. 4)";
    let needed = GLYPH_EM * 16.1 * old.chars().count() as f64;
    assert!(needed > width(&figure(&[UtilityKind::Tiers])));
}

/// The tracking figure of the embedded scenario with `seed`.
fn tracking(seed: u64) -> String {
    let scn = Scenario::paper().unwrap().with_seed(seed);
    let tracked = track_history(&scn).unwrap();
    mission::tracking_figure(&scn, &tracked, None).unwrap()
}

/// The number of lost fixes of the embedded scenario's history with `seed`.
fn lost(seed: u64) -> usize {
    let scn = Scenario::paper().unwrap().with_seed(seed);
    let tracked = track_history(&scn).unwrap();
    tracked
        .fixes
        .iter()
        .filter(|f| f.get(0).is_none() || f.get(1).is_none())
        .count()
}

#[test]
fn the_tracking_figure_marks_every_lost_fix() {
    assert!(lost(7) > 0);
    let svg = tracking(7);
    let label = format!("lost fix ({}): true position", lost(7));
    assert!(
        texts(&svg).iter().any(|t| t.content == label),
        "no `{label}`"
    );
}

#[test]
fn the_lost_fix_mark_rejects_a_history_without_losses() {
    assert_eq!(lost(2016), 0);
    assert!(
        !texts(&tracking(2016))
            .iter()
            .any(|t| t.content.starts_with("lost fix"))
    );
}

#[test]
fn the_tracking_figure_shows_the_smoothers_uncertainty_before_t_p() {
    // One circle (a red polyline) every second smoothed state x_1, x_3, ..: 6 for
    // n = 12, drawn at 25 % opacity; the forecast's 6 circles are at 45 %.
    let svg = tracking(2016);
    let count = |opacity: &str| {
        svg.split("<polyline")
            .skip(1)
            .filter(|p| p.contains(&format!("opacity=\"{opacity}\" stroke=\"#C81E1E\"")))
            .count()
    };
    assert!(
        texts(&svg)
            .iter()
            .any(|t| t.content.contains("RTS smoother (1-sigma circles"))
    );
    assert_eq!(count("0.25"), 6);
    assert_eq!(count("0.45"), 6);
}

/// The legend keys of `svg`: `(dashed, solid)`, counting a dashed key as its two 8-pixel
/// dashes and a solid key as one 20-pixel stroke (horizontal two-point polylines).
fn legend_keys(svg: &str) -> (usize, usize) {
    let (mut dashes, mut solid) = (0, 0);
    for part in svg.split("<polyline").skip(1) {
        let start = part.find("points=\"").unwrap() + 8;
        let end = part[start..].find('"').unwrap() + start;
        let pts: Vec<(i64, i64)> = part[start..end]
            .split_whitespace()
            .map(|p| {
                let (x, y) = p.split_once(',').unwrap();
                (x.parse().unwrap(), y.parse().unwrap())
            })
            .collect();
        if let [a, b] = pts[..]
            && a.1 == b.1
        {
            dashes += usize::from(b.0 - a.0 == 8);
            solid += usize::from(b.0 - a.0 == 20);
        }
    }
    (dashes / 2, solid)
}

#[test]
fn dashed_series_have_dashed_legend_keys() {
    // fig2: dashed are the true track after t_p, the Kalman forecast and the Gibbs
    // predictive mean; solid the true track (both panels), the smoother and the Gibbs
    // posterior mean.
    let fig2 = tracking(2016);
    assert_eq!(legend_keys(&fig2), (2, 3), "fig2 without Gibbs");
    let report = mission::full_report(&Scenario::paper().unwrap()).unwrap();
    let svg = |n: &str| String::from_utf8(report.output.get(n).unwrap().to_vec()).unwrap();
    assert_eq!(legend_keys(&svg("fig2_tracking.svg")), (3, 4));
    // The mission figure: dashed the expected utility and the rendezvous radius; solid
    // the realised utility and the three drones' distances.
    assert_eq!(legend_keys(&svg("fig_mission_utility.svg")), (2, 4));
}

#[test]
fn the_legend_key_count_rejects_a_figure_without_dashed_series() {
    // The control: the strategy figure draws no dashed series, and the count finds none.
    assert_eq!(legend_keys(&figure(&UtilityKind::ALL)).0, 0);
}

/// The plot frames of `svg`, one per panel: `(x0, x1, y_top, y_bottom)` from the axes
/// (a vertical and a horizontal black 1-pixel polyline of two points meeting, to a
/// pixel, at the frame's lower left corner).
fn frames(svg: &str) -> Vec<(f64, f64, f64, f64)> {
    let mut vertical = Vec::new();
    let mut horizontal = Vec::new();
    for part in svg.split("<polyline").skip(1) {
        let tag = &part[..part.find('>').unwrap()];
        if !tag.contains("stroke=\"#000000\" stroke-width=\"1\"") {
            continue;
        }
        let start = tag.find("points=\"").unwrap() + 8;
        let end = tag[start..].find('"').unwrap() + start;
        let pts: Vec<(f64, f64)> = tag[start..end]
            .split_whitespace()
            .map(|p| {
                let (x, y) = p.split_once(',').unwrap();
                (x.parse().unwrap(), y.parse().unwrap())
            })
            .collect();
        if let [a, b] = pts[..] {
            if a.0 == b.0 && (a.1 - b.1).abs() > 300.0 {
                vertical.push((a.0, a.1.min(b.1), a.1.max(b.1)));
            } else if a.1 == b.1 && (a.0 - b.0).abs() > 300.0 {
                horizontal.push((a.0.min(b.0), a.0.max(b.0), a.1));
            }
        }
    }
    vertical
        .iter()
        .filter_map(|&(x, top, bottom)| {
            horizontal
                .iter()
                .find(|h| (h.0 - x).abs() <= 1.0 && (h.2 - bottom).abs() <= 1.0)
                .map(|h| (x, h.1, top, bottom))
        })
        .collect()
}

/// The centres of the drone start triangles (`<polygon>`s of three points).
fn start_centres(svg: &str) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for part in svg.split("<polygon").skip(1) {
        let start = part.find("points=\"").unwrap() + 8;
        let end = part[start..].find('"').unwrap() + start;
        let pts: Vec<(f64, f64)> = part[start..end]
            .split_whitespace()
            .map(|p| {
                let (x, y) = p.split_once(',').unwrap();
                (x.parse().unwrap(), y.parse().unwrap())
            })
            .collect();
        if pts.len() == 3 {
            out.push((
                pts.iter().map(|p| p.0).sum::<f64>() / 3.0,
                pts.iter().map(|p| p.1).sum::<f64>() / 3.0,
            ));
        }
    }
    out
}

fn inside_a_frame(frames: &[(f64, f64, f64, f64)], p: (f64, f64)) -> bool {
    frames
        .iter()
        .any(|f| p.0 >= f.0 && p.0 <= f.1 && p.1 >= f.2 && p.1 <= f.3)
}

/// The embedded scenario with `[airspace]`: a separation of 12 m and one zone, `field`,
/// across the far drone's way to the target.
fn airspace_scenario() -> Scenario {
    let text = format!(
        "{}\n[airspace]\nseparation = 12.0\n\n[[airspace.no_fly]]\nname = \"field\"\n\
         polygon = [[110.0, 60.0], [150.0, 60.0], [150.0, 100.0], [110.0, 100.0]]\n",
        mission::DEFAULT_SCENARIO
    );
    Scenario::from_toml("airspace.toml", &text).unwrap()
}

fn figure_of(scn: &Scenario, kinds: &[UtilityKind]) -> String {
    let tracked = track_history(scn).unwrap();
    let plans: Vec<_> = kinds
        .iter()
        .map(|&k| plan_at_present(scn, &tracked, k).unwrap())
        .collect();
    let refs: Vec<_> = plans.iter().map(|p| (p.kind, &p.plan)).collect();
    strategies_figure(scn, &refs).unwrap()
}

#[test]
fn every_drones_start_lies_inside_the_plot_frame() {
    // The paper's figure (three panels) and the one with an airspace: each panel's three
    // start triangles are drawn inside its frame (none falls off the plot).
    for svg in [
        figure(&UtilityKind::ALL),
        figure_of(&airspace_scenario(), &UtilityKind::ALL),
    ] {
        let f = frames(&svg);
        assert_eq!(f.len(), 3, "{f:?}");
        let starts = start_centres(&svg);
        assert_eq!(starts.len(), 9);
        for p in starts {
            assert!(inside_a_frame(&f, p), "start at {p:?} outside {f:?}");
        }
    }
}

#[test]
fn the_frame_check_rejects_the_legend_rows_below_the_plot() {
    // The control: the legend's texts are below the frames, and the same check fails.
    let svg = figure(&UtilityKind::ALL);
    let f = frames(&svg);
    assert_eq!(f.len(), 3, "{f:?}");
    let legend: Vec<Text> = texts(&svg)
        .into_iter()
        .filter(|t| t.content.contains("(start ▲)"))
        .collect();
    assert_eq!(legend.len(), 9);
    assert!(legend.iter().all(|t| !inside_a_frame(&f, (t.x, t.y))));
}

/// The zones' fill (the figure's ZONE colour).
const ZONE_FILL: &str = "fill=\"#C82828\"";

#[test]
fn the_airspace_figure_shows_the_zones_and_the_closest_approach() {
    let scn = airspace_scenario();
    let svg = figure_of(&scn, &UtilityKind::ALL);
    // One filled zone per panel, its name on it, a legend row per panel.
    assert_eq!(
        svg.matches(&format!("<polygon opacity=\"0.18\" {ZONE_FILL}"))
            .count(),
        3
    );
    let all = texts(&svg);
    assert_eq!(all.iter().filter(|t| t.content == "field").count(), 3);
    assert_eq!(
        all.iter()
            .filter(|t| t.content == "no-fly zone: field")
            .count(),
        3
    );
    // The closest approach of every panel, with the plan's own numbers.
    let tracked = track_history(&scn).unwrap();
    for kind in UtilityKind::ALL {
        let plan = plan_at_present(&scn, &tracked, kind).unwrap().plan;
        let c = plan.closest_approach().unwrap();
        assert!(c.distance >= 12.0 - 1e-9);
        let row = format!("closest approach {:.1} m:", c.distance);
        assert!(
            all.iter().any(|t| t.content.starts_with(&row)),
            "{kind:?}: no `{row}`"
        );
    }
    // The legend still lies below every start (zones and approach rows added below).
    let frames = frames(&svg);
    assert_eq!(frames.len(), 3, "{frames:?}");
    for t in all
        .iter()
        .filter(|t| t.content.starts_with("closest approach"))
    {
        assert!(!inside_a_frame(&frames, (t.x, t.y)));
    }
}

#[test]
fn without_an_airspace_the_figure_draws_no_zone_and_no_approach() {
    // The control of the test above: the paper's figure has neither.
    let svg = figure(&UtilityKind::ALL);
    assert!(!svg.contains(ZONE_FILL));
    assert!(
        !texts(&svg)
            .iter()
            .any(|t| t.content.starts_with("closest approach") || t.content.contains("no-fly"))
    );
}
