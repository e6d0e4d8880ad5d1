//! The figures, as SVG text (plotters' SVG backend, no system font library needed: the
//! text is written as SVG `<text>` elements and rendered by the viewer).

use std::ops::Range;

use planner::Plan;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::element::ComposedElement;
use plotters::prelude::*;
use track_core::Gaussian;

use crate::error::{Error, Result};
use crate::mission::{MissionRun, Tracked, position_distance};
use crate::scenario::{Scenario, UtilityKind};

const FONT: &str = "sans-serif";
const KF: RGBColor = RGBColor(200, 30, 30);
const GIBBS: RGBColor = RGBColor(30, 70, 200);
const FIX: RGBColor = RGBColor(140, 140, 140);
const SIGMA: RGBColor = RGBColor(20, 150, 50);
/// No-fly zones in the strategy figure.
const ZONE: RGBColor = RGBColor(200, 40, 40);
/// The closest approach of two drones (where the separation binds).
const APPROACH: RGBColor = RGBColor(0, 0, 0);
const LOST: RGBColor = RGBColor(210, 60, 0);
const DRONES: [RGBColor; 6] = [
    RGBColor(230, 120, 0),
    RGBColor(120, 40, 170),
    RGBColor(0, 150, 160),
    RGBColor(170, 120, 20),
    RGBColor(200, 40, 140),
    RGBColor(90, 90, 90),
];

/// The colour of drone `i` in every figure.
fn drone_colour(i: usize) -> RGBColor {
    DRONES[i % DRONES.len()]
}

fn plot_err<E: std::fmt::Debug>(figure: &'static str) -> impl Fn(E) -> Error {
    move |e| Error::Plot {
        figure,
        message: format!("{e:?}"),
    }
}

/// A chart of figure coordinates in metres or seconds.
type Chart<'a, 's> = ChartContext<'a, SVGBackend<'s>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The plot error of one figure's backend.
type PlotError = DrawingAreaErrorKind<std::io::Error>;

/// Which mesh lines a chart draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Grid {
    /// The bold mesh lines only (the light ones drawn white): the map panels.
    BoldOnly,
    /// Bold and light mesh lines: the time series.
    Full,
}

/// A chart on `area` with the layout every figure shares (margin, label areas), its
/// caption, the `ranges` `(x, y)`, the axis descriptions `(x, y)` and its mesh drawn.
fn chart<'a, 's>(
    area: &'a DrawingArea<SVGBackend<'s>, Shift>,
    caption: impl AsRef<str>,
    caption_size: u32,
    ranges: (Range<f64>, Range<f64>),
    descriptions: (&str, &str),
    grid: Grid,
    e: &impl Fn(PlotError) -> Error,
) -> Result<Chart<'a, 's>> {
    let mut c = ChartBuilder::on(area)
        .caption(caption, (FONT, caption_size))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(ranges.0, ranges.1)
        .map_err(e)?;
    let mut mesh = c.configure_mesh();
    mesh.x_desc(descriptions.0).y_desc(descriptions.1);
    if grid == Grid::BoldOnly {
        mesh.light_line_style(WHITE);
    }
    mesh.draw().map_err(e)?;
    Ok(c)
}

/// Draws the legend box of `c` at `position` in the house style.
fn draw_legend<'a, 's: 'a>(
    c: &mut Chart<'a, 's>,
    position: SeriesLabelPosition,
    font_size: u32,
    e: &impl Fn(PlotError) -> Error,
) -> Result<()> {
    c.configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font((FONT, font_size))
        .draw()
        .map_err(e)
}

/// The legend key of a line series: a 20-pixel stroke in `style`.
fn line_key(
    style: impl Into<ShapeStyle> + Copy + 'static,
) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style)
}

/// The legend key of a dashed line series: two 8-pixel dashes in `style` with a gap, as
/// the series is drawn.
fn dashed_key<DB: DrawingBackend>(
    style: impl Into<ShapeStyle> + Copy + 'static,
) -> impl Fn((i32, i32)) -> DashedKey<DB> + 'static {
    move |(x, y)| {
        EmptyElement::at((x, y))
            + PathElement::new(vec![(0, 0), (8, 0)], style)
            + PathElement::new(vec![(12, 0), (20, 0)], style)
    }
}

/// The element [`dashed_key`] draws: two dashes.
type DashedKey<DB> =
    ComposedElement<(i32, i32), DB, PathElement<(i32, i32)>, PathElement<(i32, i32)>>;

/// A title font size at most `size` that fits `text` in `width` pixels (a sans-serif
/// glyph is about 0.55 em wide on average).
fn fitting_size(text: &str, width: u32, size: u32) -> u32 {
    let fit = (width as f64 * 0.95 / (0.55 * text.chars().count().max(1) as f64)) as u32;
    size.min(fit).max(9)
}

/// The points of a circle of `radius` metres around `c` (a closed polyline).
fn circle(c: (f64, f64), radius: f64) -> Vec<(f64, f64)> {
    (0..=48)
        .map(|i| {
            let a = i as f64 / 48.0 * std::f64::consts::TAU;
            (c.0 + radius * a.cos(), c.1 + radius * a.sin())
        })
        .collect()
}

/// Ranges covering `points` with a margin, with equal metres per pixel on both axes for a
/// plot area of `w x h` pixels.
fn equal_ranges(points: &[(f64, f64)], w: f64, h: f64) -> (Range<f64>, Range<f64>) {
    let finite = points.iter().filter(|p| p.0.is_finite() && p.1.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in finite {
        x0 = x0.min(p.0);
        x1 = x1.max(p.0);
        y0 = y0.min(p.1);
        y1 = y1.max(p.1);
    }
    if !x0.is_finite() {
        return (-1.0..1.0, -1.0..1.0);
    }
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let mut sx = (x1 - x0).max(1.0) * 1.08;
    let mut sy = (y1 - y0).max(1.0) * 1.08;
    if sx / w > sy / h {
        sy = sx / w * h;
    } else {
        sx = sy / h * w;
    }
    (cx - sx / 2.0..cx + sx / 2.0, cy - sy / 2.0..cy + sy / 2.0)
}

fn xy(v: &nalgebra::SVector<f64, 4>) -> (f64, f64) {
    (v[0], v[1])
}

fn pos_sigma(g: &Gaussian<f64, 4>) -> f64 {
    // A forecast covariance is positive semi-definite in exact arithmetic (rounding can
    // leave it slightly indefinite): draw no circle for one that is not
    // (swarm_dyn::one_sigma_radius returns a typed error for it).
    swarm_dyn::one_sigma_radius(&nalgebra::Matrix2::new(
        g.cov[(0, 0)],
        g.cov[(0, 1)],
        g.cov[(1, 0)],
        g.cov[(1, 1)],
    ))
    .unwrap_or(0.0)
}

/// The Gibbs reconstruction to draw in the Fig. 2 analogue: the posterior means of
/// `x_0 .. x_n` and of the predictive `x_{n+1} .. x_{n+H}`, and the sampler's name.
#[derive(Debug, Clone, PartialEq)]
pub struct GibbsTrack {
    /// The sampler's label.
    pub label: String,
    /// Posterior means `x_0 .. x_n`.
    pub means: Vec<(f64, f64)>,
    /// Predictive means `x_{n+1} .. x_{n+H}`.
    pub forecast: Vec<(f64, f64)>,
}

/// Figure (a), the analogue of the paper's Fig. 2: left, the true track and the radar
/// fixes with their one-sigma circles; right, the Kalman (RTS smoother until `t_p`, then
/// forecast with one-sigma circles) and the Gibbs reconstructions and forecasts against
/// the truth.
///
/// # Errors
///
/// [`Error::Plot`] if the backend fails.
pub fn tracking_figure(
    scn: &Scenario,
    tracked: &Tracked,
    gibbs: Option<&GibbsTrack>,
) -> Result<String> {
    const NAME: &str = "fig2_tracking.svg";
    let e = plot_err(NAME);
    let n = scn.history;
    let h = tracked.forecast.horizon();
    let truth: Vec<(f64, f64)> = (0..=n + h).map(|k| xy(&tracked.true_state(k))).collect();
    let fixes: Vec<(f64, f64)> = tracked
        .fixes
        .iter()
        .filter_map(|f| Some((f.get(0)?, f.get(1)?)))
        .collect();
    let meas_std = scn.target.continuous.as_ref().map_or(0.0, |c| c.meas_std);
    let smooth: Vec<(f64, f64)> = tracked
        .smoothed
        .states
        .iter()
        .map(|g| xy(&g.mean))
        .collect();
    let present = tracked.present().map(|g| xy(&g.mean)).unwrap_or((0.0, 0.0));
    let mut kf_fc = vec![*smooth.last().unwrap_or(&present)];
    kf_fc.extend(tracked.forecast.marginals().iter().map(|g| xy(&g.mean)));
    let mut all = truth.clone();
    all.extend(&fixes);
    all.extend(&kf_fc);
    for g in tracked.forecast.marginals() {
        let (x, y) = xy(&g.mean);
        let r = pos_sigma(g);
        all.extend([(x - r, y - r), (x + r, y + r)]);
    }
    if let Some(g) = gibbs {
        all.extend(&g.means);
        all.extend(&g.forecast);
    }
    let (w, hgt) = (1280u32, 560u32);
    let (xr, yr) = equal_ranges(&all, (w / 2 - 80) as f64, (hgt - 90) as f64);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, hgt)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let root = root
            .titled(
                &format!(
                    "Target tracking until t_p = {n} s and forecast of {h} s (cf. paper Fig. 2)"
                ),
                (FONT, 20),
            )
            .map_err(&e)?;
        let (left, right) = root.split_horizontally(w / 2);
        let mut a = chart(
            &left,
            "true track and radar fixes (1-sigma circles)",
            16,
            (xr.clone(), yr.clone()),
            ("p1 (m)", "p2 (m)"),
            Grid::BoldOnly,
            &e,
        )?;
        for f in &fixes {
            a.draw_series(std::iter::once(PathElement::new(
                circle(*f, meas_std),
                FIX.mix(0.5),
            )))
            .map_err(&e)?;
        }
        a.draw_series(fixes.iter().map(|p| Circle::new(*p, 3, FIX.filled())))
            .map_err(&e)?
            .label("radar fixes")
            .legend(|(x, y)| Circle::new((x + 10, y), 3, FIX.filled()));
        a.draw_series(LineSeries::new(truth[..=n].to_vec(), BLACK.stroke_width(2)))
            .map_err(&e)?
            .label("true track until t_p")
            .legend(line_key(BLACK.stroke_width(2)));
        a.draw_series(DashedLineSeries::new(
            truth[n..].to_vec(),
            6,
            4,
            BLACK.stroke_width(1),
        ))
        .map_err(&e)?
        .label("true track after t_p")
        .legend(dashed_key(BLACK.stroke_width(1)));
        // Lost fixes (either component): the true position at that step, crossed.
        let lost: Vec<(f64, f64)> = tracked
            .fixes
            .iter()
            .enumerate()
            .filter(|(_, f)| f.get(0).is_none() || f.get(1).is_none())
            .map(|(i, _)| truth[i + 1])
            .collect();
        if !lost.is_empty() {
            a.draw_series(lost.iter().map(|p| Cross::new(*p, 6, LOST.stroke_width(2))))
                .map_err(&e)?
                .label(format!("lost fix ({}): true position", lost.len()))
                .legend(|(x, y)| Cross::new((x + 10, y), 5, LOST.stroke_width(2)));
        }
        draw_legend(&mut a, SeriesLabelPosition::UpperLeft, 13, &e)?;

        let mut b = chart(
            &right,
            "reconstruction until t_p and forecast, with 1-sigma circles",
            16,
            (xr.clone(), yr.clone()),
            ("p1 (m)", "p2 (m)"),
            Grid::BoldOnly,
            &e,
        )?;
        b.draw_series(LineSeries::new(truth.clone(), BLACK.stroke_width(2)))
            .map_err(&e)?
            .label("true track")
            .legend(line_key(BLACK.stroke_width(2)));
        for g in tracked.forecast.marginals() {
            b.draw_series(std::iter::once(PathElement::new(
                circle(xy(&g.mean), pos_sigma(g)),
                KF.mix(0.45),
            )))
            .map_err(&e)?;
        }
        // The smoother's uncertainty before t_p (every other step, lighter).
        for g in tracked.smoothed.states.iter().skip(1).step_by(2) {
            b.draw_series(std::iter::once(PathElement::new(
                circle(xy(&g.mean), pos_sigma(g)),
                KF.mix(0.25),
            )))
            .map_err(&e)?;
        }
        b.draw_series(LineSeries::new(smooth.clone(), KF.stroke_width(2)))
            .map_err(&e)?
            .label("Kalman: RTS smoother (1-sigma circles, every 2nd step)")
            .legend(line_key(KF.stroke_width(2)));
        b.draw_series(DashedLineSeries::new(
            kf_fc.clone(),
            6,
            4,
            KF.stroke_width(2),
        ))
        .map_err(&e)?
        .label("Kalman: forecast (1-sigma circles)")
        .legend(dashed_key(KF.stroke_width(2)));
        b.draw_series(kf_fc[1..].iter().map(|p| Circle::new(*p, 3, KF.filled())))
            .map_err(&e)?;
        if let Some(g) = gibbs {
            b.draw_series(LineSeries::new(g.means.clone(), GIBBS.stroke_width(1)))
                .map_err(&e)?
                .label(format!("{}: posterior mean", g.label))
                .legend(line_key(GIBBS.stroke_width(2)));
            let mut fc = g.means.last().copied().into_iter().collect::<Vec<_>>();
            fc.extend(&g.forecast);
            b.draw_series(DashedLineSeries::new(fc, 3, 3, GIBBS.stroke_width(2)))
                .map_err(&e)?
                .label(format!("{}: predictive mean (crosses)", g.label))
                .legend(dashed_key(GIBBS.stroke_width(2)));
            b.draw_series(g.forecast.iter().map(|p| Cross::new(*p, 4, GIBBS)))
                .map_err(&e)?;
        }
        b.draw_series(std::iter::once(Circle::new(present, 5, BLACK.filled())))
            .map_err(&e)?
            .label("estimate at t_p")
            .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.filled()));
        draw_legend(&mut b, SeriesLabelPosition::LowerRight, 13, &e)?;
        root.present().map_err(&e)?;
    }
    Ok(svg)
}

/// Figure (b), the analogue of the paper's Fig. 4: for each utility, the forecast target
/// path `P_h` (black, its steps numbered), each drone's planned mean path from its start
/// (triangle; its steps numbered in its colour) and the one-sigma circle of its position
/// where it meets the target (green: the first step within the rendezvous radius of
/// `P_h`, see [`crate::Meeting`]) or, for a drone that never does, at its closest
/// approach (grey). The legend is below each panel, so it covers nothing.
///
/// # Errors
///
/// [`Error::Plot`] if the backend fails.
pub fn strategies_figure(scn: &Scenario, plans: &[(UtilityKind, &Plan<2>)]) -> Result<String> {
    const NAME: &str = "fig4_strategies.svg";
    let e = plot_err(NAME);
    let starts: Vec<(f64, f64)> = scn.drones.iter().map(|d| xy(&d.start.mean)).collect();
    let mut all = starts.clone();
    // The no-fly zones are part of the picture (none without `[airspace]`: the figure is
    // then as it was).
    let zones: Vec<(&str, Vec<(f64, f64)>)> = scn
        .no_fly
        .zones()
        .iter()
        .map(|z| {
            let v = z.polygon().vertices().iter().map(|v| (v.x, v.y)).collect();
            (z.name(), v)
        })
        .collect();
    for (_, v) in &zones {
        all.extend(v.iter().copied());
    }
    let approaches: Vec<Option<Approach>> = plans
        .iter()
        .map(|(_, p)| closest_approach_positions(scn, p))
        .collect::<Result<_>>()?;
    for (_, p) in plans {
        all.extend(p.target_means().iter().map(|v| (v[0], v[1])));
        for i in 0..p.drones() {
            all.extend(p.mean_path(i).iter().map(|v| (v[0], v[1])));
        }
    }
    let panels = plans.len().max(1) as u32;
    let nd = scn.drones.len() as u32;
    let legend_rows =
        nd + 3 + u32::from(!zones.is_empty()) + u32::from(approaches.iter().any(Option::is_some));
    let legend_h = 16 * legend_rows + 14;
    let (pw, plot_h) = (560u32, 540u32);
    let hgt = plot_h + legend_h + 40;
    let w = pw * panels;
    let (xr, yr) = equal_ranges(&all, (pw - 80) as f64, (plot_h - 90) as f64);
    let dt = scn.target.dt.unwrap_or(1.0);
    let title = if plans.len() == 1 {
        format!(
            "Plan at t_p = {} s over {} steps (cf. paper Fig. 4)",
            scn.history as f64 * dt,
            scn.horizon
        )
    } else {
        format!(
            "Planned drone paths at t_p = {} s over {} steps, {} utilities (cf. paper Fig. 4)",
            scn.history as f64 * dt,
            scn.horizon,
            plans.len()
        )
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, hgt)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let root = root
            .titled(&title, (FONT, fitting_size(&title, w, 20)))
            .map_err(&e)?;
        let areas = root.split_evenly((1, plans.len().max(1)));
        for ((area, (kind, plan)), approach) in areas.iter().zip(plans).zip(&approaches) {
            let (top, legend) = area.split_vertically(plot_h);
            let (fm, fs) = crate::report::fresh_pair(plan);
            let caption = format!(
                "{}: E[U] = {:.2} ± {:.2} (fresh scenarios)",
                kind.label(),
                fm,
                fs
            );
            let mut c = chart(
                &top,
                &caption,
                fitting_size(&caption, pw, 15),
                (xr.clone(), yr.clone()),
                ("p1 (m)", "p2 (m)"),
                Grid::BoldOnly,
                &e,
            )?;
            let step_font = (FONT, 10).into_font();
            for (name, v) in &zones {
                c.draw_series(std::iter::once(Polygon::new(
                    v.clone(),
                    ZONE.mix(0.18).filled(),
                )))
                .map_err(&e)?;
                let mut ring = v.clone();
                ring.extend(v.first().copied());
                c.draw_series(std::iter::once(PathElement::new(
                    ring,
                    ZONE.stroke_width(1),
                )))
                .map_err(&e)?;
                let n = v.len().max(1) as f64;
                let centre = (
                    v.iter().map(|p| p.0).sum::<f64>() / n,
                    v.iter().map(|p| p.1).sum::<f64>() / n,
                );
                c.draw_series(std::iter::once(Text::new(
                    (*name).to_owned(),
                    centre,
                    step_font.clone().color(&ZONE),
                )))
                .map_err(&e)?;
            }
            let target: Vec<(f64, f64)> =
                plan.target_means().iter().map(|v| (v[0], v[1])).collect();
            c.draw_series(LineSeries::new(target.clone(), BLACK.stroke_width(2)))
                .map_err(&e)?;
            c.draw_series(target.iter().map(|p| Circle::new(*p, 3, BLACK.filled())))
                .map_err(&e)?;
            c.draw_series(target.iter().enumerate().map(|(h, p)| {
                Text::new(format!("{}", h + 1), *p, step_font.clone().color(&BLACK))
            }))
            .map_err(&e)?;
            let mut rows: Vec<(LegendMark, String)> = vec![(
                LegendMark::Line(BLACK),
                "target forecast P_h (steps numbered)".into(),
            )];
            for (i, &start) in starts.iter().enumerate().take(plan.drones()) {
                let col = drone_colour(i);
                let mut path = vec![start];
                path.extend(plan.mean_path(i).iter().map(|v| (v[0], v[1])));
                let name = scn.drones.get(i).map_or("drone", |d| d.name.as_str());
                let m = crate::Meeting::of(plan, i, scn.rendezvous_radius);
                c.draw_series(LineSeries::new(path.clone(), col.stroke_width(2)))
                    .map_err(&e)?;
                c.draw_series(path[1..].iter().map(|p| Circle::new(*p, 2, col.filled())))
                    .map_err(&e)?;
                c.draw_series(path[1..].iter().enumerate().map(|(h, p)| {
                    Text::new(format!("{}", h + 1), *p, step_font.clone().color(&col))
                }))
                .map_err(&e)?;
                c.draw_series(std::iter::once(TriangleMarker::new(start, 6, col.filled())))
                    .map_err(&e)?;
                let (step, ring) = match m.meets {
                    Some(h) => (h, SIGMA),
                    None => (m.closest_step, FIX),
                };
                if let (Some(p), Some(r)) = (
                    plan.mean_path(i).get(step - 1),
                    plan.sigma_radii(i).get(step - 1),
                ) {
                    c.draw_series(std::iter::once(PathElement::new(
                        circle((p[0], p[1]), *r),
                        ring.stroke_width(2),
                    )))
                    .map_err(&e)?;
                }
                let text = match m.meets {
                    Some(h) => format!(
                        "{name} (start ▲): meets at step {h}; closest {:.0} m at step {}",
                        m.closest_distance, m.closest_step
                    ),
                    None => format!(
                        "{name} (start ▲): never within {} m; closest {:.0} m at step {}",
                        scn.rendezvous_radius, m.closest_distance, m.closest_step
                    ),
                };
                rows.push((LegendMark::Line(col), text));
            }
            rows.push((
                LegendMark::Ring(SIGMA),
                format!(
                    "1-sigma circle where a drone meets the target (first step within {} m)",
                    scn.rendezvous_radius
                ),
            ));
            rows.push((
                LegendMark::Ring(FIX),
                "1-sigma circle at the closest approach of a drone that never meets it".into(),
            ));
            if !zones.is_empty() {
                let names: Vec<&str> = zones.iter().map(|z| z.0).collect();
                rows.push((
                    LegendMark::Line(ZONE),
                    format!("no-fly zone: {}", names.join(", ")),
                ));
            }
            if let Some(a) = approach {
                c.draw_series(std::iter::once(PathElement::new(
                    vec![a.a, a.b],
                    APPROACH.stroke_width(2),
                )))
                .map_err(&e)?;
                c.draw_series(
                    [a.a, a.b]
                        .into_iter()
                        .map(|p| Cross::new(p, 5, APPROACH.stroke_width(2))),
                )
                .map_err(&e)?;
                let name = |i: usize| scn.drones.get(i).map_or("drone", |d| d.name.as_str());
                let c = &a.closest;
                rows.push((
                    LegendMark::Line(APPROACH),
                    format!(
                        "closest approach {:.1} m: {} and {} at t_p + {:.2} s (separation {} m, {})",
                        c.distance,
                        name(c.first),
                        name(c.second),
                        c.step as f64 * dt + c.time,
                        c.separation,
                        if c.binds() { "binds" } else { "not binding" }
                    ),
                ));
            }
            draw_legend_strip(&legend, &rows, &e)?;
        }
        root.present().map_err(&e)?;
    }
    Ok(svg)
}

/// Where a plan's closest approach of two drones is: the two drones' positions at that
/// instant.
struct Approach {
    closest: planner::separation::ClosestApproach,
    a: (f64, f64),
    b: (f64, f64),
}

/// The two drones' mean positions at the plan's closest approach (`None` without a
/// separation), from the exact motion within the interval
/// (`planner::separation::IntervalMotion`).
fn closest_approach_positions(scn: &Scenario, plan: &Plan<2>) -> Result<Option<Approach>> {
    let Some(closest) = plan.closest_approach().copied() else {
        return Ok(None);
    };
    let models = scn.drone_models()?;
    let at = |i: usize| -> Result<(f64, f64)> {
        let missing = || {
            Error::Planner(planner::Error::Internal(
                "the closest approach names a drone the scenario does not have",
            ))
        };
        let model = models.get(i).ok_or_else(missing)?;
        let commands = plan.commands(i);
        let mut x = scn.drones.get(i).ok_or_else(missing)?.start.mean;
        for u in &commands[..closest.step.min(commands.len())] {
            x = model.step_mean(&x, u)?;
        }
        let u = commands
            .get(closest.step)
            .copied()
            .unwrap_or_else(swarm_dyn::Command::zero);
        let p = planner::separation::IntervalMotion::new(model, &x, &u).position_at(closest.time);
        Ok((p[0], p[1]))
    };
    Ok(Some(Approach {
        closest,
        a: at(closest.first)?,
        b: at(closest.second)?,
    }))
}

/// The mark of a row of a legend strip.
#[derive(Debug, Clone, Copy)]
enum LegendMark {
    /// A solid line.
    Line(RGBColor),
    /// A circle outline.
    Ring(RGBColor),
}

/// A legend drawn as rows below a chart (so that it covers no data).
fn draw_legend_strip(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    rows: &[(LegendMark, String)],
    e: &impl Fn(PlotError) -> Error,
) -> Result<()> {
    let font = (FONT, 12).into_font();
    for (r, (mark, text)) in rows.iter().enumerate() {
        let y = 10 + 16 * r as i32;
        let x = 64;
        match mark {
            LegendMark::Line(c) => area
                .draw(&PathElement::new(
                    vec![(x, y), (x + 22, y)],
                    c.stroke_width(2),
                ))
                .map_err(e)?,
            LegendMark::Ring(c) => area
                .draw(&Circle::new((x + 11, y), 5, c.stroke_width(2)))
                .map_err(e)?,
        }
        area.draw(&Text::new(
            text.clone(),
            (x + 30, y - 6),
            font.clone().color(&BLACK),
        ))
        .map_err(e)?;
    }
    Ok(())
}

/// Figure (c): the closed-loop mission over time: top, the realised utility
/// `U(true target, true drones)` and the utility the plan in force expected for that
/// step; bottom, each drone's distance to the target with the rendezvous radius.
///
/// # Errors
///
/// [`Error::Plot`] if the backend fails.
pub fn mission_figure(scn: &Scenario, run: &MissionRun) -> Result<String> {
    const NAME: &str = "fig_mission_utility.svg";
    let e = plot_err(NAME);
    let dt = scn.target.dt.unwrap_or(1.0);
    let t = |k: usize| k as f64 * dt;
    let realised: Vec<(f64, f64)> = run.steps.iter().map(|s| (t(s.k), s.utility)).collect();
    let expected: Vec<(f64, f64)> = run
        .steps
        .iter()
        .filter(|s| s.expected.is_finite())
        .map(|s| (t(s.k), s.expected))
        .collect();
    let t_end = t(run.steps.len().max(1));
    let umax = realised
        .iter()
        .chain(&expected)
        .map(|p| p.1)
        .fold(0.0f64, f64::max)
        * 1.15
        + 1e-9;
    let distances: Vec<Vec<(f64, f64)>> = (0..scn.drones.len())
        .map(|i| {
            let start = run.tracked.true_state(scn.history);
            let mut v = vec![(0.0, position_distance(&run.drone_starts[i], &start))];
            v.extend(
                run.steps
                    .iter()
                    .map(|s| (t(s.k), position_distance(&s.drones[i], &s.target))),
            );
            v
        })
        .collect();
    let dmax = distances
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(scn.rendezvous_radius, f64::max)
        * 1.1;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (960, 680)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let root = root
            .titled(
                &format!(
                    "Closed-loop mission ({} utility, horizon {}, fix loss {:.0}%)",
                    scn.utility.kind.name(),
                    scn.horizon,
                    scn.fix_loss * 100.0
                ),
                (FONT, 20),
            )
            .map_err(&e)?;
        let (top, bottom) = root.split_vertically(330);
        let mut a = chart(
            &top,
            "utility over time",
            16,
            (0.0..t_end, 0.0..umax),
            ("time after t_p (s)", "utility"),
            Grid::Full,
            &e,
        )?;
        a.draw_series(LineSeries::new(realised.clone(), GIBBS.stroke_width(2)))
            .map_err(&e)?
            .label("realised U(true target, true drones)")
            .legend(line_key(GIBBS.stroke_width(2)));
        a.draw_series(realised.iter().map(|p| Circle::new(*p, 3, GIBBS.filled())))
            .map_err(&e)?;
        a.draw_series(DashedLineSeries::new(
            expected.clone(),
            6,
            4,
            KF.stroke_width(2),
        ))
        .map_err(&e)?
        .label("expected by the plan in force")
        .legend(dashed_key(KF.stroke_width(2)));
        let lost: Vec<(f64, f64)> = run
            .steps
            .iter()
            .filter(|s| s.fix_lost)
            .map(|s| (t(s.k), 0.0))
            .collect();
        a.draw_series(lost.iter().map(|p| Cross::new(*p, 5, BLACK)))
            .map_err(&e)?
            .label("target fix lost")
            .legend(|(x, y)| Cross::new((x + 10, y), 4, BLACK));
        draw_legend(&mut a, SeriesLabelPosition::LowerRight, 13, &e)?;

        let mut b = chart(
            &bottom,
            "distance of each drone to the target",
            16,
            (0.0..t_end, 0.0..dmax),
            ("time after t_p (s)", "distance (m)"),
            Grid::Full,
            &e,
        )?;
        for (i, d) in distances.iter().enumerate() {
            let col = drone_colour(i);
            let name = scn.drones[i].name.clone();
            b.draw_series(LineSeries::new(d.clone(), col.stroke_width(2)))
                .map_err(&e)?
                .label(name)
                .legend(line_key(col.stroke_width(2)));
        }
        b.draw_series(DashedLineSeries::new(
            vec![(0.0, scn.rendezvous_radius), (t_end, scn.rendezvous_radius)],
            6,
            4,
            SIGMA.stroke_width(2),
        ))
        .map_err(&e)?
        .label("rendezvous radius")
        .legend(dashed_key(SIGMA.stroke_width(2)));
        draw_legend(&mut b, SeriesLabelPosition::MiddleRight, 13, &e)?;
        root.present().map_err(&e)?;
    }
    Ok(svg)
}

/// The file name of [`sensors_figure`].
pub const SENSORS_FIGURE: &str = "fig_drone_sensors.svg";

/// The drone-sensor figure (issue 16), written by `run` when a drone carries a sensor:
/// left, the map: the true target track (black), the fused track's estimates with their
/// one-sigma position circles (red; `swarm_dyn::one_sigma_radius`, the circle of the
/// covariance's larger axis), each drone's true path and the sensor fixes it reported
/// (its colour); right, over time, the fused one-sigma radius and each drone's distance
/// to the target, on a log scale: the circles shrink as the drones approach.
///
/// # Errors
///
/// [`Error::Plot`] if the backend fails.
pub fn sensors_figure(scn: &Scenario, run: &MissionRun) -> Result<String> {
    let e = plot_err(SENSORS_FIGURE);
    let dt = scn.target.dt.unwrap_or(1.0);
    let t = |k: usize| k as f64 * dt;
    let present = run.tracked.true_state(scn.history);
    let truth: Vec<(f64, f64)> = std::iter::once(xy(&present))
        .chain(run.steps.iter().map(|s| xy(&s.target)))
        .collect();
    let estimates: Vec<((f64, f64), f64)> = run
        .tracked
        .present()
        .into_iter()
        .chain(run.steps.iter().map(|s| &s.estimate))
        .map(|g| (xy(&g.mean), pos_sigma(g)))
        .collect();
    let paths: Vec<Vec<(f64, f64)>> = (0..scn.drones.len())
        .map(|i| {
            std::iter::once(xy(&run.drone_starts[i]))
                .chain(run.steps.iter().map(|s| xy(&s.drones[i])))
                .collect()
        })
        .collect();
    let fixes: Vec<(usize, (f64, f64))> = run
        .steps
        .iter()
        .flat_map(|s| {
            s.sensor_fixes
                .iter()
                .map(|(i, f)| (*i, (f.fix().value()[0], f.fix().value()[1])))
        })
        .collect();
    let mut points: Vec<(f64, f64)> = truth.clone();
    points.extend(paths.iter().flatten());
    points.extend(
        estimates
            .iter()
            .flat_map(|(c, r)| [(c.0 - r, c.1 - r), (c.0 + r, c.1 + r)]),
    );
    let (xr, yr) = equal_ranges(&points, 520.0, 560.0);
    let sigma: Vec<(f64, f64)> = estimates
        .iter()
        .enumerate()
        .map(|(k, (_, r))| (t(k), *r))
        .filter(|p| p.1 > 0.0)
        .collect();
    let distances: Vec<Vec<(f64, f64)>> = (0..scn.drones.len())
        .map(|i| {
            std::iter::once((0.0, position_distance(&run.drone_starts[i], &present)))
                .chain(
                    run.steps
                        .iter()
                        .map(|s| (t(s.k), position_distance(&s.drones[i], &s.target))),
                )
                .collect()
        })
        .collect();
    let t_end = t(run.steps.len().max(1));
    let all: Vec<f64> = sigma
        .iter()
        .map(|p| p.1)
        .chain(distances.iter().flatten().map(|p| p.1))
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min).max(1e-3) * 0.7;
    let hi = all.iter().copied().fold(0.0f64, f64::max).max(lo * 10.0) * 1.4;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1180, 680)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let root = root
            .titled(
                &format!(
                    "Drone sensors fused into the track ({} utility, radar {} m)",
                    scn.utility.kind.name(),
                    scn.target
                        .continuous
                        .as_ref()
                        .map_or(f64::NAN, |c| c.meas_std)
                ),
                (FONT, 20),
            )
            .map_err(&e)?;
        let (left, right) = root.split_horizontally(600);
        let mut a = chart(
            &left,
            "map: the fused track's one-sigma circles",
            16,
            (xr, yr),
            ("p1 (m)", "p2 (m)"),
            Grid::BoldOnly,
            &e,
        )?;
        a.draw_series(LineSeries::new(truth.clone(), BLACK.stroke_width(2)))
            .map_err(&e)?
            .label("true target")
            .legend(line_key(BLACK.stroke_width(2)));
        for (i, p) in paths.iter().enumerate() {
            let col = drone_colour(i);
            a.draw_series(LineSeries::new(p.clone(), col.stroke_width(2)))
                .map_err(&e)?
                .label(format!("{} (its fixes: dots)", scn.drones[i].name))
                .legend(line_key(col.stroke_width(2)));
            a.draw_series(
                fixes
                    .iter()
                    .filter(|(j, _)| *j == i)
                    .map(|(_, q)| Circle::new(*q, 2, col.filled())),
            )
            .map_err(&e)?;
        }
        a.draw_series(
            estimates
                .iter()
                .map(|(c, r)| PathElement::new(circle(*c, *r), KF.stroke_width(1))),
        )
        .map_err(&e)?
        .label("fused estimate, one sigma")
        .legend(line_key(KF.stroke_width(1)));
        a.draw_series(
            estimates
                .iter()
                .map(|(c, _)| Circle::new(*c, 2, KF.filled())),
        )
        .map_err(&e)?;
        draw_legend(&mut a, SeriesLabelPosition::UpperLeft, 12, &e)?;

        let mut b = ChartBuilder::on(&right)
            .caption("one-sigma radius and drone distances", (FONT, 16))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..t_end, (lo..hi).log_scale())
            .map_err(&e)?;
        b.configure_mesh()
            .x_desc("time after t_p (s)")
            .y_desc("metres (log scale)")
            .draw()
            .map_err(&e)?;
        b.draw_series(LineSeries::new(sigma.clone(), KF.stroke_width(3)))
            .map_err(&e)?
            .label("fused one-sigma radius")
            .legend(line_key(KF.stroke_width(3)));
        for (i, d) in distances.iter().enumerate() {
            let col = drone_colour(i);
            b.draw_series(DashedLineSeries::new(
                d.iter().copied().filter(|p| p.1 > 0.0),
                6,
                4,
                col.stroke_width(2),
            ))
            .map_err(&e)?
            .label(format!("{} distance", scn.drones[i].name))
            .legend(dashed_key(col.stroke_width(2)));
        }
        b.configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font((FONT, 12))
            .draw()
            .map_err(&e)?;
        root.present().map_err(&e)?;
    }
    Ok(svg)
}

/// A wind arrow from `from` along `v` (metres on the map), with a two-stroke head.
fn arrow(from: (f64, f64), v: (f64, f64)) -> [Vec<(f64, f64)>; 2] {
    let to = (from.0 + v.0, from.1 + v.1);
    let (a, b) = (-v.0 * 0.3, -v.1 * 0.3);
    // The head's strokes: the reversed shaft turned by +-25 degrees.
    let (c, s) = (25f64.to_radians().cos(), 25f64.to_radians().sin());
    let h1 = (to.0 + a * c - b * s, to.1 + a * s + b * c);
    let h2 = (to.0 + a * c + b * s, to.1 - a * s + b * c);
    [vec![from, to], vec![h1, to, h2]]
}

/// The wind figure of a closed-loop mission in wind (`fig_wind.svg`, written when the
/// scenario has `[wind]`): the mission's true mean wind as arrows over the area (the
/// grid's value plus the mission's forecast error where a grid is given), the true target
/// track, and for each drone the first plan's path (dashed) against the path it flew
/// (solid) over the first plan's horizon, with the drift between them (grey segments
/// joining the planned and the flown position of each step). Planned blind, the plan's
/// path is the still-air one and the segments are the wind's drift; planned wind-aware,
/// it is the expected ground path and the segments are only the gust and the noise.
///
/// `None` without `[wind]`.
///
/// # Errors
///
/// [`Error::Plot`] if the backend fails.
pub fn wind_figure(scn: &Scenario, run: &MissionRun) -> Result<Option<String>> {
    const NAME: &str = "fig_wind.svg";
    let Some(spec) = scn.wind.as_ref() else {
        return Ok(None);
    };
    let e = plot_err(NAME);
    let offset = run
        .steps
        .first()
        .and_then(|s| s.wind.as_ref())
        .map_or(spec.wind.mean, |w| w.mean)
        - spec.wind.mean;
    let nd = scn.drones.len();
    let planned: Vec<Vec<(f64, f64)>> = (0..nd)
        .map(|i| {
            let mut v = vec![xy(&run.drone_starts[i])];
            if let Some(p) = run.first_plan.as_ref() {
                v.extend(p.mean_path(i).iter().map(|q| (q[0], q[1])));
            }
            v
        })
        .collect();
    let flown: Vec<Vec<(f64, f64)>> = (0..nd)
        .map(|i| {
            let mut v = vec![xy(&run.drone_starts[i])];
            v.extend(run.steps.iter().map(|s| xy(&s.drones[i])));
            v
        })
        .collect();
    let target: Vec<(f64, f64)> = (scn.history..=scn.history + run.steps.len())
        .map(|k| xy(&run.tracked.true_state(k)))
        .collect();
    let all: Vec<(f64, f64)> = planned
        .iter()
        .chain(&flown)
        .flatten()
        .chain(&target)
        .copied()
        .collect();
    let (w, h) = (960.0, 760.0);
    let (xr, yr) = equal_ranges(&all, w - 80.0, h - 110.0);
    let wind_at = |p: (f64, f64)| -> (f64, f64) {
        let m = spec.grid.as_ref().map_or(spec.wind.mean, |g| {
            g.mean_at(&nalgebra::Vector2::new(p.0, p.1))
        }) + offset;
        (m[0], m[1])
    };
    let cells = 7;
    let nodes: Vec<(f64, f64)> = (0..cells)
        .flat_map(|a| {
            let (xr, yr) = (xr.clone(), yr.clone());
            (0..cells).map(move |b| {
                (
                    xr.start + (a as f64 + 0.5) / cells as f64 * (xr.end - xr.start),
                    yr.start + (b as f64 + 0.5) / cells as f64 * (yr.end - yr.start),
                )
            })
        })
        .collect();
    let fastest = nodes
        .iter()
        .map(|p| {
            let v = wind_at(*p);
            v.0.hypot(v.1)
        })
        .fold(0.0f64, f64::max);
    // The longest arrow is 0.8 of a cell.
    let scale = 0.8 * (xr.end - xr.start) / cells as f64 / fastest.max(1e-9);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w as u32, h as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let title = format!(
            "Wind {:.1} m/s, gust {:.1} m/s: planned (dashed) and flown (solid) paths, {}",
            (spec.wind.mean + offset).norm(),
            spec.wind.gust_std,
            if scn.wind_aware {
                "wind-aware plan"
            } else {
                "wind-blind plan"
            }
        );
        let size = fitting_size(&title, w as u32, 18);
        let root = root.titled(&title, (FONT, size)).map_err(&e)?;
        let mut c = chart(
            &root,
            "",
            1,
            (xr, yr),
            ("p1 (m)", "p2 (m)"),
            Grid::BoldOnly,
            &e,
        )?;
        let air = RGBColor(120, 160, 220);
        for (k, node) in nodes.iter().enumerate() {
            let v = wind_at(*node);
            let [shaft, head] = arrow(*node, (v.0 * scale, v.1 * scale));
            let s = c
                .draw_series(std::iter::once(PathElement::new(
                    shaft,
                    air.stroke_width(2),
                )))
                .map_err(&e)?;
            if k == 0 {
                s.label(format!("mean wind (arrow of a cell = {fastest:.1} m/s)"))
                    .legend(line_key(air.stroke_width(2)));
            }
            c.draw_series(std::iter::once(PathElement::new(head, air.stroke_width(2))))
                .map_err(&e)?;
        }
        c.draw_series(LineSeries::new(target.clone(), BLACK.stroke_width(2)))
            .map_err(&e)?
            .label("true target")
            .legend(line_key(BLACK.stroke_width(2)));
        let steps = planned.iter().map(Vec::len).max().unwrap_or(0);
        for i in 0..nd {
            let col = drone_colour(i);
            let horizon_flown: Vec<(f64, f64)> = flown[i].iter().take(steps).copied().collect();
            for (p, f) in planned[i].iter().zip(&horizon_flown).skip(1) {
                c.draw_series(std::iter::once(PathElement::new(
                    vec![*p, *f],
                    FIX.stroke_width(1),
                )))
                .map_err(&e)?;
            }
            c.draw_series(DashedLineSeries::new(
                planned[i].clone(),
                6,
                4,
                col.stroke_width(2),
            ))
            .map_err(&e)?
            .label(format!("{}: first plan", scn.drones[i].name))
            .legend(dashed_key(col.stroke_width(2)));
            c.draw_series(LineSeries::new(flown[i].clone(), col.stroke_width(2)))
                .map_err(&e)?
                .label(format!("{}: flown", scn.drones[i].name))
                .legend(line_key(col.stroke_width(2)));
        }
        draw_legend(&mut c, SeriesLabelPosition::UpperRight, 12, &e)?;
        root.present().map_err(&e)?;
    }
    Ok(Some(svg))
}
