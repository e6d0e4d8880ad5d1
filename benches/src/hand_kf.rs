//! Copied verbatim (code unchanged; this header and the lint allowances added) from the
//! project's shared bench file `shared/bench/hand_kf.rs`, which issue 14 names as the
//! baseline of issue 2's speed targets. The benches must not read outside the
//! repository, hence the copy. Its own header follows.
//!
//! The hand-written baseline Kalman filter that the speed targets of `track-core` are
//! measured against: what an engineer writes for the 4x2 model with nalgebra's static
//! types (no validation, no lost fixes, no log-likelihood), with the 2x2 Cholesky factor
//! and its solves inlined. Copy it into the benches as the baseline and compare in one
//! run, with the same build profile for both sides.
//!
//! Measured next to `track-core` (four runs, fat LTO and one codegen unit for both sides,
//! 100 000 steps of the 2-D constant-velocity model, R = 25 I, q = 0.5, dt = 1, from a
//! broad prior), ns per predict + update: `step_joseph` 111-121, `step_struct` 80-83,
//! `step_struct_cv` 68, adskalman 0.18 `step` 129-136; `track_core::KalmanFilter::step`
//! 150-160 on the general model (1.24-1.43x `step_joseph`) and 92-104 with the paper's
//! structure detected (0.76-0.93x `step_joseph`, 1.5x `step_struct_cv`).
#![allow(
    non_snake_case,
    missing_docs,
    clippy::neg_cmp_op_on_partial_ord,
    clippy::needless_range_loop,
    clippy::missing_panics_doc
)]

use nalgebra::{Matrix2, Matrix2x4, Matrix4, Matrix4x2, Vector2, Vector4};

pub type M4 = Matrix4<f64>;
pub type M2 = Matrix2<f64>;
pub type V4 = Vector4<f64>;
pub type V2 = Vector2<f64>;

/// General dense model: any T, Q, C, R of these sizes (`Tt`, `Ct` precomputed).
#[derive(Clone, Copy)]
pub struct Model {
    pub T: M4,
    pub Tt: M4,
    pub Q: M4,
    pub C: Matrix2x4<f64>,
    pub Ct: Matrix4x2<f64>,
    pub R: M2,
}

/// The 2x2 Cholesky factor `(l11, l21, l22)`, or `None` if `s` is not positive definite.
#[inline(always)]
pub fn chol2(s: &M2) -> Option<(f64, f64, f64)> {
    let a = s[(0, 0)];
    if !(a > 0.0) {
        return None;
    }
    let l11 = a.sqrt();
    let l21 = s[(1, 0)] / l11;
    let d = s[(1, 1)] - l21 * l21;
    if !(d > 0.0) {
        return None;
    }
    Some((l11, l21, d.sqrt()))
}

/// K = B S^-1 where S = L L^T (2x2); solves K S = B row by row.
#[inline(always)]
pub fn solve_right_chol2(b: &Matrix4x2<f64>, l: (f64, f64, f64)) -> Matrix4x2<f64> {
    let (l11, l21, l22) = l;
    let i11 = 1.0 / l11;
    let i22 = 1.0 / l22;
    // S k = b (S symmetric): forward L u = b, backward L' k = u.
    let mut k = Matrix4x2::zeros();
    for r in 0..4 {
        let u0 = b[(r, 0)] * i11;
        let u1 = (b[(r, 1)] - l21 * u0) * i22;
        let k1 = u1 * i22;
        let k0 = (u0 - l21 * k1) * i11;
        k[(r, 0)] = k0;
        k[(r, 1)] = k1;
    }
    k
}

#[inline(always)]
pub fn predict(m: &Model, x: &mut V4, P: &mut M4) {
    *x = m.T * *x;
    *P = m.T * *P * m.Tt + m.Q;
}

/// General update, Joseph form. Returns false if S is not positive definite.
#[inline(always)]
pub fn update_joseph(m: &Model, x: &mut V4, P: &mut M4, z: &V2) -> bool {
    let PCt = *P * m.Ct;
    let S = m.C * PCt + m.R;
    let Some(l) = chol2(&S) else { return false };
    let K = solve_right_chol2(&PCt, l);
    let y = z - m.C * *x;
    *x += K * y;
    let IKC = M4::identity() - K * m.C;
    *P = IKC * *P * IKC.transpose() + K * m.R * K.transpose();
    true
}

#[inline(always)]
pub fn step_joseph(m: &Model, x: &mut V4, P: &mut M4, z: &V2) -> bool {
    predict(m, x, P);
    update_joseph(m, x, P, z)
}

/// Structure-exploiting update for C = [I 0]: C P C^T = P[0..2, 0..2], P C^T = P[:, 0..2];
/// standard form P -= K (C P), then symmetrised.
#[inline(always)]
pub fn update_struct(R: &M2, x: &mut V4, P: &mut M4, z: &V2) -> bool {
    let PCt: Matrix4x2<f64> = P.fixed_view::<4, 2>(0, 0).into_owned();
    let S = PCt.fixed_view::<2, 2>(0, 0) + R;
    let Some(l) = chol2(&S) else { return false };
    let K = solve_right_chol2(&PCt, l);
    let y = V2::new(z[0] - x[0], z[1] - x[1]);
    *x += K * y;
    // P - K * (C P) = P - K * PCt'
    let Pn = *P - K * PCt.transpose();
    *P = (Pn + Pn.transpose()) * 0.5;
    true
}

#[inline(always)]
pub fn step_struct(m: &Model, x: &mut V4, P: &mut M4, z: &V2) -> bool {
    predict(m, x, P);
    update_struct(&m.R, x, P, z)
}

/// Also exploits the constant-velocity T = [[I, dt I], [0, I]] in the predict.
#[inline(always)]
pub fn predict_cv(dt: f64, Q: &M4, x: &mut V4, P: &mut M4) {
    x[0] += dt * x[2];
    x[1] += dt * x[3];
    // P' = T P T': blocks A=P11, B=P12, D=P22 (P21 = B').
    // P11' = A + D*(B + B') + D^2 D22; P12' = B + D*D22; P22' = D22.
    let mut n = *P;
    for i in 0..2 {
        for j in 0..2 {
            n[(i, j)] =
                P[(i, j)] + dt * (P[(i, j + 2)] + P[(i + 2, j)]) + dt * dt * P[(i + 2, j + 2)];
            n[(i, j + 2)] = P[(i, j + 2)] + dt * P[(i + 2, j + 2)];
            n[(i + 2, j)] = P[(i + 2, j)] + dt * P[(i + 2, j + 2)];
        }
    }
    *P = n + Q;
}

#[inline(always)]
pub fn step_struct_cv(m: &Model, dt: f64, x: &mut V4, P: &mut M4, z: &V2) -> bool {
    predict_cv(dt, &m.Q, x, P);
    update_struct(&m.R, x, P, z)
}
