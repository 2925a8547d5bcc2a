#!/usr/bin/env python3
"""Writes a copy of a COLMAP text model without one image (for the
re-registration benchmark). Points left with fewer than two observations are
dropped and the remaining images' links to them cleared.

    bench/drop_image.py MODEL_TXT_DIR OUTPUT_DIR IMAGE_NAME
"""
import os
import sys


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__.strip())
    src, dst, name = sys.argv[1:4]
    os.makedirs(dst, exist_ok=True)
    lines = open(os.path.join(src, "images.txt")).read().splitlines()
    body = [line for line in lines if not line.startswith("#")]
    dropped = None
    images = []
    for i in range(0, len(body) - 1, 2):
        fields = body[i].split()
        if fields[9] == name:
            dropped = fields[0]
        else:
            images.append([body[i], body[i + 1].split()])
    if dropped is None:
        sys.exit(f"{src}: no image named {name}")
    kept = set()
    points = []
    for line in open(os.path.join(src, "points3D.txt")):
        if line.startswith("#") or not line.strip():
            continue
        fields = line.split()
        track = fields[8:]
        pairs = [(track[k], track[k + 1]) for k in range(0, len(track), 2) if track[k] != dropped]
        if len(pairs) < 2:
            continue
        kept.add(fields[0])
        points.append(" ".join(fields[:8] + [x for pair in pairs for x in pair]))
    with open(os.path.join(dst, "images.txt"), "w") as out:
        for header, points2d in images:
            for k in range(2, len(points2d), 3):
                if points2d[k] != "-1" and points2d[k] not in kept:
                    points2d[k] = "-1"
            out.write(header + "\n" + " ".join(points2d) + "\n")
    with open(os.path.join(dst, "points3D.txt"), "w") as out:
        out.write("\n".join(points) + "\n")
    with open(os.path.join(dst, "cameras.txt"), "w") as out:
        out.write(open(os.path.join(src, "cameras.txt")).read())
    print(f"dropped {name} (image {dropped}); {len(points)} points kept")


if __name__ == "__main__":
    main()
