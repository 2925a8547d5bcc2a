#!/usr/bin/env python3
"""Writes the awkward image files of the bad-input CLI tests from one 8-bit RGB PNG.

Only the standard library is used (no OpenCV/PIL in CI's Python), so this holds
a minimal PNG decoder/encoder; JPEGs go through cjpeg (libjpeg-turbo-progs).
  bad_images.py KIND SRC.png DST      KIND: gray rgba rgb16 black rot90exif truncated
"""
import struct
import subprocess
import sys
import zlib


def read_png(path):
    data = open(path, "rb").read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        sys.exit(f"{path}: not a PNG")
    pos, idat, width = 8, b"", 0
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, color, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if (depth, color, interlace) != (8, 2, 0):
                sys.exit(f"{path}: only 8-bit RGB non-interlaced PNGs are supported")
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw, stride, bpp = zlib.decompress(idat), width * 3, 3
    rows, prev = [], bytearray(stride)
    for y in range(height):
        start = y * (stride + 1)
        filt, line = raw[start], bytearray(raw[start + 1:start + 1 + stride])
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b, c = prev[i], prev[i - bpp] if i >= bpp else 0
            if filt == 1:
                line[i] = (line[i] + a) & 255
            elif filt == 2:
                line[i] = (line[i] + b) & 255
            elif filt == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif filt == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(line)
        prev = line
    # Pixels as [row][x] = (r, g, b).
    return [[tuple(r[3 * x:3 * x + 3]) for x in range(width)] for r in rows]


def png_chunk(kind, body):
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def write_png(path, rows, color, depth):
    """rows: lists of per-pixel sample tuples; color 0 gray, 2 RGB, 6 RGBA."""
    fmt = ">%dH" if depth == 16 else "%dB"
    raw = b"".join(b"\0" + struct.pack(fmt % (len(r) * len(r[0])), *[s for p in r for s in p])
                   for r in rows)
    ihdr = struct.pack(">IIBBBBB", len(rows[0]), len(rows), depth, color, 0, 0, 0)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr) +
                png_chunk(b"IDAT", zlib.compress(raw)) + png_chunk(b"IEND", b""))


def exif_orientation_app1(orientation):
    # Big-endian TIFF header, one IFD with the Orientation tag (0x0112, SHORT).
    ifd = struct.pack(">H", 1) + struct.pack(">HHIHH", 0x0112, 3, 1, orientation, 0) + b"\0" * 4
    tiff = b"MM\0\x2a" + struct.pack(">I", 8) + ifd
    body = b"Exif\0\0" + tiff
    return b"\xff\xe1" + struct.pack(">H", len(body) + 2) + body


def main():
    kind, src, dst = sys.argv[1:4]
    rows = read_png(src)
    if kind == "gray":
        # OpenCV's BGR2GRAY weights, so the matcher sees nearly the same image.
        write_png(dst, [[(round(0.299 * r + 0.587 * g + 0.114 * b),) for r, g, b in row]
                        for row in rows], 0, 8)
    elif kind == "rgba":
        write_png(dst, [[p + (255,) for p in row] for row in rows], 6, 8)
    elif kind == "rgb16":
        # v * 257 maps 8-bit v to the full 16-bit range and back exactly.
        write_png(dst, [[tuple(257 * s for s in p) for p in row] for row in rows], 2, 16)
    elif kind == "black":
        write_png(dst, [[(0, 0, 0) for _ in row] for row in rows], 2, 8)
    elif kind == "truncated":
        data = open(src, "rb").read()
        open(dst, "wb").write(data[:len(data) // 2])
    elif kind == "rot90exif":
        # Pixels stored rotated 90 degrees clockwise, EXIF orientation 8 (rotate
        # 90 counter-clockwise to display): a viewer shows the original upright.
        h, w = len(rows), len(rows[0])
        stored = [[rows[h - 1 - x][y] for x in range(h)] for y in range(w)]
        ppm = b"P6\n%d %d\n255\n" % (h, w) + bytes(s for r in stored for p in r for s in p)
        jpeg = subprocess.run(["cjpeg", "-quality", "95"], input=ppm, check=True,
                              stdout=subprocess.PIPE).stdout
        if jpeg[:2] != b"\xff\xd8":
            sys.exit("cjpeg did not write a JPEG")
        # The APP1 segment goes right after SOI (before cjpeg's JFIF APP0 is fine too).
        open(dst, "wb").write(jpeg[:2] + exif_orientation_app1(8) + jpeg[2:])
    else:
        sys.exit(f"unknown kind {kind}")


if __name__ == "__main__":
    main()
