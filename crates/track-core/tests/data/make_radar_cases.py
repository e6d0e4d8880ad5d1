"""Reference outputs of the EKF, IEKF and UKF with their smoothers on a range-bearing
radar, from filterpy (EKF, UKF, their RTS smoothers) and an independent numpy IEKF.

Pinned: Python 3.11.7, filterpy==2.0.0, numpy==2.4.6, scipy==1.17.1.

    /work/venv-kf/bin/python crates/track-core/tests/data/make_radar_cases.py

writes radar_cut.json and radar_close.json next to this script (see README.md, "Range-bearing
radar cases"). Conventions (those of DESIGN.md and track-core):

- state x = (p1, p2, v1, v2); x_0 ~ N(m0, P0) is never observed; x_k = T x_{k-1} + w_k,
  y_k = h(x_k) + v_k for k = 1..n; T and Q by Van Loan (scipy.linalg.expm) of the viscous
  model; h(x) = (range, bearing) from the radar at `radar`, bearing = atan2(dy, dx) in
  (-pi, pi]; R = diag(range_std^2, bearing_std^2).
- innovations and sigma-point residuals of the bearing wrapped into (-pi, pi]; the
  sigma-point mean of the bearing is the circular mean atan2(sum w sin, sum w cos).
- UKF: filterpy's MerweScaledSigmaPoints (the lower Cholesky factor's columns, as the
  rows of scipy's upper factor), but the sigma points are redrawn from the predicted
  (m, P) before each update (filterpy reuses the propagated points of the previous
  posterior, which leave out Q): `ukf.sigmas_f = points.sigma_points(ukf.x, ukf.P)`.
- lost components: a whole lost fix is a prediction only; a partial fix is an update with
  the observed rows only (reduced hx, Jacobian, R and residual).
- log-likelihood terms: ln N(nu; 0, S) of the observed components (scipy), from filterpy's
  own innovation and S after each update.
- smoothers: the UKF's unscented RTS smoother (filterpy UKF.rts_smoother) over x_0..x_n,
  the EKF's and IEKF's extended RTS smoother (filterpy KalmanFilter.rts_smoother with
  F = T, since the dynamics are linear).
"""

import json
import math
import os
import sys

import filterpy
import numpy as np
import scipy
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter, MerweScaledSigmaPoints
from filterpy.kalman import UnscentedKalmanFilter
from scipy.linalg import expm
from scipy.stats import multivariate_normal

HERE = os.path.dirname(os.path.abspath(__file__))


def wrap(a):
    """Into (-pi, pi]."""
    w = a - 2 * math.pi * math.ceil((a - math.pi) / (2 * math.pi))
    if w <= -math.pi:
        w += 2 * math.pi
    return w


def van_loan(g, q, dt):
    a = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, -g, 0], [0, 0, 0, -g]], float)
    sb = np.diag([0, 0, q, q]).astype(float)
    m = np.zeros((8, 8))
    m[:4, :4] = -a
    m[:4, 4:] = sb
    m[4:, 4:] = a.T
    e = expm(m * dt)
    t = e[4:, 4:].T
    qd = t @ e[:4, 4:]
    return t, 0.5 * (qd + qd.T)


class Radar:
    def __init__(self, pos, range_std, bearing_std):
        self.pos = np.asarray(pos, float)
        self.R = np.diag([range_std**2, bearing_std**2])

    def h(self, x):
        dx, dy = x[0] - self.pos[0], x[1] - self.pos[1]
        return np.array([math.hypot(dx, dy), wrap(math.atan2(dy, dx))])

    def jac(self, x):
        dx, dy = x[0] - self.pos[0], x[1] - self.pos[1]
        r2 = dx * dx + dy * dy
        r = math.sqrt(r2)
        return np.array([[dx / r, dy / r, 0, 0], [-dy / r2, dx / r2, 0, 0]])


def rows(obs):
    return [i for i in range(2) if obs[i] is not None]


def residual_for(rs):
    def res(a, b):
        d = np.asarray(a, float) - np.asarray(b, float)
        for j, i in enumerate(rs):
            if i == 1:
                d[j] = wrap(d[j])
        return d

    return res


def mean_for(rs):
    def mean(sigmas, wm):
        out = np.zeros(len(rs))
        for j, i in enumerate(rs):
            if i == 1:
                out[j] = wrap(
                    math.atan2(np.sum(wm * np.sin(sigmas[:, j])), np.sum(wm * np.cos(sigmas[:, j])))
                )
            else:
                out[j] = np.sum(wm * sigmas[:, j])
        return out

    return mean


def loglik(nu, s):
    return float(multivariate_normal.logpdf(nu, mean=np.zeros(len(nu)), cov=s))


def run_ekf(case, radar, t, q):
    ekf = ExtendedKalmanFilter(dim_x=4, dim_z=2)
    ekf.x = np.array(case["m0"], float)
    ekf.P = np.array(case["P0"], float)
    ekf.F, ekf.Q, ekf.R = t, q, radar.R
    pm, pc, fm, fc, ll = [], [], [], [], []
    for y in case["measurements"]:
        ekf.predict()
        pm.append(ekf.x.copy())
        pc.append(ekf.P.copy())
        rs = rows(y)
        if rs:
            z = np.array([y[i] for i in rs])
            ekf.update(
                z,
                lambda x: radar.jac(x)[rs, :],
                lambda x: radar.h(x)[rs],
                R=radar.R[np.ix_(rs, rs)],
                residual=residual_for(rs),
            )
            ll.append(loglik(ekf.y, ekf.S))
        else:
            ll.append(0.0)
        fm.append(ekf.x.copy())
        fc.append(ekf.P.copy())
    return pm, pc, fm, fc, ll


def run_iekf(case, radar, max_iter, tol):
    """Iterated EKF (Bell and Cathey 1993), the Gauss-Newton iteration on the posterior
    mode, written independently of the Rust code from the equations."""
    t, q = np.array(case["T"]), np.array(case["Q"])
    m, p = np.array(case["m0"], float), np.array(case["P0"], float)
    pm, pc, fm, fc, ll, iters = [], [], [], [], [], []
    for y in case["measurements"]:
        m = t @ m
        p = t @ p @ t.T + q
        pm.append(m.copy())
        pc.append(p.copy())
        rs = rows(y)
        if not rs:
            fm.append(m.copy())
            fc.append(p.copy())
            ll.append(0.0)
            iters.append(0)
            continue
        z = np.array([y[i] for i in rs])
        res = residual_for(rs)
        r = radar.R[np.ix_(rs, rs)]
        x = m.copy()
        for it in range(max_iter):
            hj = radar.jac(x)[rs, :]
            nu = res(z, radar.h(x)[rs]) - hj @ (m - x)
            s = hj @ p @ hj.T + r
            k = np.linalg.solve(s, hj @ p).T
            x_new = m + k @ nu
            done = np.max(np.abs(x_new - x)) <= tol * max(1.0, np.max(np.abs(x)))
            x = x_new
            if done:
                break
        iters.append(it + 1)
        a = np.eye(4) - k @ hj
        p = a @ p @ a.T + k @ r @ k.T
        m = x
        ll.append(loglik(nu, s))
        fm.append(m.copy())
        fc.append(p.copy())
    return pm, pc, fm, fc, ll, iters


def run_ukf(case, radar, t, q, alpha, beta, kappa):
    points = MerweScaledSigmaPoints(4, alpha=alpha, beta=beta, kappa=kappa)
    ukf = UnscentedKalmanFilter(
        dim_x=4, dim_z=2, dt=1.0, hx=radar.h, fx=lambda x, dt: t @ x, points=points
    )
    ukf.x = np.array(case["m0"], float)
    ukf.P = np.array(case["P0"], float)
    ukf.Q, ukf.R = q, radar.R
    pm, pc, fm, fc, ll = [], [], [], [], []
    for y in case["measurements"]:
        ukf.predict()
        pm.append(ukf.x.copy())
        pc.append(ukf.P.copy())
        rs = rows(y)
        if rs:
            ukf.sigmas_f = points.sigma_points(ukf.x, ukf.P)
            ukf.residual_z = residual_for(rs)
            ukf.z_mean = mean_for(rs)
            ukf.update(
                np.array([y[i] for i in rs]),
                R=radar.R[np.ix_(rs, rs)],
                hx=lambda x: radar.h(x)[rs],
            )
            ll.append(loglik(ukf.y, ukf.S))
        fm.append(ukf.x.copy())
        fc.append(ukf.P.copy())
        if not rs:
            ll.append(0.0)
    xs = np.array([case["m0"]] + fm)
    ps = np.array([case["P0"]] + fc)
    sm, sc, _ = ukf.rts_smoother(xs, ps, Qs=[q] * len(xs), dts=[1.0] * len(xs))
    return pm, pc, fm, fc, ll, sm, sc


def rts(case, t, q, fm, fc):
    kf = KalmanFilter(dim_x=4, dim_z=2)
    xs = np.array([case["m0"]] + fm)
    ps = np.array([case["P0"]] + fc)
    sm, sc, _, _ = kf.rts_smoother(xs, ps, Fs=[t] * len(xs), Qs=[q] * len(xs))
    return sm, sc


def lst(a):
    return np.asarray(a).tolist()


def make(name, seed, radar_pos, rel0, vel, n, lost, ukf_params):
    g, q_psd, dt = 0.05, 0.5, 1.0
    range_std, bearing_std = 5.0, 0.02
    t, q = van_loan(g, q_psd, dt)
    radar = Radar(radar_pos, range_std, bearing_std)
    rng = np.random.default_rng(seed)
    x = np.array([radar_pos[0] + rel0[0], radar_pos[1] + rel0[1], vel[0], vel[1]], float)
    x0 = x.copy()
    # Q is positive definite for g >= 0, dt > 0.
    lq = np.linalg.cholesky(q)
    states, meas = [], []
    for k in range(1, n + 1):
        x = t @ x + lq @ rng.standard_normal(4)
        z = radar.h(x) + np.array([range_std, bearing_std]) * rng.standard_normal(2)
        z[1] = wrap(z[1])
        states.append(x.copy())
        y = [float(z[0]), float(z[1])]
        for i in lost.get(k, []):
            y[i] = None
        meas.append(y)
    p0 = np.diag([400.0, 400.0, 4.0, 4.0])
    m0 = x0 + np.array([15.0, -10.0, 1.0, -0.5])
    case = {
        "seed": seed,
        "g": g,
        "q": q_psd,
        "dt": dt,
        "n": n,
        "T": lst(t),
        "Q": lst(q),
        "radar": list(radar_pos),
        "range_std": range_std,
        "bearing_std": bearing_std,
        "m0": lst(m0),
        "P0": lst(p0),
        "x0_true": lst(x0),
        "states": lst(states),
        "measurements": meas,
        "lost": {str(k): v for k, v in lost.items()},
        "versions": {
            "python": sys.version.split()[0],
            "filterpy": filterpy.__version__,
            "numpy": np.__version__,
            "scipy": scipy.__version__,
        },
    }
    pm, pc, fm, fc, ll = run_ekf(case, radar, t, q)
    sm, sc = rts(case, t, q, fm, fc)
    case["ekf"] = {
        "predicted_means": lst(pm), "predicted_covs": lst(pc),
        "filtered_means": lst(fm), "filtered_covs": lst(fc),
        "loglik_terms": ll, "loglik": float(sum(ll)),
        "smoothed_means": lst(sm), "smoothed_covs": lst(sc),
    }
    max_iter, tol = 20, 1e-10
    pm, pc, fm, fc, ll, iters = run_iekf(case, radar, max_iter, tol)
    sm, sc = rts(case, t, q, fm, fc)
    case["iekf"] = {
        "max_iterations": max_iter, "tolerance": tol, "iterations": iters,
        "predicted_means": lst(pm), "predicted_covs": lst(pc),
        "filtered_means": lst(fm), "filtered_covs": lst(fc),
        "loglik_terms": ll, "loglik": float(sum(ll)),
        "smoothed_means": lst(sm), "smoothed_covs": lst(sc),
    }
    case["ukf"] = []
    for alpha, beta, kappa in ukf_params:
        pm, pc, fm, fc, ll, sm, sc = run_ukf(case, radar, t, q, alpha, beta, kappa)
        case["ukf"].append({
            "alpha": alpha, "beta": beta, "kappa": kappa,
            "predicted_means": lst(pm), "predicted_covs": lst(pc),
            "filtered_means": lst(fm), "filtered_covs": lst(fc),
            "loglik_terms": ll, "loglik": float(sum(ll)),
            "smoothed_means": lst(sm), "smoothed_covs": lst(sc),
        })
    # Where the bearing crosses the cut and where the UKF's sigma bearings straddle it.
    case["true_bearings"] = [float(radar.h(s)[1]) for s in states]
    with open(os.path.join(HERE, name), "w") as f:
        json.dump(case, f, indent=None)
        f.write("\n")
    b = np.array(case["true_bearings"])
    print(name, "bearing range", b.min(), b.max(),
          "min range", min(radar.h(s)[0] for s in states),
          "iekf iterations", max(iters), "ekf loglik", case["ekf"]["loglik"],
          "ukf loglik", [u["loglik"] for u in case["ukf"]])


if __name__ == "__main__":
    # The target crosses the bearing cut (+-pi) behind the radar, about 300 m away, with
    # whole and partial losses, some near the cut.
    make(
        "radar_cut.json", 17, (50.0, -20.0), (-300.0, 80.0), (2.0, -8.0), 40,
        {5: [0, 1], 10: [0], 15: [1], 19: [0], 21: [1], 30: [0], 40: [1]},
        [(1.0, 2.0, 0.0), (0.5, 2.0, 1.0)],
    )
    # The target passes about 20 m from the radar: strongly nonlinear.
    make(
        "radar_close.json", 23, (0.0, 0.0), (-200.0, 60.0), (10.0, -1.0), 40,
        {3: [0, 1], 18: [1], 22: [0]},
        [(1.0, 2.0, 0.0), (0.3, 2.0, 0.5)],
    )
