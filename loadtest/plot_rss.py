#!/usr/bin/env python3
"""Draws the soak test's RSS samples (CSV: seconds,rss_kib) as an SVG line chart.

Standard library only: the samples and their rolling one-minute median as
polylines over labelled axes, with the warm-up's end and the threshold
soak.py judges the median by (--max-growth above the median of the first
minute after the warm-up) marked. Example, after loadtest/soak.py:

  loadtest/plot_rss.py loadtest/out/soak_rss.csv docs/figures/soak-rss.svg
"""
import argparse
import csv
import math
import statistics
import sys


def nice_step(span, ticks):
    """A round step (1, 2 or 5 × 10^k) giving about `ticks` intervals over `span`."""
    raw = span / max(ticks, 1)
    mag = 10 ** math.floor(math.log10(raw)) if raw > 0 else 1
    for m in (1, 2, 5, 10):
        if m * mag >= raw:
            return m * mag
    return 10 * mag


def esc(text):
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("csv", help="soak.py's samples (seconds,rss_kib)")
    ap.add_argument("svg", help="the chart to write")
    ap.add_argument("--title", default="viapoint soak test: resident memory (VmRSS) over time")
    ap.add_argument("--warmup", type=float, default=60, help="seconds of warm-up (soak.py --warmup; 60)")
    ap.add_argument("--max-growth", type=float, default=0.25, help="soak.py --max-growth (0.25)")
    args = ap.parse_args()

    with open(args.csv) as f:
        rows = [(float(r["seconds"]), int(r["rss_kib"]) / 1024) for r in csv.DictReader(f)]
    if not rows:
        print(f"no samples in {args.csv}", file=sys.stderr)
        return 1
    after = [m for t, m in rows if t > args.warmup] or [m for _, m in rows]
    window = max(1, min(60, len(after) // 3))
    level = statistics.median(after[:window])
    limit = level * (1 + args.max_growth)
    # The rolling median over the minute before each sample.
    rolling = [(t, statistics.median([m for u, m in rows if t - 60 < u <= t])) for t, _ in rows if t >= 60]

    width, height = 800, 500
    left, right, top, bottom = 70, 20, 40, 140
    pw, ph = width - left - right, height - top - bottom
    t_max = max(t for t, _ in rows) or 1
    y_top = max(max(m for _, m in rows), limit) * 1.08
    x_step = nice_step(t_max, 10)
    y_step = nice_step(y_top, 8)
    y_top = math.ceil(y_top / y_step) * y_step

    def x(t):
        return left + pw * t / t_max

    def y(m):
        return top + ph * (1 - m / y_top)

    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="12">',
        f'<rect width="{width}" height="{height}" fill="white"/>',
        f'<text x="{width / 2}" y="22" text-anchor="middle" font-size="15">{esc(args.title)}</text>',
    ]
    tick = 0.0
    while tick <= y_top + 1e-9:
        out.append(f'<line x1="{left}" y1="{y(tick):.1f}" x2="{left + pw}" y2="{y(tick):.1f}" stroke="#e4e4e4"/>')
        out.append(f'<text x="{left - 6}" y="{y(tick) + 4:.1f}" text-anchor="end">{tick:g}</text>')
        tick += y_step
    tick = 0.0
    while tick <= t_max + 1e-9:
        out.append(f'<line x1="{x(tick):.1f}" y1="{top + ph}" x2="{x(tick):.1f}" y2="{top + ph + 5}" stroke="black"/>')
        out.append(f'<text x="{x(tick):.1f}" y="{top + ph + 18}" text-anchor="middle">{tick:g}</text>')
        tick += x_step
    out.append(f'<line x1="{left}" y1="{top}" x2="{left}" y2="{top + ph}" stroke="black"/>')
    out.append(f'<line x1="{left}" y1="{top + ph}" x2="{left + pw}" y2="{top + ph}" stroke="black"/>')
    out.append(f'<text x="{left + pw / 2}" y="{top + ph + 36}" text-anchor="middle">time (s)</text>')
    out.append(f'<text x="18" y="{top + ph / 2}" text-anchor="middle" '
               f'transform="rotate(-90 18 {top + ph / 2})">RSS (MiB)</text>')
    if args.warmup < t_max:
        out.append(f'<line x1="{x(args.warmup):.1f}" y1="{top}" x2="{x(args.warmup):.1f}" y2="{top + ph}" '
                   f'stroke="#888" stroke-dasharray="4 3"/>')
        out.append(f'<text x="{x(args.warmup) + 4:.1f}" y="{top + 12}" fill="#555">end of warm-up</text>')
    out.append(f'<line x1="{left}" y1="{y(limit):.1f}" x2="{left + pw}" y2="{y(limit):.1f}" '
               f'stroke="#c33" stroke-dasharray="6 4"/>')
    points = " ".join(f"{x(t):.1f},{y(m):.1f}" for t, m in rows)
    out.append(f'<polyline points="{points}" fill="none" stroke="#8fb3dd" stroke-width="1"/>')
    if rolling:
        points = " ".join(f"{x(t):.1f},{y(m):.1f}" for t, m in rolling)
        out.append(f'<polyline points="{points}" fill="none" stroke="#0b3d78" stroke-width="2.5"/>')
    peak_t, peak_m = max(rows, key=lambda r: r[1])
    legend = [
        ('stroke="#8fb3dd" stroke-width="1"',
         f"RSS, sampled every second: {len(rows)} samples, peak {peak_m:.1f} MiB at {peak_t:g} s, "
         f"last {rows[-1][1]:.1f} MiB"),
        ('stroke="#0b3d78" stroke-width="2.5"', "its median over the minute before each sample"),
        ('stroke="#c33" stroke-dasharray="6 4"',
         f"the median's limit, {limit:.1f} MiB: +{args.max_growth:.0%} of {level:.1f} MiB, "
         f"its value over the first minute after the warm-up"),
    ]
    for k, (style, text) in enumerate(legend):
        ly = top + ph + 62 + 20 * k
        out.append(f'<line x1="{left}" y1="{ly}" x2="{left + 28}" y2="{ly}" {style}/>')
        out.append(f'<text x="{left + 36}" y="{ly + 4}">{esc(text)}</text>')
    out.append("</svg>")
    with open(args.svg, "w") as f:
        f.write("\n".join(out) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
