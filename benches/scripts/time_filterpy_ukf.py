"""filterpy's UKF step (predict + update) on the case of benches/benches/nonlinear.rs, for
comparison with `nonlinear_step_4x2/ukf_range_bearing` (outside CI).

    /work/venv-kf/bin/python benches/scripts/time_filterpy_ukf.py

filterpy 2.0.0, numpy 2.4.6, scipy 1.17.1 (the versions of tests/data/make_radar_cases.py).
The same paper model (g = 0.1 1/s, q = 0.5, Delta = 1 s), radar at (50, -20) with sd 5 m
and 0.02 rad, the same state and fix; sigma points (1, 2, 0), redrawn before the update
as in track-core. Prints the median of 7 repeats of 2000 steps, per step.
"""

import math
import statistics
import timeit

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter
from scipy.linalg import expm


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


g, q, dt = 0.1, 0.5, 1.0
a = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, -g, 0], [0, 0, 0, -g]], float)
m = np.zeros((8, 8))
m[:4, :4] = -a
m[:4, 4:] = np.diag([0, 0, q, q])
m[4:, 4:] = a.T
e = expm(m * dt)
T = e[4:, 4:].T
Q = T @ e[:4, 4:]
Q = 0.5 * (Q + Q.T)
radar = np.array([50.0, -20.0])


def hx(x):
    dx, dy = x[0] - radar[0], x[1] - radar[1]
    return np.array([math.hypot(dx, dy), math.atan2(dy, dx)])


def residual_z(a, b):
    d = a - b
    d[1] = wrap(d[1])
    return d


def z_mean(s, w):
    return np.array([np.dot(w, s[:, 0]), math.atan2(np.dot(w, np.sin(s[:, 1])), np.dot(w, np.cos(s[:, 1])))])


pts = MerweScaledSigmaPoints(4, alpha=1.0, beta=2.0, kappa=0.0)
ukf = UnscentedKalmanFilter(4, 2, dt, hx=hx, fx=lambda x, dt: T @ x, points=pts,
                            residual_z=residual_z, z_mean_fn=z_mean)
ukf.Q = Q
ukf.R = np.diag([25.0, 0.02**2])
L = np.array([[3.0, 0, 0, 0], [0.4, 2.5, 0, 0], [0.3, 0.1, 0.8, 0], [-0.2, 0.4, 0.1, 0.6]])
x0 = np.array([-250.0, 120.0, 2.0, -8.0])
P0 = L @ L.T
z = np.array([330.0, 2.70])


def step():
    ukf.x = x0.copy()
    ukf.P = P0.copy()
    ukf.predict()
    ukf.sigmas_f = pts.sigma_points(ukf.x, ukf.P)
    ukf.update(z)


reps = [t / 2000 for t in timeit.repeat(step, number=2000, repeat=7)]
print(f"filterpy UKF step: median {statistics.median(reps) * 1e6:.1f} us")
