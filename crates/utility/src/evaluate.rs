//! The expected utility of a strategy over a scenario set, with its Monte Carlo standard
//! error, and the paired difference of two strategies.

use crate::error::{Error, Result};
use crate::scenarios::Scenarios;
use crate::traits::{Discount, Position, Scratch, Strategy, Utility};

/// A Monte Carlo estimate: the mean of `N` per-scenario values and its standard error.
///
/// # Math
///
/// ```text
/// mean      = (1/N) Σ_s J_s
/// std_dev   = sqrt( Σ_s (J_s - mean)² / (N - 1) )
/// std_error = std_dev / sqrt(N)
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The sample mean.
    pub mean: f64,
    /// The Monte Carlo standard error of the mean.
    pub std_error: f64,
    /// The sample standard deviation of the per-scenario values.
    pub std_dev: f64,
    /// The number of scenarios `N`.
    pub count: usize,
}

impl Estimate {
    /// The estimate from per-scenario values (two passes, so the variance does not
    /// suffer from cancellation).
    ///
    /// # Errors
    ///
    /// [`Error::Empty`] for fewer than two values; [`Error::NonFinite`] (`what = "utility
    /// value"`, the index of the first) for a NaN or infinite value.
    pub fn from_values(values: &[f64]) -> Result<Self> {
        let n = values.len();
        if n < 2 {
            return Err(Error::Empty {
                what: "values (at least 2 are needed for a standard error)",
            });
        }
        let total = check_values(values)?;
        Ok(Self::from_checked(values, total))
    }

    /// The estimate from at least two finite values whose sum is `total`.
    fn from_checked(values: &[f64], total: f64) -> Self {
        crate::simd::vectorized(
            #[inline(always)]
            || {
                let n = values.len();
                let nf = n as f64;
                let mean = total / nf;
                let ss = sum_of(values, |v| (v - mean) * (v - mean));
                let std_dev = (ss / (nf - 1.0)).sqrt();
                Self {
                    mean,
                    std_error: std_dev / nf.sqrt(),
                    std_dev,
                    count: n,
                }
            },
        )
    }
}

/// The paired comparison of strategies `a` and `b` on the same scenarios.
///
/// # Math
///
/// ```text
/// Δ_s = J_s(a) - J_s(b)
/// difference        = Estimate of Δ_s            (paired, common random numbers)
/// unpaired_std_error = sqrt(sd_a² / N + sd_b² / N)   (what independent draws would give)
/// Var(Δ) = Var(a) + Var(b) - 2 Cov(a, b): positive correlation shrinks the paired error.
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairedEstimate {
    /// The estimate of `E[J(a)] - E[J(b)]` from the per-scenario differences.
    pub difference: Estimate,
    /// The estimate of `E[J(a)]`.
    pub a: Estimate,
    /// The estimate of `E[J(b)]`.
    pub b: Estimate,
    /// The standard error the difference would have with independent scenario sets.
    pub unpaired_std_error: f64,
    /// The sample correlation of `J(a)` and `J(b)` across scenarios (NaN when either is
    /// constant).
    pub correlation: f64,
}

impl PairedEstimate {
    /// The paired comparison from per-scenario values `a[s] = J_s(a)` and `b[s] = J_s(b)`
    /// on the same scenarios (for example a stored incumbent's
    /// [`Evaluator::last_values`] against a new candidate's), without re-evaluating
    /// either.
    ///
    /// # Math
    ///
    /// As [`PairedEstimate`]; the correlation is `Σ_s (a_s - ā)(b_s - b̄) / ((N - 1) sd_a
    /// sd_b)`.
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] when the lengths differ; as [`Estimate::from_values`]
    /// for either.
    pub fn from_values(a: &[f64], b: &[f64]) -> Result<Self> {
        if a.len() != b.len() {
            return Err(Error::DimensionMismatch {
                what: "paired values (one per scenario of the same set)",
                expected: a.len(),
                found: b.len(),
            });
        }
        let ea = Estimate::from_values(a)?;
        let eb = Estimate::from_values(b)?;
        let n = a.len() as f64;
        let (mut sd, mut sdd, mut cov) = (0.0, 0.0, 0.0);
        for (&x, &y) in a.iter().zip(b) {
            sd += x - y;
            cov += (x - ea.mean) * (y - eb.mean);
        }
        let dmean = sd / n;
        for (&x, &y) in a.iter().zip(b) {
            let e = x - y - dmean;
            sdd += e * e;
        }
        let dsd = (sdd / (n - 1.0)).sqrt();
        let correlation = cov / (n - 1.0) / (ea.std_dev * eb.std_dev);
        Ok(Self {
            difference: Estimate {
                mean: dmean,
                std_error: dsd / n.sqrt(),
                std_dev: dsd,
                count: a.len(),
            },
            a: ea,
            b: eb,
            unpaired_std_error: (ea.std_error * ea.std_error + eb.std_error * eb.std_error).sqrt(),
            correlation,
        })
    }
}

/// `Σ_s f(values[s])` with eight partial sums, so that the loop vectorises and does
/// not wait on one addition chain (its rounding error bound is the sequential sum's, or
/// smaller).
#[inline(always)]
fn sum_of(values: &[f64], f: impl Fn(f64) -> f64) -> f64 {
    let mut p = [0.0; 8];
    let chunks = values.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (p, &v) in p.iter_mut().zip(c) {
            *p += f(v);
        }
    }
    let mut total = ((p[0] + p[4]) + (p[1] + p[5])) + ((p[2] + p[6]) + (p[3] + p[7]));
    for &v in rest {
        total += f(v);
    }
    total
}

/// The sum of the values, or [`Error::NonFinite`] at the first NaN or infinite one.
fn check_values(values: &[f64]) -> Result<f64> {
    // A sum is NaN or infinite iff some term is (or the finite terms overflow, which the
    // exact scan below then reports as no error): one vectorised pass in the common case.
    let total = sum_of(values, |v| v);
    if total.is_finite() {
        return Ok(total);
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFinite {
            what: "utility value",
            index,
        }),
        None => Ok(total),
    }
}

/// Evaluates strategies on a borrowed scenario set, reusing its buffers: after the first
/// call (or from the start, as they are sized in [`Evaluator::new`]) an evaluation
/// allocates nothing. Single-threaded and deterministic; a parallel planner gives each
/// thread its own evaluator over the same scenarios.
///
/// ```
/// use nalgebra::Vector2;
/// use utility::{ClosestDrone, Discount, Evaluator, Kernel, Scenarios, Strategy};
///
/// // Target at (0, 0) or (10, 0) for two steps; one drone at (5, 0) then (0, 0).
/// let paths = [0.0, 10.0].map(|x| vec![Vector2::new(x, 0.0); 2]);
/// let scenarios = Scenarios::from_paths(2, &paths)?;
/// let drones = [Vector2::new(5.0, 0.0), Vector2::new(0.0, 0.0)];
/// let strategy = Strategy::new(&drones, 2)?;
/// let u = ClosestDrone::new(Kernel::cauchy(5.0)?);
/// let mut eval = Evaluator::new(&scenarios);
/// let e = eval.expected(&u, &strategy, Discount::NONE)?;
/// // Scenario 0: 0.5 + 1; scenario 1: 0.5 + 0.2.
/// assert!((e.mean - 1.1).abs() < 1e-12);
/// # Ok::<(), utility::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct Evaluator<'s, const D: usize> {
    scenarios: &'s Scenarios<D>,
    scratch: Scratch<D>,
    first: Vec<f64>,
    second: Vec<f64>,
}

impl<'s, const D: usize> Evaluator<'s, D> {
    /// An evaluator over `scenarios`, its buffers sized for them.
    pub fn new(scenarios: &'s Scenarios<D>) -> Self {
        let n = scenarios.len();
        Self {
            scenarios,
            scratch: Scratch::with_capacity(n, scenarios.noisy_drones().unwrap_or(0)),
            first: vec![0.0; n],
            second: vec![0.0; n],
        }
    }

    /// The scenario set.
    pub fn scenarios(&self) -> &'s Scenarios<D> {
        self.scenarios
    }

    /// The mission utility of `strategy` in every scenario: `out[s] = Σ_h γ^h U(x_{s,h},
    /// drones_{s,h})`.
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] when the strategy's horizon is not the scenarios', when
    /// the scenarios carry execution noise for another number of drones, or when
    /// `out.len()` is not the number of scenarios; [`Error::NonFinite`] (`what = "utility
    /// value"`, the scenario index) when a utility returns NaN or an infinity.
    pub fn values_into<U: Utility<D> + ?Sized>(
        &mut self,
        utility: &U,
        strategy: &Strategy<'_, D>,
        discount: Discount,
        out: &mut [f64],
    ) -> Result<()> {
        evaluate(
            self.scenarios,
            &mut self.scratch,
            utility,
            strategy,
            discount,
            out,
        )
        .map(|_| ())
    }

    /// The expected mission utility of `strategy` over the scenarios, with its Monte
    /// Carlo standard error.
    ///
    /// # Math
    ///
    /// ```text
    /// E[J] ≈ (1/N) Σ_s Σ_{h=0}^{H-1} γ^h U(x_{s,h}, x^D_h + ε_{s,h})
    /// ```
    ///
    /// # Errors
    ///
    /// As [`Evaluator::values_into`].
    pub fn expected<U: Utility<D> + ?Sized>(
        &mut self,
        utility: &U,
        strategy: &Strategy<'_, D>,
        discount: Discount,
    ) -> Result<Estimate> {
        let total = evaluate(
            self.scenarios,
            &mut self.scratch,
            utility,
            strategy,
            discount,
            &mut self.first,
        )?;
        // A scenario set holds at least two scenarios, and the values are checked.
        Ok(Estimate::from_checked(&self.first, total))
    }

    /// The expected mission utility only (no standard error), for a search that compares
    /// many candidates.
    ///
    /// # Errors
    ///
    /// As [`Evaluator::values_into`].
    pub fn mean<U: Utility<D> + ?Sized>(
        &mut self,
        utility: &U,
        strategy: &Strategy<'_, D>,
        discount: Discount,
    ) -> Result<f64> {
        let total = evaluate(
            self.scenarios,
            &mut self.scratch,
            utility,
            strategy,
            discount,
            &mut self.first,
        )?;
        Ok(total / self.first.len() as f64)
    }

    /// The per-scenario values of the last [`Evaluator::expected`], [`Evaluator::mean`]
    /// or (strategy `a` of) [`Evaluator::paired_difference`].
    pub fn last_values(&self) -> &[f64] {
        &self.first
    }

    /// The paired difference `E[J(a)] - E[J(b)]` on the same scenarios, with its own
    /// standard error (and the unpaired one for comparison).
    ///
    /// # Errors
    ///
    /// As [`Evaluator::values_into`], for either strategy.
    pub fn paired_difference<U: Utility<D> + ?Sized>(
        &mut self,
        utility: &U,
        a: &Strategy<'_, D>,
        b: &Strategy<'_, D>,
        discount: Discount,
    ) -> Result<PairedEstimate> {
        evaluate(
            self.scenarios,
            &mut self.scratch,
            utility,
            a,
            discount,
            &mut self.first,
        )?;
        evaluate(
            self.scenarios,
            &mut self.scratch,
            utility,
            b,
            discount,
            &mut self.second,
        )?;
        PairedEstimate::from_values(&self.first, &self.second)
    }

    /// The undiscounted utility of one step in every scenario: `out[s] = U(x_{s,h},
    /// drones + ε_{s,h})`, `drones` the nominal positions of the `M` drones at step `h`
    /// (for a planner that builds a strategy step by step, or weighs the steps itself).
    ///
    /// # Errors
    ///
    /// [`Error::DimensionMismatch`] when `h` is not below the scenarios' horizon, when the
    /// scenarios carry execution noise for another number of drones, or when `out.len()`
    /// is not the number of scenarios; [`Error::NonFinite`] for a non-finite drone
    /// position (`what = "step drone position"`) or utility value.
    pub fn step_values_into<U: Utility<D> + ?Sized>(
        &mut self,
        utility: &U,
        step: usize,
        drones: &[Position<D>],
        out: &mut [f64],
    ) -> Result<()> {
        let sc = self.scenarios;
        if step >= sc.horizon() {
            return Err(Error::DimensionMismatch {
                what: "step (below the scenarios' horizon)",
                expected: sc.horizon(),
                found: step,
            });
        }
        check_drones(sc, drones.len(), out.len())?;
        if let Some(index) = drones.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
            return Err(Error::NonFinite {
                what: "step drone position",
                index,
            });
        }
        out.fill(0.0);
        utility.accumulate(&sc.batch(step, drones), 1.0, out, &mut self.scratch);
        check_values(out).map(|_| ())
    }
}

/// The checks shared by every evaluation: the noisy drone count and the output length.
fn check_drones<const D: usize>(scenarios: &Scenarios<D>, drones: usize, out: usize) -> Result<()> {
    if let Some(m) = scenarios.noisy_drones()
        && m != drones
    {
        return Err(Error::DimensionMismatch {
            what: "strategy drones (the scenarios' noisy drones)",
            expected: m,
            found: drones,
        });
    }
    if out != scenarios.len() {
        return Err(Error::DimensionMismatch {
            what: "output buffer (one value per scenario)",
            expected: scenarios.len(),
            found: out,
        });
    }
    Ok(())
}

fn evaluate<const D: usize, U: Utility<D> + ?Sized>(
    scenarios: &Scenarios<D>,
    scratch: &mut Scratch<D>,
    utility: &U,
    strategy: &Strategy<'_, D>,
    discount: Discount,
    out: &mut [f64],
) -> Result<f64> {
    crate::simd::vectorized(
        #[inline(always)]
        || {
            if strategy.horizon() != scenarios.horizon() {
                return Err(Error::DimensionMismatch {
                    what: "strategy horizon (the scenarios')",
                    expected: scenarios.horizon(),
                    found: strategy.horizon(),
                });
            }
            check_drones(scenarios, strategy.drones(), out.len())?;
            out.fill(0.0);
            for h in 0..strategy.horizon() {
                let batch = scenarios.batch(h, strategy.at(h));
                utility.accumulate(&batch, discount.weight(h), out, scratch);
            }
            check_values(out)
        },
    )
}

impl<const D: usize> Scenarios<D> {
    /// The expected mission utility of one strategy (a one-off: it builds an
    /// [`Evaluator`], which allocates; reuse one for many strategies).
    ///
    /// # Errors
    ///
    /// As [`Evaluator::values_into`].
    pub fn expected<U: Utility<D> + ?Sized>(
        &self,
        utility: &U,
        strategy: &Strategy<'_, D>,
        discount: Discount,
    ) -> Result<Estimate> {
        Evaluator::new(self).expected(utility, strategy, discount)
    }
}
