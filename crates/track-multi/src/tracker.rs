//! Track management: M-of-N initiation from unexplained detections, confirmation,
//! deletion after misses, stable integer ids; association by GNN or JPDA.

use nalgebra::{SMatrix, SVector};
use track_core::{Fix, Gaussian, KalmanFilter, LinearGaussian, position_observation};

use crate::{
    DetectionSettings, Error, Hypotheses, JpdaSettings, PredictedMeasurement, Result, gnn, jpda,
    pda_update,
};

/// The association method of a [`Tracker`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Global nearest neighbour ([`crate::gnn`]): each track updated with its assigned
    /// detection, or predicted only.
    #[default]
    Gnn,
    /// Joint probabilistic data association ([`crate::jpda`] and [`crate::pda_update`]).
    Jpda(JpdaSettings),
}

/// The track-management rules (`[tracks]` in `M.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrackRules {
    /// `confirm = [M, N]`: a tentative track is confirmed once it has `M` hits among its
    /// first `N` scans (its birth counts as a hit); one that has not by its `N`-th scan is
    /// deleted.
    pub confirm: [usize; 2],
    /// A confirmed track is deleted after this many consecutive missed scans.
    pub delete_after: usize,
    /// A tentative track is also deleted after this many consecutive missed scans
    /// (`[tracks] tentative_delete_after`; `None`, the default: only the `N`-scan window
    /// of [`TrackRules::confirm`] ends it). With `confirm = [M, N]` for a large `N` this is
    /// the rule of Stone Soup's `MultiMeasurementInitiator` (`min_points = M`) behind an
    /// `UpdateTimeStepsDeleter(time_steps_since_update = k)`: `M` hits, never `k` misses
    /// in a row.
    pub tentative_delete_after: Option<usize>,
}

impl Default for TrackRules {
    /// `confirm = [2, 3]`, `delete_after = 3`, no tentative deletion before the window ends.
    fn default() -> Self {
        Self {
            confirm: [2, 3],
            delete_after: 3,
            tentative_delete_after: None,
        }
    }
}

impl TrackRules {
    /// Checks `1 <= M <= N`, `delete_after >= 1` and `tentative_delete_after >= 1`.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidTrackRule`] naming the rule.
    pub fn validate(&self) -> Result<()> {
        let [m, n] = self.confirm;
        if m == 0 || m > n {
            return Err(Error::InvalidTrackRule {
                name: "confirm",
                reason: format!("[M, N] = [{m}, {n}] needs 1 <= M <= N"),
            });
        }
        if self.delete_after == 0 {
            return Err(Error::InvalidTrackRule {
                name: "delete_after",
                reason: "must be at least 1 missed scan".to_string(),
            });
        }
        if self.tentative_delete_after == Some(0) {
            return Err(Error::InvalidTrackRule {
                name: "tentative_delete_after",
                reason: "must be at least 1 missed scan".to_string(),
            });
        }
        Ok(())
    }
}

/// Whether a track is still being initiated or confirmed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackStatus {
    /// Born from an unexplained detection, not yet confirmed.
    Tentative,
    /// Confirmed: reported, and kept until `delete_after` consecutive misses.
    Confirmed,
}

/// One track.
#[derive(Debug, Clone, PartialEq)]
pub struct Track<const S: usize> {
    /// Its id: stable for its life, never reused (1, 2, 3, ... in order of birth).
    pub id: u64,
    /// The filtered state after the last scan.
    pub state: Gaussian<f64, S>,
    /// Tentative or confirmed.
    pub status: TrackStatus,
    /// Scans lived, the birth scan included.
    pub age: usize,
    /// Hits among the scans lived (the birth counts as one).
    pub hits: usize,
    /// Consecutive missed scans up to the last one.
    pub misses: usize,
}

/// What one scan did.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ScanReport {
    /// Ids of the tracks born (tentative).
    pub born: Vec<u64>,
    /// Ids of the tracks confirmed.
    pub confirmed: Vec<u64>,
    /// Ids of the tracks deleted (tentative ones that failed, confirmed ones lost).
    pub deleted: Vec<u64>,
    /// `explained[j]`: whether detection `j` was explained by an existing track (else it
    /// started a new tentative track).
    pub explained: Vec<bool>,
}

/// A confirmed track's estimate at one scan (a row of `tracks.csv`).
#[derive(Debug, Clone, PartialEq)]
pub struct TrackEstimate<const S: usize> {
    /// The scan.
    pub k: usize,
    /// The track id.
    pub id: u64,
    /// The filtered state.
    pub state: Gaussian<f64, S>,
}

/// A multi-target tracker over a borrowed model: each scan predicts every track, associates
/// the detections (GNN or JPDA), updates, applies the M-of-N and deletion rules, and starts
/// a tentative track from every detection no track explains.
///
/// # Math
///
/// A new track from detection `z` (the model's radar must be `C = [I 0]`, `S = 2 M`):
///
/// ```text
/// m = (z, v̄),  P = blockdiag(R, P_vv)
/// ```
///
/// with `v̄`, `P_vv` the velocity block of the `[target]` prior. A track has a hit at a
/// scan when GNN gives it a detection, or, under JPDA, when `1 - β_0 > 1/2`; a detection is
/// unexplained when GNN leaves it unassigned, or, under JPDA, when `Σ_i β_ij < 1/2`. The
/// confirmed tracks are associated first, with all the detections; the tentative ones
/// then with the detections the confirmed ones left unexplained (so a track born from a
/// false alarm near a target cannot take the target's detections from its track); the
/// detections still unexplained start new tracks.
///
/// # References
///
/// Blackman and Popoli (1999), *Design and Analysis of Modern Tracking Systems*, 3.2
/// (M-of-N initiation and deletion).
#[derive(Debug, Clone)]
pub struct Tracker<'a, const S: usize, const M: usize> {
    model: &'a LinearGaussian<f64, S, M>,
    settings: DetectionSettings,
    rules: TrackRules,
    method: Method,
    velocity_mean: SVector<f64, M>,
    velocity_cov: SMatrix<f64, M, M>,
    tracks: Vec<Track<S>>,
    next_id: u64,
}

impl<'a, const S: usize, const M: usize> Tracker<'a, S, M> {
    /// A tracker with no track yet.
    ///
    /// # Errors
    ///
    /// The errors of [`DetectionSettings::validate`], [`TrackRules::validate`] and
    /// [`Gaussian::validate`] (the prior); [`Error::InvalidParameter`] for a zero clutter
    /// density; [`Error::UnsupportedModel`] unless `S = 2 M` and the radar is `C = [I 0]`.
    pub fn new(
        model: &'a LinearGaussian<f64, S, M>,
        prior: &Gaussian<f64, S>,
        settings: DetectionSettings,
        rules: TrackRules,
        method: Method,
    ) -> Result<Self> {
        settings.validate()?;
        if settings.clutter_density <= 0.0 {
            return Err(Error::InvalidParameter {
                name: "clutter_density",
                value: settings.clutter_density,
                reason: "association needs a positive clutter density",
            });
        }
        rules.validate()?;
        prior.validate()?;
        let selection =
            position_observation::<f64, S, M>().map_err(|_| Error::UnsupportedModel {
                reason: "track initiation needs a position-velocity state (S = 2 M)",
            })?;
        if *model.observation() != selection {
            return Err(Error::UnsupportedModel {
                reason: "track initiation needs the position radar C = [I 0]",
            });
        }
        let velocity_mean = SVector::<f64, M>::from_fn(|i, _| prior.mean[M + i]);
        let velocity_cov = SMatrix::<f64, M, M>::from_fn(|i, j| prior.cov[(M + i, M + j)]);
        Ok(Self {
            model,
            settings,
            rules,
            method,
            velocity_mean,
            velocity_cov,
            tracks: Vec::new(),
            next_id: 1,
        })
    }

    /// Every live track, tentative and confirmed, in order of birth.
    pub fn tracks(&self) -> &[Track<S>] {
        &self.tracks
    }

    /// The confirmed tracks, in order of birth.
    pub fn confirmed(&self) -> impl Iterator<Item = &Track<S>> {
        self.tracks
            .iter()
            .filter(|t| t.status == TrackStatus::Confirmed)
    }

    /// The state a track born from detection `z` starts with.
    pub fn birth_state(&self, z: &SVector<f64, M>) -> Gaussian<f64, S> {
        let mut mean = SVector::<f64, S>::zeros();
        let mut cov = SMatrix::<f64, S, S>::zeros();
        let r = self.model.obs_cov();
        for i in 0..M {
            mean[i] = z[i];
            mean[M + i] = self.velocity_mean[i];
            for j in 0..M {
                cov[(i, j)] = r[(i, j)];
                cov[(M + i, M + j)] = self.velocity_cov[(i, j)];
            }
        }
        Gaussian { mean, cov }
    }

    /// Processes one scan's detections.
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite detection (row = its index in `detections`,
    /// `k` = 0); the numerical errors of the filter; [`Error::ClusterTooLarge`] under JPDA.
    pub fn step(&mut self, detections: &[SVector<f64, M>]) -> Result<ScanReport> {
        for (row, z) in detections.iter().enumerate() {
            if let Some(component) = z.iter().position(|v| !v.is_finite()) {
                return Err(Error::NonFinite {
                    row,
                    k: 0,
                    component,
                });
            }
        }
        let kf = KalmanFilter::new(self.model);
        let predicted: Vec<Gaussian<f64, S>> =
            self.tracks.iter().map(|t| kf.predict(&t.state)).collect();
        let measurements = predicted
            .iter()
            .map(|p| PredictedMeasurement::new(self.model, p))
            .collect::<Result<Vec<_>>>()?;
        let mut hit = vec![false; self.tracks.len()];
        let mut explained = vec![false; detections.len()];
        // Confirmed tracks first, then tentative ones on the detections left: a new
        // track cannot take a detection from an established one.
        for status in [TrackStatus::Confirmed, TrackStatus::Tentative] {
            let rows: Vec<usize> = (0..self.tracks.len())
                .filter(|&i| self.tracks[i].status == status)
                .collect();
            let cols: Vec<usize> = (0..detections.len()).filter(|&j| !explained[j]).collect();
            let sub_meas: Vec<_> = rows.iter().map(|&i| measurements[i]).collect();
            let sub_dets: Vec<_> = cols.iter().map(|&j| detections[j]).collect();
            let hyp = Hypotheses::new(&sub_meas, &sub_dets, &self.settings)?;
            match self.method {
                Method::Gnn => {
                    let a = gnn(&hyp)?;
                    for (r, d) in a.detection.iter().enumerate() {
                        let i = rows[r];
                        match d {
                            Some(c) => {
                                self.tracks[i].state = kf
                                    .update(&predicted[i], &Fix::full(sub_dets[*c]))?
                                    .posterior;
                                hit[i] = true;
                                explained[cols[*c]] = true;
                            }
                            None => self.tracks[i].state = predicted[i],
                        }
                    }
                }
                Method::Jpda(js) => {
                    let marg = jpda(&hyp, &js)?;
                    for (r, &i) in rows.iter().enumerate() {
                        self.tracks[i].state = pda_update(
                            self.model,
                            &predicted[i],
                            &measurements[i],
                            &sub_dets,
                            &marg.beta[r],
                            marg.miss[r],
                        )?;
                        hit[i] = 1.0 - marg.miss[r] > 0.5;
                    }
                    for (c, p) in marg.detection_explained(sub_dets.len()).iter().enumerate() {
                        explained[cols[c]] = *p >= 0.5;
                    }
                }
            }
        }
        let mut report = ScanReport {
            explained: explained.clone(),
            ..ScanReport::default()
        };
        let [m_of, n_of] = self.rules.confirm;
        let delete_after = self.rules.delete_after;
        for (t, h) in self.tracks.iter_mut().zip(&hit) {
            t.age += 1;
            if *h {
                t.hits += 1;
                t.misses = 0;
            } else {
                t.misses += 1;
            }
            if t.status == TrackStatus::Tentative && t.hits >= m_of {
                t.status = TrackStatus::Confirmed;
                report.confirmed.push(t.id);
            }
        }
        self.tracks.retain(|t| {
            let dead = match t.status {
                TrackStatus::Tentative => {
                    t.age >= n_of
                        || self
                            .rules
                            .tentative_delete_after
                            .is_some_and(|k| t.misses >= k)
                }
                TrackStatus::Confirmed => t.misses >= delete_after,
            };
            if dead {
                report.deleted.push(t.id);
            }
            !dead
        });
        for (j, z) in detections.iter().enumerate() {
            if explained[j] {
                continue;
            }
            let id = self.next_id;
            self.next_id += 1;
            let mut track = Track {
                id,
                state: self.birth_state(z),
                status: TrackStatus::Tentative,
                age: 1,
                hits: 1,
                misses: 0,
            };
            report.born.push(id);
            if m_of <= 1 {
                track.status = TrackStatus::Confirmed;
                report.confirmed.push(id);
            }
            self.tracks.push(track);
        }
        Ok(report)
    }

    /// Runs every scan in order and returns the confirmed tracks' estimates after each
    /// (the rows of `tracks.csv`, by scan then id).
    ///
    /// # Errors
    ///
    /// As [`Tracker::step`], with the scan's `k` in [`Error::NonFinite`].
    pub fn run(&mut self, scans: &crate::Scans<M>) -> Result<Vec<TrackEstimate<S>>> {
        let mut out = Vec::new();
        for scan in scans.as_slice() {
            self.step(&scan.detections).map_err(|e| match e {
                Error::NonFinite { row, component, .. } => Error::NonFinite {
                    row,
                    k: scan.k,
                    component,
                },
                other => other,
            })?;
            out.extend(self.confirmed().map(|t| TrackEstimate {
                k: scan.k,
                id: t.id,
                state: t.state,
            }));
        }
        Ok(out)
    }
}
