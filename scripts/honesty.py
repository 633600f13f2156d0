#!/usr/bin/env python3
"""Honesty of a task's beliefs over seeded runs, against the sim's truth.

    python3 scripts/honesty.py tasks/single_pin.task 200 [--cell CELL.toml] [--bin PATH]

Runs `sigmatask run TASK --seed S --json` for seeds 0..N-1 (two at a time)
and prints, per step and part, the mean NEES of the truth under the belief
with its degrees of freedom and the share inside the 95 % region; for each
insertion the offset belief's NEES (2 dof), the second pin's misalignment
across the line of the pins (1 dof, the turn ψ as an offset), the search
time, the predicted time and the lower bound; for each relative belief an
expectation asks about (`expect A relative to B`), its NEES (6 dof). Standard library only; the
binary defaults to target/release/sigmatask (`cargo build --release`).
"""

import argparse
import concurrent.futures
import json
import os
import subprocess
import sys
import tempfile

# χ² quantiles at 95 %.
Q95 = {1: 3.841, 2: 5.991, 3: 7.815, 6: 12.592}


def run(binary, task, seed, cell, folder):
    out = os.path.join(folder, f"{seed}.json")
    command = [binary, "run", task, "--seed", str(seed), "--json", out]
    if cell:
        command += ["--cell", cell]
    subprocess.run(command, capture_output=True, check=False)
    try:
        with open(out, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task")
    parser.add_argument("runs", type=int)
    parser.add_argument("--cell")
    parser.add_argument("--bin", default="target/release/sigmatask")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        with concurrent.futures.ThreadPoolExecutor(2) as pool:
            traces = list(
                pool.map(
                    lambda s: run(args.bin, args.task, s, args.cell, folder),
                    range(args.runs),
                )
            )
    traces = [t for t in traces if t]
    if not traces:
        sys.exit("no trace was written: is the binary built?")
    outcomes = {}
    for t in traces:
        outcomes[json.dumps(t["outcome"])] = outcomes.get(json.dumps(t["outcome"]), 0) + 1
    print(f"{args.task}: {len(traces)} runs, outcomes {outcomes}")
    nees = {}
    figures = {}
    for t in traces:
        for step in t["steps"]:
            key = f"{step['index']:2} {step.get('label') or step['verb']}"
            for part, record in step["parts"].items():
                if record.get("nees") is not None:
                    nees.setdefault((key, part, record["nees_dof"]), []).append(record["nees"])
            for record in step.get("relative", []):
                if record.get("nees") is not None:
                    name = f"{record['part']} in {record['relative_to']}"
                    nees.setdefault((key, name, record["nees_dof"]), []).append(record["nees"])
            d = step["details"]
            if d.get("kind") != "insert":
                continue
            if d.get("true_offset_nees") is not None:
                nees.setdefault((key, "offset", 2), []).append(d["true_offset_nees"])
            second = d.get("second_pin") or {}
            if second.get("true_misalignment_m"):
                across = second["true_misalignment_m"][0] - second["misalignment_mean_m"][0]
                nees.setdefault((key, "second pin across", 1), []).append(
                    (across / second["misalignment_sigma_m"]) ** 2
                )
            for name in ("search_time_s", "predicted_expected_time_s", "lower_bound_offset_s"):
                if d.get(name) is not None:
                    figures.setdefault((key, name), []).append(d[name])
    for (key, part, dof), values in sorted(nees.items()):
        mean = sum(values) / len(values)
        inside = sum(1 for v in values if v <= Q95[dof]) / len(values)
        print(f"{key:28} {part:18} n={len(values):4}  NEES {mean:6.2f} / {dof}  inside 95 %: {inside * 100:5.1f} %")
    for (key, name), values in sorted(figures.items()):
        print(f"{key:28} {name:28} mean {sum(values) / len(values):.3f} over {len(values)}")


if __name__ == "__main__":
    main()
