"""Offline score of serving each perceived cluster from a specialist model file, from
route_dump CSVs (services/eval/examples/route_dump.rs): python3 route_score.py CAL.csv EVAL.csv
[POLICIES]. Each policy's scale is calibrated on CAL (epsilon 0.015, mean miss 0.008, as
`gmipc calibrate`), then valid steps, inclusion and the union area ratio median on EVAL.
Policies: mixed (file 0 everywhere), sofa (file 1), truth (each cluster to file 2 when the
nearest V_t sample is a chair's, file 1 for a sofa's), sizeT (file 1 when the cluster spans T m
or more, else file 2), bothT, mxcT. Needs numpy."""
import sys, collections, numpy as np
TAU = 5.991464547107979
def load(path):
    kinds = {}; slots = collections.defaultdict(dict); comps = collections.defaultdict(list)
    pts = collections.defaultdict(list); foot = {}
    for line in open(path):
        r = line.rstrip().split(',')
        t = r[0]
        if t == 'O': kinds[(int(r[1]), int(r[2]))] = r[3]
        elif t == 'S':
            k = (int(r[1]), int(r[2])); slots[k][int(r[3])] = tuple(map(float, r[4:11]))
        elif t == 'C':
            k = (int(r[1]), int(r[2])); comps[k].append((int(r[3]), int(r[4]), *map(float, r[5:11])))
        elif t == 'P':
            k = (int(r[1]), int(r[2])); pts[k].append((float(r[3]), float(r[4]), int(r[5])))
        elif t == 'F': foot[(int(r[1]), int(r[2]))] = float(r[3])
    steps = []
    for k in foot:
        if k not in pts: continue
        P = np.array(pts[k]); steps.append(dict(key=k, slots=slots.get(k, {}), comps=comps.get(k, []),
            P=P[:, :2], obs=P[:, 2].astype(int), foot=foot[k], kinds=kinds))
    return steps

def slot_kind_truth(st, j):
    cx, cy = st['slots'][j][0], st['slots'][j][1]
    d = np.hypot(st['P'][:, 0] - cx, st['P'][:, 1] - cy)
    i = int(np.argmin(d))
    if d[i] > 1.0: return None
    return st['kinds'][(st['key'][0], int(st['obs'][i]))]

def route(st, policy):
    """-> list of (mx,my,xx,xy,yy) served."""
    out = []
    by = collections.defaultdict(list)
    for f, j, mx, my, xx, xy, yy, w in st['comps']:
        by[(f, j)].append((mx, my, xx, xy, yy))
    for j, s in st['slots'].items():
        cells, along, lat, inview, tall = s[2], s[3], s[4], s[5], s[6]
        if policy == 'mixed': files = [0]
        elif policy == 'sofa': files = [1]
        elif policy == 'truth':
            k = slot_kind_truth(st, j)
            files = [2] if k == 'Chair' else [1] if k == 'LSofa' else [0]
        elif policy.startswith('size'):
            T = float(policy[4:])
            files = [1] if max(along, lat) >= T else [2]
        elif policy.startswith('both'):
            T = float(policy[4:])
            files = [1] if max(along, lat) >= T else [1, 2]
        elif policy.startswith('mxc'):  # mixed for big, chair for small
            T = float(policy[3:])
            files = [0] if max(along, lat) >= T else [2]
        for f in files: out += by[(f, j)]
    return out

def needs(st, comps):
    if not comps: return None
    C = np.array(comps)
    dx = st['P'][:, None, 0] - C[None, :, 0]; dy = st['P'][:, None, 1] - C[None, :, 1]
    xx, xy, yy = C[:, 2], C[:, 3], C[:, 4]; det = xx * yy - xy * xy
    d2 = (yy * dx * dx - 2 * xy * dx * dy + xx * dy * dy) / det / TAU
    return d2.min(axis=1)

G = np.linspace(-5 + 0.025, 5 - 0.025, 200); GX, GY = np.meshgrid(G, G); GX = GX.ravel(); GY = GY.ravel()
def area(comps, c):
    if not comps: return 0.0
    inside = np.zeros(GX.shape, bool)
    for mx, my, xx, xy, yy in comps:
        dx = GX - mx; dy = GY - my; det = xx * yy - xy * xy
        inside |= (yy * dx * dx - 2 * xy * dx * dy + xx * dy * dy) / det <= TAU * c
    return inside.sum() * 0.05 * 0.05

def calibrate(scores, miss_rows, eps=0.015, miss=0.008):
    s = np.sort(scores); n = len(s)
    c1 = s[min(n - 1, int(np.ceil((n + 1) * (1 - eps))) - 1)]
    lo, hi = np.log(1e-3), np.log(1e4)
    def bound(c): return (sum((r > c).mean() for r in miss_rows) + 1) / (n + 1)
    for _ in range(50):
        m = 0.5 * (lo + hi)
        if bound(np.exp(m)) <= miss: hi = m
        else: lo = m
    return max(c1, np.exp(hi)), c1, np.exp(hi)

if __name__ == '__main__':
    cal = load(sys.argv[1]); ev = load(sys.argv[2])
    policies = sys.argv[3].split(',') if len(sys.argv) > 3 else ['mixed', 'truth', 'size0.8']
    for pol in policies:
        rows = []; miss_rows = []
        for st in cal:
            nd = needs(st, route(st, pol))
            if nd is None: continue
            rows.append(np.sort(nd)[int(np.ceil(0.95 * len(nd))) - 1]); miss_rows.append(nd)
        c, c1, c2 = calibrate(np.array(rows), miss_rows)
        val = []; inc = []; ratios = []
        for i, st in enumerate(ev):
            comps = route(st, pol); nd = needs(st, comps)
            if nd is None: val.append(False); inc.append(0.0); continue
            fr = (nd <= c).mean(); inc.append(fr); val.append(fr >= 0.95)
            if i % 3 == 0: ratios.append(area(comps, c) / st['foot'])
        print(f"{pol:10s} scale x{c:.3f} (conf {c1:.3f} risk {c2:.3f})  valid {100*np.mean(val):.1f}%  incl {np.mean(inc):.4f}  area median {np.median(ratios):.2f} mean {np.mean(ratios):.2f}  steps {len(ev)}", flush=True)
