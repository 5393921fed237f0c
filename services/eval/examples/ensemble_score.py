"""Offline score of serving several model files as one set (session 22): route_dump CSVs (every
FILE's components per cluster) -> per step the files' components combined (`union`: all of them;
`unionbigT`: those of trace > T; `unioncap8`: the 8 largest; `mean` / `mm`: grouped by mean per
cluster and averaged, `mm` adding the spread of the means; `votemm`: groups of at least half the
files; `maxsel`: per cluster the file with the largest ellipses), one scale calibrated on CAL at
epsilon 0.015 and miss 0.008 (as route_score.py), then valid % / inclusion / area-ratio median
on each EVAL.

python3 ensemble_score.py CAL.csv EVAL1.csv,EVAL2.csv [FILES:HOW,...]   e.g. "0:mean,0+1+2:union"

FILE@T in route_dump serves a file under symmetry T of the arena (test-time augmentation)."""
import sys, collections, numpy as np
from route_score import TAU, area, calibrate, load, needs


def combine(st, files, how, scales):
    """-> list of (mx,my,xx,xy,yy)."""
    by = collections.defaultdict(list)
    for f, j, mx, my, xx, xy, yy, w in st['comps']:
        if f in files:
            s = scales[f]
            by[j].append((f, np.array([mx, my]), np.array([[xx * s, xy * s], [xy * s, yy * s]])))
    out = []
    for j, cs in by.items():
        if how == 'union':
            out += [(m[0], m[1], S[0, 0], S[0, 1], S[1, 1]) for _, m, S in cs]
            continue
        if how == 'unioncap8': how_ = 'unionbig'
        if how.startswith('unionbig') or how == 'unioncap8':
            thr = float(how[8:]) if how.startswith('unionbig') and how[8:] else 0.02
            big = [(m[0], m[1], S[0, 0], S[0, 1], S[1, 1]) for _, m, S in cs if S[0, 0] + S[1, 1] > thr]
            out += big
            continue
        if how == 'maxsel':
            per = collections.defaultdict(list)
            for f, m, S in cs: per[f].append((m, S))
            f = max(per, key=lambda f: sum(np.sqrt(max(np.linalg.det(S), 0)) for _, S in per[f]))
            out += [(m[0], m[1], S[0, 0], S[0, 1], S[1, 1]) for m, S in per[f]]
            continue
        groups = []  # each: list of (f, m, S)
        for f, m, S in cs:
            best, bd = None, 1e9
            for g in groups:
                if any(ff == f for ff, _, _ in g): continue
                d = np.linalg.norm(np.mean([mm for _, mm, _ in g], axis=0) - m)
                if d < bd: best, bd = g, d
            if best is not None and bd < 1.0: best.append((f, m, S))
            else: groups.append([(f, m, S)])
        for g in groups:
            if how.startswith('vote') and len(g) < len(files) / 2: continue
            M = np.array([m for _, m, _ in g]); mu = M.mean(axis=0)
            S = np.mean([S for _, _, S in g], axis=0)
            if how.endswith('mm'):
                D = M - mu; S = S + D.T @ D / len(g)
            out.append((mu[0], mu[1], S[0, 0], S[0, 1], S[1, 1]))
    if how == 'unioncap8':
        out.sort(key=lambda c: -(c[2] * c[4] - c[3] ** 2))
        out = out[:8]
    return out


def score(cal, evs, files, how, scales):
    rows = []; miss_rows = []
    for st in cal:
        nd = needs(st, combine(st, files, how, scales))
        if nd is None: continue
        rows.append(np.sort(nd)[int(np.ceil(0.95 * len(nd))) - 1]); miss_rows.append(nd)
    c, c1, c2 = calibrate(np.array(rows), miss_rows)
    res = []
    for ev in evs:
        val = []; inc = []; ratios = []
        for i, st in enumerate(ev):
            comps = combine(st, files, how, scales); nd = needs(st, comps)
            if nd is None: val.append(False); inc.append(0.0); continue
            fr = (nd <= c).mean(); inc.append(fr); val.append(fr >= 0.95)
            if i % 3 == 0: ratios.append(area(comps, c) / st['foot'])
        res.append((100 * np.mean(val), np.mean(inc), np.median(ratios)))
    return c, res


if __name__ == '__main__':
    cal = load(sys.argv[1]); evs = [load(p) for p in sys.argv[2].split(',')]
    nfiles = 1 + max(c[0] for st in cal for c in st['comps'])
    scales = [1.0] * nfiles
    configs = [([f], 'mean') for f in range(nfiles)]
    everyone = list(range(nfiles))
    configs += [(everyone, h) for h in ['mean', 'mm', 'votemm', 'union']]
    if len(sys.argv) > 3:
        configs = [(list(map(int, c.split(':')[0].split('+'))), c.split(':')[1]) for c in sys.argv[3].split(',')]
    for files, how in configs:
        c, res = score(cal, evs, files, how, scales)
        cells = '  '.join(f"{v:.1f}% {i:.4f} {a:.2f}" for v, i, a in res)
        print(f"{'+'.join(map(str, files)):12s} {how:7s} x{c:.3f}  {cells}", flush=True)
