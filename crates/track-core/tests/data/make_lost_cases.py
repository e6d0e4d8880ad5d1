#!/usr/bin/env python3
"""Reference cases with lost fixes and irregular intervals for tests/reference.rs.

Writes lost_whole.json, lost_partial.json and irregular.json next to this script.

Exact versions used to generate the committed files (Python 3.11.7, in a venv):

    pip install filterpy==2.0.0 statsmodels==0.15.0 numpy==2.4.6 scipy==1.17.1

Run: /work/venv-kf/bin/python crates/track-core/tests/data/make_lost_cases.py

Oracles (see README.md in this folder):
- lost_whole.json (whole fixes lost, regular interval): filterpy's KalmanFilter
  (predict / update(None), Joseph update) and rts_smoother give the predicted,
  filtered and smoothed moments; statsmodels' KalmanSmoother (NaN observations) gives the
  log-likelihood terms (filterpy's own log_likelihood is not 0 after update(None)), and
  its moments are asserted equal to filterpy's.
- lost_partial.json and irregular.json (one component of some fixes lost): the dense
  joint Gaussian of (x_0..x_n, observed y components), built and conditioned in numpy
  here; statsmodels (per-component NaN, time-varying matrices for the irregular case) is
  asserted to agree.
Every cross-check is asserted below to 1e-10 relative to the largest entry of the
compared matrix (max(1, max |a_ij|)), so a generated file is two oracles' agreement.
"""

import json
import math
import os

import numpy as np
import scipy
import scipy.linalg
import filterpy
import statsmodels
from filterpy.kalman import KalmanFilter, rts_smoother
from statsmodels.tsa.statespace.kalman_smoother import KalmanSmoother

HERE = os.path.dirname(os.path.abspath(__file__))
CROSS_TOL = 1e-10
LN2PI = math.log(2.0 * math.pi)


def model_matrices(g, q):
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    a[2, 2] = a[3, 3] = -g
    sigma_b = np.diag([0.0, 0.0, q, q])
    return a, sigma_b


def van_loan(a, sigma_b, dt):
    """T = exp(A dt), Q = int_0^dt exp(A s) Sigma_B exp(A s)^T ds (Van Loan 1978)."""
    s = a.shape[0]
    m = np.zeros((2 * s, 2 * s))
    m[:s, :s] = -a
    m[:s, s:] = sigma_b
    m[s:, s:] = a.T
    e = scipy.linalg.expm(m * dt)
    t = e[s:, s:].T
    q = t @ e[:s, s:]
    return t, 0.5 * (q + q.T)


def closed_form(g, q, dt):
    """The closed-form T and Q of the viscous (g > 0) or uniform (g = 0) model."""
    if g == 0.0:
        a, b = dt, 1.0
        qpp, qpv, qvv = q * dt**3 / 3.0, q * dt**2 / 2.0, q * dt
    else:
        e = math.exp(-g * dt)
        a, b = (1.0 - e) / g, e
        qvv = q * (1.0 - e * e) / (2.0 * g)
        qpv = q * (1.0 - e) ** 2 / (2.0 * g * g)
        qpp = q / g**2 * (dt - 2.0 * (1.0 - e) / g + (1.0 - e * e) / (2.0 * g))
    t = np.eye(4)
    t[0, 2] = t[1, 3] = a
    t[2, 2] = t[3, 3] = b
    qm = np.zeros((4, 4))
    for i in range(2):
        qm[i, i] = qpp
        qm[i, i + 2] = qm[i + 2, i] = qpv
        qm[i + 2, i + 2] = qvv
    return t, qm


def scaled_diff(a, b):
    a, b = np.asarray(a), np.asarray(b)
    scale = max(1.0, np.abs(a).max(), np.abs(b).max())
    return float(np.abs(a - b).max() / scale)


WORST = {}


def assert_close(a, b, what):
    d = scaled_diff(a, b)
    assert d <= CROSS_TOL, f"{what}: oracles differ by {d:e}"
    case = what.split()[0]
    WORST[case] = max(WORST.get(case, 0.0), d)


def sym(m):
    return 0.5 * (m + m.T)


def simulate(rng, ts, qs, m0, p0, r, n):
    x = rng.multivariate_normal(m0, p0)
    x0 = x.copy()
    states, meas = [], []
    for k in range(n):
        x = ts[k] @ x + rng.multivariate_normal(np.zeros(4), qs[k])
        states.append(x.copy())
        meas.append(x[:2] + r * rng.standard_normal(2))
    return x0, np.array(states), np.array(meas)


def statsmodels_run(ys, ts, qs, m0, p0, r):
    """statsmodels' filter and smoother; its prior is that of x_1 (T_1 m0, T_1 P0 T_1' + Q_1)."""
    n = len(ys)
    ks = KalmanSmoother(k_endog=2, k_states=4, k_posdef=4)
    ks.bind(np.array([[np.nan if v is None else v for v in y] for y in ys]))
    ks["design"] = np.eye(2, 4)
    ks["obs_cov"] = r * r * np.eye(2)
    ks["selection"] = np.eye(4)
    # transition[..., t] carries state t to t + 1 (0-based measured states): T_{t+2} here.
    trans = np.stack([ts[min(t + 1, n - 1)] for t in range(n)], axis=2)
    qcov = np.stack([qs[min(t + 1, n - 1)] for t in range(n)], axis=2)
    ks["transition"] = trans
    ks["state_cov"] = qcov
    ks.initialize_known(ts[0] @ m0, ts[0] @ p0 @ ts[0].T + qs[0])
    ks.tolerance = 0.0  # no steady-state shortcut
    res = ks.smooth()
    return {
        "predicted_means": res.predicted_state[:, :n].T,
        "predicted_covs": np.moveaxis(res.predicted_state_cov[:, :, :n], 2, 0),
        "filtered_means": res.filtered_state.T,
        "filtered_covs": np.moveaxis(res.filtered_state_cov, 2, 0),
        "smoothed_means": res.smoothed_state.T,
        "smoothed_covs": np.moveaxis(res.smoothed_state_cov, 2, 0),
        "loglik_terms": np.array(res.llf_obs),
        "loglik": float(res.llf),
    }


def filterpy_run(ys, ts, qs, m0, p0, r):
    """filterpy from the prior of x_0; rts_smoother over (x_0, x_1|1, ..., x_n|n)."""
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.x = m0.reshape(4, 1).copy()
    kf.P = p0.copy()
    kf.H = np.eye(2, 4)
    kf.R = r * r * np.eye(2)
    pm, pc, fm, fc = [], [], [], []
    for k, y in enumerate(ys):
        kf.predict(F=ts[k], Q=qs[k])
        pm.append(kf.x.ravel().copy())
        pc.append(kf.P.copy())
        if y[0] is None:
            kf.update(None)
        else:
            kf.update(np.array(y, dtype=float).reshape(2, 1))
        fm.append(kf.x.ravel().copy())
        fc.append(kf.P.copy())
    xs = np.vstack([m0, np.array(fm)])
    ps = np.stack([p0] + fc)
    # rts_smoother uses Fs[k], Qs[k] to predict k + 1 from k.
    fs = [ts[k] for k in range(len(ys))] + [ts[-1]]
    qq = [qs[k] for k in range(len(ys))] + [qs[-1]]
    sm, sc, _, _ = rts_smoother(xs, ps, Fs=fs, Qs=qq)
    return {
        "predicted_means": np.array(pm),
        "predicted_covs": np.array(pc),
        "filtered_means": np.array(fm),
        "filtered_covs": np.array(fc),
        "smoothed_means": sm[1:],
        "smoothed_covs": sc[1:],
        "smoothed_x0_mean": sm[0],
        "smoothed_x0_cov": sc[0],
    }


def dense_run(ys, ts, qs, m0, p0, r):
    """The dense joint Gaussian of (x_0..x_n, observed y components), conditioned."""
    n = len(ys)
    s = 4
    nx = s * (n + 1)
    # Prior moments of x_{0:n}: Cov(x_k, x_j) = T_k Cov(x_{k-1}, x_j) (j < k).
    mu = np.zeros(nx)
    sx = np.zeros((nx, nx))
    mu[:s] = m0
    sx[:s, :s] = p0
    for k in range(1, n + 1):
        t = ts[k - 1]
        cur, prev = slice(s * k, s * k + s), slice(s * (k - 1), s * k)
        mu[cur] = t @ mu[prev]
        sx[cur, : s * k] = t @ sx[prev, : s * k]
        sx[: s * k, cur] = sx[cur, : s * k].T
        sx[cur, cur] = t @ sx[prev, prev] @ t.T + qs[k - 1]
    # Observed components: y = C x_k + v, v ~ N(0, r^2 I).
    obs = []  # (step k, component a)
    yv = []
    for k, y in enumerate(ys, start=1):
        for a in range(2):
            if y[a] is not None:
                obs.append((k, a))
                yv.append(y[a])
    rows = [s * k + a for (k, a) in obs]
    yv = np.array(yv)
    ny = len(obs)
    sxy = sx[:, rows]  # Cov(x, y)
    syy = sx[np.ix_(rows, rows)] + r * r * np.eye(ny)
    my = mu[rows]

    def condition(upto, k):
        """x_k | y_{1:upto}."""
        sel = [i for i, (kk, _) in enumerate(obs) if kk <= upto]
        xs = slice(s * k, s * k + s)
        mean, cov = mu[xs].copy(), sx[xs, xs].copy()
        if sel:
            ch = scipy.linalg.cho_factor(syy[np.ix_(sel, sel)], lower=True)
            b = sxy[xs, sel]
            mean = mean + b @ scipy.linalg.cho_solve(ch, yv[sel] - my[sel])
            cov = cov - b @ scipy.linalg.cho_solve(ch, b.T)
        return mean, sym(cov)

    def log_marginal(sel):
        """ln N(y_sel; mu_sel, Syy_sel)."""
        if not sel:
            return 0.0
        ch = scipy.linalg.cho_factor(syy[np.ix_(sel, sel)], lower=True)
        res = yv[sel] - my[sel]
        quad = res @ scipy.linalg.cho_solve(ch, res)
        logdet = 2.0 * np.log(np.diag(ch[0])).sum()
        return -0.5 * (len(sel) * LN2PI + logdet + quad)

    pred = [condition(k - 1, k) for k in range(1, n + 1)]
    filt = [condition(k, k) for k in range(1, n + 1)]
    smooth = [condition(n, k) for k in range(0, n + 1)]
    # ln p(y_k | y_{1:k-1}) = ln p(y_{1:k}) - ln p(y_{1:k-1}), each from the joint.
    cum = [0.0]
    for k in range(1, n + 1):
        cum.append(log_marginal([i for i, (kk, _) in enumerate(obs) if kk <= k]))
    terms = np.diff(np.array(cum))
    # The per-step term directly as a conditional density (no differencing), to check.
    for k in range(1, n + 1):
        sel_k = [i for i, (kk, _) in enumerate(obs) if kk == k]
        if not sel_k:
            assert terms[k - 1] == 0.0 or abs(terms[k - 1]) < 1e-9
            terms[k - 1] = 0.0
            continue
        m, p = pred[k - 1]
        comps = [obs[i][1] for i in sel_k]
        sk = p[np.ix_(comps, comps)] + r * r * np.eye(len(comps))
        res = yv[sel_k] - m[comps]
        ch = scipy.linalg.cho_factor(sk, lower=True)
        direct = -0.5 * (
            len(comps) * LN2PI
            + 2.0 * np.log(np.diag(ch[0])).sum()
            + res @ scipy.linalg.cho_solve(ch, res)
        )
        assert abs(direct - terms[k - 1]) <= 1e-9 * max(1.0, abs(direct)), (k, direct)
        terms[k - 1] = direct
    return {
        "predicted_means": np.array([m for m, _ in pred]),
        "predicted_covs": np.array([c for _, c in pred]),
        "filtered_means": np.array([m for m, _ in filt]),
        "filtered_covs": np.array([c for _, c in filt]),
        "smoothed_means": np.array([m for m, _ in smooth[1:]]),
        "smoothed_covs": np.array([c for _, c in smooth[1:]]),
        "smoothed_x0_mean": smooth[0][0],
        "smoothed_x0_cov": smooth[0][1],
        "loglik_terms": terms,
        "loglik": float(cum[-1]),
    }


def forecast(last_mean, last_cov, t, q, horizon=5):
    means, covs, ymeans, ycovs = [], [], [], []
    m, p = last_mean, last_cov
    for _ in range(horizon):
        m = t @ m
        p = sym(t @ p @ t.T + q)
        means.append(m)
        covs.append(p)
        ymeans.append(m[:2])
        ycovs.append(p[:2, :2])
    return means, covs, ymeans, ycovs


def tolist(x):
    return np.asarray(x).tolist()


def write_case(name, description, g, q, r, dts, ys, states, x0, m0, p0, ref, seed, extra, with_forecast=True):
    n = len(ys)
    a, sigma_b = model_matrices(g, q)
    ts = [van_loan(a, sigma_b, dt)[0] for dt in dts]
    qs = [van_loan(a, sigma_b, dt)[1] for dt in dts]
    gap_t = max(scaled_diff(closed_form(g, q, dt)[0], t) for dt, t in zip(dts, ts))
    gap_q = max(scaled_diff(closed_form(g, q, dt)[1], qq) for dt, qq in zip(dts, qs))
    assert gap_t < 1e-12 and gap_q < 1e-12, (gap_t, gap_q)
    reference = {k: tolist(v) if not isinstance(v, (float, str)) else v for k, v in ref.items()}
    if with_forecast:
        # x_{n+h|n} over the (regular) interval: prediction from x_{n|n}.
        fm, fc, fym, fyc = forecast(ref["filtered_means"][-1], ref["filtered_covs"][-1], ts[-1], qs[-1])
        reference["forecast"] = {
            "h": list(range(1, 6)),
            "means": tolist(fm),
            "covs": tolist(fc),
            "y_means": tolist(fym),
            "y_covs": tolist(fyc),
        }
    data = {
        "name": name,
        "description": description,
        "generator": "make_lost_cases.py",
        "versions": {
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "filterpy": filterpy.__version__,
            "statsmodels": statsmodels.__version__,
        },
        "g": g,
        "q": q,
        "r": r,
        "n": n,
        "seed": seed,
        "A": tolist(a),
        "SigmaB": tolist(sigma_b),
        "C": tolist(np.eye(2, 4)),
        "R": tolist(r * r * np.eye(2)),
        "m0": tolist(m0),
        "P0": tolist(p0),
        "vanloan_vs_closed_form_max_scaled_diff": {"T": gap_t, "Q": gap_q},
        "x0_true": tolist(x0),
        "states": tolist(states),
        "measurements": [None if y[0] is None and y[1] is None else list(y) for y in ys],
        "n_observed": sum(1 for y in ys if y[0] is not None or y[1] is not None),
        "n_partial": sum(1 for y in ys if (y[0] is None) != (y[1] is None)),
        "reference": reference,
        **extra,
    }
    with open(os.path.join(HERE, name), "w") as f:
        json.dump(data, f, indent=1)
        f.write("\n")
    print(
        f"{name}: n = {n}, observed {data['n_observed']}, partial {data['n_partial']}, "
        f"oracles agree to {WORST[name.split('.')[0]]:.1e} (scaled)"
    )


def losses(rng, n, whole, partial, runs=()):
    """Fix pattern: 'full', 'lost', 'no1' (y1 lost), 'no2' (y2 lost)."""
    pattern = []
    for _ in range(n):
        u = rng.random()
        if u < whole:
            pattern.append("lost")
        elif u < whole + partial / 2:
            pattern.append("no1")
        elif u < whole + partial:
            pattern.append("no2")
        else:
            pattern.append("full")
    for k, kind in runs:
        pattern[k - 1] = kind
    return pattern


def apply(pattern, meas):
    out = []
    for kind, y in zip(pattern, meas):
        y1, y2 = float(y[0]), float(y[1])
        out.append(
            {
                "full": (y1, y2),
                "lost": (None, None),
                "no1": (None, y2),
                "no2": (y1, None),
            }[kind]
        )
    return out


def main():
    m0 = np.array([0.0, 0.0, 2.0, 1.0])
    p0 = np.diag([100.0, 100.0, 4.0, 4.0])

    # 1. Whole fixes lost, the paper's uniform motion (g = 0) at 1 s: the first fix, an
    # outage of 20 fixes, 15 % at random, and the last three.
    seed = 2001
    rng = np.random.default_rng(seed)
    g, q, r, dt, n = 0.0, 0.5, 5.0, 1.0, 300
    a, sb = model_matrices(g, q)
    t, qq = van_loan(a, sb, dt)
    ts, qs = [t] * n, [qq] * n
    x0, states, meas = simulate(rng, ts, qs, m0, p0, r, n)
    runs = [(1, "lost")] + [(k, "lost") for k in range(41, 61)] + [(n - 2, "lost"), (n - 1, "lost"), (n, "lost")]
    ys = apply(losses(rng, n, 0.15, 0.0, runs), meas)
    fp = filterpy_run(ys, ts, qs, m0, p0, r)
    sm = statsmodels_run(ys, ts, qs, m0, p0, r)
    for key in ["predicted_means", "predicted_covs", "filtered_means", "filtered_covs", "smoothed_means", "smoothed_covs"]:
        for k in range(n):
            assert_close(fp[key][k], sm[key][k], f"lost_whole {key} {k + 1}")
    # The terms again from filterpy's predicted moments: ln N(y_k; C m, C P C' + R), 0 if lost.
    terms = np.zeros(n)
    for k, y in enumerate(ys):
        if y[0] is not None:
            m, p = fp["predicted_means"][k], fp["predicted_covs"][k]
            sk = p[:2, :2] + r * r * np.eye(2)
            res = np.array(y) - m[:2]
            terms[k] = -0.5 * (2 * LN2PI + np.log(np.linalg.det(sk)) + res @ np.linalg.solve(sk, res))
    assert_close(terms, sm["loglik_terms"], "lost_whole loglik terms")
    ref = dict(fp)
    ref["loglik_terms"] = sm["loglik_terms"]
    ref["loglik"] = sm["loglik"]
    ref["method"] = (
        "filterpy 2.0.0 KalmanFilter (predict, update / update(None)) and rts_smoother for "
        "the moments; statsmodels 0.15.0 KalmanSmoother (NaN observations, tolerance 0) for "
        "the log-likelihood, its moments asserted equal to filterpy's to 1e-10"
    )
    write_case(
        "lost_whole.json",
        "uniform motion (g = 0), whole fixes lost: the first, k = 41..60, the last three, 15% at random",
        g, q, r, [dt] * n, ys, states, x0, m0, p0, ref, seed, {"Delta": dt},
    )

    # 2. One component of some fixes lost (and whole fixes), viscous drag at 0.5 s.
    seed = 2002
    rng = np.random.default_rng(seed)
    g, q, r, dt, n = 0.3, 2.0, 3.0, 0.5, 120
    a, sb = model_matrices(g, q)
    t, qq = van_loan(a, sb, dt)
    ts, qs = [t] * n, [qq] * n
    x0, states, meas = simulate(rng, ts, qs, m0, p0, r, n)
    runs = [(1, "no2"), (2, "no1"), (30, "no1"), (31, "no1"), (32, "no1"), (33, "lost"), (n - 1, "no1"), (n, "no2")]
    ys = apply(losses(rng, n, 0.1, 0.3, runs), meas)
    dense = dense_run(ys, ts, qs, m0, p0, r)
    sm = statsmodels_run(ys, ts, qs, m0, p0, r)
    for key in ["predicted_means", "predicted_covs", "filtered_means", "filtered_covs", "smoothed_means", "smoothed_covs"]:
        for k in range(n):
            assert_close(dense[key][k], sm[key][k], f"lost_partial {key} {k + 1}")
    assert_close(dense["loglik_terms"], sm["loglik_terms"], "lost_partial loglik terms")
    assert_close([dense["loglik"]], [sm["loglik"]], "lost_partial loglik")
    dense["method"] = (
        "dense joint Gaussian of (x_0..x_n, observed y components) conditioned in numpy "
        "(Cholesky); statsmodels 0.15.0 (per-component NaN) asserted equal to 1e-10"
    )
    write_case(
        "lost_partial.json",
        "viscous drag, one component lost in 30% of the fixes (and 10% whole), runs of y1 lost at k = 30..32",
        g, q, r, [dt] * n, ys, states, x0, m0, p0, dense, seed, {"Delta": dt},
    )

    # 3. Irregular intervals (0.2 .. 2.5 s), whole and partial losses, viscous drag.
    seed = 2003
    rng = np.random.default_rng(seed)
    g, q, r, n = 0.15, 0.7, 4.0, 100
    t0 = 10.0
    times = t0 + np.cumsum(rng.uniform(0.2, 2.5, size=n))
    # A fix 1e-3 s after the previous one (a near-duplicate radar return).
    times[49] = times[48] + 1e-3
    times[50:] = times[49] + np.cumsum(rng.uniform(0.2, 2.5, size=n - 50))
    times = [float(v) for v in times]
    prev = [t0] + times[:-1]
    dts = [tk - tp for tk, tp in zip(times, prev)]
    a, sb = model_matrices(g, q)
    ts = [van_loan(a, sb, d)[0] for d in dts]
    qs = [van_loan(a, sb, d)[1] for d in dts]
    x0, states, meas = simulate(rng, ts, qs, m0, p0, r, n)
    runs = [(1, "no1"), (50, "no2"), (n, "lost")]
    ys = apply(losses(rng, n, 0.1, 0.25, runs), meas)
    dense = dense_run(ys, ts, qs, m0, p0, r)
    sm = statsmodels_run(ys, ts, qs, m0, p0, r)
    for key in ["predicted_means", "predicted_covs", "filtered_means", "filtered_covs", "smoothed_means", "smoothed_covs"]:
        for k in range(n):
            assert_close(dense[key][k], sm[key][k], f"irregular {key} {k + 1}")
    assert_close(dense["loglik_terms"], sm["loglik_terms"], "irregular loglik terms")
    assert_close([dense["loglik"]], [sm["loglik"]], "irregular loglik")
    dense["method"] = (
        "per-interval Van Loan (scipy.linalg.expm, checked against the closed form); dense "
        "joint Gaussian conditioned in numpy; statsmodels 0.15.0 (time-varying transition "
        "and state_cov, per-component NaN) asserted equal to 1e-10"
    )
    write_case(
        "irregular.json",
        "viscous drag, fixes at irregular times (0.2..2.5 s apart, one 1 ms apart), whole and partial losses, the last fix lost",
        g, q, r, dts, ys, states, x0, m0, p0, dense, seed,
        {
            "t0": t0,
            "times": times,
            "intervals": dts,
            "transitions": [tolist(m) for m in ts],
            "process_covs": [tolist(m) for m in qs],
        },
        with_forecast=False,
    )


if __name__ == "__main__":
    main()
