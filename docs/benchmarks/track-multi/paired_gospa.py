"""Paired GOSPA of track-multi against Stone Soup over several scenes (seeds).

For each DIR (one scene of `comparison_scene DIR SEED`, then `stonesoup_compare.py DIR`),
reads `gospa_trackmulti.csv` and `gospa_stonesoup.csv` and prints, per method, each
scene's mean GOSPA for both sides, the paired difference (ours - Stone Soup) with its
standard error over the scenes, and the totals of the GOSPA parts (missed and false
target-scans, mean localisation sum of squares per scan).

Run (outside CI): python3 docs/benchmarks/track-multi/paired_gospa.py [--ours FILE] DIR [DIR ...]
(FILE: our per-scan file's name in each DIR, default gospa_trackmulti.csv). The ten scenes
of `docs/benchmarks/track-multi.md` are kept in `scenes/seed-N/`, ours under each rule:
`--ours gospa_trackmulti_confirm_3_4.csv`, `..._confirm_3_5.csv`, `..._stonesoup_rules.csv`.
"""

import csv
import math
import sys
from collections import defaultdict

HALF = 30.0**2 / 2  # c^p / 2 with c = 30 m, p = 2


def load(path):
    out = defaultdict(list)
    with open(path) as f:
        for row in csv.DictReader(f):
            out[row["method"]].append({k: float(v) for k, v in row.items() if k != "method"})
    return out


def summary(rows):
    n = len(rows)
    return (
        sum(r["distance"] for r in rows) / n,
        sum(r["missed"] for r in rows) / HALF,
        sum(r["false"] for r in rows) / HALF,
        sum(r["localisation"] for r in rows) / n,
    )


def main():
    args = sys.argv[1:]
    ours_name = "gospa_trackmulti.csv"
    if args[:1] == ["--ours"]:
        ours_name, args = args[1], args[2:]
    dirs = args
    for method in ("gnn", "jpda"):
        diffs = []
        print(f"== {method}: scene, ours, stone soup, difference; missed, false, localisation (ours / stone soup)")
        for d in dirs:
            ours, theirs = load(f"{d}/{ours_name}"), load(f"{d}/gospa_stonesoup.csv")
            if method not in ours or method not in theirs:
                continue
            a, b = summary(ours[method]), summary(theirs[method])
            diffs.append(a[0] - b[0])
            print(
                f"{d}: {a[0]:.3f} {b[0]:.3f} {a[0] - b[0]:+.3f}; "
                f"{a[1]:.0f}/{b[1]:.0f} {a[2]:.0f}/{b[2]:.0f} {a[3]:.1f}/{b[3]:.1f}"
            )
        n = len(diffs)
        if n > 1:
            mean = sum(diffs) / n
            se = math.sqrt(sum((x - mean) ** 2 for x in diffs) / (n - 1) / n)
            print(f"{method}: {n} scenes, mean difference {mean:+.3f} m, paired SE {se:.3f} m")


if __name__ == "__main__":
    main()
