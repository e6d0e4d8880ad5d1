//! Shared test helpers: tolerances and brute-force oracles.
#![allow(dead_code)]

pub mod tolerance {
    //! Every tolerance of the crate's tests, each with when it applies.

    /// The vectorised engine against the per-scenario `mission` loop: the same formula
    /// summed in another order (weights applied per term or per step), a few ulps per
    /// step on values of order 1 over at most 30 steps.
    pub const ENGINE_VS_LOOP: f64 = 1e-12;

    /// A utility against its formula written out by hand in the test (a few rounding
    /// steps on values of order 1, the kernel's exp within 4 ulps).
    pub const FORMULA: f64 = 1e-13;

    /// Rotation and translation invariance: rotating positions of size up to 1e3 m
    /// perturbs squared distances by ~1e-10 m² relative to 1e6 m², so a smooth utility
    /// moves by less than this (kernels with ℓ >= 1 m).
    pub const INVARIANCE: f64 = 1e-8;

    /// A closed-form probability against another closed form or a reference value
    /// (trapezoidal quadrature, the noncentral chi-square series, mpmath): each accurate
    /// to a few 1e-15 absolute, with erf and erfc good to an ulp.
    pub const CLOSED_FORMS: f64 = 1e-13;

    /// A closed-form probability against an independent high-resolution quadrature in the
    /// test (a chord integral, a Gaussian-weighted trapezoidal rule): the closed form
    /// stops at a change of `1e-14 + 1e-12 P` and the oracle sums a few thousand terms
    /// of order 1e-3, so both are good to ~1e-13; `1e-11` leaves room for erfc's ulps at
    /// arguments of several units and for the curvature expansion's `O(ρ^-3)` remainder.
    pub const INDEPENDENT_QUADRATURE: f64 = 1e-11;

    /// Monte Carlo against a closed form: the two-sided z-bound with a Bonferroni
    /// correction for k comparisons at a family-wise 1e-3 is Φ⁻¹(1 - 5e-4 / k), 3.29 for
    /// k = 1 and 3.89 for k = 10; 4.5 (two-sided p = 6.8e-6 per comparison, a family-wise
    /// 6.8e-5 for k = 10) covers every test with up to 10 comparisons.
    pub const MC_Z: f64 = 4.5;
}

pub fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}
