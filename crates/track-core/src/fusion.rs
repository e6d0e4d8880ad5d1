//! Multi-sensor fusion: at each step the radar fix plus any number of fixes of other
//! sensors (drone-borne ones), each with its own covariance.

use nalgebra::SMatrix;

use nalgebra::SVector;

use crate::filter::{
    CovarianceUpdate, FilterOutput, KalmanFilter, StepModels, Update, overflow, update,
};
use crate::linalg::{Real, SmallCholesky, c, check_symmetric, sqrt_eps, symmetrise};
use crate::model::LinearGaussian;
use crate::{Error, Fix, Gaussian, Result};

/// A fix of a sensor other than the radar at one step: the model's measured quantity
/// `C x_k` (for the paper's target, its position) with this fix's own noise covariance.
///
/// # Math
///
/// ```text
/// z_k = C x_k + e,   e ~ N(0, R_z)   independent of the radar's noise and of x
/// ```
///
/// Any component may be lost (as in a radar [`Fix`]); a lost sensor fix is simply not
/// given. The covariance must be finite, symmetric and positive definite, checked once
/// by [`SensorFix::new`], so a filter step can fail only numerically.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFix<T: Real, const M: usize> {
    fix: Fix<T, M>,
    cov: SMatrix<T, M, M>,
    /// `R_z⁻¹`, from the factorisation that validated `R_z` (issue 16: the fused step
    /// merges fixes in information form and need not factor each one again).
    info: SMatrix<T, M, M>,
    /// `det R_z`, kept as a determinant (not its logarithm) where it is in range, so
    /// that the fused step takes one logarithm for all its fixes.
    det: ScaledDet<T>,
}

impl<T: Real, const M: usize> SensorFix<T, M> {
    /// A sensor fix with its covariance `R_z` (metres² for a position fix).
    ///
    /// How `R_z` is checked: finite, then symmetric within `sqrt(eps)` of its largest
    /// entry (as every covariance of the crate), then symmetrised and found positive
    /// definite. For `M = 2` (every position fix) by the closed form of a 2 x 2 matrix,
    /// `[a b; b d]` positive definite iff `a > 0`, `d > 0` and `det = a d - b² > 0`,
    /// `R_z⁻¹ = [d -b; -b a] / det` (one division, no square root, no logarithm):
    /// decided there when `det` is clear of its rounding (`|det| > 16 eps a d`) and the
    /// entries are far from overflow and underflow, else (a matrix within about
    /// `1e14` of singular, or entries beyond about `1e±140`) by the Cholesky factor as
    /// for any other `M`, so both give the same verdicts (`src/fusion/tests.rs`). The
    /// two differ in `R_z⁻¹` and `ln det R_z` by rounding only (tested: relative
    /// `16 eps` times the cancellation `(a d + b²) / det`, about half the condition
    /// number; against an exact oracle the closed form was the closer of the two in the
    /// test's printed table, which does not assert it).
    ///
    /// # Errors
    ///
    /// [`Error::NonFinite`] for a non-finite observed component or covariance entry;
    /// [`Error::NotSymmetric`] or [`Error::NotPositiveDefinite`] for a covariance that
    /// is not a positive definite matrix.
    #[inline]
    pub fn new(fix: Fix<T, M>, cov: SMatrix<T, M, M>) -> Result<Self> {
        if let Some(index) = fix.first_non_finite() {
            return Err(Error::NonFinite {
                what: "sensor fix",
                index,
            });
        }
        // `check_symmetric`'s acceptance test inline; the call (for its error) only when
        // it fails.
        if !accepts_as_symmetric(&cov) {
            check_symmetric(&cov, "sensor fix covariance")?;
        }
        let cov = symmetrise(&cov);
        if M == 2 {
            match spd_inverse_2x2(&cov) {
                Closed::Inverse(info, det) => {
                    return Ok(Self {
                        fix,
                        cov,
                        info,
                        det,
                    });
                }
                Closed::NotPositiveDefinite => return Err(not_positive_definite()),
                Closed::Undecided => {}
            }
        }
        Self::by_cholesky(fix, cov)
    }

    /// The general path of [`SensorFix::new`] after its finiteness and symmetry checks
    /// (`cov` symmetrised): `R_z⁻¹` and `ln det R_z` from the Cholesky factor.
    fn by_cholesky(fix: Fix<T, M>, cov: SMatrix<T, M, M>) -> Result<Self> {
        let Some(ch) = SmallCholesky::new(&cov) else {
            return Err(not_positive_definite());
        };
        let info = symmetrise(&ch.solve(&SMatrix::<T, M, M>::identity()));
        let ln_det = ch.ln_determinant();
        if !(info.iter().all(|x| x.is_finite()) && ln_det.is_finite()) {
            return Err(not_positive_definite());
        }
        Ok(Self {
            fix,
            cov,
            info,
            det: ScaledDet::from_ln(ln_det),
        })
    }

    /// The information matrix `R_z⁻¹` (for `M = 2` the closed form `adj R_z / det R_z`,
    /// else from the Cholesky factor of `R_z`, symmetrised; see [`SensorFix::new`]).
    pub fn information(&self) -> &SMatrix<T, M, M> {
        &self.info
    }

    /// `ln det R_z` (one logarithm, taken here: the fused step takes one for all its
    /// fixes instead).
    pub fn ln_det_cov(&self) -> T {
        self.det.ln()
    }

    /// The measured values (lost components marked).
    pub fn fix(&self) -> &Fix<T, M> {
        &self.fix
    }

    /// The noise covariance `R_z`.
    pub fn cov(&self) -> &SMatrix<T, M, M> {
        &self.cov
    }
}

/// Whether [`check_symmetric`] accepts `m` (finite, every `|m_ij - m_ji|` within
/// `sqrt(eps) max(max |m_ij|, 1)`): the same test, without building its error.
#[inline(always)]
fn accepts_as_symmetric<T: Real, const M: usize>(m: &SMatrix<T, M, M>) -> bool {
    let mut ok = m.iter().fold(true, |ok, x| ok & x.is_finite());
    let tol = sqrt_eps::<T>() * m.amax().max(T::one());
    for i in 0..M {
        for j in (i + 1)..M {
            // (`<=` is false for a NaN difference, where `ok` is already false.)
            ok &= (m[(i, j)] - m[(j, i)]).abs() <= tol;
        }
    }
    ok
}

/// The error of a sensor covariance that is not positive definite.
fn not_positive_definite() -> Error {
    Error::NotPositiveDefinite {
        matrix: "sensor fix covariance",
        step: None,
    }
}

/// The range `(lo, hi)` in which [`ScaledDet`] keeps a determinant as it is: a product
/// of two such stays a normal number (`1e±140` for `f64`, `1e±15` for `f32`).
#[inline(always)]
fn det_range<T: Real>() -> (T, T) {
    if T::default_epsilon() < c(1e-10) {
        (c(1e-140), c(1e140))
    } else {
        (c(1e-15), c(1e15))
    }
}

/// `x.ln()` out of line: on the rare branches of [`ScaledDet`] and [`LnDetProduct`], so
/// that the compiler does not speculate the logarithm into the common path (it did:
/// `ln` is a pure intrinsic to it, and a branch-free select took it every time).
#[cold]
#[inline(never)]
fn cold_ln<T: Real>(x: T) -> T {
    x.ln()
}

/// [`SmallCholesky::ln_determinant`] out of line (as [`cold_ln`]).
#[cold]
#[inline(never)]
fn cold_ln_determinant<T: Real, const M: usize>(ch: &SmallCholesky<T, M>) -> T {
    ch.ln_determinant()
}

/// `Σ_i ln r_ii` out of line (as [`cold_ln`]).
#[cold]
#[inline(never)]
fn cold_ln_diagonal<T: Real, const M: usize>(r: &SMatrix<T, M, M>) -> T {
    (0..M).fold(T::zero(), |s, i| s + r[(i, i)].ln())
}

/// A positive determinant `det · e^ln_rest`, with `det` in [`det_range`] (and
/// `ln_rest = 0`) or `det = 1`: a product of several is formed with one logarithm
/// ([`LnDetProduct`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ScaledDet<T: Real> {
    det: T,
    ln_rest: T,
}

impl<T: Real> ScaledDet<T> {
    /// From `ln det`.
    #[inline(always)]
    fn from_ln(ln_det: T) -> Self {
        Self {
            det: T::one(),
            ln_rest: ln_det,
        }
    }

    /// From a positive, finite `det`: kept as it is when in [`det_range`], else as its
    /// logarithm.
    #[inline(always)]
    fn from_det(det: T) -> Self {
        let (lo, hi) = det_range::<T>();
        if det > lo && det < hi {
            Self {
                det,
                ln_rest: T::zero(),
            }
        } else {
            Self::from_ln(cold_ln(det))
        }
    }

    /// `det S` from the Cholesky factor `S = L Lᵀ`: `(Π L_ii)²`, or
    /// [`SmallCholesky::ln_determinant`] when that leaves [`det_range`].
    #[inline(always)]
    fn of_factor<const M: usize>(ch: &SmallCholesky<T, M>) -> Self {
        let mut prod = T::one();
        for i in 0..M {
            prod *= ch.l()[(i, i)];
        }
        let det = prod * prod;
        let (lo, hi) = det_range::<T>();
        if det > lo && det < hi {
            Self {
                det,
                ln_rest: T::zero(),
            }
        } else {
            Self::from_ln(cold_ln_determinant(ch))
        }
    }

    /// `ln det` (`ln 1 = 0` exactly: for `det = 1` this is `ln_rest` bit for bit).
    #[inline(always)]
    pub(crate) fn ln(self) -> T {
        self.det.ln() + self.ln_rest
    }

    /// `ln (det · f)` for a positive `f`, with one logarithm while `f` is in
    /// [`det_range`] (the EKF's pseudo-fix: `ln det S = ln (det S' · |det J|²)`).
    #[inline(always)]
    pub(crate) fn ln_times(self, f: T) -> T {
        let (lo, hi) = det_range::<T>();
        if f > lo && f < hi {
            (self.det * f).ln() + self.ln_rest
        } else {
            self.ln() + cold_ln(f)
        }
    }
}

/// `ln Π_i det_i` of [`ScaledDet`]s with one logarithm while the product stays in
/// [`det_range`] (one more each time it would leave it).
#[derive(Debug, Clone, Copy)]
struct LnDetProduct<T: Real> {
    prod: T,
    ln_rest: T,
}

impl<T: Real> LnDetProduct<T> {
    #[inline(always)]
    fn new() -> Self {
        Self {
            prod: T::one(),
            ln_rest: T::zero(),
        }
    }

    #[inline(always)]
    fn push(&mut self, d: ScaledDet<T>) {
        // Both factors in `det_range`: the product is a normal number.
        self.prod *= d.det;
        self.ln_rest += d.ln_rest;
        let (lo, hi) = det_range::<T>();
        if !(self.prod > lo && self.prod < hi) {
            self.ln_rest += cold_ln(self.prod);
            self.prod = T::one();
        }
    }

    #[inline(always)]
    fn ln(self) -> T {
        self.prod.ln() + self.ln_rest
    }
}

/// The verdict of [`spd_inverse_2x2`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Closed<T: Real, const M: usize> {
    /// Positive definite: its inverse and determinant.
    Inverse(SMatrix<T, M, M>, ScaledDet<T>),
    /// Not positive definite (a Cholesky factor fails on it too).
    NotPositiveDefinite,
    /// Too close to singular, or entries too large or small, for the closed form to
    /// decide: the caller factors it.
    Undecided,
}

/// The inverse and determinant of a symmetric `2 x 2` matrix `[a b; b d]` (`M = 2`;
/// its lower triangle is read) by the closed form:
///
/// ```text
/// positive definite  <=>  a > 0,  d > 0,  det = a d - b² > 0
/// inverse = [d -b; -b a] / det
/// ```
///
/// `det` is computed with an absolute error below about `1.5 eps (a d + b²) <= 3 eps a d`,
/// so its sign is the exact one when `|det| > 16 eps a d`, and then a Cholesky factor
/// (second pivot `d - b² / a = det / a`, computed to a few `eps d`) decides the same;
/// inside that band, for entries beyond `sqrt` of [`det_range`]'s ends (where `a d` or
/// `b²` could leave the normal range), or for an inverse that overflows, the verdict
/// is [`Closed::Undecided`]. `a <= 0` fails Cholesky's first pivot `a`, and `d <= 0`
/// with `a > 0` its second, `d - (b / √a)² <= 0`, as here.
#[inline(always)]
pub(crate) fn spd_inverse_2x2<T: Real, const M: usize>(m: &SMatrix<T, M, M>) -> Closed<T, M> {
    debug_assert_eq!(M, 2);
    let (a, b, d) = (m[(0, 0)], m[(1, 0)], m[(1, 1)]);
    if !(a > T::zero() && d > T::zero()) {
        return Closed::NotPositiveDefinite;
    }
    let (lo, hi) = det_range::<T>();
    let ad = a * d;
    let bb = b * b;
    if !(ad > lo * lo && ad < hi * hi && bb < hi * hi) {
        return Closed::Undecided;
    }
    let det = ad - bb;
    let guard = c::<T>(16.0) * T::default_epsilon() * ad;
    if det < -guard {
        return Closed::NotPositiveDefinite;
    }
    if det <= guard {
        return Closed::Undecided;
    }
    let inv_det = T::one() / det;
    let (i00, i11) = (d * inv_det, a * inv_det);
    // |b| < sqrt(a d) <= max(a, d): the off-diagonal entry is finite when these are.
    if !(i00.is_finite() && i11.is_finite()) {
        return Closed::Undecided;
    }
    let i01 = -b * inv_det;
    let mut inv = SMatrix::<T, M, M>::zeros();
    inv[(0, 0)] = i00;
    inv[(1, 0)] = i01;
    inv[(0, 1)] = i01;
    inv[(1, 1)] = i11;
    Closed::Inverse(inv, ScaledDet::from_det(det))
}

/// The inverse and determinant of a symmetric matrix that should be positive definite
/// (a sum of information matrices): [`spd_inverse_2x2`] for `M = 2`, else (or when it
/// does not decide) the Cholesky factor's; `None` when that fails.
#[inline(always)]
fn spd_inverse<T: Real, const M: usize>(
    m: &SMatrix<T, M, M>,
) -> Option<(SMatrix<T, M, M>, ScaledDet<T>)> {
    if M == 2
        && let Closed::Inverse(inv, det) = spd_inverse_2x2(m)
    {
        return Some((inv, det));
    }
    let ch = SmallCholesky::new(m)?;
    Some((
        symmetrise(&ch.solve(&SMatrix::<T, M, M>::identity())),
        ScaledDet::from_ln(ch.ln_determinant()),
    ))
}

/// What the command centre receives in one interval: the radar fix (any component may be
/// lost) and the fixes of the other sensors that reported (each may be missing: it is then
/// not in `sensors`).
///
/// With `sensors` empty this is the paper's radar-only step, and the fused filter gives
/// bit for bit what [`KalmanFilter::filter`] gives (Joseph and short forms; the
/// square-root form is updated step by step here, equal up to rounding).
#[derive(Debug, Clone, PartialEq)]
pub struct FusedStep<T: Real, const M: usize> {
    /// The radar's fix, with the model's covariance `R`.
    pub radar: Fix<T, M>,
    /// The other sensors' fixes, each with its own covariance, in the order they are
    /// fused (the posterior does not depend on it, up to rounding).
    pub sensors: Vec<SensorFix<T, M>>,
}

impl<T: Real, const M: usize> FusedStep<T, M> {
    /// A radar-only step.
    pub fn radar_only(radar: Fix<T, M>) -> Self {
        Self {
            radar,
            sensors: Vec::new(),
        }
    }

    /// A step with the radar fix and other sensors' fixes.
    pub fn new(radar: Fix<T, M>, sensors: Vec<SensorFix<T, M>>) -> Self {
        Self { radar, sensors }
    }

    /// The observed components over all sensors (the radar's included).
    pub fn observed_count(&self) -> usize {
        self.radar.observed_count()
            + self
                .sensors
                .iter()
                .map(|s| s.fix.observed_count())
                .sum::<usize>()
    }
}

/// The result of fusing one step's fixes into a predicted belief.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusedUpdate<T: Real, const S: usize> {
    /// The filtered belief `x_{k|k}` given every fix of the step.
    pub posterior: Gaussian<T, S>,
    /// `ln p(radar, z_1, .., z_J | y_{1:k-1})` over the observed components.
    pub log_likelihood: T,
    /// The NIS of the stacked measurement, chi-square with [`FusedUpdate::observed`]
    /// degrees of freedom under the model.
    pub nis: T,
    /// The observed components over all the step's fixes.
    pub observed: usize,
}

impl<T: Real, const S: usize, const M: usize> KalmanFilter<'_, T, S, M> {
    /// The update of `prior` with one other sensor's fix: [`KalmanFilter::update`] with
    /// the fix's covariance in place of the radar's `R`.
    ///
    /// # Errors
    ///
    /// As [`KalmanFilter::update`].
    pub fn update_sensor(
        &self,
        prior: &Gaussian<T, S>,
        fix: &SensorFix<T, M>,
    ) -> Result<Update<T, S, M>> {
        let mut scratch = self.model().clone();
        scratch.set_obs_cov_unchecked(&fix.cov);
        update(&scratch, self.covariance_update(), prior, &fix.fix, None)
    }

    /// The update of `prior` with every fix of one step.
    ///
    /// # Math
    ///
    /// The step's fixes are independent given `x_k`, so stacking them,
    ///
    /// ```text
    /// [y; z_1; ..; z_J] = [C; C; ..; C] x_k + [v; e_1; ..; e_J],
    /// cov = blockdiag(R, R_1, .., R_J)
    /// ```
    ///
    /// is the same as updating sequentially with each (radar first, then the sensors
    /// in order): the posterior after the last is `x_k | y, z_1..z_J`, and by the chain
    /// rule `ln p(y, z_1..z_J) = ln p(y) + Σ_j ln p(z_j | y, z_{<j})` and the stacked
    /// NIS is the sum of the sequential ones (the sequential innovations are the stacked
    /// innovation whitened block by block). Each update is [`KalmanFilter::update`]'s
    /// (the form in [`KalmanFilter::covariance_update`], lost components removed).
    ///
    /// How it is computed (the same quantities, to rounding: `tests/fusion.rs` and
    /// `tests/fusion_positions.rs` against the dense joint Gaussian). On the paper's radar
    /// `C = [I 0]` in the Joseph forms with every sensor fix full (issue 16's fast path),
    /// the radar fix (when full) and the sensor fixes are merged in information form,
    /// `Λ = R⁻¹ + Σ R_j⁻¹`, `y* = Λ⁻¹ (R⁻¹ y + Σ R_j⁻¹ z_j)`, and the position block is
    /// updated once with `(y*, Λ⁻¹)`, the likelihood's `x`-free factor added back (the
    /// sensors' `R_j⁻¹` and `det R_j` come from [`SensorFix::new`], the logarithm of all
    /// the step's determinants is taken once); a partially lost radar fix is applied
    /// first. Otherwise two to eight full sensor fixes are merged into one update after
    /// the radar's, and the rest is sequential. (Which of these a step takes is named by
    /// the crate-internal `fusion::fused_path`, which the dispatch uses and the unit
    /// tests of `src/fusion/tests.rs` check.)
    ///
    /// # Errors
    ///
    /// As [`KalmanFilter::update`].
    ///
    /// # References
    ///
    /// Y. Bar-Shalom, X. R. Li, T. Kirubarajan, "Estimation with Applications to
    /// Tracking and Navigation", 2001, section 3.4 (sequential processing of
    /// independent measurements).
    pub fn update_fused(
        &self,
        prior: &Gaussian<T, S>,
        step: &FusedStep<T, M>,
    ) -> Result<FusedUpdate<T, S>> {
        let mut scratch = None;
        fused_update(
            self.model(),
            &mut scratch,
            self.covariance_update(),
            prior,
            step,
            None,
        )
    }

    /// The batch filter over fused steps `1..n` from the prior of `x_0`: its output is a
    /// [`FilterOutput`], so the RTS smoother ([`KalmanFilter::smooth`]) and the forecasts
    /// ([`KalmanFilter::forecast_after`]) take it unchanged (they need only the predicted
    /// and filtered beliefs and the dynamics). Per step, `log_likelihood_terms`, `nis`
    /// and `observed` are those of the whole step ([`FusedUpdate`]).
    ///
    /// # Errors
    ///
    /// As [`KalmanFilter::filter`].
    pub fn filter_fused(
        &self,
        prior: &Gaussian<T, S>,
        steps: &[FusedStep<T, M>],
    ) -> Result<FilterOutput<T, S>> {
        let mut out = FilterOutput::with_capacity(steps.len());
        filter_fused_steps(
            &self.model(),
            self.covariance_update(),
            prior,
            steps,
            &mut out,
        )?;
        Ok(out)
    }
}

/// [`KalmanFilter::filter_fused`] with one model per step (irregular intervals), into a
/// caller-owned output: `models.at(k)` carries `x_{k-1}` to `x_k` and its `R` is the
/// radar's at step `k`.
///
/// # Errors
///
/// As [`crate::filter_steps`].
pub fn filter_fused_steps<T: Real, const S: usize, const M: usize, Ms: StepModels<T, S, M>>(
    models: &Ms,
    covariance_update: CovarianceUpdate,
    prior: &Gaussian<T, S>,
    steps: &[FusedStep<T, M>],
    out: &mut FilterOutput<T, S>,
) -> Result<()> {
    out.prior = None;
    out.predicted.clear();
    out.filtered.clear();
    out.log_likelihood_terms.clear();
    out.nis.clear();
    out.observed.clear();
    out.log_likelihood = T::zero();
    if steps.is_empty() {
        return Err(Error::EmptySequence { what: "fixes" });
    }
    if let Some(n) = models.steps()
        && n < steps.len()
    {
        return Err(Error::DimensionMismatch {
            what: "per-step models",
            expected: steps.len(),
            found: n,
        });
    }
    crate::inputs::check_input_steps(models, steps.len(), "control inputs (one per fix)")?;
    models.at(1).check_prior(prior)?;
    out.prior = Some(*prior);
    let per_step = models.steps().is_some();
    let mut scratch: Option<LinearGaussian<T, S, M>> = None;
    let mut state = *prior;
    let mut total = T::zero();
    for (i, step) in steps.iter().enumerate() {
        let k = i + 1;
        let model = models.at(k);
        if per_step {
            scratch = None;
        }
        let mut predicted = crate::filter::predict(model, &state);
        if let Some(b) = models.input(k) {
            predicted.mean += b;
        }
        let u = fused_update(
            model,
            &mut scratch,
            covariance_update,
            &predicted,
            step,
            Some(k),
        )?;
        total += u.log_likelihood;
        out.predicted.push(predicted);
        out.filtered.push(u.posterior);
        out.log_likelihood_terms.push(u.log_likelihood);
        out.nis.push(u.nis);
        out.observed.push(u.observed);
        state = u.posterior;
    }
    out.log_likelihood = total;
    Ok(())
}

/// The way [`fused_update`] computes one step (issue 16: named so that a test can show
/// which one a step takes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum FusedPath {
    /// No sensor fixes: the plain update of the radar fix (bit for bit
    /// [`KalmanFilter::update`]).
    RadarOnly,
    /// The fast path ([`positions_fused`]): the paper's radar `C = [I 0]` in the Joseph
    /// forms, the radar fix full and every sensor fix full, all merged in information
    /// form into one update of the positions.
    InformationForm,
    /// [`positions_fused`] with the radar fix partly or wholly lost: the radar's
    /// observed components first (if any), then the sensor fixes merged in information
    /// form into one update of the positions.
    PartialRadarFirst,
    /// The radar's update, then two to [`MAX_COMBINED`] full sensor fixes merged into
    /// one update ([`combined_update`]).
    Merged,
    /// The radar's update, then one update per sensor fix.
    Sequential,
}

/// The path [`fused_update`] takes for `step` unless a factorisation fails numerically
/// (then the information-form paths fall back to [`FusedPath::Merged`] or
/// [`FusedPath::Sequential`], and [`FusedPath::Merged`] to [`FusedPath::Sequential`]).
#[inline(always)]
pub(crate) fn fused_path<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    form: CovarianceUpdate,
    step: &FusedStep<T, M>,
) -> FusedPath {
    if step.sensors.is_empty() {
        return FusedPath::RadarOnly;
    }
    let all_full = step.sensors.iter().all(|s| s.fix.is_full());
    if all_full
        && model.structure.positions
        && matches!(
            form,
            CovarianceUpdate::Joseph | CovarianceUpdate::JosephUpper
        )
    {
        return if step.radar.is_full() {
            FusedPath::InformationForm
        } else {
            FusedPath::PartialRadarFirst
        };
    }
    generic_path(step, all_full)
}

/// The path without the information form: [`FusedPath::Merged`] for two to
/// [`MAX_COMBINED`] full sensor fixes, else [`FusedPath::Sequential`] (or
/// [`FusedPath::RadarOnly`]).
#[inline(always)]
fn generic_path<T: Real, const M: usize>(step: &FusedStep<T, M>, all_full: bool) -> FusedPath {
    let j = step.sensors.len();
    if j == 0 {
        FusedPath::RadarOnly
    } else if all_full && (2..=MAX_COMBINED).contains(&j) {
        FusedPath::Merged
    } else {
        FusedPath::Sequential
    }
}

/// The update of [`KalmanFilter::update_fused`]; `scratch` is a copy of `model` whose
/// `R` is overwritten by each sensor's (made on first use and kept).
#[inline(always)]
fn fused_update<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    scratch: &mut Option<LinearGaussian<T, S, M>>,
    form: CovarianceUpdate,
    prior: &Gaussian<T, S>,
    step: &FusedStep<T, M>,
    k: Option<usize>,
) -> Result<FusedUpdate<T, S>> {
    fused_update_traced(model, scratch, form, prior, step, k).map(|(u, _)| u)
}

/// [`fused_update`] and the path it took ([`fused_path`]'s, or the numerical
/// fallback's).
#[inline(always)]
pub(crate) fn fused_update_traced<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    scratch: &mut Option<LinearGaussian<T, S, M>>,
    form: CovarianceUpdate,
    prior: &Gaussian<T, S>,
    step: &FusedStep<T, M>,
    k: Option<usize>,
) -> Result<(FusedUpdate<T, S>, FusedPath)> {
    let path = fused_path(model, form, step);
    if matches!(
        path,
        FusedPath::InformationForm | FusedPath::PartialRadarFirst
    ) && let Some(u) = positions_fused(model, form, prior, step, k)?
    {
        return Ok((u, path));
    }
    let radar = update(model, form, prior, &step.radar, k)?;
    let mut out = FusedUpdate {
        posterior: radar.posterior,
        log_likelihood: radar.log_likelihood,
        nis: radar.nis,
        observed: radar.observed,
    };
    let path = generic_path(step, step.sensors.iter().all(|s| s.fix.is_full()));
    if path == FusedPath::Merged
        && let Some(u) = combined_update(model, scratch, form, &out, &step.sensors, k)?
    {
        return Ok((u, path));
    }
    for sensor in &step.sensors {
        let m = scratch.get_or_insert_with(|| model.clone());
        m.set_obs_cov_unchecked(&sensor.cov);
        let u = update(m, form, &out.posterior, &sensor.fix, k)?;
        out.posterior = u.posterior;
        out.log_likelihood += u.log_likelihood;
        out.nis += u.nis;
        out.observed += u.observed;
    }
    let path = if step.sensors.is_empty() {
        FusedPath::RadarOnly
    } else {
        FusedPath::Sequential
    };
    Ok((out, path))
}

/// `R⁻¹` and `det R` of the radar's covariance: by the diagonal when `R` is diagonal
/// (`Structure::axes_split`, exact reciprocals), else by [`spd_inverse`]; `None` when
/// it cannot be factorised numerically.
#[inline(always)]
fn radar_information<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
) -> Option<(SMatrix<T, M, M>, ScaledDet<T>)> {
    let r = model.obs_cov();
    if model.structure.axes_split {
        let mut info = SMatrix::<T, M, M>::zeros();
        let mut prod = T::one();
        for i in 0..M {
            info[(i, i)] = T::one() / r[(i, i)];
            prod *= r[(i, i)];
        }
        let (lo, hi) = det_range::<T>();
        let det = if prod > lo && prod < hi {
            ScaledDet::from_det(prod)
        } else {
            ScaledDet::from_ln(cold_ln_diagonal(r))
        };
        return Some((info, det));
    }
    spd_inverse(r)
}

/// The fused update for the paper's radar `C = [I 0]` (`S = 2 M`) in the Joseph forms,
/// every sensor fix full (checked by the caller): the radar fix (when full) and every
/// sensor fix merged in information form into one fix of the positions, then **one**
/// update of the position block with it (issue 16: one `M x M` solve for all fixes,
/// without a model copy or a validation per fix):
///
/// ```text
/// Λ = R⁻¹ + Σ_j R_j⁻¹,   h = R⁻¹ y + Σ_j R_j⁻¹ z_j,   R* = Λ⁻¹,   y* = R* h
/// S* = P_pp + R*,   Kᵀ = S*⁻¹ C P,   m' = m + K (y* - m_p)
/// P' = L P - F Kᵀ,   F = (L P) Cᵀ - K R*     (Joseph's form, upper triangle, mirrored)
/// ln p(y, z_1..z_J) = ln N(y*; m_p, S*) + ln c
/// ln c = -½ [(n - 1) M ln 2π + ln det R + Σ_j ln det R_j + ln det Λ + w]
/// w = (y - y*)ᵀ R⁻¹ (y - y*) + Σ_j (z_j - y*)ᵀ R_j⁻¹ (z_j - y*),   NIS = NIS* + w
/// ```
///
/// (`n` the merged fixes), exact in exact arithmetic: the `n` Gaussian factors in `x`
/// multiply to `N(y*; C x, R*) c` (see [`combined_update`]), and `P' = L P Lᵀ + K R* Kᵀ`
/// is Joseph's form for the merged fix (the same identity as `crate::hot`'s
/// `update_positions_upper`, with `R*` in place of `R`). A radar fix with some
/// components lost is applied first by the plain update, then the sensors are merged;
/// a single fix is applied with its own covariance (no inverse of an inverse). The
/// sensors' `R_j⁻¹` and `det R_j` were formed by [`SensorFix::new`]; the determinants
/// `det R`, `det R_j`, `det Λ` and `det S*` are multiplied and their logarithm taken
/// once ([`LnDetProduct`]: `ln c + ln N(y*; m_p, S*)` with one logarithm instead of
/// `n + 2`), and for `M = 2` `Λ⁻¹` is the closed form of [`spd_inverse_2x2`].
///
/// `Ok(None)` (the caller then runs the sequential path, which reports the errors) for
/// a non-finite radar component or a covariance that cannot be factorised numerically.
#[inline(always)]
fn positions_fused<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    form: CovarianceUpdate,
    prior: &Gaussian<T, S>,
    step: &FusedStep<T, M>,
    k: Option<usize>,
) -> Result<Option<FusedUpdate<T, S>>> {
    if step.radar.first_non_finite().is_some() {
        return Ok(None);
    }
    let mut out = FusedUpdate {
        posterior: *prior,
        log_likelihood: T::zero(),
        nis: T::zero(),
        observed: 0,
    };
    let radar_full = step.radar.is_full();
    let mut radar_info = None;
    if radar_full {
        let Some(ri) = radar_information(model) else {
            return Ok(None);
        };
        radar_info = Some(ri);
    } else if step.radar.observed_count() > 0 {
        let u = update(model, form, prior, &step.radar, k)?;
        out.posterior = u.posterior;
        out.log_likelihood = u.log_likelihood;
        out.nis = u.nis;
        out.observed = u.observed;
    }
    let n = step.sensors.len() + usize::from(radar_full);
    // ln det R + Σ_j ln det R_j + ln det Λ + ln det S*, with one logarithm.
    let mut dets = LnDetProduct::new();
    let (y_star, r_star, within) = if n == 1 {
        // One fix: its own value and covariance (here a sensor's: n = 1 with the radar
        // full would mean no sensors, which the caller excludes).
        let s = &step.sensors[0];
        (*s.fix.value(), s.cov, T::zero())
    } else {
        let mut lambda = SMatrix::<T, M, M>::zeros();
        let mut h = SVector::<T, M>::zeros();
        if let Some((info, det)) = &radar_info {
            lambda += info;
            h += info * step.radar.value();
            dets.push(*det);
        }
        for s in &step.sensors {
            lambda += s.info;
            h += s.info * s.fix.value();
            dets.push(s.det);
        }
        // Λ is a sum of symmetric positive definite matrices; its inverse fails only
        // numerically. ln det R* = -ln det Λ.
        let Some((r_star, det_lambda)) = spd_inverse(&lambda) else {
            return Ok(None);
        };
        dets.push(det_lambda);
        let y_star = r_star * h;
        let mut within = T::zero();
        if let Some((info, _)) = &radar_info {
            let d = step.radar.value() - y_star;
            within += d.dot(&(info * d));
        }
        for s in &step.sensors {
            let d = s.fix.value() - y_star;
            within += d.dot(&(s.info * d));
        }
        (y_star, r_star, within)
    };
    let Some((posterior, nis, det_s)) = positions_update(&out.posterior, &y_star, &r_star) else {
        return Err(Error::NotPositiveDefinite {
            matrix: "innovation covariance",
            step: k,
        });
    };
    dets.push(det_s);
    // ln N(y*; m_p, S*) + ln c, the n M components' 2π at once.
    let ll = -(c::<T>((n * M) as f64 * LN_2PI) + dets.ln() + within + nis) * c(0.5);
    // As `score_or_overflow`: a fix too large to condition on.
    if !(ll + posterior.mean.sum()).is_finite() {
        return Err(overflow(k));
    }
    out.posterior = posterior;
    out.log_likelihood += ll;
    out.nis += nis + within;
    out.observed += M * n;
    Ok(Some(out))
}

/// The Joseph update of the positions (`C = [I 0]`, `S = 2 M`) with a full fix `y` of
/// covariance `r`: [`positions_update_innovation`] with `ν = y - m_p`, without its
/// finiteness flag.
#[inline(always)]
fn positions_update<T: Real, const S: usize, const M: usize>(
    prior: &Gaussian<T, S>,
    y: &SVector<T, M>,
    r: &SMatrix<T, M, M>,
) -> Option<(Gaussian<T, S>, T, ScaledDet<T>)> {
    let mut innovation = SVector::<T, M>::zeros();
    for i in 0..M {
        innovation[i] = y[i] - prior.mean[i];
    }
    positions_update_innovation(prior, &innovation, r).map(|(post, nis, det, _)| (post, nis, det))
}

/// The Joseph update of the positions (`C = [I 0]`) for the innovation `ν` of a fix of
/// covariance `r`: `crate::hot`'s `update_positions_upper` arithmetic with `r` given
/// instead of the model's: the posterior, the NIS, `det S` of `S = P_pp + r`, and
/// whether the factor's terms are finite (`true` on the closed form's path), or `None`
/// when `S` cannot be factorised. The fused step's and the EKF pseudo-fix's update
/// (`crate::hot::nonlinear`).
///
/// For `M = 2`, `S⁻¹` is the closed form of [`spd_inverse_2x2`] (one division, where
/// the factor takes two square roots and two divisions on the step's critical path):
/// `Kᵀ = S⁻¹ C P`, `NIS = νᵀ S⁻¹ ν`, `det S = s00 s11 - s01²`; when the closed form
/// does not decide, and for other `M`, the Cholesky factor's. Loops into zeroed
/// matrices, not `SMatrix::from_fn` or nalgebra's products: those were left out of line
/// in the EKF's criterion bench (issue 17, session 12).
#[allow(clippy::type_complexity)]
#[inline(always)]
pub(crate) fn positions_update_innovation<T: Real, const S: usize, const M: usize>(
    prior: &Gaussian<T, S>,
    innovation: &SVector<T, M>,
    r: &SMatrix<T, M, M>,
) -> Option<(Gaussian<T, S>, T, ScaledDet<T>, bool)> {
    if M == 2 {
        let p = &prior.cov;
        let mut s = SMatrix::<T, M, M>::zeros();
        for j in 0..M {
            for i in 0..M {
                s[(i, j)] = p[(i, j)] + r[(i, j)];
            }
        }
        if let Closed::Inverse(s_inv, det) = spd_inverse_2x2(&s) {
            let mut kt = SMatrix::<T, M, S>::zeros();
            for j in 0..S {
                for i in 0..M {
                    let mut d = T::zero();
                    for l in 0..M {
                        d += s_inv[(i, l)] * p[(l, j)];
                    }
                    kt[(i, j)] = d;
                }
            }
            let posterior = crate::hot::positions_upper_with_gain(prior, innovation, r, &kt);
            let mut nis = T::zero();
            for i in 0..M {
                let mut d = T::zero();
                for l in 0..M {
                    d += s_inv[(i, l)] * innovation[l];
                }
                nis += innovation[i] * d;
            }
            return Some((posterior, nis, det, true));
        }
    }
    let (posterior, _, _, chol) =
        crate::hot::positions_upper_from_innovation(prior, *innovation, r)?;
    let nis = chol.mahalanobis(innovation);
    let finite = (nis + chol.diagonal_sum()).is_finite();
    Some((posterior, nis, ScaledDet::of_factor(&chol), finite))
}

/// The most full sensor fixes of one step that [`combined_update`] merges.
const MAX_COMBINED: usize = 8;

/// `ln(2π)`.
const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// The update with `J` full sensor fixes at once, merged into their information-weighted
/// mean (one update instead of `J`):
///
/// ```text
/// Λ = Σ_j R_j⁻¹,   R* = Λ⁻¹,   y* = R* Σ_j R_j⁻¹ z_j
/// Π_j N(z_j; C x, R_j) = N(y*; C x, R*) · c,   c independent of x:
/// ln c = -½ [(J-1) M ln 2π + Σ_j ln det R_j - ln det R* + Σ_j (z_j - y*)ᵀ R_j⁻¹ (z_j - y*)]
/// ```
///
/// so the posterior is the update with `(y*, R*)`, the log-likelihood that update's plus
/// `ln c`, and the stacked NIS that update's plus the within-sensor quadratic form (the
/// stacked innovation's quadratic form splits so). `Ok(None)` (the caller then runs
/// the sequential updates) when a covariance cannot be factorised numerically.
fn combined_update<T: Real, const S: usize, const M: usize>(
    model: &LinearGaussian<T, S, M>,
    scratch: &mut Option<LinearGaussian<T, S, M>>,
    form: CovarianceUpdate,
    radar: &FusedUpdate<T, S>,
    sensors: &[SensorFix<T, M>],
    k: Option<usize>,
) -> Result<Option<FusedUpdate<T, S>>> {
    let eye = SMatrix::<T, M, M>::identity();
    let mut infos = [SMatrix::<T, M, M>::zeros(); MAX_COMBINED];
    let mut lambda = SMatrix::<T, M, M>::zeros();
    let mut h = nalgebra::SVector::<T, M>::zeros();
    let mut ln_det_sum = T::zero();
    let mut ok = true;
    for (slot, s) in infos.iter_mut().zip(sensors) {
        // Each R_j was checked positive definite by `SensorFix::new`.
        let Some(ch) = SmallCholesky::new(&s.cov) else {
            ok = false;
            break;
        };
        *slot = symmetrise(&ch.solve(&eye));
        lambda += *slot;
        h += *slot * s.fix.value();
        ln_det_sum += ch.ln_determinant();
    }
    // Λ is a sum of positive definite information matrices.
    let lambda = symmetrise(&lambda);
    let chl = if ok {
        SmallCholesky::new(&lambda)
    } else {
        None
    };
    let Some(chl) = chl else {
        return Ok(None);
    };
    let r_star = symmetrise(&chl.solve(&eye));
    let y_star = chl.solve(&h);
    let mut within = T::zero();
    for (info, s) in infos.iter().zip(sensors) {
        let d = s.fix.value() - y_star;
        within += d.dot(&(info * d));
    }
    let m = scratch.get_or_insert_with(|| model.clone());
    m.set_obs_cov_unchecked(&r_star);
    let u = update(m, form, &radar.posterior, &Fix::full(y_star), k)?;
    let j: T = crate::linalg::c((sensors.len() - 1) as f64 * M as f64 * LN_2PI);
    // ln det R* = -ln det Λ.
    let ln_c = -(j + ln_det_sum + chl.ln_determinant() + within) * crate::linalg::c(0.5);
    Ok(Some(FusedUpdate {
        posterior: u.posterior,
        log_likelihood: radar.log_likelihood + (u.log_likelihood + ln_c),
        nis: radar.nis + (u.nis + within),
        observed: radar.observed + u.observed * sensors.len(),
    }))
}

#[cfg(test)]
mod tests;
