#!/usr/bin/env python3
"""Scores a pair list against GT poses: the share of pairs whose optical axes
are less than 30 / 45 degrees apart, and the recall of each image's K nearest
views (by optical-axis angle, among the images the pairs name) among the pairs.

    bench/pair_overlap.py GT_MODEL_DIR PAIRS.txt [K]

GT_MODEL_DIR holds a COLMAP text model (images.txt); PAIRS.txt has
"NAME_A NAME_B" lines, '#' comments allowed.
"""
import math
import sys


def optical_axes(images_txt):
    axes = {}
    lines = [l for l in open(images_txt) if not l.startswith("#")]
    for i in range(0, len(lines), 2):
        f = lines[i].split()
        if len(f) < 10:
            continue
        w, x, y, z = (float(v) for v in f[1:5])
        # Third row of R (cam_from_world): the camera's +z axis in world coordinates.
        axes[f[9]] = (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y))
    return axes


def main():
    gt, pairs_file = sys.argv[1], sys.argv[2]
    k = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    axes = optical_axes(f"{gt}/images.txt")

    def angle(a, b):
        dot = sum(p * q for p, q in zip(axes[a], axes[b]))
        return math.degrees(math.acos(max(-1.0, min(1.0, dot))))

    pairs = [l.split() for l in open(pairs_file) if l.strip() and not l.startswith("#")]
    chosen = {tuple(sorted(p)) for p in pairs}
    angles = [angle(a, b) for a, b in pairs]
    # The views of the subset: those named by a pair.
    names = sorted({name for pair in pairs for name in pair})
    hits = total = 0
    for n in names:
        nearest = sorted((angle(n, m), m) for m in names if m != n)[:k]
        for _, m in nearest:
            total += 1
            hits += tuple(sorted((n, m))) in chosen
    share = lambda limit: 100.0 * sum(a < limit for a in angles) / max(1, len(angles))
    print(f"{len(pairs)} pairs, {share(30):.1f} % under 30 deg, {share(45):.1f} % under 45 deg, "
          f"recall of the {k} nearest views {100.0 * hits / max(1, total):.1f} %")


if __name__ == "__main__":
    main()
