#!/usr/bin/env python3
"""Prints the per-frame cost table from criterion's results (target/criterion/<group>/<op>/<model>).

Usage: cargo bench --bench filter && python3 scripts/bench_table.py
Columns are medians in µs; the last column is the chain's cost relative to the 3-dof chain.
"""
import json
import pathlib
import sys

root = pathlib.Path(__file__).resolve().parent.parent / "target" / "criterion"
ops = ["predict", "update_markers", "update_imu", "frame"]
rows = {}
for est in root.glob("*/*/*/new/estimates.json"):
    group, op, model = est.parts[-5], est.parts[-4], est.parts[-3]
    median = json.loads(est.read_text())["median"]["point_estimate"] / 1000.0
    rows.setdefault((group, model), {})[op] = median
if not rows:
    sys.exit("no criterion results: run `cargo bench --bench filter` first")
base = rows.get(("chain", "003dof"), {}).get("frame")
print(f"| group | model | " + " | ".join(f"{o} µs" for o in ops) + " | frame / 3-dof frame |")
print("|---" * (len(ops) + 3) + "|")
for (group, model) in sorted(rows):
    r = rows[(group, model)]
    cells = " | ".join(f"{r[o]:.1f}" if o in r else "-" for o in ops)
    ratio = f"{r['frame'] / base:.1f}" if base and "frame" in r else "-"
    print(f"| {group} | {model} | {cells} | {ratio} |")
