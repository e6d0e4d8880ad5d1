//! Global nearest neighbour: the most probable joint event, by an optimal assignment.

use crate::{Error, Hypotheses, Result};

/// A joint event: each track's detection, or `None` for a miss.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// `detection[i]`: the detection given to track `i` (`None`: missed).
    pub detection: Vec<Option<usize>>,
    /// `-ln` of the event's weight, `-(Σ ln ℓ_ij + n_missed ln μ)` (see [`Hypotheses`]).
    pub cost: f64,
}

impl Assignment {
    /// The detections no track took (clutter or new targets), in increasing order.
    pub fn unassigned(&self, n_detections: usize) -> Vec<usize> {
        let mut used = vec![false; n_detections];
        for j in self.detection.iter().flatten() {
            if let Some(u) = used.get_mut(*j) {
                *u = true;
            }
        }
        (0..n_detections).filter(|j| !used[*j]).collect()
    }
}

/// The global-nearest-neighbour association: the joint event of greatest weight, found as
/// an optimal assignment.
///
/// # Math
///
/// Minimise over joint events θ (see [`Hypotheses`])
///
/// ```text
/// cost(θ) = Σ_{(i,j) ∈ θ} -ln ℓ_ij + Σ_{i missed} -ln μ
/// ```
///
/// per cluster of gated tracks and detections ([`crate::clusters`]: the cost separates over
/// them, so the union of the clusters' optima is optimal), each as a rectangular
/// assignment of `n` rows (tracks) to `m + n` columns: column `j < m` is
/// detection `j` (cost `-ln ℓ_ij` inside the gate), column `m + i` is track `i`'s own miss
/// (cost `-ln μ`), every other entry forbidden. Forbidden entries get a finite cost `B`
/// larger than the spread `Σ_i (max_i - min_i)` of the allowed costs, so that any
/// assignment using one costs more than the all-missed one: the optimum never does.
///
/// # Errors
///
/// [`Error::Assignment`] if the solver rejects the costs (non-finite) or returns a
/// forbidden pair (it cannot, by the bound above).
///
/// # References
///
/// Blackman and Popoli (1999), *Design and Analysis of Modern Tracking Systems*, 6.4;
/// Crouse (2016), "On implementing 2D rectangular assignment algorithms", IEEE TAES 52(4)
/// (the solver, via the `lsap` crate).
pub fn gnn(hyp: &Hypotheses) -> Result<Assignment> {
    let n = hyp.n_tracks();
    let miss = -hyp.ln_miss;
    let mut detection = vec![None; n];
    let mut total = 0.0;
    // The cost is a sum over clusters of terms that involve only that cluster's tracks and
    // detections: the optimum is the union of the clusters' optima.
    for cluster in crate::clusters(hyp) {
        if cluster.detections.is_empty() {
            total += miss * cluster.tracks.len() as f64;
            continue;
        }
        let (chosen, cost) = assign_cluster(hyp, &cluster.tracks, &cluster.detections)?;
        for (&i, c) in cluster.tracks.iter().zip(chosen) {
            detection[i] = c;
        }
        total += cost;
    }
    Ok(Assignment {
        detection,
        cost: total,
    })
}

/// The optimal assignment of one cluster's `tracks` to its `dets` (global indices).
fn assign_cluster(
    hyp: &Hypotheses,
    tracks: &[usize],
    dets: &[usize],
) -> Result<(Vec<Option<usize>>, f64)> {
    let n = tracks.len();
    let m = dets.len();
    let miss = -hyp.ln_miss;
    let mut spread = 0.0;
    for &i in tracks {
        let (mut lo, mut hi) = (miss, miss);
        for (_, l) in &hyp.gated[i] {
            lo = f64::min(lo, -l);
            hi = f64::max(hi, -l);
        }
        spread += hi - lo;
    }
    if !spread.is_finite() {
        return Err(Error::Assignment {
            reason: "non-finite association cost",
        });
    }
    // Any assignment with a forbidden entry costs at least B + Σ_{other rows} min, more
    // than the all-missed Σ miss <= Σ max as soon as B > Σ (max - min).
    let big = 2.0 * spread + miss.abs() + 1.0;
    let cols = m + n;
    let mut cost = vec![big; n * cols];
    for (r, &i) in tracks.iter().enumerate() {
        for &(j, l) in &hyp.gated[i] {
            if let Ok(c) = dets.binary_search(&j) {
                cost[r * cols + c] = -l;
            }
        }
        cost[r * cols + m + r] = miss;
    }
    let (rows, col_of_row) = lsap::solve(n, cols, &cost, false).map_err(|_| Error::Assignment {
        reason: "the assignment solver rejected the costs",
    })?;
    let mut chosen = vec![None; n];
    let mut total = 0.0;
    for (&r, &c) in rows.iter().zip(&col_of_row) {
        if c < m {
            if hyp.ln_ratio(tracks[r], dets[c]).is_none() {
                return Err(Error::Assignment {
                    reason: "the solver returned a pair outside the gate",
                });
            }
            chosen[r] = Some(dets[c]);
            total += cost[r * cols + c];
        } else if c == m + r {
            total += miss;
        } else {
            return Err(Error::Assignment {
                reason: "the solver returned another track's miss column",
            });
        }
    }
    Ok((chosen, total))
}
