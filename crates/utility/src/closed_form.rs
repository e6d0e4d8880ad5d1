//! Closed forms for the expectations of the count and kernel terms under a Gaussian
//! target, alternatives to (and oracles of) the Monte Carlo estimator.

use libm::{erf, erfc, expm1, lgamma};
use nalgebra::{Cholesky, Matrix2, SMatrix, SVector, Vector2};

use crate::error::{Error, Result, non_negative, positive};

fn check_finite_vector<const D: usize>(v: &SVector<f64, D>, what: &'static str) -> Result<()> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(Error::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// `erf(x2) - erf(x1)` for `x1 <= x2`, through `erfc` on a tail so that two values near
/// `±1` do not cancel.
fn erf_diff(x1: f64, x2: f64) -> f64 {
    if x1 >= 0.0 {
        erfc(x1) - erfc(x2)
    } else if x2 <= 0.0 {
        erfc(-x2) - erfc(-x1)
    } else {
        erf(x2) - erf(x1)
    }
}

/// The probability that a 2-D Gaussian target `X ~ N(m, Σ)` is within `r` metres of the
/// point `c`: the expectation of one drone's hard count `1[|X - c| <= r]`.
///
/// # Math
///
/// In polar coordinates around `c`, with `u(θ) = (cos θ, sin θ)`, `Λ = Σ⁻¹`,
/// `δ = m - c`, `a = uᵀΛu`, `b = uᵀΛδ`, `e = δᵀΛδ`, `μ = b / a`, the radial integral is
/// exact:
///
/// ```text
/// P = ∫_0^{2π} I(θ) dθ,
/// 2π sqrt|Σ| I(θ) = (e^{-e/2} - e^{-(a r² - 2 b r + e)/2}) / a
///                 + μ sqrt(π / (2a)) e^{-(e - b²/a)/2} [erf(sqrt(a/2)(r - μ)) - erf(-sqrt(a/2) μ)]
/// ```
///
/// and the angular integral of this smooth periodic function is taken by the trapezoidal
/// rule on `K` equispaced angles, which converges geometrically in `K`; `K` is doubled
/// from 32 until two successive values differ by less than `1e-14 + 1e-12 P`
/// (at most `2^16` angles).
///
/// For `Σ = σ² I` this is the noncentral chi-square law with 2 degrees of freedom,
/// `P = 1 - Q_1(|δ|/σ, r/σ)` (Marcum Q), which [`ball_probability_isotropic`] computes by
/// its series and which the tests compare.
///
/// # Errors
///
/// [`Error::InvalidParameter`] for a negative or non-finite radius; [`Error::NonFinite`]
/// for a non-finite mean or point; [`Error::NotPositiveDefinite`] when `Σ` is not
/// (symmetric) positive definite; [`Error::NotConverged`] when the quadrature does not
/// reach its tolerance (an extremely elongated `Σ`).
///
/// # References
///
/// L. N. Trefethen and J. A. C. Weideman, "The exponentially convergent trapezoidal
/// rule", SIAM Review 56(3), 2014. J. I. Marcum, "A statistical theory of target
/// detection by pulsed radar", 1950.
pub fn disc_probability(
    mean: &Vector2<f64>,
    cov: &Matrix2<f64>,
    point: &Vector2<f64>,
    radius: f64,
) -> Result<f64> {
    let r = non_negative("disc radius", radius)?;
    check_finite_vector(mean, "target mean")?;
    check_finite_vector(point, "disc centre")?;
    if !cov.iter().all(|x| x.is_finite()) || (cov[(0, 1)] - cov[(1, 0)]).abs() > 1e-12 * cov.amax()
    {
        return Err(Error::NotPositiveDefinite {
            what: "target covariance",
        });
    }
    let sym = (cov + cov.transpose()) * 0.5;
    let chol = Cholesky::new(sym).ok_or(Error::NotPositiveDefinite {
        what: "target covariance",
    })?;
    if r == 0.0 {
        return Ok(0.0);
    }
    // Λ is the 2x2 precision, used only as a quadratic form along each ray.
    let precision = chol.inverse();
    let delta = mean - point;
    let v = chol.solve(&delta);
    let e = delta.dot(&v);
    let norm = 1.0 / chol.determinant().sqrt();
    let rule = |k: usize| -> f64 {
        let mut sum = 0.0;
        for i in 0..k {
            let theta = std::f64::consts::TAU * i as f64 / k as f64;
            let u = Vector2::new(theta.cos(), theta.sin());
            let a = (precision * u).dot(&u);
            let b = u.dot(&v);
            let mu = b / a;
            let s = (0.5 * a).sqrt();
            let first = ((-0.5 * e).exp() - (-0.5 * (a * r * r - 2.0 * b * r + e)).exp()) / a;
            let gap = (e - b * mu).max(0.0);
            let second = mu
                * (std::f64::consts::PI / (2.0 * a)).sqrt()
                * (-0.5 * gap).exp()
                * erf_diff(-s * mu, s * (r - mu));
            sum += first + second;
        }
        // (2π / K) Σ I(θ_k), with 2π I = norm (first + second).
        (norm * sum / k as f64).clamp(0.0, 1.0)
    };
    let mut k = 32;
    let mut p = rule(k);
    let mut iterations = 0;
    loop {
        k *= 2;
        iterations += 1;
        let next = rule(k);
        let change = (next - p).abs();
        p = next;
        if change <= 1e-14 + 1e-12 * p {
            return Ok(p);
        }
        if k >= 1 << 16 {
            return Err(Error::NotConverged {
                what: "disc probability quadrature",
                change,
                iterations,
            });
        }
    }
}

/// The expected hard count of drones within `r` metres of a 2-D Gaussian target
/// `N(m, Σ)`: `Σ_j P(|X - x^D_j| <= r)` by [`disc_probability`]. Without saturation
/// (a cap at least the number of drones) it is exactly `E[n]` of eq. 11.
///
/// # Errors
///
/// As [`disc_probability`].
pub fn expected_count(
    mean: &Vector2<f64>,
    cov: &Matrix2<f64>,
    drones: &[Vector2<f64>],
    radius: f64,
) -> Result<f64> {
    drones
        .iter()
        .map(|p| disc_probability(mean, cov, p, radius))
        .sum()
}

/// The probability that an isotropic Gaussian target `X ~ N(m, σ² I)` in `D` dimensions
/// is within `r` metres of a point at distance `|m - c|` from its mean: the noncentral
/// chi-square distribution function, `1 - Q_{D/2}(|m - c|/σ, r/σ)` (generalised Marcum
/// Q).
///
/// # Math
///
/// ```text
/// |X - c|² / σ² ~ χ'²_D(λ),  λ = |m - c|² / σ²
/// P = Σ_{j>=0} e^{-λ/2} (λ/2)^j / j!  P(D/2 + j, r² / (2σ²))
/// ```
///
/// with `P(a, x)` the regularised lower incomplete gamma function (by its upward
/// recurrence from `1 - e^{-x}` or `erf(sqrt x)`); the Poisson weights are summed over
/// their mode `± (12 sqrt(λ/2) + 40)`, which leaves out less than `1e-20` of their mass.
///
/// # Errors
///
/// [`Error::InvalidParameter`] for a negative or non-finite distance or radius, or a
/// standard deviation that is not positive and finite.
///
/// # References
///
/// N. L. Johnson, S. Kotz and N. Balakrishnan, *Continuous Univariate Distributions*,
/// vol. 2, ch. 29 (the noncentral chi-square), 1995.
#[doc(alias = "marcum_q")]
pub fn ball_probability_isotropic<const D: usize>(
    distance: f64,
    std_dev: f64,
    radius: f64,
) -> Result<f64> {
    let delta = non_negative("distance from the mean", distance)?;
    let sigma = positive("target standard deviation", std_dev)?;
    let r = non_negative("ball radius", radius)?;
    if D == 0 {
        return Ok(1.0);
    }
    if r == 0.0 {
        return Ok(0.0);
    }
    let half_lambda = 0.5 * (delta / sigma).powi(2);
    let x = 0.5 * (r / sigma).powi(2);
    let spread = 12.0 * half_lambda.sqrt() + 40.0;
    let lo = (half_lambda - spread).max(0.0).floor() as usize;
    let hi = (half_lambda + spread).ceil() as usize;
    // P(a, x) for a = D/2 + j by the upward recurrence
    // P(a + 1, x) = P(a, x) - x^a e^{-x} / Γ(a + 1), from P(1, x) = 1 - e^{-x} or
    // P(1/2, x) = erf(sqrt x); the term is carried in logarithms so that it neither
    // under- nor overflows. The subtraction loses only absolute accuracy (~1e-16 per
    // step), which is what a weighted sum of probabilities needs.
    let a0 = 0.5 * D as f64;
    let mut p_a = if D.is_multiple_of(2) {
        // P(D/2, x) from P(1, x) upwards for D = 4, 6, ..
        -expm1(-x)
    } else {
        erf(x.sqrt())
    };
    let mut a = if D.is_multiple_of(2) { 1.0 } else { 0.5 };
    let ln_x = x.ln();
    let mut log_t = a * ln_x - x - lgamma(a + 1.0);
    while a < a0 {
        p_a -= log_t.exp();
        log_t += ln_x - (a + 1.0).ln();
        a += 1.0;
    }
    let ln_hl = half_lambda.ln();
    let mut log_fact = 0.0;
    let mut p = 0.0;
    for j in 0..=hi {
        let log_w = if half_lambda == 0.0 {
            if j == 0 { 0.0 } else { f64::NEG_INFINITY }
        } else {
            -half_lambda + j as f64 * ln_hl - log_fact
        };
        if j >= lo {
            p += log_w.exp() * p_a.max(0.0);
        }
        p_a -= log_t.exp();
        log_t += ln_x - (a + 1.0).ln();
        a += 1.0;
        log_fact += ((j + 1) as f64).ln();
    }
    Ok(p.clamp(0.0, 1.0))
}

/// The expectation of the Gaussian kernel `F(|X - p|) = exp(-|X - p|² / (2 ℓ²))` under
/// a Gaussian target `X ~ N(m, Σ)` in `D` dimensions: the exact expected closest-drone
/// utility (eq. 10) of a single drone at `p`.
///
/// # Math
///
/// ```text
/// E[exp(-|X - p|² / (2ℓ²))] = det(I + Σ/ℓ²)^{-1/2} exp(-½ (m - p)ᵀ (Σ + ℓ² I)⁻¹ (m - p))
/// ```
///
/// (the Gaussian integral of a product of two Gaussians), computed with the Cholesky
/// factor of `Σ + ℓ² I`, positive definite because `ℓ > 0` and `Σ` is semi-definite.
///
/// # Errors
///
/// [`Error::InvalidParameter`] for a length scale that is not positive and finite;
/// [`Error::NonFinite`] for a non-finite mean or point; [`Error::Track`] when `Σ` is not
/// a covariance (symmetric, positive semi-definite).
pub fn gaussian_kernel_expectation<const D: usize>(
    mean: &SVector<f64, D>,
    cov: &SMatrix<f64, D, D>,
    point: &SVector<f64, D>,
    length_scale: f64,
) -> Result<f64> {
    let l = positive("kernel length scale", length_scale)?;
    check_finite_vector(mean, "target mean")?;
    check_finite_vector(point, "kernel centre")?;
    track_core::check_covariance(cov, "target covariance")?;
    let a = (cov + cov.transpose()) * 0.5 + SMatrix::<f64, D, D>::identity() * (l * l);
    let chol = Cholesky::new(a).ok_or(Error::NotPositiveDefinite {
        what: "target covariance + ℓ² I",
    })?;
    let delta = mean - point;
    let quad = delta.dot(&chol.solve(&delta));
    let log = D as f64 * l.ln() - 0.5 * chol.ln_determinant() - 0.5 * quad;
    Ok(log.exp())
}
