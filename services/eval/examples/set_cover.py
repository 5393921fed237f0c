"""Does an observable score predict a step's need? Offline, on the rows of `set_dump` (with its
M rows, the occupied map cells). For each step, the need is the scale (relative to the one
served) at which 95 % of V_t is covered; the observable is the same for the perceived cells
(quantile q of their scales), which a provider could compute at serving time. Normalised
conformal: the scale becomes c * max(floor, observable)^power, c fitted on the even trials and
applied to the odd ones, and the other way round. Area as in set_family.py (the sum of the 95 %
ellipse areas over the footprint of V_t, for comparing rows only).

    python3 set_cover.py sets.csv [EPSILON]      (numpy)
"""
import collections
import sys

import numpy as np

from set_family import TAU, conformal, rows


def load(path):
    """(key, components, V_t samples, map cells, footprint area) per step with all four."""
    cells = collections.defaultdict(list)
    comps, pts, foot = rows(path, cells)
    keys = [k for k in foot if k in comps and k in pts and k in cells]
    return [(k, np.array(comps[k]), np.array(pts[k]), np.array(cells[k]), foot[k]) for k in keys]


def scales(c, points):
    """The scale each point needs to lie in the nearest served 95 % ellipse."""
    mu = c[:, 2:4]
    s = np.stack([np.stack([c[:, 4], c[:, 5]], 1), np.stack([c[:, 5], c[:, 6]], 1)], 1)
    dx = points[:, None, :] - mu[None]
    return np.einsum("pki,kij,pkj->pk", dx, np.linalg.inv(s), dx).min(1) / TAU


def main():
    steps, eps = load(sys.argv[1]), float(sys.argv[2]) if len(sys.argv) > 2 else 0.02
    even = np.array([s[0][0] % 2 == 0 for s in steps])
    trial = np.array([s[0][0] for s in steps])
    need = np.array([np.quantile(scales(c, p), 0.95) for _, c, p, _, _ in steps])
    area = np.array([(np.pi * TAU * np.sqrt(c[:, 4] * c[:, 6] - c[:, 5] ** 2)).sum() / f for _, c, _, _, f in steps])
    qs = [0.5, 0.8, 0.9, 0.95, 1.0]
    obs = np.array([np.quantile(scales(c, m), qs) for _, c, _, m, _ in steps])
    print(f"{len(steps)} steps, {len(np.unique(trial))} trials, epsilon {eps}")
    for i, q in enumerate(qs):
        r = np.corrcoef(np.log(need), np.log(np.maximum(obs[:, i], 1e-3)))[0, 1]
        print(f"cells' q{q}: median {np.median(obs[:, i]):.2f}, correlation of the logs with the need {r:.2f}")

    def row(name, g):
        cells = []
        for fit, test in ((even, ~even), (~even, even)):
            c = conformal(need[fit] / g[fit], eps)
            cells.append(f"valid {(need[test] <= c * g[test]).mean():.3f} area {np.median(area[test] * c * g[test]):.2f}")
        print(f"{name:28s} fit even, test odd: {cells[0]} | fit odd, test even: {cells[1]}")

    row("one scale", np.ones(len(steps)))
    for i, q in enumerate(qs):
        for floor in (0.3, 0.6, 1.0):
            for power in (0.5, 1.0):
                row(f"q{q} floor {floor} power {power}", np.maximum(floor, obs[:, i]) ** power)


if __name__ == "__main__":
    main()
