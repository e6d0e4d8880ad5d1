//! Multi-target metrics against a known truth: GOSPA with its parts, OSPA, id switches.

use nalgebra::SVector;

use crate::{Error, Result};

/// The cut-off `c` (metres) and order `p` of GOSPA and OSPA.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricSettings {
    /// The cut-off distance `c > 0`: a pair farther apart counts as a miss and a false
    /// track (GOSPA) or as `c` (OSPA).
    pub cutoff: f64,
    /// The order `p >= 1`.
    pub order: f64,
}

impl Default for MetricSettings {
    /// `c = 50` metres, `p = 2`.
    fn default() -> Self {
        Self {
            cutoff: 50.0,
            order: 2.0,
        }
    }
}

impl MetricSettings {
    /// Checks `c > 0` and `p >= 1`, both finite.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] naming `cutoff` or `order`.
    pub fn validate(&self) -> Result<()> {
        if !(self.cutoff.is_finite() && self.cutoff > 0.0) {
            return Err(Error::InvalidParameter {
                name: "cutoff",
                value: self.cutoff,
                reason: "must be finite and > 0",
            });
        }
        if !(self.order.is_finite() && self.order >= 1.0) {
            return Err(Error::InvalidParameter {
                name: "order",
                value: self.order,
                reason: "must be finite and >= 1",
            });
        }
        Ok(())
    }
}

/// GOSPA (alpha = 2) between a truth set and an estimate set, with its parts.
#[derive(Debug, Clone, PartialEq)]
pub struct Gospa {
    /// The metric `d = (localisation + missed + false_tracks)^(1/p)` (metres).
    pub distance: f64,
    /// `Σ d(x_i, y_j)^p` over the assigned pairs (those closer than `c`).
    pub localisation: f64,
    /// `c^p / 2` times the number of missed truths.
    pub missed: f64,
    /// `c^p / 2` times the number of false estimates.
    pub false_tracks: f64,
    /// `assigned[i]`: the estimate assigned to truth `i` (closer than `c`), if any.
    pub assigned: Vec<Option<usize>>,
}

impl Gospa {
    /// The number of missed truths.
    pub fn n_missed(&self) -> usize {
        self.assigned.iter().filter(|a| a.is_none()).count()
    }
}

fn check_points<const M: usize>(points: &[SVector<f64, M>]) -> Result<()> {
    for (row, p) in points.iter().enumerate() {
        if let Some(component) = p.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                row,
                k: 0,
                component,
            });
        }
    }
    Ok(())
}

/// The assignment of the smaller set into the larger minimising `Σ min(d, c)^p`: for each
/// `x_i`, its `y_j` (every element of the smaller set is assigned).
fn cut_assignment<const M: usize>(
    x: &[SVector<f64, M>],
    y: &[SVector<f64, M>],
    s: &MetricSettings,
) -> Result<Vec<Option<usize>>> {
    if x.is_empty() || y.is_empty() {
        return Ok(vec![None; x.len()]);
    }
    let cp = s.cutoff.powf(s.order);
    let cost: Vec<f64> = x
        .iter()
        .flat_map(|a| y.iter().map(move |b| (a - b).norm().powf(s.order).min(cp)))
        .collect();
    let (rows, cols) =
        lsap::solve(x.len(), y.len(), &cost, false).map_err(|_| Error::Assignment {
            reason: "the assignment solver rejected the metric's costs",
        })?;
    let mut out = vec![None; x.len()];
    for (&i, &j) in rows.iter().zip(&cols) {
        out[i] = Some(j);
    }
    Ok(out)
}

/// GOSPA with `alpha = 2` between the truth `x` and the estimates `y` (positions, metres).
///
/// # Math
///
/// ```text
/// d_p^(c,2)(X, Y) = ( min_γ Σ_{(i,j) ∈ γ} d(x_i, y_j)^p + c^p/2 (|X| + |Y| - 2|γ|) )^(1/p)
/// ```
///
/// over partial assignments γ; an optimal γ only pairs points closer than `c`, so it is
/// found from the assignment minimising `Σ min(d, c)^p` (pairs at `d >= c` then count as a
/// miss and a false estimate, `c^p = c^p/2 + c^p/2`).
///
/// # Errors
///
/// [`Error::InvalidParameter`] for bad settings; [`Error::NonFinite`] for a non-finite
/// point (`row` its index in its set, `k` = 0).
///
/// # References
///
/// Rahmathullah, García-Fernández and Svensson (2017), "Generalized optimal sub-pattern
/// assignment metric", FUSION 2017 (Proposition 1, alpha = 2).
pub fn gospa<const M: usize>(
    x: &[SVector<f64, M>],
    y: &[SVector<f64, M>],
    settings: &MetricSettings,
) -> Result<Gospa> {
    settings.validate()?;
    check_points(x)?;
    check_points(y)?;
    let p = settings.order;
    let half = settings.cutoff.powf(p) / 2.0;
    let pairs = cut_assignment(x, y, settings)?;
    let mut localisation = 0.0;
    let mut assigned = vec![None; x.len()];
    let mut n_pairs = 0usize;
    for (i, j) in pairs.iter().enumerate() {
        if let Some(j) = j {
            let d = (x[i] - y[*j]).norm();
            if d < settings.cutoff {
                localisation += d.powf(p);
                assigned[i] = Some(*j);
                n_pairs += 1;
            }
        }
    }
    let missed = half * (x.len() - n_pairs) as f64;
    let false_tracks = half * (y.len() - n_pairs) as f64;
    Ok(Gospa {
        distance: (localisation + missed + false_tracks).powf(1.0 / p),
        localisation,
        missed,
        false_tracks,
        assigned,
    })
}

/// OSPA between `x` and `y` (metres); 0 when both are empty.
///
/// # Math
///
/// For `|X| = m <= |Y| = n` (else swap), `n > 0`:
///
/// ```text
/// d_p^(c)(X, Y) = ( (1/n) ( min_π Σ_{i=1..m} min(d(x_i, y_π(i)), c)^p + c^p (n - m) ) )^(1/p)
/// ```
///
/// # Errors
///
/// As [`gospa`].
///
/// # References
///
/// Schuhmacher, Vo and Vo (2008), "A consistent metric for performance evaluation of
/// multi-object filters", IEEE TSP 56(8), eq. 3.
pub fn ospa<const M: usize>(
    x: &[SVector<f64, M>],
    y: &[SVector<f64, M>],
    settings: &MetricSettings,
) -> Result<f64> {
    settings.validate()?;
    check_points(x)?;
    check_points(y)?;
    let (small, large) = if x.len() <= y.len() { (x, y) } else { (y, x) };
    if large.is_empty() {
        return Ok(0.0);
    }
    let p = settings.order;
    let cp = settings.cutoff.powf(p);
    let pairs = cut_assignment(small, large, settings)?;
    let mut sum = cp * (large.len() - small.len()) as f64;
    for (i, j) in pairs.iter().enumerate() {
        if let Some(j) = j {
            sum += (small[i] - large[*j]).norm().powf(p).min(cp);
        }
    }
    Ok((sum / large.len() as f64).powf(1.0 / p))
}

/// The number of identity switches of a run: at each scan the truths present are matched
/// to the estimates by GOSPA's optimal assignment (pairs closer than `c`); a switch is
/// counted when a truth is matched to an estimate id other than the one it was last
/// matched to (scans where it is unmatched do not reset its last id).
///
/// `truth[k][i]`: target `i`'s position at scan `k` (`None` if absent);
/// `estimates[k]`: the `(id, position)` of every reported track at scan `k`.
///
/// # Errors
///
/// [`Error::DimensionMismatch`] when `truth` and `estimates` cover different numbers of
/// scans; as [`gospa`] otherwise.
///
/// # References
///
/// Bernardin and Stiefelhagen (2008), "Evaluating multiple object tracking performance:
/// the CLEAR MOT metrics", EURASIP JIVP (mismatches).
pub fn id_switches<const M: usize>(
    truth: &[Vec<Option<SVector<f64, M>>>],
    estimates: &[Vec<(u64, SVector<f64, M>)>],
    settings: &MetricSettings,
) -> Result<usize> {
    if truth.len() != estimates.len() {
        return Err(Error::DimensionMismatch {
            what: "scans of estimates against scans of truth",
            expected: truth.len(),
            found: estimates.len(),
        });
    }
    let n_targets = truth.iter().map(Vec::len).max().unwrap_or(0);
    let mut last: Vec<Option<u64>> = vec![None; n_targets];
    let mut switches = 0;
    for (t, e) in truth.iter().zip(estimates) {
        let present: Vec<usize> = (0..t.len()).filter(|&i| t[i].is_some()).collect();
        let xs: Vec<SVector<f64, M>> = present.iter().filter_map(|&i| t[i]).collect();
        let ys: Vec<SVector<f64, M>> = e.iter().map(|(_, p)| *p).collect();
        let g = gospa(&xs, &ys, settings)?;
        for (r, a) in g.assigned.iter().enumerate() {
            if let Some(j) = a {
                let i = present[r];
                let id = e[*j].0;
                if last[i].is_some_and(|l| l != id) {
                    switches += 1;
                }
                last[i] = Some(id);
            }
        }
    }
    Ok(switches)
}
