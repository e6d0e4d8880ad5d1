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

/// How many standard deviations beyond which a Gaussian's mass is below every `f64`
/// probability that matters: `P(|Z| > 38) < 1e-300`, and for the norm of a `D`-variate
/// standard normal `P(|Z| > sqrt(D) + 38) <= e^{-722}` (Gaussian concentration of the
/// 1-Lipschitz norm).
const FAR_SIGMAS: f64 = 38.0;

/// The smallest and largest number of angles of the trapezoidal rule.
const MIN_ANGLES: usize = 64;
const MAX_ANGLES: usize = 1 << 24;

/// The probability that a 2-D Gaussian target `X ~ N(m, Σ)` is within `r` metres of the
/// point `c`: the expectation of one drone's hard count `1[|X - c| <= r]`.
///
/// # Math
///
/// In polar coordinates around `c`, with `u(θ) = (cos θ, sin θ)`, `Σ = L Lᵀ` (Cholesky),
/// `y = L⁻¹u`, `w = L⁻¹δ`, `δ = m - c`, `a = |y|² = uᵀΣ⁻¹u`, `b = y·w`, `e = |w|² =
/// δᵀΣ⁻¹δ`, `μ = b / a`, `g = e - b²/a = (y × w)²/a >= 0`, `Δ = a r²/2 - b r`, the radial integral
/// is exact:
///
/// ```text
/// P = ∫_0^{2π} I(θ) dθ,
/// 2π sqrt|Σ| I(θ) = (e^{-e/2} - e^{-e/2 - Δ}) / a                    (by expm1)
///                 + μ sqrt(π / (2a)) e^{-g/2} [erf(sqrt(a/2)(r - μ)) - erf(-sqrt(a/2) μ)]
/// ```
///
/// The angular integral of this smooth periodic function is taken by the trapezoidal
/// rule on `K` equispaced angles, the first along `δ` (where `I` peaks), which converges
/// geometrically in `K`. `I` has an angular peak of width about `1/sqrt(e)`, so `K`
/// starts at `64 (1 + sqrt(e))` rounded up to a power of two (at least 64) and is doubled
/// until two successive values differ by less than `1e-14 + 1e-12 P` (at most `2^24`
/// angles). Only the final value is clamped to `[0, 1]`.
///
/// When the disc's edge is more than 38 `σ_max` (the largest principal standard
/// deviation) from the mean, the result is 0 (mean outside) or 1 (mean inside) without
/// quadrature: the mass beyond 38 standard deviations is below `1e-300`.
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
/// reach its tolerance with `2^24` angles (`e = δᵀΣ⁻¹δ` beyond about `5e10`, a target
/// tracked to better than `4e-6` of its distance, or an extremely elongated `Σ`).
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
    let delta = mean - point;
    let dist = delta.norm();
    // σ_max² is the largest eigenvalue of the 2x2 symmetric Σ.
    let (s00, s01, s11) = (sym[(0, 0)], sym[(0, 1)], sym[(1, 1)]);
    let sigma_max =
        (0.5 * (s00 + s11) + (0.25 * (s00 - s11) * (s00 - s11) + s01 * s01).sqrt()).sqrt();
    if r - dist > FAR_SIGMAS * sigma_max {
        return Ok(1.0);
    }
    if dist - r > FAR_SIGMAS * sigma_max {
        return Ok(0.0);
    }
    let l = chol.l();
    let (l00, l10, l11) = (l[(0, 0)], l[(1, 0)], l[(1, 1)]);
    // w = L⁻¹δ, and y = L⁻¹u per angle, by forward substitution.
    let w0 = delta[0] / l00;
    let w1 = (delta[1] - l10 * w0) / l11;
    let e = w0 * w0 + w1 * w1;
    let norm = 1.0 / (l00 * l11);
    let theta0 = if dist > 0.0 {
        delta[1].atan2(delta[0])
    } else {
        0.0
    };
    let node = |theta: f64| -> f64 {
        let (sin, cos) = theta.sin_cos();
        let y0 = cos / l00;
        let y1 = (sin - l10 * y0) / l11;
        let a = y0 * y0 + y1 * y1;
        let b = y0 * w0 + y1 * w1;
        let mu = b / a;
        let s = (0.5 * a).sqrt();
        // g = |w|² - (y·w)²/|y|² = (y × w)²/|y|², without the cancellation of the
        // difference (e and b μ are both ~e for a well-tracked target).
        let cross = y0 * w1 - y1 * w0;
        let gap = cross * cross / a;
        // (e^{-e/2} - e^{-e/2 - Δ}) / a without cancellation for small r, and with both
        // exponents <= 0 (e/2 + Δ = (a (r - μ)² + g)/2 >= 0, formed from its parts).
        let dd = 0.5 * a * r * r - b * r;
        let first = if dd >= 0.0 {
            -(-0.5 * e).exp() * expm1(-dd) / a
        } else {
            (-0.5 * (a * (r - mu) * (r - mu) + gap)).exp() * expm1(dd) / a
        };
        let second = mu
            * (std::f64::consts::PI / (2.0 * a)).sqrt()
            * (-0.5 * gap).exp()
            * erf_diff(-s * mu, s * (r - mu));
        first + second
    };
    // Sum over the angles θ0 + 2π i / k for i ≡ offset (mod stride), i < k.
    let partial = |k: usize, offset: usize, stride: usize| -> f64 {
        let mut sum = 0.0;
        let mut i = offset;
        while i < k {
            sum += node(theta0 + std::f64::consts::TAU * i as f64 / k as f64);
            i += stride;
        }
        sum
    };
    let start = (MIN_ANGLES as f64 * (1.0 + e.sqrt())).min(MAX_ANGLES as f64);
    let mut k = (start as usize)
        .next_power_of_two()
        .clamp(MIN_ANGLES, MAX_ANGLES);
    // (2π / K) Σ I(θ_k), with 2π I = norm (first + second); the K-angle sum is reused
    // as the even nodes of the 2K-angle one.
    let mut sum = partial(k, 0, 1);
    let mut p = norm * sum / k as f64;
    let mut iterations = 0;
    loop {
        if k >= MAX_ANGLES {
            return Err(Error::NotConverged {
                what: "disc probability quadrature",
                change: f64::NAN,
                iterations,
            });
        }
        k *= 2;
        iterations += 1;
        sum += partial(k, 1, 2);
        let next = norm * sum / k as f64;
        let change = (next - p).abs();
        p = next;
        if change <= 1e-14 + 1e-12 * p.abs() {
            return Ok(p.clamp(0.0, 1.0));
        }
        if k >= MAX_ANGLES {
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

/// `log1p(t) - t` without cancellation for small `t` (`t > -1`).
fn log1pmx(t: f64) -> f64 {
    if t.abs() < 0.01 {
        // -t²/2 + t³/3 - ..: 14 terms leave out < 0.01^15 / 15 relative to t²/2.
        // The series Σ_{n>=2} (-1)^{n+1} t^n / n; `term` is (-1)^{n+1} t^n.
        let mut term = t;
        let mut sum = 0.0;
        for n in 2..16 {
            term *= -t;
            sum += term / n as f64;
        }
        sum
    } else {
        libm::log1p(t) - t
    }
}

/// `ln(x^a e^{-x} / Γ(a + 1))` for `a >= 0`, `x >= 0` (the Poisson log-probability of
/// `a` events at mean `x`, extended to real `a`), accurate to about `1e-14` absolute
/// where it is not far below `ln 1e-300`: Stirling's series removes the cancellation
/// between `a ln x`, `x` and `ln Γ(a + 1)` when `a` and `x` are large.
fn ln_poisson(a: f64, x: f64) -> f64 {
    if a == 0.0 {
        return -x;
    }
    if x == 0.0 {
        return f64::NEG_INFINITY;
    }
    if a < 15.0 {
        return a * x.ln() - x - lgamma(a + 1.0);
    }
    // ln Γ(a + 1) = a ln a - a + ½ ln(2π a) + s(a), s by Stirling's series (error below
    // 1 / (1188 a^9) < 3e-14 for a >= 15).
    let inv = 1.0 / a;
    let inv2 = inv * inv;
    let s =
        inv * (1.0 / 12.0 - inv2 * (1.0 / 360.0 - inv2 * (1.0 / 1260.0 - inv2 * (1.0 / 1680.0))));
    a * log1pmx((x - a) / a) - 0.5 * (std::f64::consts::TAU * a).ln() - s
}

/// The regularised lower incomplete gamma function `P(a, x)` for `a > 0` by its series
/// (`x < a + 1`) or the continued fraction of `Q = 1 - P` (modified Lentz), with the
/// prefactor from [`ln_poisson`]; both converge in `O(sqrt(a))` steps near `x = a`.
fn gamma_p(a: f64, x: f64) -> Result<f64> {
    const MAX_STEPS: usize = 100_000_000;
    if x <= 0.0 {
        return Ok(0.0);
    }
    let prefactor = ln_poisson(a, x).exp();
    if prefactor == 0.0 {
        return Ok(if x < a { 0.0 } else { 1.0 });
    }
    if x < a + 1.0 {
        // P = x^a e^{-x} / Γ(a + 1) Σ_{n>=0} x^n / ((a + 1)..(a + n)).
        let (mut term, mut sum) = (1.0, 1.0);
        for n in 1..MAX_STEPS {
            term *= x / (a + n as f64);
            sum += term;
            if term < 1e-17 * sum {
                return Ok((prefactor * sum).min(1.0));
            }
        }
    } else {
        // Q = a x^a e^{-x} / Γ(a + 1) / (x + 1 - a - 1(1 - a) / (x + 3 - a - ..)).
        const TINY: f64 = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / TINY;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..MAX_STEPS {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < TINY {
                d = TINY;
            }
            c = b + an / c;
            if c.abs() < TINY {
                c = TINY;
            }
            d = 1.0 / d;
            let step = d * c;
            h *= step;
            if (step - 1.0).abs() < 1e-16 {
                return Ok((1.0 - a * prefactor * h).clamp(0.0, 1.0));
            }
        }
    }
    Err(Error::NotConverged {
        what: "incomplete gamma function",
        change: f64::NAN,
        iterations: MAX_STEPS,
    })
}

/// The probability that an isotropic Gaussian target `X ~ N(m, σ² I)` in `D` dimensions
/// is within `r` metres of a point at distance `|m - c|` from its mean: the noncentral
/// chi-square distribution function, `1 - Q_{D/2}(|m - c|/σ, r/σ)` (generalised Marcum
/// Q).
///
/// # Math
///
/// ```text
/// |X - c|² / σ² ~ χ'²_D(λ),  λ = |m - c|² / σ²,  x = r² / (2σ²)
/// P = Σ_{j>=0} e^{-λ/2} (λ/2)^j / j!  P(D/2 + j, x)
/// ```
///
/// with `P(a, x)` the regularised lower incomplete gamma function. The sum starts at the
/// Poisson mode `j* = floor(λ/2)`, with `P(D/2 + j*, x)` from its series or continued
/// fraction, and recurs both ways (`P(a + 1, x) = P(a, x) - x^a e^{-x} / Γ(a + 1)`, the
/// weights by their ratios, both re-evaluated exactly every 64 steps) until the Poisson
/// weights fall below `1e-22`: `O(sqrt(λ))` work.
///
/// Short cuts: when the sphere's edge is more than `(38 + sqrt D) σ` from the mean the
/// result is 0 or 1 (the norm of a standard normal exceeds `sqrt D + 38` with
/// probability below `e^{-722}`). For `ρ = r/σ >= 10^5 D` (a target tracked far more
/// precisely than its distance) the curvature expansion of the 1-D limit is used,
/// with `g = (r - |m - c|)/σ`, `k = D - 1`, `Φ`, `φ` the standard normal functions:
///
/// ```text
/// P = E_W Φ(sqrt(ρ² - W) - ν),  W ~ χ²_k                     (exact, up to Φ(-ρ - ν))
///   = Φ(g) - φ(g) [k / (2ρ) + g k (k + 2) / (8ρ²)] + O(k³ / ρ³)
/// ```
///
/// # Errors
///
/// [`Error::InvalidParameter`] for a negative or non-finite distance or radius, or a
/// standard deviation that is not positive and finite; [`Error::NotConverged`] if
/// `x = r²/(2σ²)` is not finite where the series is needed (it cannot be with the short
/// cuts above) or the incomplete gamma function does not converge.
///
/// # References
///
/// N. L. Johnson, S. Kotz and N. Balakrishnan, *Continuous Univariate Distributions*,
/// vol. 2, ch. 29 (the noncentral chi-square), 1995. W. H. Press et al., *Numerical
/// Recipes*, 3rd ed., §6.2 (the incomplete gamma function), 2007.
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
    let dims = D as f64;
    // g = (r - δ)/σ without forming (r/σ)², which overflows for r/σ > 1e154.
    let g = (r - delta) / sigma;
    if g > FAR_SIGMAS + dims.sqrt() {
        return Ok(1.0);
    }
    if g < -(FAR_SIGMAS + dims.sqrt()) {
        return Ok(0.0);
    }
    let rho = r / sigma;
    if rho >= 1e5 * dims {
        let k = dims - 1.0;
        let phi_g = (-0.5 * g * g).exp() / (std::f64::consts::TAU).sqrt();
        let cdf = 0.5 * erfc(-g / std::f64::consts::SQRT_2);
        let p = cdf - phi_g * (k / (2.0 * rho) + g * k * (k + 2.0) / (8.0 * rho * rho));
        return Ok(p.clamp(0.0, 1.0));
    }
    let half_lambda = 0.5 * (delta / sigma).powi(2);
    let x = 0.5 * rho * rho;
    if !x.is_finite() || !half_lambda.is_finite() {
        return Err(Error::NotConverged {
            what: "noncentral chi-square series (r²/(2σ²) overflows)",
            change: x,
            iterations: 0,
        });
    }
    let a0 = 0.5 * dims;
    let mode = half_lambda.floor();
    let p_mode = gamma_p_start(a0, mode, x)?;
    const REFRESH: usize = 64;
    const NEGLIGIBLE: f64 = 1e-22;
    let weight = |j: f64| ln_poisson(j, half_lambda).exp();
    let term = |a: f64| ln_poisson(a, x).exp();
    // Upwards from the mode: P_{j+1} = P_j - T_j, T_j = x^{a0+j} e^{-x} / Γ(a0 + j + 1).
    let mut total = 0.0;
    let (mut j, mut w, mut p_j, mut t) = (mode, weight(mode), p_mode, term(a0 + mode));
    let mut steps = 0usize;
    loop {
        total += w * p_j;
        p_j = (p_j - t).max(0.0);
        t *= x / (a0 + j + 1.0);
        w *= half_lambda / (j + 1.0);
        j += 1.0;
        steps += 1;
        if steps.is_multiple_of(REFRESH) {
            w = weight(j);
            t = term(a0 + j);
        }
        if (w < NEGLIGIBLE && j > half_lambda) || p_j < NEGLIGIBLE {
            break;
        }
    }
    // Downwards: P_{j-1} = P_j + T_{j-1}, T_{j-1} = T_j (a0 + j) / x.
    let (mut j, mut w, mut p_j, mut t) = (mode, weight(mode), p_mode, term(a0 + mode));
    steps = 0;
    while j > 0.0 {
        t *= (a0 + j) / x;
        w *= j / half_lambda;
        j -= 1.0;
        steps += 1;
        if steps.is_multiple_of(REFRESH) {
            w = weight(j);
            t = term(a0 + j);
        }
        p_j = (p_j + t).min(1.0);
        total += w * p_j;
        if w < NEGLIGIBLE {
            break;
        }
    }
    Ok(total.clamp(0.0, 1.0))
}

/// `P(a0 + m, x)`: for a small order by the exact upward recurrence from
/// `P(1, x) = 1 - e^{-x}` or `P(1/2, x) = erf(sqrt x)` (absolute error ~1e-16 per step),
/// otherwise by [`gamma_p`].
fn gamma_p_start(a0: f64, m: f64, x: f64) -> Result<f64> {
    let target = a0 + m;
    if target > 50.0 || (2.0 * a0).fract() != 0.0 {
        return gamma_p(target, x);
    }
    let half = (2.0 * a0) as usize % 2 == 1;
    let (mut a, mut p) = if half {
        (0.5, erf(x.sqrt()))
    } else {
        (1.0, -expm1(-x))
    };
    let ln_x = x.ln();
    let mut log_t = a * ln_x - x - lgamma(a + 1.0);
    while a < target {
        p -= log_t.exp();
        log_t += ln_x - (a + 1.0).ln();
        a += 1.0;
    }
    Ok(p.max(0.0))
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
