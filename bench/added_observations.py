#!/usr/bin/env python3
"""Reprojection error of the observations track extension adds, under the poses of each model.

bench/added_observations.py INPUT_TXT EXTENDED_TXT REFINED_TXT: COLMAP text models (PINHOLE-style
fx fy cx cy first) of the input to `densesfm extend`, its output, and a later model with the same
point ids. "Added" = (point, image) pairs not in the input track."""
import math
import statistics
import sys

def load(d):
    cams = {}
    for l in open(d + '/cameras.txt'):
        if l.startswith('#'): continue
        t = l.split(); cams[int(t[0])] = list(map(float, t[4:]))
    imgs = {}
    lines = [l for l in open(d + '/images.txt') if not l.startswith('#')]
    for i in range(0, len(lines), 2):
        t = lines[i].split()
        w, x, y, z = map(float, t[1:5]); tr = list(map(float, t[5:8]))
        R = [[1-2*(y*y+z*z), 2*(x*y-z*w), 2*(x*z+y*w)], [2*(x*y+z*w), 1-2*(x*x+z*z), 2*(y*z-x*w)], [2*(x*z-y*w), 2*(y*z+x*w), 1-2*(x*x+y*y)]]
        p = list(map(float, lines[i+1].split()))
        xy = [(p[k], p[k+1]) for k in range(0, len(p), 3)]
        imgs[int(t[0])] = (R, tr, int(t[8]), xy)
    pts = {}
    for l in open(d + '/points3D.txt'):
        if l.startswith('#'): continue
        t = l.split(); tr = list(map(int, t[8:]))
        pts[int(t[0])] = (list(map(float, t[1:4])), list(zip(tr[0::2], tr[1::2])))
    return cams, imgs, pts
def err(cams, imgs, X, iid, idx):
    R, t, cid, xy = imgs[iid]; fx, fy, cx, cy = cams[cid][:4]
    c = [sum(R[r][k] * X[k] for k in range(3)) + t[r] for r in range(3)]
    return math.hypot(fx * c[0] / c[2] + cx - xy[idx][0], fy * c[1] / c[2] + cy - xy[idx][1])
init, ext, ref = (load(d) for d in sys.argv[1:4])
init_imgs = {pid: {i for i, _ in tr} for pid, (X, tr) in init[2].items()}
for name, m in (('extended', ext), ('extended + refined (known poses, no BA)', ref)):
    added, orig = [], []
    for pid, (X, tr) in m[2].items():
        base = init_imgs.get(pid, set())
        for iid, idx in tr:
            (orig if iid in base else added).append(err(m[0], m[1], X, iid, idx))
    for label, e in (('original', orig), ('added', added)):
        n = len(e)
        print(f"{name}: {label} {n} obs, reprojection error under GT poses mean {sum(e)/n:.3f} median {statistics.median(e):.3f} px, "
              f"<=1 px {100*sum(v<=1 for v in e)/n:.1f} %, <=2 px {100*sum(v<=2 for v in e)/n:.1f} %")
