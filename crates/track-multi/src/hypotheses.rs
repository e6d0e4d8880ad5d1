//! Gating and the single-pair likelihoods every association method starts from.

use nalgebra::SVector;
use statrs::distribution::{ChiSquared, ContinuousCDF};
use track_core::{Gaussian, LinearGaussian, SmallCholesky};

use crate::{DetectionSettings, Error, Result};

/// A track's predicted measurement `ẑ = C m⁻`, its innovation covariance
/// `S = C P⁻ Cᵀ + R` (factorised) and the normalising constant of `N(·; ẑ, S)`.
#[derive(Debug, Clone, Copy)]
pub struct PredictedMeasurement<const M: usize> {
    /// `ẑ = C m⁻`.
    pub mean: SVector<f64, M>,
    /// The Cholesky factor of `S`.
    pub chol: SmallCholesky<f64, M>,
    /// `-(M ln 2π + ln det S) / 2`.
    pub ln_norm: f64,
}

impl<const M: usize> PredictedMeasurement<M> {
    /// The predicted measurement of a predicted state.
    ///
    /// # Errors
    ///
    /// [`track_core::Error::NotPositiveDefinite`] (wrapped) when `S` is not numerically
    /// positive definite.
    pub fn new<const S: usize>(
        model: &LinearGaussian<f64, S, M>,
        predicted: &Gaussian<f64, S>,
    ) -> Result<Self> {
        let c = model.observation();
        let s = c * predicted.cov * c.transpose() + model.obs_cov();
        // S = C P Cᵀ + R is symmetric; symmetrise against rounding before factorising.
        let s = (s + s.transpose()) * 0.5;
        let chol = SmallCholesky::new(&s).ok_or(track_core::Error::NotPositiveDefinite {
            matrix: "innovation covariance",
            step: None,
        })?;
        let ln_norm = -0.5 * (M as f64 * (2.0 * std::f64::consts::PI).ln() + chol.ln_determinant());
        Ok(Self {
            mean: c * predicted.mean,
            chol,
            ln_norm,
        })
    }

    /// The squared Mahalanobis distance `(z - ẑ)ᵀ S⁻¹ (z - ẑ)`.
    pub fn distance2(&self, z: &SVector<f64, M>) -> f64 {
        self.chol.mahalanobis(&(z - self.mean))
    }
}

/// The chi-square gate of probability `P_G`: threshold `γ = F⁻¹_{χ²(M)}(P_G)`.
///
/// ```
/// use track_multi::Gate;
/// let gate = Gate::new::<2>(0.99)?;
/// // The chi-square(2) quantile has the closed form -2 ln(1 - P).
/// assert!((gate.threshold() + 2.0 * (0.01f64).ln()).abs() < 1e-9);
/// # Ok::<(), track_multi::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gate {
    probability: f64,
    threshold: f64,
}

impl Gate {
    /// The gate of probability `probability` for `M`-dimensional measurements.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] unless `0 < probability < 1` and `M >= 1`.
    pub fn new<const M: usize>(probability: f64) -> Result<Self> {
        if !(probability > 0.0 && probability < 1.0) {
            return Err(Error::InvalidParameter {
                name: "gate_probability",
                value: probability,
                reason: "must be in (0, 1)",
            });
        }
        let chi2 = ChiSquared::new(M as f64).map_err(|_| Error::InvalidParameter {
            name: "measurement dimension",
            value: M as f64,
            reason: "must be at least 1",
        })?;
        Ok(Self {
            probability,
            threshold: chi2.inverse_cdf(probability),
        })
    }

    /// `P_G`.
    pub fn probability(&self) -> f64 {
        self.probability
    }

    /// `γ`: a detection is in the gate when its squared Mahalanobis distance is `<= γ`.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }
}

/// The gated single-pair hypotheses of one scan: for each track, the detections in its
/// gate with their log likelihood ratios against clutter, and the log weight of a miss.
///
/// # Math
///
/// Bar-Shalom's parametric model: a joint event θ assigns each track at most one detection
/// and each detection at most one track; with `d(θ)` pairs among `m` detections,
///
/// ```text
/// P(θ | Z) ∝ Π_{(i,j) ∈ θ} P_D N(z_j; ẑ_i, S_i) · Π_{i missed} (1 - P_D P_G) · λ^{m - d(θ)}
///          ∝ Π_{(i,j) ∈ θ} ℓ_ij · Π_{i missed} μ
/// ℓ_ij = P_D N(z_j; ẑ_i, S_i) / λ,   μ = 1 - P_D P_G
/// ```
///
/// (dividing by the constant `λ^m`); pairs outside the gate are excluded. `ln ℓ_ij` and
/// `ln μ` are stored.
///
/// # References
///
/// Bar-Shalom, Daum and Huang (2009), "The probabilistic data association filter", IEEE
/// Control Systems Magazine 29(6), 82-100 (eq. 37-39 of the JPDA events).
#[derive(Debug, Clone, PartialEq)]
pub struct Hypotheses {
    /// The number of detections `m` of the scan.
    pub n_detections: usize,
    /// `gated[i]`: `(j, ln ℓ_ij)` for every detection `j` in track `i`'s gate, by `j`.
    pub gated: Vec<Vec<(usize, f64)>>,
    /// `ln μ = ln(1 - P_D P_G)`.
    pub ln_miss: f64,
}

impl Hypotheses {
    /// The hypotheses of a scan for tracks whose predicted measurements are given.
    ///
    /// # Errors
    ///
    /// [`Error::InvalidParameter`] for bad settings or a zero clutter density (then a
    /// detection no track explains has probability 0 and `ℓ_ij` is infinite: association
    /// needs `λ > 0`).
    pub fn new<const M: usize>(
        predicted: &[PredictedMeasurement<M>],
        detections: &[SVector<f64, M>],
        settings: &DetectionSettings,
    ) -> Result<Self> {
        settings.validate()?;
        if settings.clutter_density <= 0.0 {
            return Err(Error::InvalidParameter {
                name: "clutter_density",
                value: settings.clutter_density,
                reason: "association needs a positive clutter density",
            });
        }
        let gate = Gate::new::<M>(settings.gate_probability)?;
        let ln_pd_over_lambda = settings.p_detect.ln() - settings.clutter_density.ln();
        let gated = predicted
            .iter()
            .map(|p| {
                detections
                    .iter()
                    .enumerate()
                    .filter_map(|(j, z)| {
                        let d2 = p.distance2(z);
                        (d2 <= gate.threshold())
                            .then_some((j, ln_pd_over_lambda + p.ln_norm - 0.5 * d2))
                    })
                    .collect()
            })
            .collect();
        Ok(Self {
            n_detections: detections.len(),
            gated,
            ln_miss: (1.0 - settings.p_detect * settings.gate_probability).ln(),
        })
    }

    /// The number of tracks.
    pub fn n_tracks(&self) -> usize {
        self.gated.len()
    }

    /// `ln ℓ_ij` if detection `j` is in track `i`'s gate.
    pub fn ln_ratio(&self, track: usize, detection: usize) -> Option<f64> {
        self.gated
            .get(track)?
            .iter()
            .find(|(j, _)| *j == detection)
            .map(|(_, l)| *l)
    }

    /// The log weight `Σ ln ℓ_ij + (missed) ln μ` of a joint event given as each track's
    /// detection (`None`: missed), or `None` when the event is infeasible (a pair outside
    /// the gate, or a detection used twice).
    pub fn ln_event_weight(&self, event: &[Option<usize>]) -> Option<f64> {
        if event.len() != self.n_tracks() {
            return None;
        }
        let mut used = vec![false; self.n_detections];
        let mut w = 0.0;
        for (i, e) in event.iter().enumerate() {
            match e {
                None => w += self.ln_miss,
                Some(j) => {
                    if *j >= self.n_detections || used[*j] {
                        return None;
                    }
                    used[*j] = true;
                    w += self.ln_ratio(i, *j)?;
                }
            }
        }
        Some(w)
    }
}
