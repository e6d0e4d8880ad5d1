"""Stone Soup's GNN and JPDA trackers on the detections of `comparison_scene`.

The same model as track-multi's side: the discrete transition and process covariance of
the viscous model (g = 0.1 1/s, q = 0.5 m^2/s^3, dt = 1 s, by Van Loan's exponential), the
position radar with 5 m noise, p_detect 0.9, clutter density 5e-6 per m^2, a 99% chi-square
gate; Stone Soup's standard components: Kalman predictor and updater, PDAHypothesiser
behind a Mahalanobis DistanceGater, GNNWith2DAssignment or JPDA, MultiMeasurementInitiator
(3 points) and UpdateTimeStepsDeleter (4 scans). Scores: mean GOSPA over the scans
(c = 30 m, p = 2, alpha = 2, scipy's linear_sum_assignment), against truth.csv.

Run (outside CI): python3 -m venv /work/venv-stonesoup
  && /work/venv-stonesoup/bin/pip install stonesoup
  && /work/venv-stonesoup/bin/python docs/benchmarks/track-multi/stonesoup_compare.py DIR [gnn,jpda]
"""

import csv
import datetime
import sys
import time
from collections import defaultdict

import numpy as np
import scipy.linalg
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from stonesoup.dataassociator.neighbour import GNNWith2DAssignment
from stonesoup.dataassociator.probability import JPDA
from stonesoup.deleter.time import UpdateTimeStepsDeleter
from stonesoup.gater.distance import DistanceGater
from stonesoup.hypothesiser.probability import PDAHypothesiser
from stonesoup.initiator.simple import MultiMeasurementInitiator
from stonesoup.measures import Mahalanobis
from stonesoup.models.measurement.linear import LinearGaussian
from stonesoup.models.transition.linear import LinearGaussianTimeInvariantTransitionModel
from stonesoup.predictor.kalman import KalmanPredictor
from stonesoup.tracker.simple import MultiTargetMixtureTracker, MultiTargetTracker
from stonesoup.types.detection import Detection
from stonesoup.types.state import GaussianState
from stonesoup.updater.kalman import KalmanUpdater

DIR = sys.argv[1] if len(sys.argv) > 1 else "docs/benchmarks/track-multi"
G, Q, DT, SIGMA = 0.1, 0.5, 1.0, 5.0
PD, LAMBDA, PG = 0.9, 5e-6, 0.99
C, P = 30.0, 2.0


def discretise():
    """Van Loan (1978): T = exp(A dt), Q = int exp(A s) Sigma_B exp(A s)^T ds."""
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    a[2, 2] = a[3, 3] = -G
    sb = np.diag([0.0, 0.0, Q, Q])
    m = np.zeros((8, 8))
    m[:4, :4] = -a
    m[:4, 4:] = sb
    m[4:, 4:] = a.T
    e = scipy.linalg.expm(m * DT)
    t = e[4:, 4:].T
    qd = t @ e[:4, 4:]
    return t, (qd + qd.T) / 2


def gospa_parts(xs, ys):
    """GOSPA (alpha = 2) and its parts: localisation sum d^p, c^p/2 times missed, c^p/2 times false."""
    if len(xs) == 0 or len(ys) == 0:
        missed, false = C**P / 2 * len(xs), C**P / 2 * len(ys)
        return (missed + false) ** (1 / P), 0.0, missed, false
    d = np.linalg.norm(np.asarray(xs)[:, None, :] - np.asarray(ys)[None, :, :], axis=2)
    cost = np.minimum(d, C) ** P
    r, c = linear_sum_assignment(cost)
    pairs = d[r, c] < C
    loc = float((d[r, c][pairs] ** P).sum())
    n = int(pairs.sum())
    missed, false = C**P / 2 * (len(xs) - n), C**P / 2 * (len(ys) - n)
    return (loc + missed + false) ** (1 / P), loc, missed, false


def gospa(xs, ys):
    return gospa_parts(xs, ys)[0]


def main():
    scans = defaultdict(list)
    n_scans = 0
    with open(f"{DIR}/detections.csv") as f:
        for row in csv.DictReader(f):
            k = int(row["k"])
            n_scans = max(n_scans, k)
            if row["y1"]:
                scans[k].append((float(row["y1"]), float(row["y2"])))
    truth = defaultdict(list)
    with open(f"{DIR}/truth.csv") as f:
        for row in csv.DictReader(f):
            truth[int(row["k"])].append((float(row["p1"]), float(row["p2"])))

    t, qd = discretise()
    transition = LinearGaussianTimeInvariantTransitionModel(transition_matrix=t, covariance_matrix=qd)
    measurement = LinearGaussian(ndim_state=4, mapping=(0, 1), noise_covar=np.eye(2) * SIGMA**2)
    predictor = KalmanPredictor(transition)
    updater = KalmanUpdater(measurement)
    start = datetime.datetime(2026, 1, 1)
    times = [start + datetime.timedelta(seconds=k * DT) for k in range(n_scans + 1)]
    frames = [
        (times[k], {Detection(np.array([[x], [y]]), timestamp=times[k], measurement_model=measurement) for x, y in scans[k]})
        for k in range(1, n_scans + 1)
    ]
    prior = GaussianState(np.zeros((4, 1)), np.diag([1e6, 1e6, 4.0, 4.0]), timestamp=start)
    gate = float(np.sqrt(chi2.ppf(PG, 2)))

    def hypothesiser():
        return DistanceGater(
            PDAHypothesiser(predictor, updater, clutter_spatial_density=LAMBDA, prob_detect=PD, prob_gate=PG),
            Mahalanobis(),
            gate,
        )

    results = {}
    rows = ["method,k,distance,localisation,missed,false"]
    for name in (sys.argv[2].split(",") if len(sys.argv) > 2 else ["gnn", "jpda"]):
        assoc = GNNWith2DAssignment(hypothesiser()) if name == "gnn" else JPDA(hypothesiser())
        init_assoc = GNNWith2DAssignment(hypothesiser())
        initiator = MultiMeasurementInitiator(
            prior_state=prior,
            measurement_model=measurement,
            deleter=UpdateTimeStepsDeleter(time_steps_since_update=2),
            data_associator=init_assoc,
            updater=updater,
            min_points=3,
        )
        deleter = UpdateTimeStepsDeleter(time_steps_since_update=4)
        cls = MultiTargetTracker if name == "gnn" else MultiTargetMixtureTracker
        tracker = cls(initiator=initiator, deleter=deleter, detector=iter(frames), data_associator=assoc, updater=updater)
        clock = time.perf_counter()
        per_scan = []
        for k, (_, tracks) in enumerate(tracker, start=1):
            per_scan.append([tuple(np.asarray(tr.state_vector[:2]).ravel()) for tr in tracks])
        seconds = time.perf_counter() - clock
        mean = sum(gospa(truth[k], per_scan[k - 1]) for k in range(1, n_scans + 1)) / n_scans
        for k in range(1, n_scans + 1):
            parts = gospa_parts(truth[k], per_scan[k - 1])
            rows.append(f"{name},{k}," + ",".join(repr(float(x)) for x in parts))
        results[name] = (seconds, mean)
        with open(f"{DIR}/gospa_stonesoup.csv", "w") as f:
            f.write("\n".join(rows) + "\n")
        print(f"stonesoup {name}: {n_scans} scans in {seconds * 1e3:.1f} ms, {seconds * 1e6 / n_scans:.1f} us per scan; mean GOSPA {mean:.3f} m")


if __name__ == "__main__":
    main()
