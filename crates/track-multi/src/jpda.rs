//! Joint probabilistic data association: exact marginal association probabilities by
//! enumerating the joint events inside each cluster, and the PDA state update.

use nalgebra::SVector;
use track_core::{Gaussian, LinearGaussian};

use crate::{Error, Hypotheses, PredictedMeasurement, Result};

/// A cluster: tracks connected through shared gated detections, and those detections.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cluster {
    /// Its tracks, increasing.
    pub tracks: Vec<usize>,
    /// Its detections, increasing (empty for a track with nothing in its gate).
    pub detections: Vec<usize>,
}

/// The clusters of a scan: the connected components of the bipartite graph with an edge
/// from track `i` to detection `j` when `j` is in `i`'s gate. Every track is in exactly
/// one cluster; detections in no gate are in none. Ordered by their smallest track.
pub fn clusters(hyp: &Hypotheses) -> Vec<Cluster> {
    let n = hyp.n_tracks();
    // Union-find over tracks: two tracks sharing a detection are joined.
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut owner: Vec<Option<usize>> = vec![None; hyp.n_detections];
    for (i, row) in hyp.gated.iter().enumerate() {
        for &(j, _) in row {
            match owner[j] {
                None => owner[j] = Some(i),
                Some(o) => {
                    let (a, b) = (root(&mut parent, o), root(&mut parent, i));
                    if a != b {
                        parent[a.max(b)] = a.min(b);
                    }
                }
            }
        }
    }
    let mut index_of_root: Vec<Option<usize>> = vec![None; n];
    let mut out: Vec<Cluster> = Vec::new();
    for i in 0..n {
        let r = root(&mut parent, i);
        let c = match index_of_root[r] {
            Some(c) => c,
            None => {
                index_of_root[r] = Some(out.len());
                out.push(Cluster {
                    tracks: Vec::new(),
                    detections: Vec::new(),
                });
                out.len() - 1
            }
        };
        out[c].tracks.push(i);
    }
    for (j, o) in owner.iter().enumerate() {
        if let Some(o) = o {
            let r = root(&mut parent, *o);
            if let Some(c) = index_of_root[r] {
                out[c].detections.push(j);
            }
        }
    }
    out
}

/// Settings of the exact JPDA enumeration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JpdaSettings {
    /// The most joint events enumerated in one cluster before giving up with
    /// [`Error::ClusterTooLarge`].
    pub max_events: u64,
}

impl Default for JpdaSettings {
    /// `max_events = 1_000_000`.
    fn default() -> Self {
        Self {
            max_events: 1_000_000,
        }
    }
}

/// The marginal association probabilities of one scan.
#[derive(Debug, Clone, PartialEq)]
pub struct Marginals {
    /// `beta[i]`: `(j, β_ij)` for every detection `j` in track `i`'s gate (the order of
    /// [`Hypotheses::gated`]).
    pub beta: Vec<Vec<(usize, f64)>>,
    /// `miss[i]`: `β_i0`, the probability that track `i` was not detected.
    pub miss: Vec<f64>,
    /// The clusters the enumeration split the scan into.
    pub clusters: Vec<Cluster>,
    /// The joint events enumerated, summed over clusters.
    pub events: u64,
}

impl Marginals {
    /// `Σ_i β_ij`: the probability that detection `j` came from some track.
    pub fn detection_explained(&self, n_detections: usize) -> Vec<f64> {
        let mut out = vec![0.0; n_detections];
        for row in &self.beta {
            for &(j, b) in row {
                if let Some(o) = out.get_mut(j) {
                    *o += b;
                }
            }
        }
        out
    }
}

/// Exact JPDA marginals: every joint event of every cluster is enumerated.
///
/// # Math
///
/// With the event weights of [`Hypotheses`], inside each cluster `c` (events of different
/// clusters are independent, so the joint posterior factorises over clusters):
///
/// ```text
/// β_ij = Σ_{θ ∋ (i,j)} w(θ) / Σ_θ w(θ),   β_i0 = Σ_{θ: i missed} w(θ) / Σ_θ w(θ)
/// w(θ) = Π_{(i,j) ∈ θ} ℓ_ij · Π_{i missed} μ
/// ```
///
/// The weights are accumulated in scaled form (a running maximum of `ln w`), so that
/// neither tiny likelihoods nor large clusters underflow.
///
/// # Errors
///
/// [`Error::ClusterTooLarge`] when a cluster has more than `settings.max_events` events.
///
/// # References
///
/// Fortmann, Bar-Shalom and Scheffe (1983), "Sonar tracking of multiple targets using
/// joint probabilistic data association", IEEE JOE 8(3); Bar-Shalom, Daum and Huang (2009).
pub fn jpda(hyp: &Hypotheses, settings: &JpdaSettings) -> Result<Marginals> {
    let n = hyp.n_tracks();
    let clusters = clusters(hyp);
    let mut beta: Vec<Vec<(usize, f64)>> = hyp
        .gated
        .iter()
        .map(|row| row.iter().map(|&(j, _)| (j, 0.0)).collect())
        .collect();
    let mut miss = vec![0.0; n];
    let mut events = 0u64;
    let mut used = vec![false; hyp.n_detections];
    for cluster in &clusters {
        let mut acc = Accumulator {
            hyp,
            tracks: &cluster.tracks,
            used: &mut used,
            choice: vec![0; cluster.tracks.len()],
            // acc[t][0] is the miss, acc[t][1 + r] the r-th gated detection of track t.
            sums: cluster
                .tracks
                .iter()
                .map(|&i| vec![0.0; hyp.gated[i].len() + 1])
                .collect(),
            total: 0.0,
            max_ln: f64::NEG_INFINITY,
            events: 0,
            limit: settings.max_events,
        };
        acc.enumerate(0, 0.0)?;
        events += acc.events;
        let (sums, total) = (acc.sums, acc.total);
        // The all-missed event has weight μ^n > 0 (μ = 1 - P_D P_G with P_G < 1), so the
        // total is positive unless it underflowed, which the scaling prevents.
        if total.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Err(Error::Assignment {
                reason: "every joint event of a cluster has weight zero",
            });
        }
        for (t, &i) in cluster.tracks.iter().enumerate() {
            miss[i] = sums[t][0] / total;
            for (r, b) in beta[i].iter_mut().enumerate() {
                b.1 = sums[t][r + 1] / total;
            }
        }
    }
    Ok(Marginals {
        beta,
        miss,
        clusters,
        events,
    })
}

struct Accumulator<'a> {
    hyp: &'a Hypotheses,
    tracks: &'a [usize],
    used: &'a mut [bool],
    choice: Vec<usize>,
    sums: Vec<Vec<f64>>,
    total: f64,
    max_ln: f64,
    events: u64,
    limit: u64,
}

impl Accumulator<'_> {
    fn enumerate(&mut self, t: usize, ln_w: f64) -> Result<()> {
        if t == self.tracks.len() {
            self.events += 1;
            if self.events > self.limit {
                let mut dets: Vec<usize> = self
                    .tracks
                    .iter()
                    .flat_map(|&i| self.hyp.gated[i].iter().map(|g| g.0))
                    .collect();
                dets.sort_unstable();
                dets.dedup();
                return Err(Error::ClusterTooLarge {
                    tracks: self.tracks.len(),
                    detections: dets.len(),
                    limit: self.limit,
                });
            }
            if ln_w > self.max_ln {
                // Rescale what is accumulated to the new maximum (exp(-inf) = 0 at first).
                let scale = (self.max_ln - ln_w).exp();
                self.total *= scale;
                for row in &mut self.sums {
                    for s in row {
                        *s *= scale;
                    }
                }
                self.max_ln = ln_w;
            }
            let w = (ln_w - self.max_ln).exp();
            self.total += w;
            for (row, &c) in self.sums.iter_mut().zip(&self.choice) {
                row[c] += w;
            }
            return Ok(());
        }
        let i = self.tracks[t];
        self.choice[t] = 0;
        self.enumerate(t + 1, ln_w + self.hyp.ln_miss)?;
        for r in 0..self.hyp.gated[i].len() {
            let (j, l) = self.hyp.gated[i][r];
            if !self.used[j] {
                self.used[j] = true;
                self.choice[t] = r + 1;
                let out = self.enumerate(t + 1, ln_w + l);
                self.used[j] = false;
                out?;
            }
        }
        Ok(())
    }
}

/// The PDA update of one track from its marginal association probabilities: the
/// moment-matched mixture of "missed" and "detection j" posteriors.
///
/// # Math
///
/// ```text
/// ν_j = z_j - ẑ,  ν = Σ_j β_j ν_j,  K = P⁻ Cᵀ S⁻¹
/// m⁺ = m⁻ + K ν
/// P⁺ = β_0 P⁻ + (1 - β_0) (P⁻ - K S Kᵀ) + K (Σ_j β_j ν_j ν_jᵀ - ν νᵀ) Kᵀ
/// ```
///
/// # Errors
///
/// [`Error::DimensionMismatch`] when `beta` names a detection beyond `detections`.
///
/// # References
///
/// Bar-Shalom, Daum and Huang (2009), eq. 22-27.
pub fn pda_update<const S: usize, const M: usize>(
    model: &LinearGaussian<f64, S, M>,
    predicted: &Gaussian<f64, S>,
    measurement: &PredictedMeasurement<M>,
    detections: &[SVector<f64, M>],
    beta: &[(usize, f64)],
    miss: f64,
) -> Result<Gaussian<f64, S>> {
    let pct = predicted.cov * model.observation().transpose();
    // Kᵀ = S⁻¹ C P⁻ (S and P⁻ symmetric).
    let kt = measurement.chol.solve(&pct.transpose());
    let k = kt.transpose();
    let mut nu = SVector::<f64, M>::zeros();
    let mut spread = nalgebra::SMatrix::<f64, M, M>::zeros();
    for &(j, b) in beta {
        let z = detections.get(j).ok_or(Error::DimensionMismatch {
            what: "detections named by the association probabilities",
            expected: j + 1,
            found: detections.len(),
        })?;
        let v = z - measurement.mean;
        nu += v * b;
        spread += v * v.transpose() * b;
    }
    spread -= nu * nu.transpose();
    let mean = predicted.mean + k * nu;
    // P⁻ - K S Kᵀ = P⁻ - K C P⁻.
    let p_correct = predicted.cov - k * pct.transpose();
    let cov = predicted.cov * miss + p_correct * (1.0 - miss) + k * spread * kt;
    // A mixture's covariance: symmetric in exact arithmetic; symmetrise the rounding.
    let cov = (cov + cov.transpose()) * 0.5;
    Ok(Gaussian { mean, cov })
}
