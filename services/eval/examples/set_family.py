"""Score other ways to enlarge the served sets than one covariance scale, offline, on the rows
of `set_dump` (see set_dump.rs). For each family member the conformal scale is fitted on the
even trials and applied to the odd ones, and the other way round (a rule fitted on some trials
has to hold on others). Area is the sum of the 95 % ellipse areas over the footprint of V_t
(an upper bound of the union, not clipped: for comparing rows only).

    python3 set_family.py sets.csv [EPSILON]
"""
import collections
import sys

import numpy as np

TAU = 5.991464547107979  # chi2_2(0.95)


def rows(path, cells=None, labelled=False):
    """set_dump's rows per (trial, step): components (rx, ry, mx, my, xx, xy, yy), V_t samples
    (x, y, and the obstacle's index when `labelled`) and the footprint area; the map cells (x, y)
    into `cells` when given a dict of lists."""
    comps, pts, foot = collections.defaultdict(list), collections.defaultdict(list), {}
    for line in open(path):
        f = line.rstrip().split(",")
        key = (int(f[1]), int(f[2]))
        if f[0] == "C":
            comps[key].append([float(x) for x in f[3:]])
        elif f[0] == "P":
            pts[key].append([float(f[3]), float(f[4])] + ([int(f[5])] if labelled else []))
        elif f[0] == "M" and cells is not None:
            cells[key].append([float(f[3]), float(f[4])])
        elif f[0] == "F":
            foot[key] = float(f[3])
    return comps, pts, foot


def load(path):
    comps, pts, foot = rows(path)
    return [(k, np.array(comps[k]), np.array(pts[k]), foot[k]) for k in foot if k in comps and k in pts]


def transform(c, stretch, shift, margin, power):
    """Stretch by `stretch` along the ray from the robot, move the mean `shift` standard
    deviations away from the robot, add `margin`^2 to both variances, scale each component by
    (area / 5 m^2)^-power."""
    r, mu = c[:, 0:2], c[:, 2:4]
    s = np.stack([np.stack([c[:, 4], c[:, 5]], 1), np.stack([c[:, 5], c[:, 6]], 1)], 1)
    u = mu - r
    u /= np.linalg.norm(u, axis=1, keepdims=True) + 1e-9
    sa = np.sqrt(np.einsum("ni,nij,nj->n", u, s, u))
    a = np.eye(2)[None] + (stretch - 1) * np.einsum("ni,nj->nij", u, u)
    s = a @ s @ a + margin**2 * np.eye(2)[None]
    area = np.pi * TAU * np.sqrt(np.linalg.det(s))
    s = s * ((area / 5.0) ** (-power))[:, None, None]
    return mu + (shift * sa)[:, None] * u, s


def score(step, **family):
    _, c, p, foot = step
    mu, s = transform(c, **family)
    dx = p[:, None, :] - mu[None]
    d2 = np.einsum("pki,kij,pkj->pk", dx, np.linalg.inv(s), dx).min(1) / TAU
    return np.quantile(d2, 0.95), (np.pi * TAU * np.sqrt(np.linalg.det(s))).sum() / foot


def conformal(scores, eps):
    s = np.sort(scores)
    return s[min(int(np.ceil((len(s) + 1) * (1 - eps))), len(s)) - 1]


def main():
    steps = load(sys.argv[1])
    eps = float(sys.argv[2]) if len(sys.argv) > 2 else 0.025
    trial = np.array([s[0][0] for s in steps])
    even = trial % 2 == 0
    base = dict(stretch=1.0, shift=0.0, margin=0.0, power=0.0)
    sc, ar = map(np.array, zip(*(score(s, **base) for s in steps)))
    print(f"{len(steps)} steps, {len(np.unique(trial))} trials, epsilon {eps}")
    print(f"one scale, all trials: area median {np.median(ar * conformal(sc, eps)):.2f}")
    print(f"each step at its own need (no calibration can do better): {np.median(sc * ar):.2f}")
    per_trial = np.zeros(len(steps))
    for t in np.unique(trial):
        per_trial[trial == t] = np.quantile(sc[trial == t], 1 - eps)
    print(f"each trial at its own {1 - eps:.3f} quantile: {np.median(per_trial * ar):.2f}")
    members = [("one scale", base)]
    members += [(f"stretch {k} shift {d}", dict(base, stretch=k, shift=d)) for k in (0.75, 1.5, 2.0, 3.0) for d in (0.0, 0.5, 1.0)]
    members += [(f"margin {m} m", dict(base, margin=m)) for m in (0.1, 0.2, 0.3, 0.5)]
    members += [(f"power {b}", dict(base, power=b)) for b in (-0.5, -0.25, 0.25, 0.5)]
    for name, fam in members:
        sc, ar = map(np.array, zip(*(score(s, **fam) for s in steps)))
        cells = []
        for fit, test in ((even, ~even), (~even, even)):
            c = conformal(sc[fit], eps)
            cells.append(f"valid {(sc[test] <= c).mean():.3f} area {np.median(ar[test] * c):.2f}")
        print(f"{name:24s} fit even, test odd: {cells[0]} | fit odd, test even: {cells[1]}")


if __name__ == "__main__":
    main()
