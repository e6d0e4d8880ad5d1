//! Shared test support: tolerances and the dense joint-Gaussian oracle.
#![allow(dead_code)]

pub mod range_bearing;

pub mod tolerance {
    //! Every tolerance the tests use, with when it applies.

    /// Two float64 computations of the same filter quantity by different but stable
    /// algorithms on well-conditioned data (reference filters, the dense oracle): they
    /// differ by rounding amplified by the condition number, far below 1e-9 relative.
    pub const REFERENCE_REL: f64 = 1e-9;
    /// Closed form against Van Loan's exponential (Padé, scaling and squaring): both near
    /// machine precision on entries of order one.
    pub const DISCRETISATION_REL: f64 = 1e-12;
    /// The published 8-digit textbook values.
    pub const PUBLISHED_8_DIGITS: f64 = 5e-9;
    /// A fast path against the general path of the same algorithm: same operations in
    /// another order, rounding only.
    pub const FAST_PATH_REL: f64 = 1e-12;
    /// The dense oracle conditions an (S(n+1) + Mn)-dimensional Gaussian: its rounding,
    /// relative to the largest entry, stays below 1e-8 for the small random models used.
    pub const ORACLE_REL: f64 = 1e-8;
    /// The Joseph update's smallest eigenvalue against the exact posterior's, in units of
    /// `u ‖P⁻‖_max (1 + ‖K‖_max)²` (`u` the unit roundoff): the rounding of its products
    /// `K (C P)` scales so. Measured at most 1.11 over 2.4e5 random f32 updates (prior
    /// condition numbers up to 1e8, R down to 1e-9 ‖P⁻‖), so 2 has a margin; the short
    /// form with a gain 1e-3 off breaks it by orders of magnitude.
    pub const JOSEPH_EIGEN_ROUNDING: f64 = 2.0;
    /// A converged fit's log-likelihood against the best point of a brute-force grid:
    /// at a gradient norm `g` of `-ln L / m` the fit is below the maximum by about
    /// `m² g² / (2 λ_min)`, under 1e-9 for the tolerances used; the remaining slack is
    /// the filter's rounding of `ln L` (1e-13 relative of a few thousand).
    pub const FIT_LOGLIK_ABS: f64 = 1e-6;
    /// Standard errors from the fit's Hessian step (1e-2) against the curvature of a grid
    /// of step 0.25 standard errors: two second differences of a near-quadratic surface,
    /// whose truncation errors (fourth derivative times h²/12) stay below 1%.
    pub const SE_CURVATURE_REL: f64 = 0.02;
    /// The f32 square-root update's posterior `L⁺ L⁺ᵀ` against the exact one (f64), in
    /// units of `u ‖P⁻‖_max`, on tests/joseph.rs's cases where the f32 Joseph result is
    /// indefinite (priors with condition numbers up to 1e8, R down to 1e-9 ‖P⁻‖): the
    /// inputs' conditioning dominates (the posterior's sensitivity to an `O(u)` change of
    /// `P⁻` grows with the gain), so every form is off by hundreds of `u ‖P⁻‖` there.
    /// Measured: square root 1170, Joseph 705, short form 686 (76 cases); 2500 leaves a
    /// margin. The factored form's gain on these cases is definiteness, not accuracy.
    pub const SQRT_VS_EXACT_F32: f64 = 2500.0;
    /// An f32 filter's total log-likelihood over the 400-step long run of
    /// tests/square_root.rs against the f64 reference: the f32 rounding of 400 terms of
    /// a few units each, up to about `n u Σ|terms|` = 400 x 6e-8 x 2000 = 0.05 in the
    /// worst case (the square-root filter: 0.008 measured); 0.1.
    pub const LONG_RUN_F32_LOGLIK_ABS: f64 = 0.1;
    /// The nonlinear filters and smoothers on a range-bearing radar against filterpy and
    /// the numpy IEKF (`tests/data/make_radar_cases.py`): the same equations in another
    /// order of operations (numpy's `inv`/`solve` against a Cholesky solve), float64
    /// rounding amplified by the conditioning of 40 updates. Measured worst 1.1e-13 (the
    /// close pass, UKF with α = 0.3); 1e-9 (as `REFERENCE_REL`) leaves a wide margin, and
    /// the negative controls (unwrapped innovation, arithmetic bearing mean) miss by 4.6
    /// or more, 1e9 times it.
    pub const NONLINEAR_REFERENCE_REL: f64 = 1e-9;
    /// A nonlinear filter on a linear observation against the Kalman filter (and the
    /// smoothers against RTS): the same algebra in another order (a general Joseph
    /// product against the position fast path, sigma-point sums against `C P Cᵀ`), so
    /// rounding of entries of order `max|P|` over 60 steps of a well-conditioned model.
    pub const LINEAR_REDUCTION_REL: f64 = 1e-10;
    /// The fused update with a step's full sensor fixes merged into one
    /// information-weighted fix against the sequential updates, one per fix: the same
    /// quantities through 2 x 2 inverses and a within-sensor quadratic form instead of
    /// `J` Kalman updates, on covariances of condition number up to ~1e3 (random
    /// sensor covariances 0.05 to 225 m², priors of 20): rounding amplified by the
    /// conditioning, ~1e-12 measured; 1e-9 relative leaves a margin.
    pub const MERGED_FIXES_REL: f64 = 1e-9;
    /// `CovarianceUpdate::JosephUpper` against `Joseph`, relative to the belief's largest
    /// entry (or 1), one step from the same state, in f64: the same algebra with the
    /// products grouped otherwise, so rounding of the unit roundoff `u` amplified by the
    /// gain and the conditioning of `tests/joseph_upper.rs`'s random dense models.
    /// Measured worst over its 400 tracks of 20 steps: 3.5e-13 (about 3200 `u`, f64) and
    /// 1.16e-4 (about 1900 `u`, f32); the tolerance is 1e4 `u` in each precision. The
    /// negative control's 1e-6 error in `R` is five orders of magnitude above it.
    pub const UPPER_VS_JOSEPH_F64: f64 = 1e4 * f64::EPSILON / 2.0;
    /// The same in f32: 1e4 `u` with `u = 6e-8`.
    pub const UPPER_VS_JOSEPH_F32: f64 = 1e4 * f32::EPSILON as f64 / 2.0;
    /// The structured EKF/UKF updates (`src/hot/nonlinear.rs`) against the general ones
    /// on the same radar, one step, each quantity relative to the scale of its rounding
    /// (`tests/nonlinear_structured.rs`, `update_diff`): the same sums with the equal
    /// terms of the velocity columns grouped, so rounding only. The EKF is bit for bit;
    /// the UKF's measured worst over 2000 random cases is 1.8e-13 (about 1640 `u`, in the
    /// NIS; its circular mean from the rotations against the polynomial one included); 1e4 `u` as `UPPER_VS_JOSEPH_F64`. The negative controls (velocity columns
    /// dropped) miss by 7e-5 or more.
    pub const STRUCTURED_NONLINEAR_REL: f64 = 1e4 * f64::EPSILON / 2.0;
}

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use track_core::{Fix, Gaussian, LinearGaussian};

/// `|a - b| <= tol * max(1, |a|, |b|)` entrywise, with a message naming the quantity.
pub fn assert_close_slice(a: &[f64], b: &[f64], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths differ");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        let scale = 1f64.max(x.abs()).max(y.abs());
        assert!(
            (x - y).abs() <= tol * scale,
            "{what}[{i}]: {x} vs {y} (diff {:e}, tol {:e})",
            (x - y).abs(),
            tol * scale
        );
    }
}

pub fn assert_close_mat<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    tol: f64,
    what: &str,
) {
    assert_close_slice(a.as_slice(), b.as_slice(), tol, what);
}

/// Relative closeness with the scale of the whole matrix (for covariances whose entries
/// span orders of magnitude).
pub fn assert_close_scaled(a: &[f64], b: &[f64], tol: f64, what: &str) {
    let scale = a.iter().chain(b).fold(1f64, |m, x| m.max(x.abs()));
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= tol * scale,
            "{what}[{i}]: {x} vs {y} (diff {:e}, tol {:e})",
            (x - y).abs(),
            tol * scale
        );
    }
}

/// The exact posterior of the stacked Gaussian `(x_0..x_n, y_1..y_n)` by dense linear
/// algebra, independent of any recursion.
pub struct DenseOracle<const S: usize> {
    /// Mean and covariance of each `x_k | y_{1:k}` (`k = 1..n`).
    pub filtered: Vec<Gaussian<f64, S>>,
    /// Mean and covariance of each `x_k | y_{1:n}` (`k = 0..n`).
    pub smoothed: Vec<Gaussian<f64, S>>,
    /// `ln p(y_{1:n})` over the observed components.
    pub log_likelihood: f64,
    /// The mean of the whole path `(x_0, .., x_n) | y_{1:n}`, stacked.
    pub joint_mean: DVector<f64>,
    /// Its covariance.
    pub joint_cov: DMatrix<f64>,
}

impl<const S: usize> DenseOracle<S> {
    pub fn new<const M: usize>(
        model: &LinearGaussian<f64, S, M>,
        prior: &Gaussian<f64, S>,
        fixes: &[Fix<f64, M>],
    ) -> Self {
        Self::with_inputs(model, prior, fixes, &[])
    }

    /// The oracle of `x_k = T x_{k-1} + b_k + w_k` with known inputs `effects[k-1] = b_k`
    /// (none when empty): a known shift of the stacked mean,
    /// `E x_k = T^k m0 + Σ_{j=1..k} T^{k-j} b_j`, the covariance unchanged.
    pub fn with_inputs<const M: usize>(
        model: &LinearGaussian<f64, S, M>,
        prior: &Gaussian<f64, S>,
        fixes: &[Fix<f64, M>],
        effects: &[SVector<f64, S>],
    ) -> Self {
        let n = fixes.len();
        assert!(
            effects.is_empty() || effects.len() >= n,
            "oracle: too few inputs"
        );
        let nx = S * (n + 1);
        let ny = M * n;
        let nxi = S * (n + 1) + M * n; // (x0 - m0, w_1..w_n, v_1..v_n)
        let t = model.transition();
        // z = L ξ + μ.
        let mut l = DMatrix::<f64>::zeros(nx + ny, nxi);
        let mut mu = DVector::<f64>::zeros(nx + ny);
        // x_k = T^k m0 + T^k e0 + Σ_{j=1..k} T^{k-j} w_j.
        let mut powers = vec![SMatrix::<f64, S, S>::identity()];
        for k in 1..=n {
            powers.push(t * powers[k - 1]);
        }
        let mut shift = SVector::<f64, S>::zeros();
        for k in 0..=n {
            if k > 0 && !effects.is_empty() {
                shift = t * shift + effects[k - 1];
            }
            let mk = powers[k] * prior.mean + shift;
            for i in 0..S {
                mu[S * k + i] = mk[i];
            }
            for j in 0..=k {
                let block = powers[k - j];
                for a in 0..S {
                    for b in 0..S {
                        l[(S * k + a, S * j + b)] = block[(a, b)];
                    }
                }
            }
        }
        // y_k = C x_k + v_k.
        let c = model.observation();
        for k in 1..=n {
            let row0 = nx + M * (k - 1);
            let ym = c * SVector::<f64, S>::from_fn(|i, _| mu[S * k + i]);
            for a in 0..M {
                mu[row0 + a] = ym[a];
                for col in 0..nxi {
                    let mut s = 0.0;
                    for b in 0..S {
                        s += c[(a, b)] * l[(S * k + b, col)];
                    }
                    l[(row0 + a, col)] = s;
                }
                l[(row0 + a, S * (n + 1) + M * (k - 1) + a)] = 1.0;
            }
        }
        let mut d = DMatrix::<f64>::zeros(nxi, nxi);
        for a in 0..S {
            for b in 0..S {
                d[(a, b)] = prior.cov[(a, b)];
                for j in 1..=n {
                    d[(S * j + a, S * j + b)] = model.process_cov()[(a, b)];
                }
            }
        }
        for j in 1..=n {
            let o = S * (n + 1) + M * (j - 1);
            for a in 0..M {
                for b in 0..M {
                    d[(o + a, o + b)] = model.obs_cov()[(a, b)];
                }
            }
        }
        let sigma = &l * d * l.transpose();
        let y_full: Vec<f64> = fixes
            .iter()
            .flat_map(|f| f.value().iter().copied())
            .collect();
        let observed_rows = |upto: usize| -> Vec<usize> {
            let mut rows = vec![];
            for (k, f) in fixes.iter().enumerate().take(upto) {
                for a in 0..M {
                    if f.observed()[a] {
                        rows.push(M * k + a);
                    }
                }
            }
            rows
        };
        let condition = |rows: &[usize], k: usize| -> Gaussian<f64, S> {
            let xr: Vec<usize> = (0..S).map(|i| S * k + i).collect();
            let mut mean = SVector::<f64, S>::from_fn(|i, _| mu[xr[i]]);
            let mut cov = SMatrix::<f64, S, S>::from_fn(|i, j| sigma[(xr[i], xr[j])]);
            if !rows.is_empty() {
                let m = rows.len();
                let syy = DMatrix::from_fn(m, m, |i, j| sigma[(nx + rows[i], nx + rows[j])]);
                let sxy = DMatrix::from_fn(S, m, |i, j| sigma[(xr[i], nx + rows[j])]);
                let resid = DVector::from_fn(m, |i, _| y_full[rows[i]] - mu[nx + rows[i]]);
                let ch = syy.cholesky().expect("oracle S_yy positive definite");
                let w = ch.solve(&resid);
                let g = ch.solve(&sxy.transpose());
                let dm = &sxy * w;
                let dc = &sxy * g;
                for i in 0..S {
                    mean[i] += dm[i];
                    for j in 0..S {
                        cov[(i, j)] -= dc[(i, j)];
                    }
                }
            }
            Gaussian { mean, cov }
        };
        let filtered = (1..=n).map(|k| condition(&observed_rows(k), k)).collect();
        let all = observed_rows(n);
        let smoothed = (0..=n).map(|k| condition(&all, k)).collect();
        let mut joint_mean = DVector::from_fn(nx, |i, _| mu[i]);
        let mut joint_cov = DMatrix::from_fn(nx, nx, |i, j| sigma[(i, j)]);
        if !all.is_empty() {
            let m = all.len();
            let syy = DMatrix::from_fn(m, m, |i, j| sigma[(nx + all[i], nx + all[j])]);
            let sxy = DMatrix::from_fn(nx, m, |i, j| sigma[(i, nx + all[j])]);
            let resid = DVector::from_fn(m, |i, _| y_full[all[i]] - mu[nx + all[i]]);
            let ch = syy.cholesky().expect("oracle S_yy positive definite");
            joint_mean += &sxy * ch.solve(&resid);
            joint_cov -= &sxy * ch.solve(&sxy.transpose());
        }
        let log_likelihood = if all.is_empty() {
            0.0
        } else {
            let m = all.len();
            let syy = DMatrix::from_fn(m, m, |i, j| sigma[(nx + all[i], nx + all[j])]);
            let resid = DVector::from_fn(m, |i, _| y_full[all[i]] - mu[nx + all[i]]);
            let ch = syy.cholesky().expect("oracle S_yy positive definite");
            let q = resid.dot(&ch.solve(&resid));
            -0.5 * (m as f64 * (2.0 * std::f64::consts::PI).ln() + ch.ln_determinant() + q)
        };
        Self {
            filtered,
            smoothed,
            log_likelihood,
            joint_mean,
            joint_cov,
        }
    }
}

/// One observed block of the stacked Gaussian of [`FusedDenseOracle`]: at step `k`
/// (1-based), `C x_k + e` with `e ~ N(0, cov)`, independent of every other block, with
/// lost components marked in `fix`.
pub struct OracleBlock<const M: usize> {
    pub step: usize,
    pub fix: Fix<f64, M>,
    pub cov: SMatrix<f64, M, M>,
}

/// The exact posterior of `(x_0..x_N, every block)` by dense linear algebra, for any
/// number of independent fixes per step with their own covariances (the multi-sensor
/// oracle). `N` may exceed the last observed step: the states beyond it are the
/// forecast.
pub struct FusedDenseOracle<const S: usize> {
    /// `x_k | every block at steps <= k` (`k = 1..N`).
    pub filtered: Vec<Gaussian<f64, S>>,
    /// `x_k | every block` (`k = 0..N`).
    pub smoothed: Vec<Gaussian<f64, S>>,
    /// `ln p(every block)` over the observed components.
    pub log_likelihood: f64,
}

impl<const S: usize> FusedDenseOracle<S> {
    pub fn new<const M: usize>(
        model: &LinearGaussian<f64, S, M>,
        prior: &Gaussian<f64, S>,
        steps: usize,
        blocks: &[OracleBlock<M>],
    ) -> Self {
        let n = steps;
        let nx = S * (n + 1);
        // Latent noises: x0 - m0, w_1..w_n; each block's noise.
        let nb = blocks.len();
        let nxi = nx + M * nb;
        let t = model.transition();
        let c = model.observation();
        let mut powers = vec![SMatrix::<f64, S, S>::identity()];
        for k in 1..=n {
            powers.push(t * powers[k - 1]);
        }
        // State rows: x_k = T^k m0 + Σ_{j<=k} T^{k-j} ξ_j.
        let mut lx = DMatrix::<f64>::zeros(nx, nxi);
        let mut mux = DVector::<f64>::zeros(nx);
        for k in 0..=n {
            let mk = powers[k] * prior.mean;
            for i in 0..S {
                mux[S * k + i] = mk[i];
            }
            for j in 0..=k {
                let block = powers[k - j];
                for a in 0..S {
                    for b in 0..S {
                        lx[(S * k + a, S * j + b)] = block[(a, b)];
                    }
                }
            }
        }
        // Observed rows only: (block, component).
        let mut rows: Vec<(usize, usize)> = vec![];
        for (bi, b) in blocks.iter().enumerate() {
            assert!(b.step >= 1 && b.step <= n, "block step out of range");
            for a in 0..M {
                if b.fix.observed()[a] {
                    rows.push((bi, a));
                }
            }
        }
        let ny = rows.len();
        let mut ly = DMatrix::<f64>::zeros(ny, nxi);
        let mut muy = DVector::<f64>::zeros(ny);
        let mut yv = DVector::<f64>::zeros(ny);
        for (r, &(bi, a)) in rows.iter().enumerate() {
            let k = blocks[bi].step;
            for col in 0..nxi {
                let mut s = 0.0;
                for b in 0..S {
                    s += c[(a, b)] * lx[(S * k + b, col)];
                }
                ly[(r, col)] = s;
            }
            let mut m = 0.0;
            for b in 0..S {
                m += c[(a, b)] * mux[S * k + b];
            }
            muy[r] = m;
            ly[(r, nx + M * bi + a)] = 1.0;
            yv[r] = blocks[bi].fix.value()[a];
        }
        let mut d = DMatrix::<f64>::zeros(nxi, nxi);
        for a in 0..S {
            for b in 0..S {
                d[(a, b)] = prior.cov[(a, b)];
                for j in 1..=n {
                    d[(S * j + a, S * j + b)] = model.process_cov()[(a, b)];
                }
            }
        }
        for (bi, b) in blocks.iter().enumerate() {
            for i in 0..M {
                for j in 0..M {
                    d[(nx + M * bi + i, nx + M * bi + j)] = b.cov[(i, j)];
                }
            }
        }
        let sxx = &lx * &d * lx.transpose();
        let sxy = &lx * &d * ly.transpose();
        let syy = &ly * &d * ly.transpose();
        let condition = |upto: usize, k: usize| -> Gaussian<f64, S> {
            let sel: Vec<usize> = (0..ny)
                .filter(|&r| blocks[rows[r].0].step <= upto)
                .collect();
            let mut mean = SVector::<f64, S>::from_fn(|i, _| mux[S * k + i]);
            let mut cov = SMatrix::<f64, S, S>::from_fn(|i, j| sxx[(S * k + i, S * k + j)]);
            if !sel.is_empty() {
                let m = sel.len();
                let s = DMatrix::from_fn(m, m, |i, j| syy[(sel[i], sel[j])]);
                let g = DMatrix::from_fn(S, m, |i, j| sxy[(S * k + i, sel[j])]);
                let resid = DVector::from_fn(m, |i, _| yv[sel[i]] - muy[sel[i]]);
                let ch = s.cholesky().expect("oracle S_yy positive definite");
                let dm = &g * ch.solve(&resid);
                let dc = &g * ch.solve(&g.transpose());
                for i in 0..S {
                    mean[i] += dm[i];
                    for j in 0..S {
                        cov[(i, j)] -= dc[(i, j)];
                    }
                }
            }
            Gaussian { mean, cov }
        };
        let filtered = (1..=n).map(|k| condition(k, k)).collect();
        let smoothed = (0..=n).map(|k| condition(n, k)).collect();
        let log_likelihood = if ny == 0 {
            0.0
        } else {
            let resid = &yv - &muy;
            let ch = syy
                .clone()
                .cholesky()
                .expect("oracle S_yy positive definite");
            let q = resid.dot(&ch.solve(&resid));
            -0.5 * (ny as f64 * (2.0 * std::f64::consts::PI).ln() + ch.ln_determinant() + q)
        };
        Self {
            filtered,
            smoothed,
            log_likelihood,
        }
    }
}
