#!/usr/bin/env python3
"""Radial component of a model's reprojection residuals, in rings from the image centre.

    bench/radial_residuals.py MODEL_TXT_DIR [RINGS]

MODEL_TXT_DIR is a COLMAP text model with one PINHOLE camera (e.g. OUT/sparse-txt of a run with
GT intrinsics). For each image, and over all images, prints the mean of (observed - projected)
along the direction away from the principal point, per ring of equal width from the centre to
the farthest corner: a trend with the radius means distortion the camera model does not hold.
"""
import math
import sys


def rotate(q, v):
    w, x, y, z = q
    rows = ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))
    return [sum(r[i] * v[i] for i in range(3)) for r in rows]


def data_lines(path):
    return [l.rstrip("\n") for l in open(path, encoding="utf-8") if not l.startswith("#")]


def main():
    folder = sys.argv[1]
    rings = int(sys.argv[2]) if len(sys.argv) > 2 else 6
    camera = data_lines(folder + "/cameras.txt")[0].split()
    if camera[1] != "PINHOLE":
        sys.exit(f"{folder}/cameras.txt: expected one PINHOLE camera, got {camera[1]}")
    width, height = float(camera[2]), float(camera[3])
    fx, fy, cx, cy = map(float, camera[4:8])
    max_radius = math.hypot(max(cx, width - cx), max(cy, height - cy))
    points = {}
    for line in data_lines(folder + "/points3D.txt"):
        fields = line.split()
        points[int(fields[0])] = tuple(map(float, fields[1:4]))
    lines = data_lines(folder + "/images.txt")
    total, count_all = [0.0] * rings, [0] * rings
    for i in range(0, len(lines) - 1, 2):
        fields = lines[i].split(" ", 9)
        q, t, name = tuple(map(float, fields[1:5])), tuple(map(float, fields[5:8])), fields[9]
        sums, counts = [0.0] * rings, [0] * rings
        obs = lines[i + 1].split()
        for k in range(0, len(obs), 3):
            point_id = int(obs[k + 2])
            if point_id < 0:
                continue
            x, y = float(obs[k]), float(obs[k + 1])
            cam = [a + b for a, b in zip(rotate(q, points[point_id]), t)]
            u, v = fx * cam[0] / cam[2] + cx, fy * cam[1] / cam[2] + cy
            dx, dy = x - cx, y - cy
            radius = math.hypot(dx, dy)
            if radius < 1:
                continue
            ring = min(rings - 1, int(radius / max_radius * rings))
            radial = ((x - u) * dx + (y - v) * dy) / radius
            sums[ring] += radial
            counts[ring] += 1
            total[ring] += radial
            count_all[ring] += 1
        print(name, " ".join(f"{s / max(1, c):+.3f}({c})" for s, c in zip(sums, counts)))
    print("all", " ".join(f"{s / max(1, c):+.3f}" for s, c in zip(total, count_all)))


if __name__ == "__main__":
    main()
