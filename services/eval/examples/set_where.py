"""Where the served area and the invalid steps sit, on the rows of `set_dump` (session 20).

Per step with V_t: the union area of the served 95 % ellipses (5 cm grid, clipped to the arena)
over the footprint, all of it and only the components holding a V_t sample ("on view": the rest
serve obstacles the map remembers out of view, or false boxes), split by footprint size (under
0.8 m^2 is a chair alone). Then each step's need (the scale, relative to the one served, at
which 95 % of V_t is covered; <= 1 is valid as served), its quantiles, and which obstacle
(large: at least 0.4 of the step's samples) the invalid steps miss.

    cargo run --release -p gmipc-eval --example set_dump -- MODEL SCENARIO SEED TRIALS > sets.csv
    python3 set_where.py sets.csv          (needs numpy)
"""
import collections
import sys

import numpy as np

TAU = 5.991464547107979
C, P, F = collections.defaultdict(list), collections.defaultdict(list), {}
for line in open(sys.argv[1]):
    f = line.rstrip().split(",")
    if f[0] not in "CPF":
        continue
    key = (int(f[1]), int(f[2]))
    if f[0] == "C":
        C[key].append([float(x) for x in f[3:]])
    elif f[0] == "P":
        P[key].append([float(f[3]), float(f[4]), int(f[5])])
    else:
        F[key] = float(f[3])

h = 0.05
xs = np.arange(-5 + h / 2, 5, h)
G = np.stack([a.ravel() for a in np.meshgrid(xs, xs)], 1)
rows = []
for key in sorted(F):
    if key not in P:
        continue
    p = np.array(P[key])
    obs = p[:, 2].astype(int)
    if key not in C:
        rows.append((F[key], 0.0, 0.0, np.inf, np.inf, np.inf))
        continue
    c = np.array(C[key])
    mu = c[:, 2:4]
    S = np.stack([np.stack([c[:, 4], c[:, 5]], 1), np.stack([c[:, 5], c[:, 6]], 1)], 1)
    inv = np.linalg.inv(S)
    d = p[:, None, :2] - mu[None]
    d2 = np.einsum("pki,kij,pkj->pk", d, inv, d)
    on = (d2 <= TAU).any(0)
    inside, inside_on = np.zeros(len(G), bool), np.zeros(len(G), bool)
    for k in range(len(mu)):
        r = np.sqrt(TAU * np.linalg.eigvalsh(S[k]).max())
        box = np.where((np.abs(G[:, 0] - mu[k, 0]) <= r) & (np.abs(G[:, 1] - mu[k, 1]) <= r))[0]
        g = G[box] - mu[k]
        hit = box[np.einsum("pi,ij,pj->p", g, inv[k], g) <= TAU]
        inside[hit] = True
        if on[k]:
            inside_on[hit] = True
    need = d2.min(1) / TAU
    per = {o: np.quantile(need[obs == o], 0.95) for o in np.unique(obs)}
    large = [o for o in per if (obs == o).sum() >= 0.4 * len(obs)]
    rows.append((F[key], inside.sum() * h * h / F[key], inside_on.sum() * h * h / F[key], np.quantile(need, 0.95),
                 max([per[o] for o in large] or [0.0]), max([per[o] for o in per if o not in large] or [0.0])))
r = np.array(rows)
print("steps %d: area ratio median %.2f, on view %.2f; off-view share of the summed union %.3f"
      % (len(r), np.median(r[:, 1]), np.median(r[:, 2]), 1 - r[:, 2].sum() / r[:, 1].sum()))
for name, sel in (("footprint < 0.8", r[:, 0] < 0.8), ("0.8-3", (r[:, 0] >= 0.8) & (r[:, 0] < 3)), (">= 3", r[:, 0] >= 3)):
    if sel.any():
        print("  %-16s %.3f of steps: median %.2f, on view %.2f" % (name, sel.mean(), np.median(r[sel, 1]), np.median(r[sel, 2])))
q = np.quantile(r[:, 3], [0.5, 0.9, 0.97, 0.985])
bad = r[:, 3] > 1
print("need q50 %.2f q90 %.2f q97 %.2f q98.5 %.2f; valid %.3f; invalid %d: the large obstacle missed in %d, a small one in %d"
      % (*q, 1 - bad.mean(), bad.sum(), (r[bad, 4] > 1).sum(), (r[bad, 5] > 1).sum()))
