#!/usr/bin/env python3
"""A scene made of some views of another: image symlinks and the GT model of those views.

    bench/subset_scene.py SRC DST (--step K | --count N)

SRC holds the images (directly or in images/) and gt-colmap/ (COLMAP text model).
--step K keeps views 1, 1 + K, 1 + 2K, ... in name order; --count N keeps N views
spread evenly over the sequence (view floor(i * total / N) for i < N). Writes
DST/images/ (symlinks), DST/names.txt and DST/gt-colmap/ (cameras, the kept
images' poses, no points), replacing what was there.
"""
import argparse
import os
import shutil
import sys

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def kept_names(names, step, count):
    if step:
        return names[::step]
    if count > len(names):
        sys.exit(f"subset_scene.py: {count} views asked, the scene has {len(names)}")
    return [names[i * len(names) // count] for i in range(count)]


def write_gt(src_gt, dst_gt, keep):
    os.makedirs(dst_gt)
    shutil.copyfile(os.path.join(src_gt, "cameras.txt"), os.path.join(dst_gt, "cameras.txt"))
    with open(os.path.join(dst_gt, "points3D.txt"), "w") as f:
        f.write("# empty\n")
    with open(os.path.join(src_gt, "images.txt")) as f:
        body = [line.rstrip("\n") for line in f if not line.startswith("#")]
    with open(os.path.join(dst_gt, "images.txt"), "w") as f:
        f.write("# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n# POINTS2D[]\n")
        for i in range(0, len(body) - 1, 2):
            fields = body[i].split()
            if len(fields) >= 10 and fields[9] in keep:
                f.write(body[i] + "\n" + body[i + 1] + "\n")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("src")
    parser.add_argument("dst")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--step", type=int)
    group.add_argument("--count", type=int)
    args = parser.parse_args()
    image_dir = os.path.join(args.src, "images")
    if not os.path.isdir(image_dir):
        image_dir = args.src
    gt = os.path.join(args.src, "gt-colmap")
    if not os.path.isfile(os.path.join(gt, "images.txt")):
        sys.exit(f"subset_scene.py: {gt}/images.txt missing")
    names = sorted(n for n in os.listdir(image_dir) if n.lower().endswith(IMAGE_SUFFIXES))
    if (args.step or 1) < 1 or (args.count is not None and args.count < 1):
        sys.exit("subset_scene.py: --step and --count must be positive")
    keep = kept_names(names, args.step, args.count)
    shutil.rmtree(args.dst, ignore_errors=True)
    os.makedirs(os.path.join(args.dst, "images"))
    for name in keep:
        os.symlink(os.path.realpath(os.path.join(image_dir, name)),
                   os.path.join(args.dst, "images", name))
    with open(os.path.join(args.dst, "names.txt"), "w") as f:
        f.write("".join(n + "\n" for n in keep))
    write_gt(gt, os.path.join(args.dst, "gt-colmap"), set(keep))


if __name__ == "__main__":
    main()
