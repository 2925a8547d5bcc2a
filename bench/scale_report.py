#!/usr/bin/env python3
"""Tables and plot of bench/scale.sh's runs.

    bench/scale_report.py PROGRAM OUT PLOT.svg

Reads OUT/dino-N/ (densesfm/summary.json, colmap/model, times.txt), scores the
models against gt-colmap/ with `PROGRAM evaluate poses`, and writes
OUT/scale.md, OUT/scale.json and the SVG: wall time of the whole run and of
each stage against the matched pairs, log-log, with the exponent of a
least-squares power law fitted over the runs of at least FIT_MIN_VIEWS views
(environment, default 50).
"""
import glob
import json
import math
import os
import subprocess
import sys

STAGES = ["matches", "initial", "extended", "refined-1", "refined-2"]
COLORS = {"total": "#000000", "matches": "#1f77b4", "initial": "#d62728", "extended": "#2ca02c",
          "refined-1": "#9467bd", "refined-2": "#8c564b", "COLMAP": "#7f7f7f"}


def poses(prog, gt, model):
    if not os.path.isfile(os.path.join(model, "images.bin")):
        return None
    text = subprocess.run([prog, "evaluate", "poses", "--gt", gt, "--model", model, "--json"],
                          check=True, capture_output=True, text=True).stdout
    d = json.loads(text)
    return {f"auc@{a['threshold_deg']:g}": a["auc_percent"] for a in d["auc"]}


def registered(prog, model):
    if not os.path.isfile(os.path.join(model, "images.bin")):
        return 0
    text = subprocess.run([prog, "evaluate", "model", "--model", model, "--json"],
                          check=True, capture_output=True, text=True).stdout
    return json.loads(text)["num_registered_images"]


def times(path):
    rows = {}
    if os.path.isfile(path):
        for line in open(path):
            f = line.split()
            if len(f) >= 3:
                rows[f[0]] = {"wall_s": float(f[1]), "peak_mb": float(f[2]) / 1024,
                              "exit": int(f[3]) if len(f) > 3 else 0}
    return rows


def one_run(prog, d):
    n = sum(1 for _ in open(os.path.join(d, "names.txt")))
    gt = os.path.join(d, "gt-colmap")
    run = {"views": n}
    t = times(os.path.join(d, "times.txt"))
    summary_file = os.path.join(d, "densesfm", "summary.json")
    if os.path.isfile(summary_file):
        s = json.load(open(summary_file))
        stages = {st["name"]: st for st in s["stages"]}
        m = stages["matches"]["stats"]
        run["pairs"] = m["pairs"]
        run["matched_pairs"] = m["pairs"] - m["failed"]
        run["stages"] = {k: {"wall_s": v["wall_seconds"], "cpu_s": v.get("cpu_seconds", 0.0),
                             "peak_mb": v["peak_rss_mb"]} for k, v in stages.items()}
        run["wall_s"] = s["total_seconds"]
        run["peak_mb"] = s["peak_rss_mb"]
        run["registered"] = s["registered_images"]
        run["points"] = s["points"]
        run["auc"] = poses(prog, gt, os.path.join(d, "densesfm", "sparse"))
    colmap = {k: v for k, v in t.items() if k.startswith("colmap_")}
    if colmap:
        model = os.path.join(d, "colmap", "model")
        run["colmap"] = {"wall_s": sum(v["wall_s"] for v in colmap.values()),
                         "peak_mb": max(v["peak_mb"] for v in colmap.values()),
                         "steps": colmap, "registered": registered(prog, model),
                         "auc": poses(prog, gt, model)}
    return run


def fit(points):
    """Exponent b and factor a of y = a x^b by least squares in log-log."""
    pts = [(math.log(x), math.log(y)) for x, y in points if x > 0 and y > 0]
    if len(pts) < 2:
        return None
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    if sxx == 0:
        return None
    b = sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx
    return b, math.exp(my - b * mx)


def series(runs):
    out = {"total": [(r["matched_pairs"], r["wall_s"]) for r in runs if "wall_s" in r]}
    for st in STAGES:
        out[st] = [(r["matched_pairs"], r["stages"][st]["wall_s"]) for r in runs
                   if st in r.get("stages", {})]
    out["COLMAP"] = [(r["matched_pairs"], r["colmap"]["wall_s"]) for r in runs
                     if "colmap" in r and "matched_pairs" in r]
    return out


def ticks(log_lo, log_hi):
    """1, 2, 5 times the powers of ten between 10^log_lo and 10^log_hi."""
    return [m * 10 ** e for e in range(math.floor(log_lo), math.ceil(log_hi) + 1)
            for m in (1, 2, 5) if log_lo <= math.log10(m * 10 ** e) <= log_hi]


def svg(data, fits, path):
    w, h, left, right, top, bottom = 720, 480, 70, 170, 20, 50
    xs = [x for pts in data.values() for x, _ in pts]
    ys = [y for pts in data.values() for _, y in pts]
    if not xs:
        return
    x0, x1 = math.log10(min(xs)) - 0.1, math.log10(max(xs)) + 0.1
    y0, y1 = math.log10(max(min(ys), 0.1)) - 0.1, math.log10(max(ys)) + 0.1
    px = lambda x: left + (math.log10(x) - x0) / (x1 - x0) * (w - left - right)
    py = lambda y: h - bottom - (math.log10(max(y, 0.1)) - y0) / (y1 - y0) * (h - top - bottom)
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
             f'font-family="sans-serif" font-size="12">',
             f'<rect width="{w}" height="{h}" fill="white"/>',
             f'<rect x="{left}" y="{top}" width="{w - left - right}" height="{h - top - bottom}" '
             'fill="none" stroke="#444"/>']
    for v in ticks(x0, x1):
        parts.append(f'<line x1="{px(v):.1f}" y1="{h - bottom}" x2="{px(v):.1f}" '
                     f'y2="{h - bottom + 5}" stroke="#444"/><text x="{px(v):.1f}" '
                     f'y="{h - bottom + 18}" text-anchor="middle">{v:g}</text>')
    for v in ticks(y0, y1):
        parts.append(f'<line x1="{left - 5}" y1="{py(v):.1f}" x2="{left}" y2="{py(v):.1f}" '
                     f'stroke="#444"/><text x="{left - 8}" y="{py(v) + 4:.1f}" '
                     f'text-anchor="end">{v:g}</text>')
    parts.append(f'<text x="{(left + w - right) / 2}" y="{h - 12}" text-anchor="middle">'
                 'matched pairs</text>')
    parts.append(f'<text x="16" y="{(top + h - bottom) / 2}" text-anchor="middle" '
                 f'transform="rotate(-90 16 {(top + h - bottom) / 2})">wall time, s</text>')
    for i, (name, pts) in enumerate(data.items()):
        if not pts:
            continue
        color = COLORS[name]
        pts = sorted(pts)
        path_d = " ".join(f"{'M' if j == 0 else 'L'}{px(x):.1f},{py(y):.1f}"
                          for j, (x, y) in enumerate(pts))
        dash = ' stroke-dasharray="4 3"' if name == "COLMAP" else ""
        parts.append(f'<path d="{path_d}" fill="none" stroke="{color}" stroke-width="1.5"{dash}/>')
        for x, y in pts:
            parts.append(f'<circle cx="{px(x):.1f}" cy="{py(y):.1f}" r="3" fill="{color}"/>')
        label = name if name not in fits or fits[name] is None else \
            f"{name} (exp. {fits[name][0]:.2f})"
        ly = top + 16 + 18 * i
        parts.append(f'<line x1="{w - right + 10}" y1="{ly - 4}" x2="{w - right + 28}" '
                     f'y2="{ly - 4}" stroke="{color}" stroke-width="2"{dash}/>'
                     f'<text x="{w - right + 32}" y="{ly}">{label}</text>')
    parts.append("</svg>\n")
    with open(path, "w") as f:
        f.write("\n".join(parts))


def fmt_auc(auc):
    if not auc:
        return "– / – / –"
    return " / ".join(f"{auc[k]:.2f}" for k in ("auc@1", "auc@3", "auc@5"))


def table(runs, fits, fit_min):
    lines = ["| views | pairs (matched) | densesfm registered | AUC@1 / 3 / 5 | points | "
             + " | ".join(f"{s} s" for s in STAGES)
             + " | total s | peak RSS MB | COLMAP registered | COLMAP AUC@1 / 3 / 5 | COLMAP s | COLMAP MB |",
             "|" + "---|" * (11 + len(STAGES))]
    for r in runs:
        st = r.get("stages", {})
        c = r.get("colmap", {})
        stage_cells = " | ".join(f"{st[s]['wall_s']:.0f}" if s in st else "–" for s in STAGES)
        lines.append(
            f"| {r['views']} | {r.get('pairs', '–')} ({r.get('matched_pairs', '–')}) | "
            f"{r.get('registered', 0)}/{r['views']} | {fmt_auc(r.get('auc'))} | "
            f"{r.get('points', 0):,} | {stage_cells} | {r.get('wall_s', 0):.0f} | "
            f"{r.get('peak_mb', 0):.0f} | {c.get('registered', '–')}/{r['views']} | "
            f"{fmt_auc(c.get('auc'))} | {c.get('wall_s', 0):.0f} | {c.get('peak_mb', 0):.0f} |")
    lines.append("")
    lines.append(f"Exponent of wall time against matched pairs (runs of {fit_min}+ views): " +
                 ", ".join(f"{k} {v[0]:.2f}" for k, v in fits.items() if v))
    return "\n".join(lines) + "\n"


def main():
    prog, out, plot = sys.argv[1:4]
    fit_min = int(os.environ.get("FIT_MIN_VIEWS", "50"))
    runs = [one_run(prog, d) for d in glob.glob(os.path.join(out, "dino-*"))
            if os.path.isfile(os.path.join(d, "names.txt"))]
    runs.sort(key=lambda r: r["views"])
    data = series(runs)
    fitted = series([r for r in runs if r["views"] >= fit_min])
    fits = {k: fit(v) for k, v in fitted.items()}
    with open(os.path.join(out, "scale.json"), "w") as f:
        json.dump({"runs": runs, "fit_min_views": fit_min,
                   "exponents": {k: (v[0] if v else None) for k, v in fits.items()}}, f, indent=1)
    text = table(runs, fits, fit_min)
    with open(os.path.join(out, "scale.md"), "w") as f:
        f.write(text)
    svg(data, fits, plot)
    print(text, end="")


if __name__ == "__main__":
    main()
