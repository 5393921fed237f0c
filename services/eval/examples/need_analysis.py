"""Reads need_dump's CSV and prints what RESULTS.md's "Locally adaptive scores" quotes: how the
steps' needed scale spreads, how much of it trials disagree on (even against odd trials), what
steps with an unperceived obstacle add, and the served area per step when components off the
camera's axis get a larger share of the scale (a Mondrian-style split of the score).

    python3 need_analysis.py need.csv [more.csv ...]   (needs numpy)
"""
import collections
import csv
import sys

import numpy as np


def steps_of(path):
    steps = collections.OrderedDict()
    for row in csv.DictReader(open(path)):
        steps.setdefault((row["trial"], row["step"]), []).append({k: float(v) for k, v in row.items()})
    return list(steps.values())


def served(steps, share, q=0.975, least=0.25):
    """The conformal scale (q-quantile of the step scores, each component's need divided by its
    share) and the median and mean served component area per step at that scale."""
    scores, areas = [], []
    for s in steps:
        comps = [c for c in s if c["weight"] >= least]
        g = [share(c) for c in comps]
        scores.append(max([c["need95"] / w for c, w in zip(comps, g) if c["nsamp"] >= 5] or [0.0]))
        areas.append(sum(w * c["area"] for c, w in zip(comps, g)))
    scale = np.quantile(scores, q)
    return scale, np.median(scale * np.array(areas)), np.mean(scale * np.array(areas))


for path in sys.argv[1:]:
    steps = steps_of(path)
    first = np.array([[s[0]["step_need95"], s[0]["unperceived"], s[0]["step_need95_perceived"]] for s in steps])
    trials = sorted({s[0]["trial"] for s in steps})
    even = [s for s in steps if trials.index(s[0]["trial"]) % 2 == 0]
    odd = [s for s in steps if trials.index(s[0]["trial"]) % 2 == 1]
    print(f"{path}: {len(trials)} trials, {len(steps)} steps with a perceived map and V_t")
    print("  step need (95 % of V_t) at q50/q90/q97.5/q99:", np.round(np.quantile(first[:, 0], [0.5, 0.9, 0.975, 0.99]), 3))
    perceived = first[~np.isnan(first[:, 2]), 2]
    print("  same, perceived obstacles only:              ", np.round(np.quantile(perceived, [0.5, 0.9, 0.975, 0.99]), 3))
    print(f"  steps with an unperceived visible obstacle: {100 * (first[:, 1] > 0).mean():.1f} %")
    for name, share in [("one scale", lambda c: 1.0)] + [
        (f"|bearing|>{th} x{k}", (lambda th, k: lambda c: k if abs(c["bearing"]) > th else 1.0)(th, k))
        for th in (0.5, 0.8)
        for k in (1.5, 2.0)
    ]:
        a, b = served(even, share), served(odd, share)
        print(f"  {name:16s} even trials: scale {a[0]:.3f} area median {a[1]:.2f} | odd: scale {b[0]:.3f} area median {b[1]:.2f}")
