"""What one covariance scale costs, and whether anything a step shows tells its need, on the
rows of `set_dump` (see set_dump.rs). A step's need is the scale its served sets need to hold
95 % of V_t (1 = valid as served). Prints, for one dump:

- the one-scale conformal area (epsilon 0.02 and 0.03; fitted on even trials and tested on odd
  ones and the other way round) against each step at its own need (no calibration does better);
- the need and the area by what V_t holds (one or two obstacles, a small footprint: the chair
  alone);
- the need by how much of the largest visible obstacle the map holds (its samples within
  0.16 m of an occupied cell; truth, which no provider has) and a Mondrian calibration on that
  fraction (one scale per bin), an upper bound for any feature that tracks it;
- how the need of a step follows the need of the steps before it (lag correlation of log need).

    python3 need_structure.py sets.csv
"""
import collections
import sys

import numpy as np

from set_family import TAU, conformal, rows

HALF, CELLS = 5.0, 128  # the arena and the default grid


def mapped(cells, p):
    """Whether each point lies within two cells (0.16 m) of an occupied cell."""
    grid = np.zeros((CELLS + 4, CELLS + 4), bool)
    if len(cells):
        ij = np.clip(((np.asarray(cells) + HALF) / (2 * HALF) * CELLS).astype(int), 0, CELLS - 1) + 2
        for di in range(-2, 3):
            for dj in range(-2, 3):
                grid[ij[:, 1] + dj, ij[:, 0] + di] = True
    ij = np.clip(((p + HALF) / (2 * HALF) * CELLS).astype(int), 0, CELLS - 1) + 2
    return grid[ij[:, 1], ij[:, 0]]


def steps_of(path):
    cells = collections.defaultdict(list)
    comps, pts, foot = rows(path, cells, labelled=True)
    out = []
    for key in foot:
        if key not in comps or key not in pts:
            continue
        c, p = np.array(comps[key]), np.array(pts[key])
        mu = c[:, 2:4]
        s = np.stack([np.stack([c[:, 4], c[:, 5]], 1), np.stack([c[:, 5], c[:, 6]], 1)], 1)
        dx = p[:, None, :2] - mu[None]
        d2 = np.einsum("pki,kij,pkj->pk", dx, np.linalg.inv(s), dx).min(1) / TAU
        area = (np.pi * TAU * np.sqrt(np.linalg.det(s))).sum() / foot[key]
        obstacles = p[:, 2].astype(int)
        largest = np.bincount(obstacles).argmax()
        held = mapped(cells[key], p[obstacles == largest, :2]).mean()
        out.append((key[0], key[1], np.quantile(d2, 0.95), area, len(np.unique(obstacles)), foot[key], held))
    return np.array(out)


def halves(need, area, even, scale_of):
    """valid share / area median on each half, with the scales fitted on the other."""
    out = []
    for fit, test in ((even, ~even), (~even, even)):
        scale = scale_of(fit)
        out.append(f"{(need[test] <= scale[test]).mean():.3f} / {np.median((area * scale)[test]):.2f}")
    return "  |  ".join(out)


def main():
    r = steps_of(sys.argv[1])
    trial, step, need, area, nobs, foot, held = r.T
    even = trial.astype(int) % 2 == 0
    print(f"{len(r)} steps of {len(np.unique(trial))} trials; need q50 {np.median(need):.2f}, "
          f"q90 {np.quantile(need, 0.9):.2f}, q98 {np.quantile(need, 0.98):.2f}")
    for eps in (0.02, 0.03):
        c = conformal(need, eps)
        one = halves(need, area, even, lambda fit: np.full(len(need), conformal(need[fit], eps)))
        print(f"one scale at epsilon {eps}: {c:.3f}, area median {np.median(area * c):.2f}; "
              f"even -> odd | odd -> even (valid / area): {one}")
    print(f"each step at its own need: area median {np.median(area * need):.2f}")
    c = conformal(need, 0.02)
    print("by what V_t holds (share of steps, area median at the one scale, need q50 / q98):")
    for name, sel in (("one obstacle, footprint >= 1 m^2", (nobs == 1) & (foot >= 1)),
                      ("one obstacle, footprint < 1 m^2", (nobs == 1) & (foot < 1)),
                      ("two or more", nobs >= 2)):
        if sel.any():
            print(f"  {name:34s} {sel.mean():.2f}  {np.median(area[sel] * c):6.2f}  "
                  f"{np.median(need[sel]):.2f} / {np.quantile(need[sel], 0.98):.2f}")
    hard = need >= np.quantile(need, 0.98)
    print("by the share of the largest obstacle the map holds (steps, need q50 / q98, share of the hardest 2 %):")
    for lo, hi in ((0, 0.3), (0.3, 0.5), (0.5, 0.7), (0.7, 0.85), (0.85, 1.01)):
        sel = (held >= lo) & (held < hi)
        if sel.any():
            print(f"  {lo:.2f}-{hi:.2f}: {sel.sum():5d}  {np.median(need[sel]):.2f} / "
                  f"{np.quantile(need[sel], 0.98):.2f}  {(hard & sel).sum() / hard.sum():.2f}")
    for edges in ([0.5], [0.3, 0.7], [0.3, 0.5, 0.85]):
        b = np.searchsorted(edges, held)

        def per_bin(fit, b=b, n=len(edges) + 1):
            scale = np.zeros(len(need))
            for i in range(n):
                scale[b == i] = conformal(need[fit & (b == i)], 0.02)
            return scale

        print(f"Mondrian on that share, edges {edges} (valid / area): {halves(need, area, even, per_bin)}")
    by = {(int(t), int(s)): n for t, s, n in zip(trial, step, need)}
    lags = []
    for lag in (1, 5, 20):
        pairs = np.array([(by[(t, s - lag)], n) for (t, s), n in by.items() if (t, s - lag) in by])
        lags.append(f"lag {lag}: {np.corrcoef(np.log(pairs.T))[0, 1]:.2f}")
    print("correlation of log need with the steps before: " + ", ".join(lags))


if __name__ == "__main__":
    main()
