//! Shared test support: tolerances, random small scans and the brute-force oracles.
#![allow(dead_code)]

use nalgebra::{Matrix2, Matrix4, SVector, Vector2, Vector4};
use rand::{Rng, RngExt};
use track_core::{ContinuousModel, Gaussian, LinearGaussian};

pub mod tolerance {
    //! Every tolerance the tests use, with when it applies.

    /// A log weight or a probability computed by the library (Cholesky, log-space,
    /// scaled accumulation) against the dense brute-force oracle (explicit inverse and
    /// determinant of 2 x 2 matrices, linear space): both are a few dozen roundings of
    /// quantities of order one, far below 1e-9.
    pub const ORACLE_ABS: f64 = 1e-9;
    /// The PDA update against the moment-matched mixture of Kalman posteriors: the same
    /// algebra in another order (Joseph form in the filter), on entries of order 1..1e3,
    /// rounding only, 1e-9 relative to the largest entry.
    pub const UPDATE_REL: f64 = 1e-9;
    /// The chi-square quantile of statrs against the closed form `-2 ln(1 - P)` of two
    /// degrees of freedom: statrs inverts the CDF numerically to about 1e-12 relative.
    pub const QUANTILE_REL: f64 = 1e-9;
}

/// The 2-D viscous model the tests use: g = 0.1 1/s, q = 0.5 m²/s³, dt = 1 s, 5 m noise.
pub fn model() -> LinearGaussian<f64, 4, 2> {
    let motion = ContinuousModel::<f64, 4>::viscous(0.1, 0.5).unwrap();
    LinearGaussian::position_radar(&motion, 1.0, 5.0).unwrap()
}

/// A small random scan: `n` predicted track states near each other (so that gates
/// overlap) and `m` detections, some near the tracks, some anywhere in the box.
pub struct SmallScan {
    pub predicted: Vec<Gaussian<f64, 4>>,
    pub detections: Vec<SVector<f64, 2>>,
}

pub fn small_scan<R: Rng>(rng: &mut R, n: usize, m: usize) -> SmallScan {
    let predicted: Vec<_> = (0..n)
        .map(|_| {
            let mean = Vector4::new(
                rng.random_range(0.0..40.0),
                rng.random_range(0.0..40.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            );
            let a = Matrix4::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let scale = rng.random_range(5.0..60.0);
            let cov = a * a.transpose() * scale + Matrix4::identity() * 2.0;
            Gaussian::new(mean, cov).unwrap()
        })
        .collect();
    let detections = (0..m)
        .map(|_| {
            if rng.random::<f64>() < 0.6 && n > 0 {
                let t = rng.random_range(0..n);
                let p = &predicted[t].mean;
                Vector2::new(
                    p[0] + rng.random_range(-10.0..10.0),
                    p[1] + rng.random_range(-10.0..10.0),
                )
            } else {
                Vector2::new(rng.random_range(-10.0..50.0), rng.random_range(-10.0..50.0))
            }
        })
        .collect();
    SmallScan {
        predicted,
        detections,
    }
}

/// The dense single-pair quantities, computed independently of the library: explicit
/// inverse and determinant of the 2 x 2 innovation covariance.
pub struct DensePair {
    pub d2: f64,
    pub density: f64,
}

pub fn dense_pair(
    model: &LinearGaussian<f64, 4, 2>,
    predicted: &Gaussian<f64, 4>,
    z: &SVector<f64, 2>,
) -> DensePair {
    let c = model.observation();
    let s: Matrix2<f64> = c * predicted.cov * c.transpose() + model.obs_cov();
    let v = z - c * predicted.mean;
    let d2 = (v.transpose() * s.try_inverse().unwrap() * v)[(0, 0)];
    let density = (-0.5 * d2).exp() / (2.0 * std::f64::consts::PI * s.determinant().sqrt());
    DensePair { d2, density }
}

/// The chi-square(2) quantile in closed form: `F(x) = 1 - exp(-x/2)`.
pub fn chi2_2_quantile(p: f64) -> f64 {
    -2.0 * (1.0 - p).ln()
}

/// Every feasible joint event of a scan (each track: a gated detection or none, no
/// detection used twice) with its posterior probability, by brute force over all
/// `(m + 1)^n` maps from tracks to detections, in linear space, without clusters:
///
/// `P(θ) ∝ Π_{(i,j)} P_D N_ij · Π_{missed} (1 - P_D P_G) · λ^{m - d(θ)}`.
pub fn brute_force_events(
    model: &LinearGaussian<f64, 4, 2>,
    scan: &SmallScan,
    p_detect: f64,
    clutter_density: f64,
    gate_probability: f64,
) -> Vec<(Vec<Option<usize>>, f64)> {
    let n = scan.predicted.len();
    let m = scan.detections.len();
    let gamma = chi2_2_quantile(gate_probability);
    let pair: Vec<Vec<DensePair>> = scan
        .predicted
        .iter()
        .map(|p| {
            scan.detections
                .iter()
                .map(|z| dense_pair(model, p, z))
                .collect()
        })
        .collect();
    let mut out = Vec::new();
    let total_maps = (m + 1).pow(n as u32);
    for code in 0..total_maps {
        let mut c = code;
        let mut event = Vec::with_capacity(n);
        for _ in 0..n {
            let d = c % (m + 1);
            c /= m + 1;
            event.push(if d == m { None } else { Some(d) });
        }
        let mut used = vec![false; m];
        let mut w = 1.0;
        let mut feasible = true;
        let mut assigned = 0;
        for (i, e) in event.iter().enumerate() {
            match e {
                None => w *= 1.0 - p_detect * gate_probability,
                Some(j) => {
                    if used[*j] || pair[i][*j].d2 > gamma {
                        feasible = false;
                        break;
                    }
                    used[*j] = true;
                    assigned += 1;
                    w *= p_detect * pair[i][*j].density;
                }
            }
        }
        if feasible {
            w *= clutter_density.powi((m - assigned) as i32);
            out.push((event, w));
        }
    }
    let total: f64 = out.iter().map(|e| e.1).sum();
    for e in &mut out {
        e.1 /= total;
    }
    out
}

/// Brute-force marginals `(β_ij as a dense n x m table, β_i0)` from the events.
pub fn brute_force_marginals(
    events: &[(Vec<Option<usize>>, f64)],
    n: usize,
    m: usize,
) -> (Vec<Vec<f64>>, Vec<f64>) {
    let mut beta = vec![vec![0.0; m]; n];
    let mut miss = vec![0.0; n];
    for (event, p) in events {
        for (i, e) in event.iter().enumerate() {
            match e {
                None => miss[i] += p,
                Some(j) => beta[i][*j] += p,
            }
        }
    }
    (beta, miss)
}
