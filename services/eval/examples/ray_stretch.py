"""Offline test of a calibrated stretch along the ray from the robot (session 22): each served
component's covariance stretched by `a` along the unit vector from the robot to its mean, and its
mean pushed away from the robot by b sigma along it, then one scale calibrated as
ensemble_score.py does. Scores one FILE of route_dump CSVs.

python3 ray_stretch.py CAL.csv EVAL1.csv,EVAL2.csv FILE "1:0,1.3:0,1:0.3"   (a:b pairs)"""
import sys, collections, numpy as np
import ensemble_score as ens
def load(path):
    steps = ens.load(path); robot = {}
    for line in open(path):
        if line[0] == 'R':
            r = line.split(','); robot[(int(r[1]), int(r[2]))] = (float(r[3]), float(r[4]))
    for st in steps: st['robot'] = robot[st['key']]
    return steps
def transform(st, f, a, b):
    out = []; rx, ry = st['robot']
    for ff, j, mx, my, xx, xy, yy, w in st['comps']:
        if ff != f: continue
        u = np.array([mx - rx, my - ry]); n = np.linalg.norm(u)
        u = u / n if n > 1e-6 else np.array([1.0, 0.0])
        S = np.array([[xx, xy], [xy, yy]])
        A = np.eye(2) + (a - 1) * np.outer(u, u)
        S2 = A @ S @ A.T
        sig = np.sqrt(u @ S @ u)
        m = np.array([mx, my]) + b * sig * u
        out.append((m[0], m[1], S2[0, 0], S2[0, 1], S2[1, 1]))
    return out
def run(cal, evs, f, a, b):
    rows = []; miss_rows = []
    for st in cal:
        nd = ens.needs(st, transform(st, f, a, b))
        if nd is None: continue
        rows.append(np.sort(nd)[int(np.ceil(0.95 * len(nd))) - 1]); miss_rows.append(nd)
    c, _, _ = ens.calibrate(np.array(rows), miss_rows)
    res = []
    for ev in evs:
        val = []; inc = []; ratios = []
        for i, st in enumerate(ev):
            comps = transform(st, f, a, b); nd = ens.needs(st, comps)
            if nd is None: val.append(False); inc.append(0.0); continue
            fr = (nd <= c).mean(); inc.append(fr); val.append(fr >= 0.95)
            if i % 3 == 0: ratios.append(ens.area(comps, c) / st['foot'])
        res.append((100 * np.mean(val), np.mean(inc), np.median(ratios)))
    return c, res
cal = load(sys.argv[1]); evs = [load(p) for p in sys.argv[2].split(',')]
f = int(sys.argv[3])
for ab in sys.argv[4].split(','):
    a, b = map(float, ab.split(':'))
    c, res = run(cal, evs, f, a, b)
    print(f"file {f} a {a:.2f} b {b:.2f} x{c:.3f}  " + '  '.join(f"{v:.1f}% {i:.4f} {ar:.2f}" for v, i, ar in res), flush=True)
