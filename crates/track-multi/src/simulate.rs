//! Simulation of several targets and of the unlabelled detections of them, with missed
//! detections and clutter.

use nalgebra::SVector;
use rand::seq::SliceRandom;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, Poisson};
use track_core::{Gaussian, LinearGaussian, psd_sqrt, standard_normal};

use crate::{Area, DetectionSettings, Error, Result, Scan, Scans};

/// One simulated target: its prior and the scans during which it is present.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetSpec<const S: usize> {
    /// The belief over the state one step before it appears (`x_{first-1}`).
    pub prior: Gaussian<f64, S>,
    /// The first scan at which it is present (`>= 1`).
    pub first: usize,
    /// The last scan at which it is present (`None`: to the end).
    pub last: Option<usize>,
}

impl<const S: usize> TargetSpec<S> {
    /// A target present at every scan, `x_0 ~ prior`.
    pub fn always(prior: Gaussian<f64, S>) -> Self {
        Self {
            prior,
            first: 1,
            last: None,
        }
    }

    /// Whether it is present at scan `k`.
    pub fn present_at(&self, k: usize) -> bool {
        k >= self.first && self.last.is_none_or(|l| k <= l)
    }
}

/// Where a simulated detection came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// The target of that index (in the order of the [`TargetSpec`]s).
    Target(usize),
    /// A false alarm.
    Clutter,
}

/// A simulated scene: the truth, the scans and the origin of every detection.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene<const S: usize, const M: usize> {
    /// `truth[k - 1][i]`: target `i`'s state at scan `k`, `None` when it is absent.
    pub truth: Vec<Vec<Option<SVector<f64, S>>>>,
    /// The scans `k = 1..n` (detections shuffled: no labels).
    pub scans: Scans<M>,
    /// `origins[k - 1][j]`: where detection `j` of scan `k` came from (kept for tests and
    /// metrics; a tracker never sees it).
    pub origins: Vec<Vec<Origin>>,
}

/// Simulates `n` scans of several targets moving by the model, each detected with
/// probability `p_detect` through the model's radar (`y = C x + M_k`), plus a
/// `Poisson(clutter_density · V)` number of false alarms uniform over the area, the
/// detections of a scan then shuffled.
///
/// # Math
///
/// ```text
/// x^i_{first_i - 1} ~ prior_i,  x^i_k = T x^i_{k-1} + φ^i_k            (paper eq. 3)
/// target i present at k is detected w.p. p_detect: z = C x^i_k + M_k    (paper eq. 6)
/// N_k ~ Poisson(λ V),  clutter z ~ Uniform(area)
/// ```
///
/// Reproducible: for each scan in order, for each target present in order, its process
/// noise (and its initial draw at its first scan), a uniform for the detection and, if
/// detected, its measurement noise; then the clutter count and positions; then the
/// shuffle.
///
/// # Errors
///
/// [`Error::InvalidParameter`] for bad settings, `n = 0` or a target with `first = 0` or
/// `last < first`; the errors of [`Gaussian::validate`] for a bad prior.
pub fn simulate_scene<const S: usize, const M: usize, R: Rng + ?Sized>(
    model: &LinearGaussian<f64, S, M>,
    targets: &[TargetSpec<S>],
    n: usize,
    settings: &DetectionSettings,
    area: &Area<M>,
    rng: &mut R,
) -> Result<Scene<S, M>> {
    settings.validate()?;
    if n == 0 {
        return Err(Error::InvalidParameter {
            name: "scans",
            value: 0.0,
            reason: "at least one scan must be simulated",
        });
    }
    for t in targets {
        t.prior.validate()?;
        if t.first == 0 || t.last.is_some_and(|l| l < t.first) {
            return Err(Error::InvalidParameter {
                name: "target first/last scan",
                value: t.first as f64,
                reason: "first must be >= 1 and last >= first",
            });
        }
    }
    let mean_clutter = settings.clutter_density * area.volume();
    let poisson = if mean_clutter > 0.0 {
        Some(
            Poisson::new(mean_clutter).map_err(|_| Error::InvalidParameter {
                name: "clutter_density",
                value: settings.clutter_density,
                reason: "clutter_density times the area is too large for a Poisson draw",
            })?,
        )
    } else {
        None
    };
    let q_sqrt = psd_sqrt(model.process_cov());
    let r_sqrt = psd_sqrt(model.obs_cov());
    let prior_sqrt: Vec<_> = targets.iter().map(|t| psd_sqrt(&t.prior.cov)).collect();
    let mut state: Vec<Option<SVector<f64, S>>> = vec![None; targets.len()];
    let mut truth = Vec::with_capacity(n);
    let mut scans = Vec::with_capacity(n);
    let mut origins = Vec::with_capacity(n);
    for k in 1..=n {
        let mut dets: Vec<(SVector<f64, M>, Origin)> = Vec::new();
        for (i, t) in targets.iter().enumerate() {
            if !t.present_at(k) {
                state[i] = None;
                continue;
            }
            let previous = match state[i] {
                Some(x) => x,
                None => t.prior.mean + prior_sqrt[i] * standard_normal::<f64, S, R>(rng),
            };
            let x = model.transition() * previous + q_sqrt * standard_normal::<f64, S, R>(rng);
            state[i] = Some(x);
            let u: f64 = rng.random();
            if u < settings.p_detect {
                let z = model.observation() * x + r_sqrt * standard_normal::<f64, M, R>(rng);
                dets.push((z, Origin::Target(i)));
            }
        }
        if let Some(p) = &poisson {
            let count: f64 = p.sample(rng);
            // A Poisson draw is a non-negative integer in f64; its mean is bounded above.
            let count = count as usize;
            for _ in 0..count {
                dets.push((area.sample(rng), Origin::Clutter));
            }
        }
        dets.shuffle(rng);
        truth.push(state.clone());
        origins.push(dets.iter().map(|d| d.1).collect());
        scans.push(Scan {
            k,
            detections: dets.into_iter().map(|d| d.0).collect(),
        });
    }
    Ok(Scene {
        truth,
        scans: Scans::new(scans)?,
        origins,
    })
}
