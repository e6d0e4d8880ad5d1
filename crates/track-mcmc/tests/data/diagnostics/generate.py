"""Fixed chains and their MCMC diagnostics by ArviZ (arviz-stats 1.3.3).

Writes, next to this script:
  chains.json     the chains of every case, 17 significant digits (exact doubles)
  reference.json  R-hat, ESS and MCSE of every case by arviz-stats' array interface

Run (Python >= 3.12, which arviz-stats 1.x requires):
  python3 -m venv /work/venv-arviz
  /work/venv-arviz/bin/pip install arviz-stats==1.3.3 numpy==2.5.5 scipy==1.18.1
  /work/venv-arviz/bin/python generate.py

The Rust tests (tests/diagnostics.rs) read the two JSON files, never this script.
"""

import json
import math
import pathlib
import sys
import warnings

import numpy as np
import scipy
import arviz_stats
from arviz_stats.base import array_stats as az

HERE = pathlib.Path(__file__).resolve().parent
PROBS = [0.05, 0.25, 0.5, 0.75, 0.95]


def ar1(rng, chains, draws, rho, scale=1.0):
    """Stationary AR(1): x_t = rho x_{t-1} + sqrt(1 - rho^2) e_t, x_0 ~ N(0, 1)."""
    out = np.empty((chains, draws))
    s = math.sqrt(1.0 - rho * rho)
    for c in range(chains):
        x = rng.standard_normal()
        for t in range(draws):
            x = rho * x + s * rng.standard_normal()
            out[c, t] = x
    return scale * out


def cases():
    """(name, what it exercises, chains as a (chain, draw) array)."""
    out = []
    rng = np.random.default_rng(1)
    out.append(("iid_normal_4x200", "well-mixed iid N(0, 1)", rng.standard_normal((4, 200))))
    rng = np.random.default_rng(2)
    out.append(("ar1_rho0.9_4x500", "AR(1), rho = 0.9 (tau = 19)", ar1(rng, 4, 500, 0.9)))
    rng = np.random.default_rng(3)
    out.append(("ar1_rho0.99_4x1000", "AR(1), rho = 0.99 (tau = 199)", ar1(rng, 4, 1000, 0.99)))
    rng = np.random.default_rng(4)
    x = rng.standard_normal((4, 200)) + np.array([[0.0], [0.5], [1.0], [3.0]])
    out.append(("different_means_4x200", "chain means 0, 0.5, 1, 3: R-hat >> 1", x))
    rng = np.random.default_rng(5)
    out.append(("student_t2_4x300", "iid Student-t, 2 degrees of freedom", rng.standard_t(2, (4, 300))))
    rng = np.random.default_rng(6)
    x = rng.standard_cauchy((4, 300)) * np.array([[1.0], [1.0], [1.0], [4.0]])
    out.append(("cauchy_scale_mismatch_4x300",
                "iid Cauchy, chain 4 four times wider: only the folded R-hat sees it", x))
    rng = np.random.default_rng(7)
    out.append(("ar1_rho0.5_odd_4x201", "odd draw count: split drops the middle draw",
                ar1(rng, 4, 201, 0.5)))
    rng = np.random.default_rng(8)
    out.append(("one_chain_1x1000", "one chain, AR(1) rho = 0.3", ar1(rng, 1, 1000, 0.3)))
    rng = np.random.default_rng(9)
    x = rng.standard_normal((1, 301)) + np.linspace(0.0, 2.0, 301)
    out.append(("one_chain_trend_odd_1x301", "one chain with a trend, odd length", x))
    rng = np.random.default_rng(10)
    out.append(("poisson_ties_4x300", "discrete Poisson(2) draws: many ties",
                rng.poisson(2.0, (4, 300)).astype(float)))
    rng = np.random.default_rng(11)
    out.append(("bernoulli_4x250",
                "0/1 draws, P(1) = 0.3: the 95 % indicator is constant (ESS = N by ArviZ)",
                (rng.random((4, 250)) < 0.3).astype(float)))
    rng = np.random.default_rng(12)
    out.append(("antithetic_ar1_rho-0.7_4x250",
                "AR(1), rho = -0.7: tau = 0.18 < 1/log10(N), the ESS floor is active",
                ar1(rng, 4, 250, -0.7)))
    rng = np.random.default_rng(13)
    out.append(("short_2x7", "the shortest accepted chains, odd (split halves of 3)",
                rng.standard_normal((2, 7))))
    rng = np.random.default_rng(14)
    out.append(("random_walk_short_3x12", "short random walks: Geyer's sequence runs to the end",
                np.cumsum(rng.standard_normal((3, 12)), axis=1)))
    rng = np.random.default_rng(15)
    out.append(("lognormal_8x100", "8 chains, skewed (log-normal, sigma = 1.5)",
                np.exp(1.5 * rng.standard_normal((8, 100)))))
    return out


def num(v):
    """17 significant digits; NaN as JSON null."""
    v = float(v)
    if math.isnan(v):
        return "null"
    return format(v, ".17g")


def rhat_of(x):
    """arviz-stats' R-hat methods. The public function returns NaN for one chain (it asks
    for two); for one chain we call the same methods' bodies without that guard:
    `_rhat_rank` = max(`_rhat(_z_scale(split))`, `_rhat(abs(split - median(split)) z-scaled)`)."""
    if x.shape[0] >= 2:
        return {m: az.rhat(x, chain_axis=0, draw_axis=1, method=m)
                for m in ["rank", "z_scale", "folded", "split", "identity"]}
    s = az._split_chains(x)
    bulk = az._rhat(az._z_scale(s))
    folded = az._rhat(az._z_scale(abs(s - np.median(s))))
    return {"rank": max(bulk, folded), "z_scale": bulk, "folded": az._rhat(az._z_fold(s)),
            "split": az._rhat(s), "identity": az._rhat(x)}


def main():
    # One chain: the non-split R-hat's between-chain variance of one mean is NaN (numpy
    # warns "degrees of freedom <= 0"); that NaN is the reference value.
    warnings.filterwarnings("ignore", category=RuntimeWarning)
    chains_out, ref_out = [], []
    for name, what, x in cases():
        x = np.asarray(x, dtype=float)
        rows = ",\n".join("      [" + ", ".join(num(v) for v in c) + "]" for c in x)
        chains_out.append(f'    {{"name": "{name}", "what": "{what}",\n'
                          f'     "chains": [\n{rows}\n     ]}}')
        r = rhat_of(x)
        ess = {m: az.ess(x, chain_axis=0, draw_axis=1, method=m)
               for m in ["bulk", "mean", "sd", "identity"]}
        ess["tail"] = az.ess(x, chain_axis=0, draw_axis=1, method="tail", prob=(0.05, 0.95))
        mcse = {m: az.mcse(x, chain_axis=0, draw_axis=1, method=m) for m in ["mean", "sd"]}
        essq = [az.ess(x, chain_axis=0, draw_axis=1, method="quantile", prob=p) for p in PROBS]
        mcseq = [az.mcse(x, chain_axis=0, draw_axis=1, method="quantile", prob=p) for p in PROBS]
        fields = [("mean", np.mean(x)), ("sd", np.std(x, ddof=1))]
        fields += [(f"rhat_{m}", v) for m, v in r.items()]
        fields += [(f"ess_{m}", v) for m, v in ess.items()]
        fields += [(f"mcse_{m}", v) for m, v in mcse.items()]
        body = ",\n".join(f'     "{k}": {num(v)}' for k, v in fields)
        body += ',\n     "ess_quantile": [' + ", ".join(num(v) for v in essq) + "]"
        body += ',\n     "mcse_quantile": [' + ", ".join(num(v) for v in mcseq) + "]"
        ref_out.append(f'    {{"name": "{name}",\n{body}}}')
    (HERE / "chains.json").write_text(
        '{\n  "generator": "generate.py, numpy.random.default_rng(seed) per case, numpy '
        + np.__version__ + '",\n  "layout": "chains[chain][draw]",\n  "cases": [\n'
        + ",\n".join(chains_out) + "\n  ]\n}\n")
    (HERE / "reference.json").write_text(
        '{\n  "implementation": "arviz-stats ' + arviz_stats.__version__ + " (numpy "
        + np.__version__ + ", scipy " + scipy.__version__ + ", Python "
        + sys.version.split()[0] + ')",\n'
        '  "calls": "arviz_stats.base.array_stats.{rhat,ess,mcse}(x, chain_axis=0, draw_axis=1, '
        'method=M[, prob=P]); ess tail with prob=(0.05, 0.95); one chain: R-hat from the '
        'methods\' bodies (the public function needs 2 chains)",\n'
        '  "quantile_probs": [' + ", ".join(num(p) for p in PROBS) + '],\n'
        '  "cases": [\n' + ",\n".join(ref_out) + "\n  ]\n}\n")


if __name__ == "__main__":
    main()
