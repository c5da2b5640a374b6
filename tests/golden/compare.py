#!/usr/bin/env python3
"""Before/after table of two sets of golden answers (one JSON per example).

    python3 tests/golden/compare.py BEFORE_DIR AFTER_DIR

For each example: the status, the number of keyframes, per correction its
time, selected candidate, divergence and candidates weighed, the
collision queries, and the largest change of any other number (so a change
that only moves last digits says so)."""
import json
import sys
from pathlib import Path


def numbers(x, path=""):
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return
    if isinstance(x, (int, float)):
        yield path, float(x)
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from numbers(v, f"{path}[{i}]")
    elif isinstance(x, dict):
        for k, v in x.items():
            if k != "elapsed_ms":
                yield from numbers(v, f"{path}.{k}")


def summary(d):
    cs = d.get("corrections", [])
    return (
        d.get("status"),
        len(d.get("keyframes", [])),
        "; ".join(
            f"t {c['time']:.3f} sel {c['selected']} θ {c['divergence_deg']:.3f}° n {c['candidates_evaluated']}"
            for c in cs
        ),
        d.get("stats", {}).get("collision_queries"),
    )


def main(before, after):
    print("| example | status | keyframes | corrections (time, selected, θ, candidates) | queries | largest other change |")
    print("|---|---|---|---|---|---|")
    for f in sorted(Path(after).glob("*.json")):
        new = json.loads(f.read_text())
        old_path = Path(before) / f.name
        if not old_path.exists():
            print(f"| {f.stem} | (new) | | {summary(new)[2]} | | |")
            continue
        old = json.loads(old_path.read_text())
        so, sn = summary(old), summary(new)
        a = dict(numbers(old))
        b = dict(numbers(new))
        common = a.keys() & b.keys()
        worst = max(((abs(a[k] - b[k]), k) for k in common), default=(0.0, ""))
        shape = "" if a.keys() == b.keys() else f"; {len(a.keys() ^ b.keys())} numbers added or removed"
        cell = lambda o, n: str(n) if o == n else f"{o} → {n}"
        print(
            f"| {f.stem} | {cell(so[0], sn[0])} | {cell(so[1], sn[1])} | {cell(so[2], sn[2])} | {cell(so[3], sn[3])} "
            f"| {worst[0]:.3g} at `{worst[1]}`{shape} |"
        )


if __name__ == "__main__":
    main(*sys.argv[1:3])
