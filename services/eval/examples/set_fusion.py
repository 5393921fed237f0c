"""Offline test of fusing each step's served sets with an earlier step's (views from elsewhere):
every served ellipse E that overlaps an ellipse F served `lag` steps before (one holds the
other's centre, at the served scale) is replaced by the smallest ellipse of the family
lam q_E + (1 - lam) q_F <= 1, which holds E n F; an E overlapping nothing stays whole. Scored
like set_family.py: per step the relative scale r at which 95 % of V_t is covered (bisection),
the conformal r fitted on the even trials and applied to the odd ones and the other way round,
and the sum of the ellipse areas over the footprint at that r (an upper bound of the union).

    python3 set_fusion.py sets.csv [EPSILON] [LAGS] [union]      (rows of set_dump.rs)

With `union` the earlier step's ellipses join the current ones instead (no intersection).
"""
import sys

import numpy as np

from set_family import TAU, conformal, rows

LAMS = np.linspace(0.0, 1.0, 21)


def load(path):
    comps, pts, foot = rows(path)
    # Without the robot position: centres and covariances only.
    return {k: np.array(v)[:, 2:] for k, v in comps.items()}, {k: np.array(v) for k, v in pts.items()}, foot


def ellipses(c):
    """Centres [K, 2] and shape matrices Q = (tau Sigma)^-1 [K, 2, 2] of served components."""
    s = np.stack([np.stack([c[:, 2], c[:, 3]], 1), np.stack([c[:, 3], c[:, 4]], 1)], 1)
    return c[:, 0:2], np.linalg.inv(TAU * s)


def inside(q, c, x):
    d = x - c
    return float(d @ q @ d) <= 1.0


def union(cur, past):
    """The current ellipses and those served `lag` steps before, all whole."""
    out = [("whole", c, q) for c, q in zip(*cur)]
    if past is not None:
        out += [("whole", c, q) for c, q in zip(*past)]
    return out


def pieces(cur, past):
    """Per current ellipse: either ('whole', c, Q) or ('fused', centres [J, L, 2], Q [J, L, 2, 2],
    delta [J, L]) for the family members of every overlapping past ellipse."""
    out = []
    cc, qc = cur
    for i in range(len(cc)):
        if past is None:
            out.append(("whole", cc[i], qc[i]))
            continue
        cp, qp = past
        js = [j for j in range(len(cp)) if inside(qp[j], cp[j], cc[i]) or inside(qc[i], cc[i], cp[j])]
        if not js:
            out.append(("whole", cc[i], qc[i]))
            continue
        cs, qs, ds = [], [], []
        for j in js:
            q = LAMS[:, None, None] * qc[i] + (1 - LAMS)[:, None, None] * qp[j]
            b = LAMS[:, None] * (qc[i] @ cc[i]) + (1 - LAMS)[:, None] * (qp[j] @ cp[j])
            c = np.linalg.solve(q, b[..., None])[..., 0]
            d = LAMS * (cc[i] @ qc[i] @ cc[i]) + (1 - LAMS) * (cp[j] @ qp[j] @ cp[j]) - np.einsum("li,lij,lj->l", c, q, c)
            cs.append(c), qs.append(q), ds.append(d)
        out.append(("fused", np.array(cs), np.array(qs), np.array(ds)))
    return out


def evaluate(pc, x, r):
    """Fraction of samples x covered at relative scale r, and the area sum (m^2)."""
    cov = np.zeros(len(x), bool)
    area = 0.0
    for p in pc:
        if p[0] == "whole":
            _, c, q = p
            d = np.einsum("pi,ij,pj->p", x - c, q, x - c)
            cov |= d <= r
            area += np.pi * r / np.sqrt(np.linalg.det(q))
        else:
            _, c, q, dl = p
            a = np.pi * (r - dl) / np.sqrt(np.linalg.det(q))  # [J, L]
            a = np.where(r - dl > 0, a, np.inf)
            best = a.argmin(1)
            for j in range(len(c)):
                l = best[j]
                if not np.isfinite(a[j, l]):
                    continue
                d = np.einsum("pi,ij,pj->p", x - c[j, l], q[j, l], x - c[j, l])
                cov |= d <= r - dl[j, l]
                area += a[j, l]
    return cov.mean(), area


def need(pc, x):
    lo, hi = 0.02, 50.0
    if evaluate(pc, x, hi)[0] < 0.95:
        return np.inf
    for _ in range(22):
        mid = np.sqrt(lo * hi)
        if evaluate(pc, x, mid)[0] >= 0.95:
            hi = mid
        else:
            lo = mid
    return hi


def main():
    comps, pts, foot = load(sys.argv[1])
    eps = float(sys.argv[2]) if len(sys.argv) > 2 else 0.02
    lags = [int(v) for v in sys.argv[3].split(",")] if len(sys.argv) > 3 else [0, 5, 15, 40]
    combine = union if len(sys.argv) > 4 and sys.argv[4] == "union" else pieces
    keys = sorted(k for k in foot if k in comps and k in pts)
    trial = np.array([k[0] for k in keys])
    even = trial % 2 == 0
    print(f"{len(keys)} steps, {len(np.unique(trial))} trials, epsilon {eps}")
    for lag in lags:
        need_r, areas = [], []
        for k in keys:
            past = comps.get((k[0], k[1] - lag)) if lag > 0 else None
            pc = combine(ellipses(comps[k]), ellipses(past) if past is not None else None)
            n = need(pc, pts[k])
            need_r.append(n)
            areas.append(pc)
        need_r = np.array(need_r)
        cells = []
        for fit, test in ((even, ~even), (~even, even)):
            r = conformal(need_r[fit], eps)
            idx = np.nonzero(test)[0]
            ar = [evaluate(areas[i], pts[keys[i]], r)[1] / foot[keys[i]] for i in idx]
            cells.append(f"r {r:.2f} valid {(need_r[test] <= r).mean():.3f} area {np.median(ar):.2f}")
        ar1 = [evaluate(areas[i], pts[keys[i]], 1.0)[1] / foot[keys[i]] for i in range(len(keys))]
        print(f"lag {lag:3d}: at r 1 valid {(need_r <= 1).mean():.3f} area {np.median(ar1):.2f} | "
              f"fit even, test odd: {cells[0]} | fit odd, test even: {cells[1]}", flush=True)


if __name__ == "__main__":
    main()
