//! Hand-written baselines that the criterion benches compare the workspace against.
//!
//! They are what an engineer would write by hand for the paper's 4x2 model with
//! nalgebra's static sizes: no validation, no missing fixes, no structure detection.
//! [`baseline`] (nalgebra's out-of-line Cholesky and solve) gives the library's results
//! to 1e-12 relative (checked in `tests/baseline.rs`). The speed targets are measured
//! against [`hand_kf`] (the 2x2 factor inlined; issue 14): the library's general step at
//! most [`hand_kf::step_joseph`], its structured step at most [`hand_kf::step_struct_cv`]
//! (`benches/kf_hand.rs`, `docs/benchmarks/track-core.md`).

pub mod ab;
pub mod hand_kf;
pub mod planner_setup;
pub mod sensors_setup;

pub mod paper {
    //! The paper's set-up that the tracking benches share.

    use nalgebra::{Matrix4, Vector4};
    use track_core::{ContinuousModel, Gaussian, PaperModel, Result};

    /// The paper's target and radar: viscous motion (`g = 0.1` 1/s, `q = 0.5` m²/s³),
    /// a fix of both positions every second with 4 m noise per axis
    /// ([`PaperModel::position_radar`]).
    ///
    /// # Errors
    ///
    /// None for these constants; as [`PaperModel::position_radar`].
    pub fn model() -> Result<PaperModel> {
        PaperModel::position_radar(&ContinuousModel::viscous(0.1, 0.5)?, 1.0, 4.0)
    }

    /// The prior of the first state: at the origin (5 m sd), moving at `(2, 1)` m/s
    /// (2 m/s sd).
    ///
    /// # Errors
    ///
    /// None for these constants; as [`Gaussian::new`].
    pub fn prior() -> Result<Gaussian<f64, 4>> {
        Gaussian::new(
            Vector4::new(0.0, 0.0, 2.0, 1.0),
            Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 4.0, 4.0)),
        )
    }

    /// The times of `n` fixes at irregular intervals (0.5 to 2 s, a fixed pattern; the
    /// prior at `t = 0`).
    pub fn irregular_times(n: usize) -> Vec<f64> {
        (1..=n)
            .scan(0.0, |t, k| {
                *t += 0.5 + 1.5 * ((k * 37 % 11) as f64 / 10.0);
                Some(*t)
            })
            .collect()
    }

    /// The times of `n` fixes at a 1 s period with clock jitter (each interval
    /// `1 + 0.1 (u - 1/2)` s, `u` uniform from a ChaCha stream of `seed`): every interval
    /// is a floating-point value of its own, so a timestamped fit discretises each fix's
    /// interval anew at each evaluation (the prior at `t = 0`).
    pub fn jittered_times(n: usize, seed: u64) -> Vec<f64> {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .scan(0.0, |t, _| {
                let u: f64 = rng.random();
                *t += 1.0 + 0.1 * (u - 0.5);
                Some(*t)
            })
            .collect()
    }

    /// `n` fixes of the paper's target at [`jittered_times`] of `seed + 1` (all intervals
    /// distinct) simulated from `seed`, every 7th lost and every 5th missing its `y2`: the
    /// times and the fixes.
    ///
    /// # Errors
    ///
    /// None for these constants; as [`track_core::simulate`].
    pub fn jittered_lost_log(
        n: usize,
        seed: u64,
    ) -> Result<(Vec<f64>, Vec<track_core::Fix<f64, 2>>)> {
        lost_log(jittered_times(n, seed.wrapping_add(1)), seed)
    }

    /// `n` fixes of the paper's target at [`irregular_times`] simulated from `seed`,
    /// every 7th lost and every 5th missing its `y2`: the times and the fixes.
    ///
    /// # Errors
    ///
    /// None for these constants; as [`track_core::simulate`].
    pub fn irregular_lost_log(
        n: usize,
        seed: u64,
    ) -> Result<(Vec<f64>, Vec<track_core::Fix<f64, 2>>)> {
        lost_log(irregular_times(n), seed)
    }

    /// Fixes simulated at `times` from `seed`, every 7th lost and every 5th missing its
    /// `y2`.
    fn lost_log(times: Vec<f64>, seed: u64) -> Result<(Vec<f64>, Vec<track_core::Fix<f64, 2>>)> {
        use rand::SeedableRng;
        let n = times.len();
        let irregular = track_core::IrregularModel::new(
            ContinuousModel::viscous(0.1, 0.5)?,
            1.0,
            track_core::position_observation()?,
            nalgebra::Matrix2::identity() * 16.0,
        )?;
        let models = irregular.models_for_times(0.0, &times)?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut fixes = track_core::simulate(&models.as_slice(), &prior()?, n, &mut rng)?.fixes;
        for (k, f) in fixes.iter_mut().enumerate() {
            if k % 7 == 3 {
                *f = track_core::Fix::missing();
            } else if k % 5 == 1 {
                *f = track_core::Fix::partial([f.get(0), None]);
            }
        }
        Ok((times, fixes))
    }
}

pub mod baseline {
    //! The hand-written static-size Kalman filter and RTS step.

    use nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};

    /// The four matrices of a 4x2 model.
    #[derive(Debug, Clone, Copy)]
    pub struct Model {
        /// `T`.
        pub t: Matrix4<f64>,
        /// `Q`.
        pub q: Matrix4<f64>,
        /// `C`.
        pub c: Matrix2x4<f64>,
        /// `R`.
        pub r: Matrix2<f64>,
    }

    /// One predict + Joseph update: `(m, P) -> (m', P')`; `None` when `S` is not
    /// positive definite.
    #[inline]
    pub fn joseph_step(
        model: &Model,
        m: &Vector4<f64>,
        p: &Matrix4<f64>,
        y: &Vector2<f64>,
    ) -> Option<(Vector4<f64>, Matrix4<f64>)> {
        let mp = model.t * m;
        let pp = model.t * p * model.t.transpose() + model.q;
        let pct = pp * model.c.transpose();
        let s = model.c * pct + model.r;
        let chol = s.cholesky()?;
        let k = chol.solve(&pct.transpose()).transpose();
        let mn = mp + k * (y - model.c * mp);
        let l = Matrix4::identity() - k * model.c;
        let pn = l * pp * l.transpose() + k * model.r * k.transpose();
        Some((mn, pn))
    }

    /// One RTS backward step in the stable form
    /// `P_s = (I - G T) P_f (I - G T)ᵀ + G (Q + P_s') Gᵀ`, `G = P_f Tᵀ P_p⁻¹`.
    #[inline]
    pub fn rts_step(
        model: &Model,
        mf: &Vector4<f64>,
        pf: &Matrix4<f64>,
        mp: &Vector4<f64>,
        pp: &Matrix4<f64>,
        ms_next: &Vector4<f64>,
        ps_next: &Matrix4<f64>,
    ) -> Option<(Vector4<f64>, Matrix4<f64>)> {
        let chol = pp.cholesky()?;
        let g = chol.solve(&(model.t * pf)).transpose();
        let ms = mf + g * (ms_next - mp);
        let a = Matrix4::identity() - g * model.t;
        let ps = a * pf * a.transpose() + g * (model.q + ps_next) * g.transpose();
        Some((ms, ps))
    }

    /// One RTS backward step in the textbook form `P_s = P_f + G (P_s' - P_p) Gᵀ`
    /// (cheaper, and it cancels catastrophically for a tiny `R` and a huge prior).
    #[inline]
    pub fn rts_step_textbook(
        model: &Model,
        mf: &Vector4<f64>,
        pf: &Matrix4<f64>,
        mp: &Vector4<f64>,
        pp: &Matrix4<f64>,
        ms_next: &Vector4<f64>,
        ps_next: &Matrix4<f64>,
    ) -> Option<(Vector4<f64>, Matrix4<f64>)> {
        let chol = pp.cholesky()?;
        let g = chol.solve(&(model.t * pf)).transpose();
        let ms = mf + g * (ms_next - mp);
        let ps = pf + g * (ps_next - pp) * g.transpose();
        Some((ms, ps))
    }
}
